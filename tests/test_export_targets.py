"""Exports in each reader's own robot model: joint order and body set per robot, checked by loading
the files into the robots' MJCFs with MuJoCo's own forward kinematics; the chair the motion starts
on, loaded with the robot; the qpos npz; the fps a BeyondMimic user must pass; and mjlab's and
holosoma-retargeting's own code reading the files, in the trackers' venv (tests/tracker_venv.py)."""
from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

from solvers.errors import InputError
from solvers.robot.description import PROJECT_ROOT
from solvers.session.export import export_trajectory, reader_kinematics
from solvers.session.export.chair import chair_of
from solvers.session.export.kinematics import robot_kinematics
from solvers.robot.robots.g1 import GMR_JOINTS as G1_GMR_JOINTS
from solvers.session.export.targets import TargetModel, mjcf_order
from solvers.session.files import load_session
from solvers.trajectory import RobotTrajectory
from studio.cli import main

EXAMPLE = PROJECT_ROOT / "sessions" / "example_natural.json"
CB_XML = PROJECT_ROOT / "assets" / "robots" / "cb" / "cb.xml"
MM = 1e-3
# GMR's g1_mocap_29dof.xml and BeyondMimic's joint_names, as DESIGN.md's "Trackers' contracts" lists them.
GMR_G1_JOINTS = [
    "left_hip_pitch_joint", "left_hip_roll_joint", "left_hip_yaw_joint", "left_knee_joint",
    "left_ankle_pitch_joint", "left_ankle_roll_joint", "right_hip_pitch_joint", "right_hip_roll_joint",
    "right_hip_yaw_joint", "right_knee_joint", "right_ankle_pitch_joint", "right_ankle_roll_joint",
    "waist_yaw_joint", "waist_roll_joint", "waist_pitch_joint", "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint", "left_shoulder_yaw_joint", "left_elbow_joint", "left_wrist_roll_joint",
    "left_wrist_pitch_joint", "left_wrist_yaw_joint", "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint", "right_shoulder_yaw_joint", "right_elbow_joint", "right_wrist_roll_joint",
    "right_wrist_pitch_joint", "right_wrist_yaw_joint",
]
# Links of the G1's URDF on fixed joints: no MJCF body carries them.
G1_FIXED_LINKS = {"imu_in_pelvis", "pelvis_contour_link", "d435_link", "head_link", "imu_in_torso",
                  "left_rubber_hand", "right_rubber_hand", "logo_link", "mid360_link"}


@pytest.fixture(scope="module")
def cb_motion() -> tuple[RobotTrajectory, str]:
    session = load_session(EXAMPLE)
    assert session.trajectory is not None and session.robot_id == "cb"
    return session.trajectory, "cb"


@pytest.fixture(scope="module")
def g1_motion() -> tuple[RobotTrajectory, str]:
    """The G1's natural rise (the shipped clip retargeted on the CAD model: about 8 s)."""
    from solvers.pipeline import retarget_clip
    from solvers.settings import IKSettings

    out = retarget_clip(PROJECT_ROOT / "assets" / "clips" / "sts_natural.c3d", robot_id="g1",
                        ik_settings=IKSettings(mass_model="cad"))
    return out.result.trajectory, "g1"


def g1_mjcf() -> Path:
    from solvers.robot.robots import g1

    return g1.mjcf_file()


