"""Generate a robot's files from its description: URDF (CAD), MJCF (true), meshes, sitting posture.

``sts-studio build-robot`` calls ``build_robot``. The sitting posture is *measured*: the true robot
is lowered onto a chair in MuJoCo under joint PD and left to settle; what it settles to is stored.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from solvers.robot.joint_map import JointMap
from solvers.sim.scene import Chair, build_sim_scene
from solvers.robot.writers import mjcf_string, urdf_string, write_meshes
from solvers.robot.description import RobotDescription, SittingPosture
from solvers.robot.registry import DEFAULT_ROBOT
from solvers.robot.spec import RobotSpec
from solvers.sim.mujoco_log import route_mujoco_log

route_mujoco_log()  # wherever MuJoCo is loaded: its warnings to logging, no MUJOCO_LOG.TXT

SETTLE_TIME_S = 2.0
SEAT_FIT_ROUNDS = 5
SOLE_GAP_TOLERANCE_M = 0.001


@dataclass(frozen=True)
class BuiltFiles:
    urdf: Path
    mjcf: Path
    sitting: Path
    meshes: list[Path]


def write_model_files(spec: RobotSpec, desc: RobotDescription, out_dir: Path) -> tuple[Path, Path, list[Path]]:
    out_dir.mkdir(parents=True, exist_ok=True)
    mesh_files = write_meshes(spec, out_dir / "meshes")
    urdf_path = out_dir / desc.urdf_file
    urdf_path.write_text(urdf_string(spec, "cad", mesh_files))
    mjcf_path = out_dir / desc.mjcf_file
    mjcf_path.write_text(mjcf_string(spec, "true"))
    return urdf_path, mjcf_path, [out_dir / "meshes" / f for f in mesh_files.values()]


def initial_sitting_q(pin_model: pin.Model, desc: RobotDescription) -> np.ndarray:
    """Joint command with the root placed so the ankles' midpoint is over the world origin and the
    soles are on the floor."""
    q = pin.neutral(pin_model)
    for name, value in desc.sitting_command_rad.items():
        q[pin_model.joints[pin_model.getJointId(name)].idx_q] = value
    data = pin_model.createData()
    pin.framesForwardKinematics(pin_model, data, q)
    soles = np.array([data.oMf[pin_model.getFrameId(f)].translation for f in desc.sole_frames])
    ankles = np.array([data.oMi[pin_model.getJointId(j)].translation for j in desc.ankle_joints])
    q[0] = -ankles[:, 0].mean()
    q[1] = -ankles[:, 1].mean()
    q[2] = -soles[:, 2].mean()
    return q


def lowest_seat_point(pin_model: pin.Model, q: np.ndarray, desc: RobotDescription) -> np.ndarray:
    """World position of the lowest buttock contact point (the chair's top goes there)."""
    data = pin_model.createData()
    pin.framesForwardKinematics(pin_model, data, q)
    centre = data.oMi[1].act(np.asarray(desc.seat_contact_centre))
    return centre - np.array([0.0, 0.0, desc.seat_contact_radius_m])


def settle_sitting(desc: RobotDescription) -> SittingPosture:
    """Lower the true robot onto a chair under PD hold and record where it comes to rest."""
    pin_model = desc.pin_model("cad")
    q0 = initial_sitting_q(pin_model, desc)
    seat_pt = lowest_seat_point(pin_model, q0, desc)
    front_x = float(seat_pt[0]) + desc.seat_front_ahead_m
    # The seat top goes under the seat contact (the thighs do not touch the chair).
    return _settle(pin_model, desc, q0, float(seat_pt[2]), front_x)


def settle_on_chair(desc: RobotDescription, q0: np.ndarray, seat_height_m: float,
                    front_x_m: float) -> SittingPosture:
    """Settle the true robot from pinocchio posture ``q0`` onto a chair of the given seat height
    and front edge (world m), as for the robot's own chair."""
    return _settle(desc.pin_model("cad"), desc, q0, seat_height_m, front_x_m)


def _settle(pin_model: pin.Model, desc: RobotDescription, q0: np.ndarray,
            seat_height_m: float, front_x_m: float) -> SittingPosture:
    chair = Chair(seat_height_m=round(seat_height_m, 3), front_x_m=round(front_x_m, 3))
    # The thighs may land on the seat before the feet reach the floor; lower the seat by the gap
    # and settle again until the soles rest on the floor.
    for _ in range(SEAT_FIT_ROUNDS):
        model, data, jmap = _settle_on(desc, chair, pin_model, q0)
        gap = _sole_gap_m(model, data, desc)
        if gap < SOLE_GAP_TOLERANCE_M:
            break
        chair = replace(chair, seat_height_m=round(chair.seat_height_m - gap, 3))
    # Settle once more commanding the posture it settled to: that is what a trajectory starting
    # from the stored posture will command, so the stored contacts are the ones a replay sees.
    settled = jmap.mj_to_pin_q(data.qpos, pin_model.nq)
    settled[:7] = q0[:7]
    model, data, jmap = _settle_on(desc, chair, pin_model, settled)
    qpos = data.qpos.copy()
    q = jmap.mj_to_pin_q(qpos, pin_model.nq)
    joints = {name: float(q[i]) for name, i in zip(jmap.names, jmap.pin_q_idx)}
    r = jmap.mj_root_qpos
    return SittingPosture(
        joints_rad=joints,
        base_pos_m=tuple(float(x) for x in qpos[r:r + 3]),  # type: ignore[arg-type]
        base_quat_wxyz=tuple(float(x) for x in qpos[r + 3:r + 7]),  # type: ignore[arg-type]
        seat_height_m=chair.seat_height_m,
        seat_front_x_m=chair.front_x_m,
        seat_depth_m=chair.depth_m,
        seat_width_m=chair.width_m,
    )


def _settle_on(desc: RobotDescription, chair: Chair, pin_model: pin.Model, q0: np.ndarray
               ) -> tuple[mujoco.MjModel, mujoco.MjData, JointMap]:
    model = build_sim_scene(desc, chair).model  # compiled once per chair (the G1's takes 1.8 s)
    data = mujoco.MjData(model)
    jmap = JointMap.build(pin_model, model)
    data.qpos[:] = jmap.pin_to_mj_qpos(q0, nq_mj=model.nq)
    data.qpos[jmap.mj_root_qpos + 2] += 0.003  # drop from 3 mm so nothing starts interpenetrating
    data.ctrl[:] = _ctrl_for(model, jmap, q0)
    mujoco.mj_forward(model, data)
    for _ in range(int(SETTLE_TIME_S / model.opt.timestep)):
        mujoco.mj_step(model, data)
    return model, data, jmap


def _sole_gap_m(model: mujoco.MjModel, data: mujoco.MjData, desc: RobotDescription) -> float:
    """Mean height of the sole sites above the floor (m)."""
    return float(np.mean([data.site(s).xpos[2] for s in desc.sole_sites]))


def feet_load_share(model: mujoco.MjModel, data: mujoco.MjData, desc: RobotDescription) -> float:
    """Fraction of the robot's weight the sole force sensors carry."""
    load = sum(abs(float(data.sensor(f"{s}_force").data[2])) for s in desc.sole_sites)
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, desc.root_link)
    return load / (float(model.body_subtreemass[root]) * float(np.linalg.norm(model.opt.gravity)))


