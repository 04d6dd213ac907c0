"""The ``id`` controller's loop on the simulated (true) robot: sensors, base state, QP, delay, torques.

Each 2 ms step the controller reads what a robot measures, never the simulator's state itself:
joint encoders (angle and velocity, with ``noise``), an IMU on the pelvis (orientation, angular
velocity and specific force, with ``noise`` and a bias drawn once per run from ``seed``) and the
soles' force sensors (the last step's, as a sampled sensor is). ``perfect_state`` replaces the
estimated base pose and velocity (``base_estimator``) by MuJoCo's; the joints are measured either way.
The torques go to the true robot's actuators, switched to torque motors in this run's copy of the
scene: their force ranges (the MJCF's) clip them as the drives would. ``delay_ms`` delays the
torques as it delays the PD's (a fractional delay blends the two neighbouring buffered torques).

The scene is settled seated under the position actuators first, exactly as the PD playback is,
so both controllers start from the same state.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.quat import wxyz_to_xyzw
from solvers.robot.description import RobotDescription
from solvers.robot.joint_map import JointMap
from solvers.settings import SimSettings
from solvers.sim.base_estimator import BaseEstimator
from solvers.sim.delayed_pd import ENCODER_NOISE_STD_RAD, VELOCITY_NOISE_STD_RADPS
from solvers.sim.id_reference import IdReference
from solvers.sim.outcome import SATURATED_FRACTION
from solvers.sim.sole_limit import FOOT_FORCE_NOISE_STD_N
from solvers.sim.wbid import WholeBodyController
from solvers.trajectory import RobotTrajectory

# Sensor noise at SimSettings.noise = 1 (the encoders' are the PD's: ENCODER_NOISE_STD_RAD ...).
IMU_TILT_NOISE_STD_RAD = 2e-3
IMU_TILT_BIAS_STD_RAD = 5e-3
GYRO_NOISE_STD_RADPS = 1e-2
GYRO_BIAS_STD_RADPS = 5e-3
ACCEL_NOISE_STD_MPS2 = 5e-2
ACCEL_BIAS_STD_MPS2 = 2e-2
STANCE_WEIGHT_FRACTION = 0.03  # a sole carrying this share of the (planner's) weight is in stance


@dataclass
class IdLog:
    """What the id loop records besides the scene's sensors (per step)."""

    torque_nm: np.ndarray  # (N, nu) actuator force applied (after the force range)
    base_pos_error_m: np.ndarray  # (N,) |estimated - true| base position
    base_vel_error_mps: np.ndarray  # (N,)
    qp_failures: int = 0
    info: dict = field(default_factory=dict)


def _small_rotation_wxyz(rotvec: np.ndarray) -> np.ndarray:
    angle = float(np.sqrt(rotvec @ rotvec))
    quat = np.array([1.0, 0.0, 0.0, 0.0])
    if angle > 1e-12:
        mujoco.mju_axisAngle2Quat(quat, rotvec / angle, angle)
    return quat


def use_torque_motors(model: mujoco.MjModel) -> None:
    """Turn the position actuators into torque motors in place (ctrl = N m, force range kept)."""
    model.actuator_gainprm[:, :] = 0.0
    model.actuator_gainprm[:, 0] = 1.0
    model.actuator_biasprm[:, :] = 0.0
    model.actuator_biastype[:] = mujoco.mjtBias.mjBIAS_NONE
    model.actuator_ctrllimited[:] = 0