def mujoco_fk(mjcf: Path, qpos: np.ndarray, bodies: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """World positions (T, B, 3) and wxyz quaternions (T, B, 4) of ``bodies`` by mj_kinematics."""
    model = mujoco.MjModel.from_xml_path(str(mjcf))
    data = mujoco.MjData(model)
    ids = [model.body(b).id for b in bodies]
    pos = np.zeros((qpos.shape[0], len(ids), 3))
    quat = np.zeros((qpos.shape[0], len(ids), 4))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[t], quat[t] = data.xpos[ids], data.xquat[ids]
    return pos, quat


def same_rotation(a_wxyz: np.ndarray, b_wxyz: np.ndarray) -> float:
    """Largest angle (rad) between two stacks of orientations."""
    dot = np.abs(np.sum(a_wxyz * b_wxyz, axis=-1)) / (np.linalg.norm(a_wxyz, axis=-1) * np.linalg.norm(b_wxyz, axis=-1))
    return float(np.max(2.0 * np.arccos(np.clip(dot, -1.0, 1.0))))


# ---------------------------------------------------------------------------------------------
# Joint order and body set per reader


def test_g1_gmr_and_beyondmimic_joint_order_is_their_list_and_the_g1_mjcf_order() -> None:
    assert list(G1_GMR_JOINTS) == GMR_G1_JOINTS
    joints, bodies = mjcf_order(g1_mjcf())
    assert list(joints) == GMR_G1_JOINTS
    for fmt in ("gmr", "beyondmimic", "mjlab", "qpos"):
        kin, target = reader_kinematics("g1", fmt)
        assert list(kin.joint_names) == GMR_G1_JOINTS and target is not None
        assert kin.body_names == bodies


def test_mjcf_order_is_the_compiled_models_order() -> None:
    for mjcf in (CB_XML, g1_mjcf()):
        model = mujoco.MjModel.from_xml_path(str(mjcf))
        joints, bodies = mjcf_order(mjcf)
        hinges = [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] != mujoco.mjtJoint.mjJNT_FREE]
        assert list(joints) == hinges
        assert list(bodies) == [model.body(b).name for b in range(1, model.nbody)]


def test_cb_exports_follow_cb_xml_not_pinocchio(cb_motion, tmp_path: Path) -> None:
    traj, robot = cb_motion
    joints, bodies = mjcf_order(CB_XML)
    assert joints[0] == "waist_yaw" and robot_kinematics("cb").joint_names[0] == "l_hip_yaw"
    export_trajectory(traj, robot, "mjlab", tmp_path / "m.npz", fps=50)
    export_trajectory(traj, robot, "gmr", tmp_path / "m.pkl", fps=50)
    export_trajectory(traj, robot, "qpos", tmp_path / "q.npz", fps=50)
    from solvers.session.export.trackers import read_gmr

    d = np.load(tmp_path / "m.npz")
    assert tuple(d["joint_names"]) == joints and tuple(d["body_names"]) == bodies
    assert read_gmr(tmp_path / "m.pkl").extra["link_body_list"] == list(bodies)
    q = np.load(tmp_path / "q.npz")
    assert tuple(q["joint_names"]) == joints
    np.testing.assert_array_equal(q["qpos"][:, 7:], d["joint_pos"])
    k = joints.index("l_knee")
    np.testing.assert_allclose(d["joint_pos"][:, k], traj.joint("l_knee")[::2], atol=1e-12)


@pytest.mark.parametrize("robot", ["cb", "g1"])
def test_loaded_into_the_robot_mjcf_by_qpos_fk_matches_the_exported_bodies_within_1mm(
        robot: str, cb_motion, g1_motion, tmp_path: Path) -> None:
    """What a GMR or plain MuJoCo user does: ``qpos = [root_pos, wxyz, dof_pos]`` into the MJCF."""
    traj, _ = cb_motion if robot == "cb" else g1_motion
    mjcf = CB_XML if robot == "cb" else g1_mjcf()
    export_trajectory(traj, robot, "mjlab", tmp_path / "m.npz", fps=50)
    export_trajectory(traj, robot, "gmr", tmp_path / "m.pkl", fps=50)
    from solvers.session.export.trackers import read_gmr

    d = np.load(tmp_path / "m.npz")
    gmr = read_gmr(tmp_path / "m.pkl")
    np.testing.assert_array_equal(gmr.dof_pos_rad, d["joint_pos"])
    qpos = np.column_stack([gmr.root_pos_m, gmr.root_quat_wxyz, gmr.dof_pos_rad])
    pos, quat = mujoco_fk(mjcf, qpos, list(d["body_names"]))
    error_m = np.abs(pos - d["body_pos_w"]).max()
    assert error_m < MM, error_m
    assert same_rotation(quat, d["body_quat_w"]) < 1e-3
    print(f"{robot}: MuJoCo FK of the exported qpos vs the exported bodies, max {error_m * 1e3:.4f} mm")