def _ctrl_for(model: mujoco.MjModel, jmap: JointMap, q: np.ndarray) -> np.ndarray:
    """Position-actuator targets equal to the joint angles of q (actuators are named after joints)."""
    ctrl = np.zeros(model.nu)
    for name, iq in zip(jmap.names, jmap.pin_q_idx):
        a = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)
        if a >= 0:
            ctrl[a] = q[iq]
    return ctrl


@dataclass(frozen=True)
class SittingDrift:
    """How far the seated robot moved while held by PD (m, rad, rad/s, N)."""

    base_translation_m: float
    base_tilt_rad: float
    max_joint_speed_rad_s: float
    chair_force_n: float


def sitting_scene(desc: RobotDescription, posture: SittingPosture | None = None
                  ) -> tuple[mujoco.MjModel, mujoco.MjData, JointMap]:
    """The true robot seated on its chair in the stored posture, PD targets set to hold it."""
    posture = desc.sitting_posture() if posture is None else posture
    chair = Chair(seat_height_m=posture.seat_height_m, front_x_m=posture.seat_front_x_m,
                  depth_m=posture.seat_depth_m, width_m=posture.seat_width_m)
    model = build_sim_scene(desc, chair).model
    data = mujoco.MjData(model)
    pin_model = desc.pin_model("cad")
    jmap = JointMap.build(pin_model, model)
    r = jmap.mj_root_qpos
    data.qpos[r:r + 3] = posture.base_pos_m
    data.qpos[r + 3:r + 7] = posture.base_quat_wxyz
    for name, adr in zip(jmap.names, jmap.mj_qpos_idx):
        data.qpos[adr] = posture.joints_rad[name]
    q = jmap.mj_to_pin_q(data.qpos, pin_model.nq)
    data.ctrl[:] = _ctrl_for(model, jmap, q)
    mujoco.mj_forward(model, data)
    return model, data, jmap


