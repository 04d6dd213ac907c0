"""MuJoCo playback: standing up, falls reported (not raised), the COP inside the feet, CLI output."""
from __future__ import annotations

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from solvers.sim.scene import Chair, chair_from_posture
from solvers.quat import matrix_to_quat_wxyz
from solvers.robot.description import PROJECT_ROOT
from solvers.robot.registry import load_robot
from solvers.settings import SimSettings
from solvers.sim.analysis import support_margins
from solvers.sim.outcome import SimResult
from solvers.sim.playback import simulate
from solvers.trajectory import RobotTrajectory

NATURAL_CLIP = PROJECT_ROOT / "assets" / "clips" / "sts_natural.c3d"
RATE_HZ = 100.0
# A chair well behind and below a standing robot: present in the scene, never touched.
OUT_OF_THE_WAY_CHAIR = Chair(seat_height_m=0.25, front_x_m=-0.45)


@pytest.fixture(scope="module")
def desc():
    return load_robot("cb")


def _ik_urdf(desc) -> Path:
    return desc.identified_urdf_path if desc.identified_urdf_path.exists() else desc.urdf_path


def _quintic(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return 10 * u ** 3 - 15 * u ** 4 + 6 * u ** 5


def rise_from_squat(desc, com_x_offset_m: float = 0.0, squat_depth_m: float = 0.12,
                    rise_s: float = 1.2, hold_s: float = 0.3) -> RobotTrajectory:
    """placo IK: feet hard, COM hard; the COM rises from a squat to standing over mid-foot, with its
    x moved by ``com_x_offset_m`` (negative: behind the heels) during the rise."""
    import placo

    robot = placo.RobotWrapper(str(_ik_urdf(desc)), placo.Flags.ignore_collisions)
    knee = {"l_knee": 0.3, "r_knee": 0.3, "l_hip_pitch": -0.15, "r_hip_pitch": -0.15,
            "l_ankle_pitch": -0.15, "r_ankle_pitch": -0.15, "l_elbow": -0.3, "r_elbow": -0.3}
    for name, value in knee.items():
        robot.set_joint(name, value)
    robot.update_kinematics()
    # Put the soles on the floor, ankles' midpoint over the origin.
    soles = np.array([robot.get_T_world_frame(f)[:3, 3] for f in desc.sole_frames])
    T = robot.get_T_world_fbase()
    T[:3, 3] -= np.array([soles[:, 0].mean() - 0.05, soles[:, 1].mean(), soles[:, 2].mean()])
    robot.set_T_world_fbase(T)
    robot.update_kinematics()
    solver = placo.KinematicsSolver(robot)
    solver.mask_fbase(False)
    for f in desc.sole_frames:
        solver.add_frame_task(f, robot.get_T_world_frame(f)).configure(f, "hard", 1.0, 1.0)
    sole_x = float(np.mean([robot.get_T_world_frame(f)[0, 3] for f in desc.sole_frames]))
    stand_com = robot.com_world().copy()
    stand_com[0] = sole_x - 0.01
    com = solver.add_com_task(stand_com.copy())
    # A deliberately bad target may be unreachable: then the COM is soft so the plan still exists.
    com.configure("com", "hard" if com_x_offset_m == 0.0 else "soft", 1.0 if com_x_offset_m == 0.0 else 1e3)
    trunk = solver.add_orientation_task("torso", np.eye(3))
    trunk.configure("torso", "soft", 0.1)
    posture = solver.add_joints_task()
    posture.set_joints({n: robot.get_joint(n) for n in robot.joint_names()})
    posture.configure("posture", "soft", 0.1)
    solver.add_regularization_task(1e-3)
    squat = stand_com + np.array([0.0, 0.0, -squat_depth_m])
    for k in range(80):
        # Ramp into the squat: a large COM jump in one solve leaves the QP infeasible.
        com.target_world = stand_com + min(1.0, (k + 1) / 60) * (squat - stand_com)
        solver.solve(True)
        robot.update_kinematics()
    solver.dt = 1.0 / RATE_HZ
    solver.enable_velocity_limits(True)
    times = np.arange(0.0, rise_s + hold_s, 1.0 / RATE_HZ)
    names = list(robot.joint_names())
    rows_q, rows_p, rows_r, rows_c, rows_ik = [], [], [], [], []
    for t in times:
        u = _quintic(np.array(t / rise_s))
        target = squat + u * np.array([com_x_offset_m, 0.0, squat_depth_m])
        com.target_world = target
        for _ in range(3):
            solver.solve(True)
            robot.update_kinematics()
        Tb = robot.get_T_world_fbase()
        rows_q.append([robot.get_joint(n) for n in names])
        rows_p.append(Tb[:3, 3].copy())
        rows_r.append(matrix_to_quat_wxyz(Tb[:3, :3]))
        rows_c.append(target.copy())
        rows_ik.append(robot.com_world().copy())
    return RobotTrajectory(time_s=times, joint_names=names, joints_rad=np.array(rows_q),
                           base_pos_m=np.array(rows_p), base_quat_wxyz=np.array(rows_r),
                           com_planned_m=np.array(rows_c), com_ik_m=np.array(rows_ik), seat_off_s=0.0,
                           flagged=np.zeros(times.size, bool))


@pytest.fixture(scope="module")
def squat_rise(desc) -> RobotTrajectory:
    return rise_from_squat(desc)


@pytest.fixture(scope="module")
def squat_rise_result(desc, squat_rise) -> SimResult:
    return simulate(desc, squat_rise, SimSettings(hold_s=1.0), chair=OUT_OF_THE_WAY_CHAIR)


@pytest.fixture(scope="session")
def natural_trajectory():
    """The natural built-in clip retargeted once per session (identified model, COM hard)."""
    # The clip and the identified model ship with the project; without them the suite must fail.
    from solvers.pipeline import retarget_clip

    assert NATURAL_CLIP.exists(), f"built-in clip {NATURAL_CLIP} is missing"
    assert load_robot("cb").identified_urdf_path.exists(), "the shipped identified mass model is missing"
    return retarget_clip(NATURAL_CLIP).result.trajectory


def sitting_hold(desc, seconds: float = 0.6) -> RobotTrajectory:
    """The measured sitting posture, held (a short run that needs no IK)."""
    sit = desc.sitting_posture()
    names = list(sit.joints_rad)
    times = np.arange(0.0, seconds, 1.0 / RATE_HZ)
    n = times.size
    q = np.tile([sit.joints_rad[k] for k in names], (n, 1))
    com = np.tile([-0.19, 0.0, 0.58], (n, 1))
    return RobotTrajectory(time_s=times, joint_names=names, joints_rad=q,
                           base_pos_m=np.tile(sit.base_pos_m, (n, 1)),
                           base_quat_wxyz=np.tile(sit.base_quat_wxyz, (n, 1)), com_planned_m=com,
                           com_ik_m=com, seat_off_s=float("nan"))


# ------------------------------------------------------------------------------------------------


def test_robot_rises_from_a_squat_and_stands(squat_rise_result):
    r = squat_rise_result
    assert r.stood_up, r.summary()
    assert not r.fell
    assert desc_has_identified(), "the shipped identified mass model is missing"
    assert r.com_track_rms_m < 0.03
    assert r.min_margin_m is not None and r.min_margin_m > 0.0
    assert r.duration_s == pytest.approx(1.5 + 1.0, abs=0.01)


def test_runs_are_deterministic(desc, squat_rise, squat_rise_result):
    again = simulate(desc, squat_rise, SimSettings(hold_s=1.0), chair=OUT_OF_THE_WAY_CHAIR)
    np.testing.assert_array_equal(again.com_true_m, squat_rise_result.com_true_m)


@pytest.mark.slow
def test_natural_clip_stands_up_with_identified_model_and_hard_com(desc, natural_trajectory):
    r = simulate(desc, natural_trajectory)
    assert r.stood_up and not r.fell, r.summary()
    assert r.seat_off_s is not None


def test_com_pushed_behind_the_heels_is_reported_as_a_fall(desc):
    bad = rise_from_squat(desc, com_x_offset_m=-0.20)  # COM ends ~12 cm behind the heels
    r = simulate(desc, bad, SimSettings(hold_s=1.0), chair=OUT_OF_THE_WAY_CHAIR)
    assert r.fell and not r.stood_up
    assert r.fall_reason
    assert r.fall_s is not None and r.fall_s <= r.duration_s
    s = r.summary()
    assert s["fell"] is True and s["stood_up"] is False
    json.dumps(s)


def test_a_run_that_ends_while_tipping_over_says_so(desc, squat_rise_result):
    from solvers.sim.outcome import sim_outcome

    # The COM ends behind the heels; with no standing hold the run stops before the fall.
    bad = rise_from_squat(desc, com_x_offset_m=-0.12)
    r = simulate(desc, bad, SimSettings(hold_s=0.0), chair=OUT_OF_THE_WAY_CHAIR)
    assert not r.fell and not r.stood_up, r.summary()
    s = r.summary()
    assert s["end_com_side"] == "behind the heels"
    assert s["end_com_margin_m"] < -0.05 and s["end_com_outward_speed_mps"] > 0.1, s
    o = sim_outcome(s)
    assert o.kind == "not_standing" and "tipping over" in o.headline
    assert any("behind the heels and moving further out" in d for d in o.details), o.details
    # A run that stands carries none of it.
    assert "end_com_margin_m" not in squat_rise_result.summary()


def test_cop_stays_inside_both_feet_while_standing_still(desc, squat_rise_result):
    r = squat_rise_result
    t_still = r.time_s > r.duration_s - 0.8
    both = np.all(r.foot_force_n > 0.1 * 93.6 * 9.81 / 2, axis=1)
    sel = np.flatnonzero(t_still & both)
    assert sel.size > 100
    # Sole poses at standing: the feet do not move, so the polygon is the final frames' one.
    margins = support_margins(desc, r.cop_m[sel, :2], _sole_positions(desc, r, sel),
                              np.tile([1.0, 0, 0, 0], (sel.size, 2, 1)), np.ones((sel.size, 2), bool))
    assert np.all(margins > 0.0), margins.min()
    # Standing, the COP stays near the COM; the PD's low damping in stance (kv from qpos0 inertia)
    # leaves a ~1 Hz sway of a few cm, so this is loose on purpose.
    d = np.linalg.norm(r.cop_m[sel, :2] - r.com_true_m[sel, :2], axis=1)
    assert np.median(d) < 0.04


def _sole_positions(desc, r: SimResult, sel: np.ndarray) -> np.ndarray:
    """Sole centres from the last replay frame's FK (feet stay put while standing)."""
    import mujoco

    from solvers.sim.scene import build_sim_scene

    scene = build_sim_scene(desc, OUT_OF_THE_WAY_CHAIR)
    m = scene.model
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    i = scene.root_qpos
    d.qpos[i:i + 3] = r.replay_base_pos_m[-1]
    d.qpos[i + 3:i + 7] = r.replay_base_quat_wxyz[-1]
    for k, name in enumerate(r.joint_names):
        d.qpos[m.jnt_qposadr[m.joint(name).id]] = r.replay_joints_rad[-1, k]
    mujoco.mj_kinematics(m, d)
    pos = np.array([d.site(s).xpos.copy() for s in desc.sole_sites])
    return np.tile(pos, (sel.size, 1, 1))


def test_sitting_hold_stays_seated_on_the_chair(desc):
    r = simulate(desc, sitting_hold(desc), SimSettings(hold_s=0.2))
    assert not r.fell and not r.stood_up
    weight = 93.6 * 9.81
    assert np.all(r.chair_force_n[-50:] > 0.5 * weight)
    assert r.seat_off_s is None
    assert "chair" in r.summary()["not_standing_reason"]
    assert np.isnan(r.cop_m[-1]).all() or r.foot_force_n[-1].sum() < 0.3 * weight


def test_traces_have_consistent_shapes(desc, squat_rise_result):
    r = squat_rise_result
    n = r.time_s.size
    for a in (r.com_true_m, r.com_fk_identified_m, r.com_fk_cad_m, r.cop_m, r.com_planned_m):
        assert a.shape == (n, 3)
    assert r.chair_force_n.shape == (n,)
    assert r.joint_error_rad.shape == (n, len(r.joint_names))
    k = r.replay_time_s.size
    assert k == pytest.approx(r.duration_s * RATE_HZ, abs=1)
    assert r.replay_joints_rad.shape == (k, len(r.joint_names))
    assert r.replay_base_quat_wxyz.shape == (k, 4)
    assert set(r.summary()) == {"stood_up", "fell", "fall_reason", "fall_s", "seat_off_s", "com_track_rms_m",
                                "cop_com_rms_m", "min_margin_m", "cop_inside_1cm_fraction",
                                "realtime_factor", "duration_s", "not_standing_reason",
                                "both_feet_down_share_end"}
    # The FK estimate with the true geometry is close to MuJoCo's COM up to the mass model error.
    assert np.max(np.abs(r.com_fk_cad_m[:, 2] - r.com_true_m[:, 2])) < 0.1


def test_cancel_stops_early_and_progress_is_reported(desc, squat_rise):
    cancel = threading.Event()
    seen: list[tuple[float, float]] = []

    def progress(done: float, total: float) -> None:
        seen.append((done, total))
        if done >= 0.5:
            cancel.set()

    r = simulate(desc, squat_rise, SimSettings(), chair=OUT_OF_THE_WAY_CHAIR, progress=progress,
                 cancel=cancel)
    assert r.cancelled and not r.stood_up
    assert r.duration_s < 1.0
    assert seen and seen[-1][1] == pytest.approx(squat_rise.time_s[-1] + 1.0, abs=0.01)


def test_playback_time_scale_slows_playback(desc, squat_rise):
    r = simulate(desc, squat_rise, SimSettings(playback_time_scale=2.0, hold_s=0.5), chair=OUT_OF_THE_WAY_CHAIR)
    assert r.duration_s == pytest.approx(2 * squat_rise.time_s[-1] + 0.5, abs=0.01)
    assert r.stood_up


def test_chair_from_posture_matches_the_seat(desc):
    sit = desc.sitting_posture()
    c = chair_from_posture(sit, fixed=False)
    assert c.seat_height_m == sit.seat_height_m and c.front_x_m == sit.seat_front_x_m and not c.fixed


def test_cli_simulate_prints_json_and_plots(tmp_path, desc, squat_rise, capsys):
    from studio.cli import main

    npz = tmp_path / "traj.npz"
    np.savez(npz, **sitting_hold(desc, 0.3).arrays())
    rc = main(["simulate", str(npz), "--json", "--no-progress", "--plot", str(tmp_path / "p.png")])
    out = capsys.readouterr().out.strip().splitlines()[-1]
    d = json.loads(out)
    assert rc == 0
    for key in ("stood_up", "fell", "seat_off_s", "com_track_rms_m", "cop_com_rms_m", "min_margin_m",
                "realtime_factor", "duration_s"):
        assert key in d
    # The outcome in the Sim tab's words: a seated hold never stands up.
    assert d["outcome"] == "Still on or leaning on the chair" and d["outcome_details"], d
    assert (tmp_path / "p_fig6.png").stat().st_size > 1000
    assert (tmp_path / "p_fig7.png").stat().st_size > 1000


def test_cli_simulate_missing_file_is_input_error(capsys):
    from studio.cli import main

    assert main(["simulate", "/nonexistent/clip.c3d", "--json"]) == 2


def desc_has_identified() -> bool:
    return load_robot("cb").identified_urdf_path.exists()


# ------------------------------------------------------------------------------------------------
# Real-robot effects (delay, noise) and the standing-quality figure


def _standing_pose(desc, com_ahead_m: float):
    """placo: straight legs, soles flat around the origin, COM hard at ``com_ahead_m`` ahead of the
    soles' centre. Returns (joint names, joint angles, base position, base wxyz, COM)."""
    import placo

    robot = placo.RobotWrapper(str(_ik_urdf(desc)), placo.Flags.ignore_collisions)
    robot.update_kinematics()
    soles = np.array([robot.get_T_world_frame(f)[:3, 3] for f in desc.sole_frames])
    T = robot.get_T_world_fbase()
    T[:3, 3] -= soles.mean(axis=0)
    robot.set_T_world_fbase(T)
    robot.update_kinematics()
    solver = placo.KinematicsSolver(robot)
    solver.mask_fbase(False)
    for f in desc.sole_frames:
        solver.add_frame_task(f, robot.get_T_world_frame(f)).configure(f, "hard", 1.0, 1.0)
    start = robot.com_world().copy()
    target = start.copy()
    target[0] = com_ahead_m
    com = solver.add_com_task(start.copy())
    com.configure("com", "hard", 1.0)
    solver.add_orientation_task("torso", np.eye(3)).configure("torso", "soft", 0.1)
    solver.add_regularization_task(1e-3)
    for k in range(100):
        com.target_world = start + min(1.0, (k + 1) / 60) * (target - start)
        solver.solve(True)
        robot.update_kinematics()
    names = list(robot.joint_names())
    Tb = robot.get_T_world_fbase()
    return (names, np.array([robot.get_joint(n) for n in names]), Tb[:3, 3].copy(),
            matrix_to_quat_wxyz(Tb[:3, :3]), robot.com_world().copy())


def standing_lean(desc, com_ahead_m: float, lean_s: float, hold_s: float) -> RobotTrajectory:
    """Standing with the COM over the soles' centre, then leaning (quintic, over ``lean_s``) until the
    COM is ``com_ahead_m`` ahead of it, then held. ``lean_s = 0`` with ``com_ahead_m = 0`` stands still."""
    names, q0, p0, r0, c0 = _standing_pose(desc, 0.0)
    _, q1, p1, r1, c1 = _standing_pose(desc, com_ahead_m) if com_ahead_m else (names, q0, p0, r0, c0)
    t = np.arange(0.0, lean_s + hold_s, 1.0 / RATE_HZ)
    u = _quintic(t / lean_s) if lean_s > 0 else np.ones_like(t)
    blend = lambda a, b: a + u[:, None] * (b - a)  # noqa: E731
    quat = blend(r0, r1)
    com = blend(c0, c1)
    return RobotTrajectory(time_s=t, joint_names=names, joints_rad=blend(q0, q1), base_pos_m=blend(p0, p1),
                           base_quat_wxyz=quat / np.linalg.norm(quat, axis=1, keepdims=True),
                           com_planned_m=com, com_ik_m=com, seat_off_s=0.0)


def elbow_step(desc, step_rad: float = -0.3, at_s: float = 0.3, seconds: float = 0.8) -> RobotTrajectory:
    """Seated (a base the arm cannot disturb), the left elbow's reference steps by ``step_rad``."""
    traj = sitting_hold(desc, seconds)
    j = traj.joint_names.index("l_elbow")
    traj.joints_rad[traj.time_s >= at_s, j] += step_rad
    return traj


def _onset_s(r: SimResult, traj: RobotTrajectory, joint: str, step_rad: float, fraction: float = 0.05) -> float:
    """When the measured joint angle has first covered ``fraction`` of the reference step
    (interpolated between samples). Before it the robot is at rest, so a delay shifts it whole."""
    j = r.joint_names.index(joint)
    measured = r.joint_error_rad[:, j] + np.interp(r.time_s, traj.time_s, traj.joint(joint))
    moved = (measured - measured[0]) / step_rad
    i = int(np.flatnonzero(moved >= fraction)[0])
    assert i > 0
    return float(np.interp(fraction, moved[i - 1:i + 1], r.time_s[i - 1:i + 1]))


@pytest.fixture(scope="module")
def elbow_traj(desc) -> RobotTrajectory:
    return elbow_step(desc)


def test_zero_delay_and_noise_is_the_ideal_pd_exactly(desc, squat_rise, squat_rise_result):
    r = simulate(desc, squat_rise, SimSettings(hold_s=1.0, delay_ms=0.0, noise=0.0, seed=7),
                 chair=OUT_OF_THE_WAY_CHAIR)
    np.testing.assert_array_equal(r.com_true_m, squat_rise_result.com_true_m)
    np.testing.assert_array_equal(r.joint_error_rad, squat_rise_result.joint_error_rad)
    assert r.summary() | {"realtime_factor": 0} == squat_rise_result.summary() | {"realtime_factor": 0}


def test_feedback_pd_without_effects_matches_the_position_actuators(desc, elbow_traj):
    """The Python-side PD (taken for any delay or noise) is the same law as MuJoCo's actuators:
    with a negligible noise it reproduces the ideal run."""
    ideal = simulate(desc, elbow_traj, SimSettings(hold_s=0.2, sole_limited_ankles=False))
    fed = simulate(desc, elbow_traj, SimSettings(hold_s=0.2, noise=1e-9, sole_limited_ankles=False))
    assert np.max(np.abs(fed.joint_error_rad - ideal.joint_error_rad)) < 1e-6
    assert np.max(np.abs(fed.com_true_m - ideal.com_true_m)) < 1e-6


def _elbow_onset(desc, traj: RobotTrajectory, delay_ms: float) -> float:
    return _onset_s(simulate(desc, traj, SimSettings(hold_s=0.2, delay_ms=delay_ms)), traj, "l_elbow",
                    SMALL_STEP_RAD)


# Small enough that no torque saturates (kp 300, force limit 40 N m, the velocity lead included):
# the response is then linear and a fractional delay blends like the torque itself.
SMALL_STEP_RAD = -0.005


@pytest.fixture(scope="module")
def small_elbow_step(desc) -> RobotTrajectory:
    return elbow_step(desc, step_rad=SMALL_STEP_RAD)


@pytest.fixture(scope="module")
def elbow_onsets(desc, small_elbow_step) -> dict[float, float]:
    return {d: _elbow_onset(desc, small_elbow_step, d) for d in (0.0, 4.0, 5.0, 6.0)}


def test_actuation_delay_shifts_the_joint_response(elbow_onsets):
    assert elbow_onsets[4.0] - elbow_onsets[0.0] == pytest.approx(0.004, abs=0.0005)
    assert elbow_onsets[6.0] - elbow_onsets[0.0] == pytest.approx(0.006, abs=0.0005)


def test_fractional_delay_lies_between_its_neighbouring_steps(elbow_onsets):
    """5 ms at a 2 ms step: the blend of the torques 2 and 3 steps old."""
    lag4, lag5, lag6 = elbow_onsets[4.0], elbow_onsets[5.0], elbow_onsets[6.0]
    assert lag4 < lag5 < lag6
    assert lag5 == pytest.approx((lag4 + lag6) / 2, abs=0.0006)


def test_noise_is_seeded(desc, elbow_traj):
    runs = [simulate(desc, elbow_traj, SimSettings(hold_s=0.2, noise=1.0, seed=s)) for s in (3, 3, 4)]
    np.testing.assert_array_equal(runs[0].joint_error_rad, runs[1].joint_error_rad)
    diff = np.max(np.abs(runs[0].joint_error_rad - runs[2].joint_error_rad))
    assert diff > 1e-5
    ideal = simulate(desc, elbow_traj, SimSettings(hold_s=0.2))
    # At noise 1 the PD's own tracking error stays of the order of the noise, not larger.
    assert np.max(np.abs(runs[0].joint_error_rad - ideal.joint_error_rad)) < 0.05


@pytest.mark.parametrize("field, value", [("delay_ms", -1.0), ("noise", -0.5), ("noise", float("nan")),
                                          ("seed", -1), ("seed", 1.5)])
def test_bad_delay_noise_or_seed_is_an_input_error(desc, elbow_traj, field, value):
    from solvers.errors import InputError

    with pytest.raises(InputError, match=field):
        simulate(desc, elbow_traj, SimSettings(**{field: value}))


def test_cop_inside_fraction_is_one_standing_still(desc):
    r = simulate(desc, standing_lean(desc, 0.0, 0.0, 2.0), SimSettings(hold_s=0.0), chair=OUT_OF_THE_WAY_CHAIR)
    assert not r.fell, r.summary()
    assert r.seat_off_s == 0.0  # the chair is never touched
    assert r.summary()["cop_inside_1cm_fraction"] == 1.0


def test_cop_inside_fraction_drops_when_the_com_is_pushed_to_the_toes(desc):
    # The COM ends 5 cm behind the toe edge; the plain PD's compliance carries it onto the toes.
    r = simulate(desc, standing_lean(desc, 0.07, 1.0, 1.0), SimSettings(hold_s=0.0, sole_limited_ankles=False),
                 chair=OUT_OF_THE_WAY_CHAIR)
    assert not r.fell, r.summary()
    f = r.cop_inside_1cm_fraction
    assert f is not None and 0.0 <= f < 0.6
    late = np.isfinite(r.margin_m) & (r.time_s > 1.5)
    assert np.median(r.margin_m[late]) < 0.01


def test_cop_inside_fraction_is_a_fraction_or_none(desc, squat_rise_result):
    f = squat_rise_result.summary()["cop_inside_1cm_fraction"]
    assert f is not None and 0.0 <= f <= 1.0
    seated = simulate(desc, sitting_hold(desc), SimSettings(hold_s=0.2))
    assert seated.summary()["cop_inside_1cm_fraction"] is None  # never left the seat


def test_cop_inside_fraction_is_none_after_a_fall(desc):
    r = simulate(desc, rise_from_squat(desc, com_x_offset_m=-0.20), SimSettings(hold_s=1.0),
                 chair=OUT_OF_THE_WAY_CHAIR)
    assert r.fell and r.cop_inside_1cm_fraction is None


def test_cli_simulate_takes_delay_noise_and_seed(tmp_path, desc, capsys):
    from studio.cli import main

    npz = tmp_path / "traj.npz"
    np.savez(npz, **elbow_step(desc).arrays())
    outs = []
    for extra in ([], ["--delay-ms", "10", "--noise", "1", "--seed", "2"]):
        assert main(["simulate", str(npz), "--json", "--no-progress", *extra]) == 0
        outs.append(json.loads(capsys.readouterr().out.strip().splitlines()[-1]))
    assert "cop_inside_1cm_fraction" in outs[0]
    assert outs[0]["com_track_rms_m"] != outs[1]["com_track_rms_m"]
    assert main(["simulate", str(npz), "--json", "--delay-ms", "-3"]) == 2


def test_the_drive_torque_trace_keeps_each_windows_peak_and_matches_the_report(natural_session_plan) -> None:
    """The studio plots each drive's |torque| over its limit against time: the trace keeps the peak
    of every window, so its maximum is the report's peak, and a session stores it."""
    from solvers.session.results import sim_arrays
    from solvers.sim.playback import TORQUE_TRACE_S, simulate, torque_trace

    traj, desc = natural_session_plan
    result = simulate(desc, traj, SimSettings(hold_s=0.5))
    t, ratio = result.torque_time_s, result.torque_over_limit
    assert ratio.shape == (t.size, len(result.actuator_names)) and t.size > 10
    assert np.allclose(np.diff(t), TORQUE_TRACE_S)
    report = result.extra["torques"]
    for k, name in enumerate(result.actuator_names):
        if report[name]["peak_over_limit"] is not None:
            assert ratio[:, k].max() == pytest.approx(report[name]["peak_over_limit"], abs=2e-4)
    traces, _ = sim_arrays(result)
    assert traces["torque_over_limit"].shape == ratio.shape and list(traces["actuator_names"]) == result.actuator_names
    # A saturated step inside a window survives the decimation; an unlimited drive reads 0.
    torque = np.zeros((20, 2))
    torque[7, 0] = -5.0
    times, peaks = torque_trace(torque, np.array([5.0, np.inf]), 0.002)
    assert peaks.shape == (4, 2) and peaks[1, 0] == 1.0 and peaks[:, 1].max() == 0.0
    assert np.allclose(times, [0.008, 0.018, 0.028, 0.038])


def test_a_chattering_foot_that_carries_weight_counts_as_loaded_at_the_end():
    """The standing check reads each foot's load over the end window, not at the last step: a sole
    that chatters (down every other step, carrying 30 % of the weight on average) is loaded whatever
    the chatter's phase at the last step, and a foot lifted for the whole window is not."""
    from solvers.sim.analysis import both_feet_down_share, feet_loaded_at_end

    weight, dt, w = 600.0, 0.002, 250
    steps = np.arange(400)
    chatter = np.where(steps % 2 == 0, 0.6 * weight, 0.0)
    for phase in (0, 1):  # the last step with the chattering foot down, then up
        force = np.stack([np.full(400, 0.7 * weight), np.roll(chatter, phase)], 1)
        assert feet_loaded_at_end(force, weight, w).tolist() == [True, True]
        assert both_feet_down_share(force > 0.05 * weight, dt) == pytest.approx(0.5)
    lifted = np.stack([np.full(400, weight), np.zeros(400)], 1)
    lifted[-w - 1:-w + 5, 1] = weight  # it left the floor just as the window began
    assert feet_loaded_at_end(lifted, weight, w).tolist() == [True, False]
    assert both_feet_down_share(np.ones((10, 2), bool), dt) is None  # a run shorter than the window