class IdLoop:
    """Sensors -> base state -> QP -> delayed torques, one ``mj_step`` per control step."""

    def __init__(self, desc: RobotDescription, model: mujoco.MjModel, data: mujoco.MjData, scene,
                 traj: RobotTrajectory, settings: SimSettings, n_steps: int):
        import pinocchio as pin  # noqa: PLC0415

        self.dt = float(model.opt.timestep)
        ts = float(settings.playback_time_scale)
        self.ref = IdReference(traj, ts)
        self.ref_rows = self.ref.table(np.arange(n_steps) * self.dt)
        self.ctl = WholeBodyController(desc, settings.controller_mass_model, self.dt,
                                       planned_seat_off_s=float(traj.seat_off_s - traj.time_s[0]) * ts,
                                       gain_scale=settings.gain_scale, joint_names=list(traj.joint_names))
        pin_model = self.ctl.robot.model
        self.jmap = JointMap.build(pin_model, model)
        self.root_q, self.root_v = self.jmap.mj_root_qpos, self.jmap.mj_root_dof
        names = list(self.jmap.names)
        # Controller joint k -> actuator of that name (-1: none) and its pin v index.
        v_of = {j: int(i) for j, i in zip(self.ctl.joint_names, self.ctl.v_idx)}
        self.act_joint_v = np.full(model.nu, -1)
        for a in range(model.nu):
            jname = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[a, 0])
            if jname in v_of:
                self.act_joint_v[a] = v_of[jname]
        self._ctl_pos = {int(i): k for k, i in enumerate(self.ctl.v_idx)}
        self.act_ctl = np.array([self._ctl_pos.get(int(v), -1) for v in self.act_joint_v])
        self.names = names
        self.perfect = bool(settings.perfect_state)
        self.noise = float(settings.noise)
        rng = np.random.default_rng(int(settings.seed))
        self.rng = rng
        n_j = len(names)
        s = self.noise
        self.q_noise = rng.standard_normal((n_steps, n_j)) * (s * ENCODER_NOISE_STD_RAD)
        self.v_noise = rng.standard_normal((n_steps, n_j)) * (s * VELOCITY_NOISE_STD_RADPS)
        self.tilt_bias = np.r_[rng.standard_normal(2) * (s * IMU_TILT_BIAS_STD_RAD), 0.0]
        self.gyro_bias = rng.standard_normal(3) * (s * GYRO_BIAS_STD_RADPS)
        self.accel_bias = rng.standard_normal(3) * (s * ACCEL_BIAS_STD_MPS2)
        self.sole_force = [scene.sensor[f"{site}_force"] for site in desc.sole_sites]
        delay = float(settings.delay_ms) * 1e-3 / self.dt
        self.delay_steps = int(np.floor(delay + 1e-9))
        self.delay_frac = float(max(0.0, delay - self.delay_steps))
        self.ring = np.zeros((self.delay_steps + 2, model.nu))
        self.act_dof = model.jnt_dofadr[model.actuator_trnid[:, 0]].copy()
        self.log = IdLog(np.zeros((n_steps, model.nu)), np.zeros(n_steps), np.zeros(n_steps))
        # The estimator's anchors: the plan's feet at its first frame, on the planner's kinematics.
        self.pin_template = pin.neutral(pin_model)
        q_plan0 = self._pin_q(traj.base_pos_m[0], wxyz_to_xyzw(traj.base_quat_wxyz[0]),
                              self._plan_joints0(traj, pin_model))
        weight = self.ctl.total_mass_kg() * GRAVITY_M_S2
        self.estimator = BaseEstimator(pin_model, tuple(desc.sole_frames), q_plan0, self.dt,
                                       STANCE_WEIGHT_FRACTION * weight)
        # Start: the measured state, and the joints the plan does not list held where they are.
        q, v = self._measured(data, 0)
        hold = {j: float(q[self.ctl.q_idx[k]]) for k, j in enumerate(self.ctl.joint_names)
                if j not in traj.joint_names}
        self.ctl.start(q, v, hold)
        # Torques "computed" before t = 0: gravity compensation of the seated start is the QP's first.
        first = self._actuator_torques(self.ctl.torques(q, v, 0.0, self.ref.at(0.0)))
        self.ring[:] = first

    def _plan_joints0(self, traj: RobotTrajectory, pin_model) -> np.ndarray:
        q = self.pin_template.copy()
        for k, name in enumerate(traj.joint_names):
            if pin_model.existJointName(name):
                q[pin_model.joints[pin_model.getJointId(name)].idx_q] = traj.joints_rad[0, k]
        return q[7:]

    def _pin_q(self, pos: np.ndarray, quat_xyzw: np.ndarray, joints: np.ndarray) -> np.ndarray:
        q = self.pin_template.copy()
        q[:3] = pos
        q[3:7] = quat_xyzw
        q[7:] = joints
        return q

    def _measured(self, data: mujoco.MjData, k: int) -> tuple[np.ndarray, np.ndarray]:
        """The controller's (q, v), pinocchio convention, from the sensors at step ``k``."""
        jm = self.jmap
        k = min(k, self.q_noise.shape[0] - 1)
        q = self.pin_template.copy()
        v = np.zeros(self.ctl.robot.model.nv)
        q[jm.pin_q_idx] = data.qpos[jm.mj_qpos_idx] + self.q_noise[k]
        v[jm.pin_v_idx] = data.qvel[jm.mj_dof_idx] + self.v_noise[k]
        r, rv = self.root_q, self.root_v
        quat_true = data.qpos[r + 3:r + 7]
        s = self.noise
        tilt = self.tilt_bias.copy()
        tilt[:2] += self.rng.standard_normal(2) * (s * IMU_TILT_NOISE_STD_RAD)
        quat_imu = np.empty(4)
        mujoco.mju_mulQuat(quat_imu, quat_true, _small_rotation_wxyz(tilt))
        mujoco.mju_normalize4(quat_imu)
        gyro = data.qvel[rv + 3:rv + 6] + self.gyro_bias + self.rng.standard_normal(3) * (s * GYRO_NOISE_STD_RADPS)
        rot_true = np.empty(9)
        mujoco.mju_quat2Mat(rot_true, quat_true)
        rot_true = rot_true.reshape(3, 3)
        true_vel = data.qvel[rv:rv + 3].copy()
        if self.perfect:
            pos, vel, quat_xyzw = data.qpos[r:r + 3].copy(), true_vel, wxyz_to_xyzw(quat_true)
            omega = data.qvel[rv + 3:rv + 6].copy()
        else:
            # Specific force: the base's last acceleration (world) without gravity, in the base frame.
            accel = rot_true.T @ (data.qacc[rv:rv + 3] + np.array([0.0, 0.0, GRAVITY_M_S2]))
            accel = accel + self.accel_bias + self.rng.standard_normal(3) * (s * ACCEL_NOISE_STD_MPS2)
            forces = np.array([abs(float(data.sensordata[sl][2])) for sl in self.sole_force])
            forces = forces + self.rng.standard_normal(2) * (s * FOOT_FORCE_NOISE_STD_N)
            quat_xyzw = wxyz_to_xyzw(quat_imu)
            est = self.estimator.update(q, v, quat_xyzw, gyro, accel, forces)
            pos, vel, omega = est.position_m, est.velocity_mps, gyro
        q[:3] = pos
        q[3:7] = quat_xyzw
        rot_est = np.empty(9)
        mujoco.mju_quat2Mat(rot_est, np.array([quat_xyzw[3], *quat_xyzw[:3]]))
        v[:3] = rot_est.reshape(3, 3).T @ vel  # pinocchio: base linear velocity in the base frame
        v[3:6] = omega
        if k < self.log.base_pos_error_m.shape[0]:
            self.log.base_pos_error_m[k] = float(np.linalg.norm(pos - data.qpos[r:r + 3]))
            self.log.base_vel_error_mps[k] = float(np.linalg.norm(vel - true_vel))
        return q, v

    def _actuator_torques(self, tau_ctl: np.ndarray) -> np.ndarray:
        out = np.zeros(self.act_ctl.shape[0])
        has = self.act_ctl >= 0
        out[has] = tau_ctl[self.act_ctl[has]]
        return out

    def step(self, model: mujoco.MjModel, data: mujoco.MjData, k0: int, k1: int, states: np.ndarray,
             sens: np.ndarray, state_spec: int) -> None:
        """Steps k0..k1-1, recording what ``rollout`` records (state after, sensors at the start)."""
        ring, size = self.ring, self.ring.shape[0]
        d, f = self.delay_steps, self.delay_frac
        for k in range(k0, k1):
            t = k * self.dt
            q, v = self._measured(data, k)
            ref = self.ref_rows[k] if k < len(self.ref_rows) else self.ref.at(t)
            ring[k % size] = self._actuator_torques(self.ctl.torques(q, v, t, ref))
            newer = ring[(k - d) % size]
            applied = newer if f == 0.0 else (1.0 - f) * newer + f * ring[(k - d - 1) % size]
            data.ctrl[:] = applied
            mujoco.mj_step(model, data)
            mujoco.mj_getState(model, data, states[k], state_spec)
            sens[k] = data.sensordata
            # The joint torque the drives delivered: after the actuator's and the joint's force range.
            self.log.torque_nm[k] = data.qfrc_actuator[self.act_dof]
        self.log.qp_failures = self.ctl.failures