def hold_sitting(desc: RobotDescription, seconds: float = 2.0) -> SittingDrift:
    """Simulate the seated robot under PD hold and measure how much it drifts."""
    return hold_sitting_scene(desc, seconds)[0]


def hold_sitting_scene(desc: RobotDescription, seconds: float = 2.0
                       ) -> tuple[SittingDrift, mujoco.MjModel, mujoco.MjData]:
    """``hold_sitting`` with the scene as it ended (for the feet's share of the weight)."""
    model, data, jmap = sitting_scene(desc)
    r = jmap.mj_root_qpos
    pos0 = data.qpos[r:r + 3].copy()
    z0 = _up_axis(data.qpos[r + 3:r + 7])
    for _ in range(int(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    seat = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "chair")
    force = np.zeros(6)
    chair_n = 0.0
    for i in range(data.ncon):
        c = data.contact[i]
        if seat in (model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]):
            mujoco.mj_contactForce(model, data, i, force)
            chair_n += force[0]
    tilt = float(np.arccos(np.clip(_up_axis(data.qpos[r + 3:r + 7]) @ z0, -1.0, 1.0)))
    return SittingDrift(
        base_translation_m=float(np.linalg.norm(data.qpos[r:r + 3] - pos0)),
        base_tilt_rad=tilt,
        max_joint_speed_rad_s=float(np.max(np.abs(data.qvel[jmap.mj_dof_idx]))),
        chair_force_n=float(chair_n),
    ), model, data


def _up_axis(quat_wxyz: np.ndarray) -> np.ndarray:
    from solvers.quat import quat_wxyz_to_matrix

    return quat_wxyz_to_matrix(quat_wxyz)[:, 2]


def build_robot(desc: RobotDescription, out_dir: Path | None = None) -> BuiltFiles:
    """Rewrite every generated file of the robot (deterministically).

    A generated robot gets its URDF, MJCF and meshes written; a shipped one keeps its files and
    gets the record of its true model (what the project adds to the shipped MJCF). Both get their
    sitting posture measured."""
    import dataclasses

    out_dir = desc.directory if out_dir is None else Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if desc.generated:
        if desc.spec_factory is None:
            raise ValueError(f"robot {desc.robot_id} is generated but has no spec factory")
        urdf_path, mjcf_path, meshes = write_model_files(desc.spec_factory(), desc, out_dir)
    else:
        urdf_path, mjcf_path, meshes = desc.urdf_path, desc.mjcf_path, []
        record = desc.extra.get("true_model_record")
        if record is not None:
            mjcf_path = out_dir / "true_model.json"
            mjcf_path.write_text(json.dumps(_rounded(record()), indent=2) + "\n")
    desc = dataclasses.replace(desc, directory=out_dir) if desc.generated else desc
    posture = settle_sitting(desc)
    if desc.robot_id != DEFAULT_ROBOT:
        posture = dataclasses.replace(posture, command=f"sts-studio build-robot --robot {desc.robot_id}")
    sitting_path = out_dir / desc.sitting_file
    sitting_path.write_text(json.dumps(_rounded(posture.to_json()), indent=2) + "\n")
    return BuiltFiles(urdf_path, mjcf_path, sitting_path, meshes)


def _rounded(d):
    # 1e-9 rad is far below anything physical and keeps the file stable across BLAS builds.
    if isinstance(d, dict):
        return {k: _rounded(v) for k, v in d.items()}
    if isinstance(d, list):
        return [_rounded(v) for v in d]
    if isinstance(d, float):
        return round(d, 9)
    return d


__all__ = ["build_robot", "settle_sitting", "sitting_scene", "hold_sitting", "hold_sitting_scene",
           "feet_load_share"]
