"""What a clip's solved frames amount to on the IK model: the ``RobotTrajectory`` the simulation
and the exports take, the planned joint speeds against their URDF limits, and the deepest the
buttock goes into the seat.

Each function reads a ``Retargeter``'s solved configurations (solvers.retarget.retargeter, which
is not imported here: its annotations are names only) and changes nothing on it.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin

from solvers.quat import xyzw_to_wxyz
from solvers.retarget.tasks.seat import SEAT_FRAME
from solvers.trajectory import RobotTrajectory


def trajectory(rt: "Retargeter", n: int | None = None) -> RobotTrajectory:
    """The first ``n`` frames (all by default) as joint angles, base pose and COM (world, m)."""
    n = rt.n_frames if n is None else n
    q = rt.q_frames[:n]
    model = rt.robot.model
    idx = [model.joints[model.getJointId(j)].idx_q for j in rt.joint_names]
    data = model.createData()
    com_ik = np.array([pin.centerOfMass(model, data, qi) for qi in q]) if n else np.zeros((0, 3))
    return RobotTrajectory(
        time_s=np.arange(n) / rt.rate_hz, joint_names=list(rt.joint_names),
        joints_rad=q[:, idx].copy(), base_pos_m=q[:, :3].copy(),
        base_quat_wxyz=xyzw_to_wxyz(q[:, 3:7]), com_planned_m=rt.com_target[:n].copy(),
        com_ik_m=com_ik, seat_off_s=rt.seat_off_frame / rt.rate_hz,
        flagged=np.array([bool(r and r.flagged) for r in rt.reports[:n]]),
        com_human_m=np.asarray(rt.human.com_m[:n], float),
        chair_seat_height_m=rt.posture.seat_height_m, chair_front_x_m=rt.posture.seat_front_x_m,
    )


def joint_speed_ratio(rt: "Retargeter", n: int | None = None) -> float:
    """Largest planned joint speed over its URDF velocity limit, over the first ``n`` frames."""
    n = rt.n_frames if n is None else n
    if n < 2:
        return 0.0
    model = rt.robot.model
    limits = np.array([model.velocityLimit[model.joints[model.getJointId(j)].idx_v]
                       for j in rt.joint_names])
    speed = np.abs(np.diff(rt.q_frames[:n, rt._joint_q_idx], axis=0)) * rt.rate_hz
    return float(np.max(speed / np.maximum(limits, 1e-9)))


def seat_penetration_max_m(rt: "Retargeter") -> float:
    """Deepest the buttock contact goes below the seat surface over the solved frames (m)."""
    model = rt.robot.model
    data = model.createData()
    fid = model.getFrameId(SEAT_FRAME)
    seat_z = rt.posture.seat_height_m + rt.desc.seat_contact_radius_m
    depth = 0.0
    for f in np.flatnonzero(rt.solved):
        pin.framesForwardKinematics(model, data, rt.q_frames[f])
        depth = max(depth, seat_z - float(data.oMf[fid].translation[2]))
    return depth


__all__ = ["trajectory", "joint_speed_ratio", "seat_penetration_max_m"]