def actuator_torque_limits(model: mujoco.MjModel) -> np.ndarray:
    """(nu,) the torque each actuator can deliver to its joint, N m (inf: unlimited): the tighter
    of the actuator's force range and its joint's actuator-force range."""
    trn = model.actuator_trnid[:, 0]
    act = np.where(model.actuator_forcelimited.astype(bool),
                   np.minimum(np.abs(model.actuator_forcerange[:, 0]), np.abs(model.actuator_forcerange[:, 1])), np.inf)
    jnt = np.where(model.jnt_actfrclimited[trn].astype(bool),
                   np.minimum(np.abs(model.jnt_actfrcrange[trn, 0]), np.abs(model.jnt_actfrcrange[trn, 1])), np.inf)
    return np.minimum(act, jnt)


def torque_report(names: list[str], torque_nm: np.ndarray, limit_nm: np.ndarray) -> dict[str, dict]:
    """Per actuator: peak |torque| (N m) against its limit and the share of steps at the limit."""
    out = {}
    for a, name in enumerate(names):
        tau = np.abs(torque_nm[:, a])
        lim = float(limit_nm[a])
        peak = float(tau.max()) if tau.size else 0.0
        sat = float(np.mean(tau >= SATURATED_FRACTION * lim)) if tau.size and np.isfinite(lim) else 0.0
        out[name] = {"peak_torque_nm": round(peak, 3), "limit_nm": round(lim, 3) if np.isfinite(lim) else None,
                     "peak_over_limit": round(peak / lim, 4) if np.isfinite(lim) and lim > 0 else None,
                     "saturated_fraction": round(sat, 4)}
    return out