def test_the_g1_mjlab_npz_has_the_mjcf_bodies_in_order_and_no_fixed_links(g1_motion, tmp_path: Path) -> None:
    traj, robot = g1_motion
    export_trajectory(traj, robot, "mjlab", tmp_path / "m.npz", fps=50)
    d = np.load(tmp_path / "m.npz")
    _, bodies = mjcf_order(g1_mjcf())
    assert list(d["body_names"]) == list(bodies) and len(bodies) == 30
    assert not set(d["body_names"]) & G1_FIXED_LINKS
    assert set(G1_FIXED_LINKS) <= set(robot_kinematics("g1").body_names)  # the URDF has them
    assert d["body_pos_w"].shape[1] == d["body_quat_w"].shape[1] == d["body_ang_vel_w"].shape[1] == 30
    # mjlab's MotionLoader reads its anchor by the entity's index of torso_link.
    torso = list(bodies).index("torso_link")
    pos, _ = mujoco_fk(g1_mjcf(), np.column_stack([d["body_pos_w"][:, 0], d["body_quat_w"][:, 0], d["joint_pos"]]),
                       ["torso_link"])
    np.testing.assert_allclose(d["body_pos_w"][:, torso], pos[:, 0], atol=MM)


def test_a_name_missing_from_the_target_refuses_the_export_naming_it(cb_motion, tmp_path: Path) -> None:
    traj, robot = cb_motion
    kin = robot_kinematics(robot)
    target = TargetModel("a reader", None, kin.joint_names[:-1] + ("tail_joint",), kin.body_names[:3] + ("tail",))
    with pytest.raises(InputError) as err:
        kin.in_order(target.joint_names, target.body_names, target.reader)
    for name in ("tail_joint", "tail", kin.joint_names[-1], "a reader"):
        assert name in str(err.value)
    dropped = RobotTrajectory(**{**traj.__dict__, "joint_names": traj.joint_names[1:],
                                 "joints_rad": traj.joints_rad[:, 1:]})
    with pytest.raises(InputError, match=traj.joint_names[0]):
        export_trajectory(dropped, robot, "qpos", tmp_path / "x.npz")
    assert not (tmp_path / "x.npz").exists()


# ---------------------------------------------------------------------------------------------
# qpos npz and the fps


def test_qpos_npz_is_xyz_wxyz_joints_with_its_fps(cb_motion, tmp_path: Path) -> None:
    traj, robot = cb_motion
    result = export_trajectory(traj, robot, "qpos", tmp_path / "q.npz", fps=30)
    q = np.load(tmp_path / "q.npz")
    n = len(mjcf_order(CB_XML)[0])
    assert q["qpos"].shape == (result.frames, 7 + n) and int(q["fps"]) == 30
    np.testing.assert_allclose(q["qpos"][0, :3], traj.base_pos_m[0], atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(q["qpos"][0, 3:7] * traj.base_quat_wxyz[0])), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(q["qpos"][:, 3:7], axis=1), 1.0, atol=1e-12)


