"""Exports of a retargeted motion: the project's own CSV/NPZ and the formats RL motion trackers read.

``export_trajectory`` is the one call; the package holds ``motion`` (resampling to a rate),
``kinematics`` (the robot's FK), ``trackers`` (GMR, BeyondMimic, mjlab: build, write, read back)
and ``tables`` (the project's own CSV and NPZ).

Every tracker format is resampled to a fixed rate from the trajectory's own time stamps (a slowed
plan runs on a stretched clock, so frame k is not at k / clip rate). Joints are linear in time, the
root orientation is a sign-continuous slerp, and velocities are finite differences of the resampled
positions, so a tracker sees the same motion its own FK would rebuild from the file.

Quaternion orders, per format (conversions go through :mod:`solvers.quat` only):

- ``csv`` / ``npz`` (the project's own): base quaternion wxyz.
- ``gmr`` (GMR motion pickle): ``root_rot`` xyzw.
- ``beyondmimic`` (BeyondMimic / mjlab motion CSV): ``qx, qy, qz, qw`` (xyzw).
- ``mjlab`` (mjlab / BeyondMimic motion npz): ``body_quat_w`` wxyz.

Frames: world (Z up, X forward, origin on the floor between the ankles); positions in m, angles in
rad, velocities in m/s and rad/s. Bodies are the URDF's links, in pinocchio's frame order; joints
of the tracker formats are the URDF's actuated joints in pinocchio's order, matched by name.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from solvers.errors import InputError
from solvers.session.export.kinematics import RobotKinematics, robot_kinematics
from solvers.session.export.motion import check_fps, checked_trajectory, motion_at_clip_rate, resample
from solvers.session.export.tables import trajectory_table, write_csv, write_npz
from solvers.session.export.trackers import (beyondmimic_table, gmr_motion, mjlab_motion, write_beyondmimic,
                                             write_gmr, write_mjlab)
from solvers.trajectory import RobotTrajectory

FORMATS = ("csv", "npz", "gmr", "beyondmimic", "mjlab")
TRACKER_FORMATS = ("gmr", "beyondmimic", "mjlab")
# What --out's suffix means when --format is not given; .csv stays the project's named-column CSV.
SUFFIX_FORMATS = {".csv": "csv", ".npz": "npz", ".pkl": "gmr", ".pickle": "gmr"}
DEFAULT_TRACKER_FPS = 50.0


@dataclass(frozen=True)
class ExportResult:
    """What one export wrote: rows (frames) at ``fps`` Hz, table columns (0 for dict formats),
    joints and FK bodies (0 for csv/npz)."""

    format: str
    frames: int
    fps: float
    columns: int
    joints: int
    bodies: int


def export_trajectory(trajectory: RobotTrajectory, robot_id: str, fmt: str, out: Path,
                      fps: float | None = None, what: str = "export",
                      kinematics: RobotKinematics | None = None) -> ExportResult:
    """Write ``trajectory`` as ``fmt`` to ``out`` (atomically).

    ``fps`` None keeps the clip's own frames for csv/npz and means DEFAULT_TRACKER_FPS for the
    tracker formats. Raises :class:`InputError` for an unknown format, a bad rate, NaN rows or a
    trajectory whose joints are not the robot's. ``kinematics`` overrides the robot's URDF.
    """
    if fmt not in FORMATS:
        raise InputError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    checked_trajectory(trajectory, what)
    if fps is None and fmt in TRACKER_FORMATS:
        fps = DEFAULT_TRACKER_FPS
    motion = motion_at_clip_rate(trajectory) if fps is None else resample(trajectory, check_fps(fps))
    rate = motion.fps if motion.fps is not None else trajectory.rate_hz
    if fmt in ("csv", "npz"):
        names, table = trajectory_table(motion)
        if fmt == "csv":
            write_csv(out, names, table)
        else:
            write_npz(out, names, table, list(motion.joint_names))
        return ExportResult(fmt, motion.n_frames, rate, len(names), len(motion.joint_names), 0)
    kin = kinematics if kinematics is not None else robot_kinematics(robot_id)
    if fmt == "gmr":
        write_gmr(out, gmr_motion(motion, kin, what))
        columns = 0
    elif fmt == "beyondmimic":
        table = beyondmimic_table(motion, kin, what)
        write_beyondmimic(out, table)
        columns = int(table.shape[1])
    else:
        write_mjlab(out, mjlab_motion(motion, kin, what))
        columns = 0
    return ExportResult(fmt, motion.n_frames, rate, columns, kin.n_joints, len(kin.body_names))
