"""What the simulated robot is commanded: the joint targets interpolated to every control step, the
seated start it is settled in, and the controller that tracks them (the joint PD, on delayed and
noisy measurements when the settings ask, or the whole-body inverse dynamics of
``solvers.sim.id_playback``).

Frames: world (Z up, X forward). Units: SI.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from solvers.robot.description import RobotDescription
from solvers.settings import SimSettings
from solvers.sim.delayed_pd import FeedbackPD, feedback_pd
from solvers.sim.id_playback import IdLoop, use_torque_motors
from solvers.sim.scene import SimScene, joint_tables
from solvers.sim.sole_limit import sole_limit
from solvers.trajectory import RobotTrajectory

SETTLE_S = 0.6  # seated hold before the clip starts, so contacts are at rest at t = 0


@dataclass(frozen=True)
class JointTargets:
    """The commands of every control step of one run, and where the trajectory's joints are."""

    ctrl: np.ndarray  # (N, nu) actuator commands during each step (angle + velocity feed-forward)
    qref: np.ndarray  # (N, nu) the interpolated joint angle targets themselves
    joint_qpos_idx: np.ndarray  # (J,) qpos address of each trajectory joint
    joint_act_idx: np.ndarray  # (J,) actuator of each trajectory joint (-1: unactuated)
    clip_s: float  # trajectory duration on the sim clock (playback_time_scale applied)


def joint_targets(model: mujoco.MjModel, traj: RobotTrajectory, qpos0: np.ndarray, time_scale: float,
                  hold_s: float) -> JointTargets:
    """Joint targets interpolated linearly between trajectory frames at every control step."""
    dt = model.opt.timestep
    t_traj = (traj.time_s - traj.time_s[0]) * time_scale
    clip_s = float(t_traj[-1])
    n = int(round((clip_s + hold_s) / dt))
    t_step = np.arange(n) * dt
    qidx, aidx = joint_tables(model, traj.joint_names)
    # Unlisted actuators hold their initial angle.
    base = np.zeros(model.nu)
    for a in range(model.nu):
        base[a] = qpos0[model.jnt_qposadr[model.actuator_trnid[a, 0]]]
    qref = np.tile(base, (n, 1))
    for k, a in enumerate(aidx):
        if a >= 0:
            qref[:, a] = np.interp(t_step, t_traj, traj.joints_rad[:, k])
    # A position actuator pushes kp (u - q) - kv q'. Commanding u = q_ref + (kv/kp) q_ref' makes
    # that kp (q_ref - q) + kv (q_ref' - q'): PD on the velocity error too, so the damping does not
    # brake the planned motion itself.
    kp = -model.actuator_biasprm[:, 1]
    kv = -model.actuator_biasprm[:, 2]
    lead_s = np.divide(kv, kp, out=np.zeros_like(kp), where=kp > 0)
    qref_dot = np.gradient(qref, dt, axis=0) if n > 1 else np.zeros_like(qref)
    ctrl = qref + qref_dot * lead_s
    return JointTargets(ctrl, qref, qidx, aidx, clip_s)


def seated_qpos(model: mujoco.MjModel, scene: SimScene, traj: RobotTrajectory) -> np.ndarray:
    """The qpos of the trajectory's first frame: base pose and joints, the rest at qpos0."""
    qpos = model.qpos0.copy()
    r = scene.root_qpos
    qpos[r:r + 3] = traj.base_pos_m[0]
    qpos[r + 3:r + 7] = traj.base_quat_wxyz[0] / np.linalg.norm(traj.base_quat_wxyz[0])
    qidx, _ = joint_tables(model, traj.joint_names)
    qpos[qidx] = traj.joints_rad[0]
    return qpos


def settle(model: mujoco.MjModel, data: mujoco.MjData, scene: SimScene, qpos: np.ndarray,
           ctrl0: np.ndarray) -> None:
    """Place the robot seated in frame 0, lift it clear of any penetration and let it come to rest."""
    data.qpos[:] = qpos
    data.qvel[:] = 0
    data.ctrl[:] = ctrl0
    mujoco.mj_forward(model, data)
    if data.ncon:
        # One-off check (not per step): the IK may have pushed the pelvis a little into the seat.
        depth = float(np.min(data.contact.dist[:data.ncon]))
        if depth < 0:
            data.qpos[scene.root_qpos + 2] += -depth + 0.001
    data.qpos[scene.root_qpos + 2] += 0.002
    mujoco.mj_forward(model, data)
    mujoco.mj_step(model, data, nstep=int(round(SETTLE_S / model.opt.timestep)))
    data.time = 0.0


def start_controller(desc: RobotDescription, model: mujoco.MjModel, data: mujoco.MjData, scene: SimScene,
                     trajectory: RobotTrajectory, settings: SimSettings, ctrl: np.ndarray
                     ) -> tuple[IdLoop | None, FeedbackPD | None]:
    """The controller of ``settings.controller`` on the settled ``data``: the id loop (the model's
    actuators turned into torque motors), or the PD on delayed, noisy measurements with its ankles
    limited by the soles (the model's ctrl limits off), or neither: MuJoCo's position actuators
    then do the PD on ``ctrl`` (N, nu)."""
    id_loop = None
    feedback = None
    if settings.controller == "id":
        use_torque_motors(model)
        id_loop = IdLoop(desc, model, data, scene, trajectory, settings, ctrl.shape[0])
    else:
        sole = sole_limit(desc, model, data, scene.sensor) if settings.sole_limited_ankles else None
        feedback = feedback_pd(model, data, settings, ctrl, sole)
    if feedback is not None:
        model.actuator_ctrllimited[:] = 0
    return id_loop, feedback