def test_beyondmimic_states_the_input_fps_and_30fps_works(tmp_path: Path, capsys) -> None:
    out = tmp_path / "natural_30fps.csv"
    assert main(["export", str(EXAMPLE), "--format", "beyondmimic", "--fps", "30", "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "--input_fps 30" in printed
    table = np.loadtxt(out, delimiter=",")
    traj = load_session(EXAMPLE).trajectory
    assert table.shape[0] == int(np.floor((traj.time_s[-1] - traj.time_s[0]) * 30 + 1e-9)) + 1
    assert main(["export", str(EXAMPLE), "--format", "beyondmimic", "--out", str(tmp_path / "b.csv"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert "--input_fps 50" in result["input_fps"]
    assert "holosoma" not in result
    assert main(["export", str(EXAMPLE), "--format", "qpos", "--out", str(tmp_path / "q.npz"), "--json"]) == 0
    result = json.loads(capsys.readouterr().out.splitlines()[-1])
    assert "--input-fps 50" in result["holosoma"] and "input_fps" not in result


# ---------------------------------------------------------------------------------------------
# The chair travels with the motion


def seat_penetration_m(scene: Path, qpos0: np.ndarray) -> float:
    """Deepest overlap (m, 0 when clear) of the seat with any robot geom that can touch it."""
    model = mujoco.MjModel.from_xml_path(str(scene))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos0
    mujoco.mj_forward(model, data)
    seat = model.geom("seat").id
    chair = model.body("chair").id
    deepest = 0.0
    for g in range(model.ngeom):
        if model.geom_bodyid[g] in (0, chair):
            continue
        if not (model.geom_contype[g] & model.geom_conaffinity[seat] or model.geom_conaffinity[g] & model.geom_contype[seat]):
            continue
        dist = mujoco.mj_geomDistance(model, data, seat, g, 0.05, None)
        deepest = max(deepest, -dist)
    return deepest


@pytest.mark.parametrize("robot", ["cb", "g1"])
def test_the_chair_loads_with_the_robot_and_the_first_frame_sits_on_it(robot: str, cb_motion, g1_motion,
                                                                       tmp_path: Path) -> None:
    traj, _ = cb_motion if robot == "cb" else g1_motion
    out = tmp_path / "motion.npz"
    result = export_trajectory(traj, robot, "qpos", out, fps=50, scene=True)
    assert result.chair_file == tmp_path / "motion_chair.xml" and result.scene_file == tmp_path / "motion_scene.xml"
    chair = chair_of(traj, robot)
    model = mujoco.MjModel.from_xml_path(str(result.chair_file))  # stands alone
    seat_top = model.geom_pos[model.geom("seat").id, 2] + model.geom_size[model.geom("seat").id, 2]
    assert seat_top == pytest.approx(chair.seat_height_m, abs=1e-9)
    assert traj.chair_seat_height_m is not None and chair.seat_height_m == traj.chair_seat_height_m
    qpos = np.load(out)["qpos"]
    scene = mujoco.MjModel.from_xml_path(str(result.scene_file))
    assert scene.nq == qpos.shape[1]
    assert scene.body("chair").id > 0 and any(scene.geom_type == mujoco.mjtGeom.mjGEOM_PLANE)
    depth_m = seat_penetration_m(result.scene_file, qpos[0])
    assert depth_m < 0.005, depth_m
    # Seated: the buttocks rest on the seat, not above it (the root is at most a few cm over it).
    assert qpos[0, 2] - chair.seat_height_m < 0.2


# ---------------------------------------------------------------------------------------------
# mjlab's own loader and tracking env, in the trackers' venv (mjlab pins mujoco 3.11, the project 4.1)


@pytest.fixture(scope="module")
def mjlab_tracked(mjlab_python: Path, g1_motion, tmp_path_factory) -> tuple[dict, int]:
    """tests/mjlab_client/track_with_mjlab.py's report on the G1 npz at 50 fps (mjlab's
    MotionLoader, then its Mjlab-Tracking-Flat-Unitree-G1 env on CPU with our chair: about 80 s
    while warp compiles its kernels into a cold cache, 20 s after), and the export's frame count.
    One run serves both tests below."""
    import subprocess

    out = tmp_path_factory.mktemp("mjlab")
    traj, robot = g1_motion
    result = export_trajectory(traj, robot, "mjlab", out / "m.npz", fps=50)
    script = Path(__file__).parent / "mjlab_client" / "track_with_mjlab.py"
    proc = subprocess.run([str(mjlab_python), str(script), str(out / "m.npz"), str(result.chair_file)],
                          capture_output=True, text=True, timeout=1200, cwd=out)
    assert proc.returncode == 0, proc.stderr[-2000:]
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    worst = {k: max(r[k] for r in report["resets"]) for k in ("error_body_pos_m", "error_anchor_pos_m")}
    print(f"mjlab {len(report['resets'])} resets: worst {worst}, env built in {report['env_build_s']} s")
    return report, result.frames


@pytest.mark.slow
def test_mjlabs_own_motion_loader_reads_the_g1_npz_in_its_entity_order(mjlab_tracked) -> None:
    got, frames = mjlab_tracked
    assert got["mujoco"].startswith("3.11")
    assert got["file_bodies_match_entity"] and got["entity_joints_match_file"]
    assert got["loader_frames"] == frames and len(got["entity_bodies"]) == 30


@pytest.mark.slow
def test_mjlabs_g1_tracking_env_resets_onto_every_10th_frame_within_its_bounds(mjlab_tracked) -> None:
    got, frames = mjlab_tracked
    assert got["scene_has_chair"]
    assert len(got["resets"]) == (frames + 9) // 10
    for reset in got["resets"]:
        assert reset["error_body_pos_m"] <= 0.03 and reset["error_anchor_pos_m"] <= 0.01, reset


# ---------------------------------------------------------------------------------------------
# holosoma-retargeting's own readers, in the trackers' venv

# holosoma's G1 (models/g1/g1_29dof.xml) has the G1's waist before rev 1.0: waist_roll_link 3.5 cm
# above waist_yaw_link and torso_link 1.9 cm above that, where the rev 1.0 MJCF our exports follow
# (mjlab's, Menagerie's) has 4.4 cm and 0. The bodies above the waist sit up to a few cm apart for
# the same joint angles (1 cm on the natural rise); the pelvis, the legs and waist_yaw_link do not.
HOLOSOMA_OTHER_WAIST = ("waist_roll", "torso", "left_shoulder", "left_elbow", "left_wrist", "right_shoulder",
                        "right_elbow", "right_wrist")


@pytest.mark.slow
def test_holosomas_own_player_and_converter_read_the_g1_qpos_npz(holosoma_python: Path, g1_motion,
                                                                tmp_path: Path) -> None:
    import subprocess

    traj, robot = g1_motion
    exported = export_trajectory(traj, robot, "qpos", tmp_path / "q.npz", fps=50)
    export_trajectory(traj, robot, "mjlab", tmp_path / "m.npz", fps=50)
    script = Path(__file__).parent / "holosoma_client" / "convert_with_holosoma.py"
    proc = subprocess.run([str(holosoma_python), str(script), str(tmp_path / "q.npz"), str(tmp_path / "holo.npz")],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    qpos, ours = np.load(tmp_path / "q.npz"), np.load(tmp_path / "m.npz")
    assert got["player_qpos_shape"] == [exported.frames, 36] and got["player_fps"] == 50
    # The converter fills its MJCF's joints through its own G1 joint list: ours must be that list.
    assert got["converter_joint_names"] == [str(n) for n in qpos["joint_names"]]
    # holosoma 0.1.0 reads a file's fps as a period (its own files' fps=30 too); see the client.
    assert got["converter_as_is_error"].startswith("ZeroDivisionError"), got["converter_as_is_error"]

    held = np.load(got["output"])
    frames = held["joint_pos"].shape[0]
    assert exported.frames - 1 <= frames <= exported.frames  # its resampling may drop the last frame
    np.testing.assert_allclose(held["joint_pos"], qpos["qpos"][:frames], atol=1e-5)  # float32 inside
    names = [str(n) for n in ours["body_names"]]
    theirs = [str(n) for n in held["body_names"]]
    assert set(names) <= set(theirs)
    error_m = np.linalg.norm(held["body_pos_w"][:, [theirs.index(n) for n in names]]
                             - ours["body_pos_w"][:frames], axis=-1).max(axis=0)
    by_name = dict(zip(names, error_m))
    shared = {n: e for n, e in by_name.items() if not n.startswith(HOLOSOMA_OTHER_WAIST)}
    print(f"holosoma: {frames} frames; worst body error {max(shared.values()) * 1e3:.3f} mm below the waist, "
          f"{max(by_name.values()) * 1e3:.1f} mm above it (its pre-rev-1.0 waist)")
    assert len(shared) == 14 and max(shared.values()) < 1 * MM, shared
    assert max(by_name.values()) < 20 * MM, by_name
