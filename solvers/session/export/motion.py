"""A retargeted motion on a uniform clock: the trajectory resampled to a rate, or at its own frames.

Resampling follows the trajectory's own time stamps (a slowed plan runs on a stretched clock, so
frame k is not at k / clip rate): joints and base position are linear in time, the base
orientation a sign-continuous slerp (wxyz). Times in s, rates in Hz.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from solvers.errors import InputError
from solvers.quat import sign_continuous, slerp_wxyz
from solvers.trajectory import RobotTrajectory, validate_trajectory

MAX_FPS = 1000.0
# A resampled clip longer than this (10 min at 1 kHz) is a mistake, not a motion.
MAX_EXPORT_FRAMES = 600_000


@dataclass(frozen=True)
class Motion:
    """A floating-base motion sampled at ``fps``, or at the clip's own frames when ``fps`` is None.

    ``base_quat_wxyz`` is unit-norm and sign-continuous (consecutive dot products >= 0).
    """

    time_s: np.ndarray  # (T,)
    joint_names: tuple[str, ...]
    joints_rad: np.ndarray  # (T, n)
    base_pos_m: np.ndarray  # (T, 3)
    base_quat_wxyz: np.ndarray  # (T, 4)
    fps: float | None

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def dt_s(self) -> float:
        if self.fps is not None:
            return 1.0 / self.fps
        return float(np.median(np.diff(self.time_s))) if self.n_frames > 1 else 0.0


def check_fps(value: Any, what: str = "--fps") -> float:
    """``value`` as a rate in Hz, in (0, MAX_FPS]; :class:`InputError` otherwise."""
    try:
        fps = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{what}: {value!r} is not a number") from None
    if not math.isfinite(fps) or not 0.0 < fps <= MAX_FPS:
        raise InputError(f"{what}: {fps:g} frames/s is out of range; expected 0 < fps <= {MAX_FPS:g}")
    return fps


def checked_trajectory(trajectory: RobotTrajectory, what: str) -> RobotTrajectory:
    """Refuse what a tracker would choke on far from here: NaN/inf rows, bad quaternions, no frames."""
    validate_trajectory(trajectory, what)  # names the array and the first frame holding NaN/inf
    return trajectory


def resample_times(time_s: np.ndarray, fps: float) -> np.ndarray:
    """Uniform times t0 + k / fps that stay within the trajectory's span [t0, tN]."""
    t0, t_end = float(time_s[0]), float(time_s[-1])
    # The tolerance keeps a sample that lands on tN up to round-off (2.99 * 50 = 149.49999...).
    n = int(math.floor((t_end - t0) * fps + 1e-6)) + 1
    if n > MAX_EXPORT_FRAMES:
        raise InputError(f"--fps {fps:g} over {t_end - t0:.3g} s makes {n} frames, over the "
                         f"{MAX_EXPORT_FRAMES} limit")
    return t0 + np.arange(n) / fps


def motion_at_clip_rate(trajectory: RobotTrajectory) -> Motion:
    """The trajectory's own frames, unchanged (the CSV/NPZ layout exports them exactly)."""
    return Motion(
        time_s=np.asarray(trajectory.time_s, float).copy(),
        joint_names=tuple(trajectory.joint_names),
        joints_rad=np.asarray(trajectory.joints_rad, float).reshape(trajectory.n_frames, -1).copy(),
        base_pos_m=np.asarray(trajectory.base_pos_m, float).copy(),
        base_quat_wxyz=np.asarray(trajectory.base_quat_wxyz, float).copy(),
        fps=None,
    )


def resample(trajectory: RobotTrajectory, fps: float) -> Motion:
    """The trajectory at ``fps`` on its own clock: joints and base position linear, base slerp."""
    fps = check_fps(fps)
    src_t = np.asarray(trajectory.time_s, float)
    t = resample_times(src_t, fps)
    joints = np.asarray(trajectory.joints_rad, float).reshape(trajectory.n_frames, -1)
    pos = np.asarray(trajectory.base_pos_m, float)
    quat = np.asarray(trajectory.base_quat_wxyz, float)
    quat = sign_continuous(quat / np.linalg.norm(quat, axis=1, keepdims=True))
    if src_t.shape[0] == 1:
        return Motion(t, tuple(trajectory.joint_names), joints.copy(), pos.copy(), quat.copy(), fps)
    # Segment i holds t in [src_t[i], src_t[i+1]); the last sample may sit exactly on src_t[-1].
    seg = np.clip(np.searchsorted(src_t, t, side="right") - 1, 0, src_t.shape[0] - 2)
    alpha = np.clip((t - src_t[seg]) / (src_t[seg + 1] - src_t[seg]), 0.0, 1.0)
    a = alpha[:, None]
    new_joints = (1.0 - a) * joints[seg] + a * joints[seg + 1]
    new_pos = (1.0 - a) * pos[seg] + a * pos[seg + 1]
    new_quat = sign_continuous(slerp_wxyz(quat[seg], quat[seg + 1], alpha))
    return Motion(t, tuple(trajectory.joint_names), new_joints, new_pos, new_quat, fps)
