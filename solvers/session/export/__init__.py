"""Exports of a retargeted motion: the project's own CSV/NPZ and the formats RL motion trackers read.

``export_trajectory`` is the one call; the package holds ``motion`` (resampling to a rate),
``kinematics`` (the robot's FK), ``targets`` (each reader's joint order and body set, one function
per robot), ``trackers`` (GMR, BeyondMimic, mjlab, qpos: build, write, read back), ``chair`` (the
chair the motion starts on, as MJCF, and a scene with it) and ``tables`` (the project's own CSV
and NPZ).

Every tracker format is resampled to a fixed rate from the trajectory's own time stamps (a slowed
plan runs on a stretched clock, so frame k is not at k / clip rate). Joints are linear in time, the
root orientation is a sign-continuous slerp, and velocities are finite differences of the resampled
positions, so a tracker sees the same motion its own FK would rebuild from the file.

Quaternion orders, per format (conversions go through :mod:`solvers.quat` only):

- ``csv`` / ``npz`` (the project's own): base quaternion wxyz.
- ``gmr`` (GMR motion pickle): ``root_rot`` xyzw.
- ``beyondmimic`` (BeyondMimic's motion CSV, read by its ``csv_to_npz.py``): ``qx, qy, qz, qw`` (xyzw).
- ``mjlab`` (mjlab's motion npz, MuJoCo order): ``body_quat_w`` wxyz.
- ``qpos`` (holosoma / plain MuJoCo npz): ``qpos[:, 3:7]`` wxyz.

Frames: world (Z up, X forward, origin on the floor between the ankles); positions in m, angles in
rad, velocities in m/s and rad/s. Joints and bodies of the tracker formats are those of the reader's
robot model (:mod:`.targets`: the robot's MJCF for mjlab and qpos, GMR's and BeyondMimic's G1 joint
list), matched by name; a robot with no mapping keeps its URDF's order (pinocchio's).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from solvers.errors import InputError
from solvers.robot.registry import load_robot, robot_ids
from solvers.session.export.chair import chair_of, write_chair, write_scene
from solvers.session.export.kinematics import RobotKinematics, robot_kinematics
from solvers.session.export.motion import check_fps, checked_trajectory, motion_at_clip_rate, resample
from solvers.session.export.tables import trajectory_table, write_csv, write_npz
from solvers.session.export.targets import TargetModel, target_model
from solvers.session.export.trackers import (beyondmimic_table, gmr_motion, mjlab_motion, qpos_motion,
                                             write_beyondmimic, write_gmr, write_mjlab, write_qpos)
from solvers.trajectory import RobotTrajectory

FORMATS = ("csv", "npz", "gmr", "beyondmimic", "mjlab", "qpos")
TRACKER_FORMATS = ("gmr", "beyondmimic", "mjlab", "qpos")
# What --out's suffix means when --format is not given; .csv stays the project's named-column CSV.
SUFFIX_FORMATS = {".csv": "csv", ".npz": "npz", ".pkl": "gmr", ".pickle": "gmr"}
DEFAULT_TRACKER_FPS = 50.0


@dataclass(frozen=True)
class ExportResult:
    """What one export wrote: rows (frames) at ``fps`` Hz, table columns (0 for dict formats),
    joints and FK bodies (0 for csv/npz), the reader whose order it follows, the chair's MJCF and
    (``scene``) the scene's."""

    format: str
    frames: int
    fps: float
    columns: int
    joints: int
    bodies: int
    reader: str = ""
    chair_file: Path | None = None
    scene_file: Path | None = None


def reader_kinematics(robot_id: str, fmt: str, kinematics: RobotKinematics | None = None
                      ) -> tuple[RobotKinematics, TargetModel | None]:
    """The robot's FK in the order and body set of ``fmt``'s reader (its target model), or in the
    URDF's own order for a robot without one. Raises :class:`InputError` naming what a target
    holds that the URDF lacks, or the reverse."""
    kin = kinematics if kinematics is not None else robot_kinematics(robot_id)
    target = target_model(robot_id, fmt)
    if target is None:
        return kin, None
    return kin.in_order(target.joint_names, target.body_names, target.reader), target


def export_trajectory(trajectory: RobotTrajectory, robot_id: str, fmt: str, out: Path,
                      fps: float | None = None, what: str = "export",
                      kinematics: RobotKinematics | None = None, chair: bool = True,
                      scene: bool = False) -> ExportResult:
    """Write ``trajectory`` as ``fmt`` to ``out`` (atomically), and beside it the chair the motion
    starts on (``<stem>_chair.xml``) and, with ``scene``, the robot's MJCF with that chair
    (``<stem>_scene.xml``).

    ``fps`` None keeps the clip's own frames for csv/npz and means DEFAULT_TRACKER_FPS for the
    tracker formats. Raises :class:`InputError` for an unknown format, a bad rate, NaN rows or a
    trajectory whose joints are not the reader's. ``kinematics`` overrides the robot's URDF (and,
    for a robot id without a target model, its order); ``chair`` False writes no chair (a robot
    id the project does not know has none).
    """
    if fmt not in FORMATS:
        raise InputError(f"--format: {fmt!r} is not one of {', '.join(FORMATS)}")
    checked_trajectory(trajectory, what)
    if fps is None and fmt in TRACKER_FORMATS:
        fps = DEFAULT_TRACKER_FPS
    motion = motion_at_clip_rate(trajectory) if fps is None else resample(trajectory, check_fps(fps))
    rate = motion.fps if motion.fps is not None else trajectory.rate_hz
    target: TargetModel | None = None
    if fmt in ("csv", "npz"):
        names, table = trajectory_table(motion)
        if fmt == "csv":
            write_csv(out, names, table)
        else:
            write_npz(out, names, table, list(motion.joint_names))
        columns, joints, bodies = len(names), len(motion.joint_names), 0
    else:
        kin, target = reader_kinematics(robot_id, fmt, kinematics)
        columns = 0
        if fmt == "gmr":
            write_gmr(out, gmr_motion(motion, kin, what))
        elif fmt == "beyondmimic":
            table = beyondmimic_table(motion, kin, what)
            write_beyondmimic(out, table)
            columns = int(table.shape[1])
        elif fmt == "mjlab":
            write_mjlab(out, mjlab_motion(motion, kin, what))
        else:
            arrays = qpos_motion(motion, kin, what)
            write_qpos(out, arrays)
            columns = int(arrays["qpos"].shape[1])
        joints, bodies = kin.n_joints, len(kin.body_names)
    chair_file = scene_file = None
    if scene and robot_id not in robot_ids():
        raise InputError(f"--scene: robot {robot_id!r} has no MJCF the project knows")
    if (chair or scene) and robot_id in robot_ids():
        robot_model = target if target is not None else target_model(robot_id, fmt)
        bits = robot_model.chair_contype if robot_model is not None else 1
        chair_file = write_chair(out, chair_of(trajectory, robot_id), out.stem, bits)
    if scene and chair_file is not None:
        robot_mjcf = robot_model.mjcf if robot_model is not None and robot_model.mjcf is not None else \
            load_robot(robot_id).mjcf_path
        scene_file = write_scene(out, robot_mjcf, chair_file)
    return ExportResult(fmt, motion.n_frames, rate, columns, joints, bodies,
                        target.reader if target is not None else "", chair_file, scene_file)
