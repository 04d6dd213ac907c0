"""The reference the whole-body inverse-dynamics controller tracks: the plan, smoothed.

The IK's seat-off gives raw joint accelerations of 1000-2000 rad/s^2 (a torque-control trial,
../shared/DESIGN.md), which no torque limit follows. So the joints and the pelvis orientation are
low-passed at REFERENCE_CUTOFF_HZ, zero-phase (no lag against the COM plan), and velocities and
accelerations come from cubic splines of the smoothed samples, not from finite differences.
The COM plan is a jerk-limited QP's output and is splined as it is.

Clock: the simulation's (t = 0 at the first trajectory frame, ``SimSettings.playback_time_scale``
applied); after the clip's end every reference holds its last value with zero velocity and
acceleration. Frames: world.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.filters import butter_lowpass, filtfilt
from solvers.quat import quat_multiply_wxyz, quat_conjugate_wxyz, quat_wxyz_to_matrix, sign_continuous
from solvers.trajectory import RobotTrajectory

REFERENCE_CUTOFF_HZ = 6.0
REFERENCE_FILTER_ORDER = 2


def lowpass_zero_phase(x: np.ndarray, rate_hz: float, cutoff_hz: float = REFERENCE_CUTOFF_HZ) -> np.ndarray:
    """``x`` (T, ...) sampled at ``rate_hz``, Butterworth-filtered forward and back; unchanged where
    the cutoff is not below the Nyquist frequency or the clip is too short to pad."""
    nyquist = rate_hz / 2.0
    if cutoff_hz >= nyquist or x.shape[0] <= 3 * (REFERENCE_FILTER_ORDER + 1):
        return np.array(x, dtype=float)
    b, a = butter_lowpass(REFERENCE_FILTER_ORDER, cutoff_hz / nyquist)
    return filtfilt(b, a, x, axis=0)


@dataclass(frozen=True)
class ReferenceSample:
    """The reference at one instant: joints (J,) by ``IdReference.joint_names`` (rad, rad/s,
    rad/s^2), pelvis rotation (3,3) world, its angular velocity and acceleration (world, rad/s,
    rad/s^2), COM position, velocity and acceleration (world, m, m/s, m/s^2)."""

    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    pelvis_rot: np.ndarray
    pelvis_omega: np.ndarray
    pelvis_domega: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray


class IdReference:
    """Splines of the smoothed plan on the simulation clock."""

    def __init__(self, traj: RobotTrajectory, time_scale: float = 1.0,
                 cutoff_hz: float = REFERENCE_CUTOFF_HZ):
        from scipy.interpolate import CubicSpline  # noqa: PLC0415 - only the id controller needs it

        t = (traj.time_s - traj.time_s[0]) * float(time_scale)
        rate_hz = (len(t) - 1) / float(t[-1]) if t[-1] > 0 else 1.0
        self.joint_names = list(traj.joint_names)
        self.clip_s = float(t[-1])
        joints = lowpass_zero_phase(np.asarray(traj.joints_rad, float), rate_hz, cutoff_hz)
        quat = lowpass_zero_phase(sign_continuous(np.asarray(traj.base_quat_wxyz, float)), rate_hz, cutoff_hz)
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        # Clamped ends: the robot starts at rest and the hold after the clip is at rest.
        self._joints = CubicSpline(t, joints, axis=0, bc_type="clamped")
        self._quat = CubicSpline(t, quat, axis=0, bc_type="clamped")
        self._com = CubicSpline(t, np.asarray(traj.com_planned_m, float), axis=0, bc_type="clamped")

    def at(self, time_s: float) -> ReferenceSample:
        t = min(max(float(time_s), 0.0), self.clip_s)
        moving = 0.0 <= time_s <= self.clip_s
        q = self._joints(t)
        qd = self._joints(t, 1) if moving else np.zeros_like(q)
        qdd = self._joints(t, 2) if moving else np.zeros_like(q)
        quat = self._quat(t)
        quat = quat / np.linalg.norm(quat)
        if moving:
            # For a unit quaternion, omega = 2 vec(q' q*) and its derivative 2 vec(q'' q*) (world).
            omega = 2.0 * quat_multiply_wxyz(self._quat(t, 1), quat_conjugate_wxyz(quat))[1:]
            domega = 2.0 * quat_multiply_wxyz(self._quat(t, 2), quat_conjugate_wxyz(quat))[1:]
        else:
            omega, domega = np.zeros(3), np.zeros(3)
        com = self._com(t)
        com_vel = self._com(t, 1) if moving else np.zeros(3)
        com_acc = self._com(t, 2) if moving else np.zeros(3)
        return ReferenceSample(q, qd, qdd, quat_wxyz_to_matrix(quat), omega, domega, com, com_vel, com_acc)

    def table(self, times_s: np.ndarray) -> list[ReferenceSample]:
        """``at`` for every time of ``times_s`` (one vectorised spline evaluation per quantity: the
        control loop then reads a row per step)."""
        t_all = np.asarray(times_s, float)
        t = np.clip(t_all, 0.0, self.clip_s)
        moving = ((t_all >= 0.0) & (t_all <= self.clip_s))[:, None]
        q = self._joints(t)
        qd = np.where(moving, self._joints(t, 1), 0.0)
        qdd = np.where(moving, self._joints(t, 2), 0.0)
        quat = self._quat(t)
        quat /= np.linalg.norm(quat, axis=1, keepdims=True)
        conj = quat_conjugate_wxyz(quat)
        omega = np.where(moving, 2.0 * quat_multiply_wxyz(self._quat(t, 1), conj)[:, 1:], 0.0)
        domega = np.where(moving, 2.0 * quat_multiply_wxyz(self._quat(t, 2), conj)[:, 1:], 0.0)
        rot = quat_wxyz_to_matrix(quat)
        com = self._com(t)
        com_vel = np.where(moving, self._com(t, 1), 0.0)
        com_acc = np.where(moving, self._com(t, 2), 0.0)
        return [ReferenceSample(q[i], qd[i], qdd[i], rot[i], omega[i], domega[i], com[i], com_vel[i], com_acc[i])
                for i in range(t.shape[0])]

    def peak_joint_acceleration_radps2(self) -> float:
        """Largest smoothed joint acceleration over the clip (a figure for the logs and tests)."""
        t = np.linspace(0.0, self.clip_s, max(2, int(self.clip_s * 500)))
        return float(np.max(np.abs(self._joints(t, 2))))
