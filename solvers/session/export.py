"""Exports of a retargeted motion: the project's own CSV/NPZ and the formats RL motion trackers read.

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

import functools
import io
import math
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from solvers.errors import InputError
from solvers.quat import (angular_velocity_world, matrix_to_quat_wxyz, sign_continuous, slerp_wxyz, wxyz_to_xyzw,
                          xyzw_to_wxyz)
from solvers.trajectory import RobotTrajectory, validate_trajectory

FORMATS = ("csv", "npz", "gmr", "beyondmimic", "mjlab")
TRACKER_FORMATS = ("gmr", "beyondmimic", "mjlab")
# What --out's suffix means when --format is not given; .csv stays the project's named-column CSV.
SUFFIX_FORMATS = {".csv": "csv", ".npz": "npz", ".pkl": "gmr", ".pickle": "gmr"}
DEFAULT_TRACKER_FPS = 50.0
MAX_FPS = 1000.0
BASE_COLUMNS = ("time_s", "base_x_m", "base_y_m", "base_z_m", "base_qw", "base_qx", "base_qy", "base_qz")
# Protocol 4 loads on every Python a tracker runs on (3.4+), and GMR writes it too.
GMR_PICKLE_PROTOCOL = 4
# A resampled clip longer than this (10 min at 1 kHz) is a mistake, not a motion.
MAX_EXPORT_FRAMES = 600_000


# ----------------------------------------------------------------------------------------------
# The motion on a uniform clock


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


# ----------------------------------------------------------------------------------------------
# Forward kinematics on the robot's URDF


@dataclass(frozen=True)
class RobotKinematics:
    """Pinocchio FK of one URDF on a free-flyer: actuated joints and bodies (links) by name."""

    urdf: Path
    model: Any  # pinocchio.Model
    joint_names: tuple[str, ...]  # actuated joints, pinocchio order
    body_names: tuple[str, ...]  # URDF links, pinocchio frame order (root first)
    body_frame_ids: tuple[int, ...]

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def joints_in_robot_order(self, names: tuple[str, ...] | list[str], joints_rad: np.ndarray,
                              what: str) -> np.ndarray:
        """(T, n) in this robot's joint order from columns named ``names``; every joint must be there."""
        index = {name: i for i, name in enumerate(names)}
        missing = [j for j in self.joint_names if j not in index]
        extra = [j for j in names if j not in set(self.joint_names)]
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"lacks joints {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}")
            if extra:
                parts.append(f"has joints the robot does not ({', '.join(extra[:4])}"
                             f"{' ...' if len(extra) > 4 else ''})")
            raise InputError(f"{what}: the trajectory {' and '.join(parts)} ({self.urdf.name})")
        return np.asarray(joints_rad, float)[:, [index[j] for j in self.joint_names]]

    def configuration(self, base_pos_m: np.ndarray, base_quat_wxyz: np.ndarray,
                      joints_rad: np.ndarray) -> np.ndarray:
        """pinocchio q (xyz, quat xyzw, joints) of one frame; joints in this robot's order."""
        import pinocchio as pin

        q = pin.neutral(self.model)
        q[0:3] = base_pos_m
        quat = np.asarray(base_quat_wxyz, float)
        q[3:7] = wxyz_to_xyzw(quat / np.linalg.norm(quat))
        for k, jid in enumerate(self._actuated_ids):
            joint = self.model.joints[jid]
            if joint.nq == 1:
                q[joint.idx_q] = joints_rad[k]
            else:  # unbounded revolute: (cos, sin)
                q[joint.idx_q], q[joint.idx_q + 1] = math.cos(joints_rad[k]), math.sin(joints_rad[k])
        return q

    @functools.cached_property
    def _actuated_ids(self) -> tuple[int, ...]:
        return tuple(self.model.getJointId(name) for name in self.joint_names)

    def body_poses(self, base_pos_m: np.ndarray, base_quat_wxyz: np.ndarray, joints_rad: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """World positions (T, B, 3) and rotation matrices (T, B, 3, 3) of every body."""
        import pinocchio as pin

        data = self.model.createData()
        n = int(np.asarray(joints_rad).shape[0])
        pos = np.zeros((n, len(self.body_names), 3))
        rot = np.zeros((n, len(self.body_names), 3, 3))
        for t in range(n):
            q = self.configuration(base_pos_m[t], base_quat_wxyz[t], joints_rad[t])
            pin.framesForwardKinematics(self.model, data, q)
            for b, fid in enumerate(self.body_frame_ids):
                placement = data.oMf[fid]
                pos[t, b] = placement.translation
                rot[t, b] = placement.rotation
        return pos, rot


def kinematics_of_urdf(urdf: str | Path) -> RobotKinematics:
    """FK of any URDF on a free-flyer (cached per file version: a rebuilt robot is re-read)."""
    path = Path(urdf)
    if not path.is_file():
        raise InputError(f"no URDF at {path}; run 'sts-studio build-robot'")
    stat = path.stat()
    return _kinematics(str(path), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=4)
def _kinematics(urdf: str, _mtime_ns: int, _size: int) -> RobotKinematics:
    import pinocchio as pin

    path = Path(urdf)
    try:
        model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"{path.name}: pinocchio cannot read it ({exc})") from None
    names = []
    for jid in range(2, model.njoints):  # 0 is the universe, 1 the free-flyer
        joint = model.joints[jid]
        if joint.nv != 1 or joint.nq not in (1, 2):
            raise InputError(f"{path.name}: joint {model.names[jid]!r} ({joint.shortname()}) is not a "
                             "1-DOF joint; the tracker formats hold one angle per joint")
        names.append(str(model.names[jid]))
    bodies = [(str(f.name), i) for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
    return RobotKinematics(path, model, tuple(names), tuple(b for b, _ in bodies),
                           tuple(i for _, i in bodies))


def robot_kinematics(robot_id: str) -> RobotKinematics:
    """FK of the robot's planning URDF; kinematics are the same for every mass model, so the CAD one."""
    from solvers.robot.description import load_robot

    return kinematics_of_urdf(load_robot(robot_id).urdf_for("cad"))


def _gradient(values: np.ndarray, dt_s: float) -> np.ndarray:
    if values.shape[0] < 2 or dt_s <= 0.0:
        return np.zeros_like(values)
    return np.gradient(values, dt_s, axis=0)


# ----------------------------------------------------------------------------------------------
# Tracker formats: build, write, read


def _fps_value(fps: float) -> int | float:
    # Trackers write integer rates (GMR 30, BeyondMimic 50); keep an integral one an int.
    return int(fps) if float(fps).is_integer() else float(fps)


def tracker_joints(motion: Motion, kin: RobotKinematics, what: str) -> np.ndarray:
    return kin.joints_in_robot_order(motion.joint_names, motion.joints_rad, what)


def gmr_motion(motion: Motion, kin: RobotKinematics, what: str = "export") -> dict[str, Any]:
    """GMR's motion dict: root pose (root_rot xyzw), dof_pos in robot order, FK in the root frame."""
    dof = tracker_joints(motion, kin, what)
    n = motion.n_frames
    identity = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (n, 1))
    local_pos, _ = kin.body_poses(np.zeros((n, 3)), identity, dof)
    return {
        "fps": _fps_value(motion.fps if motion.fps is not None else 1.0 / motion.dt_s),
        "root_pos": np.ascontiguousarray(motion.base_pos_m, dtype=np.float64),
        "root_rot": np.ascontiguousarray(wxyz_to_xyzw(motion.base_quat_wxyz), dtype=np.float64),
        "dof_pos": np.ascontiguousarray(dof, dtype=np.float64),
        "local_body_pos": np.ascontiguousarray(local_pos, dtype=np.float64),
        "link_body_list": list(kin.body_names),
    }


def beyondmimic_table(motion: Motion, kin: RobotKinematics, what: str = "export") -> np.ndarray:
    """(T, 7 + n): x, y, z, qx, qy, qz, qw, then the joints in robot order."""
    dof = tracker_joints(motion, kin, what)
    return np.column_stack([motion.base_pos_m, wxyz_to_xyzw(motion.base_quat_wxyz), dof])


def mjlab_motion(motion: Motion, kin: RobotKinematics, what: str = "export") -> dict[str, np.ndarray]:
    """mjlab's motion arrays, world frame, body_quat_w wxyz, velocities by finite differences."""
    dof = tracker_joints(motion, kin, what)
    dt = motion.dt_s
    body_pos, body_rot = kin.body_poses(motion.base_pos_m, motion.base_quat_wxyz, dof)
    # Sign-continuous along time for each body, so the finite-difference angular velocity stays short.
    body_quat = np.swapaxes(sign_continuous(np.swapaxes(matrix_to_quat_wxyz(body_rot), 0, 1)), 0, 1)
    fps = motion.fps if motion.fps is not None else 1.0 / dt
    return {
        # BeyondMimic's writer stores the rate as a one-element array; its loader reads it so.
        "fps": np.array([_fps_value(fps)]),
        "joint_pos": dof,
        "joint_vel": _gradient(dof, dt),
        "body_pos_w": body_pos,
        "body_quat_w": body_quat,
        "body_lin_vel_w": _gradient(body_pos, dt),
        "body_ang_vel_w": np.swapaxes(angular_velocity_world(np.swapaxes(body_quat, 0, 1), dt), 0, 1),
        "joint_names": np.asarray(kin.joint_names),
        "body_names": np.asarray(kin.body_names),
    }


def _csv_bytes(table: np.ndarray, header: str | None = None) -> bytes:
    # %.17g round-trips float64 exactly, so an exported CSV loses nothing.
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", header=header or "", comments="", fmt="%.17g")
    return buf.getvalue().encode("utf-8")


def write_gmr(path: Path, motion: dict[str, Any]) -> None:
    _atomic_bytes(path, pickle.dumps(dict(motion), protocol=GMR_PICKLE_PROTOCOL))


def write_beyondmimic(path: Path, table: np.ndarray) -> None:
    _atomic_bytes(path, _csv_bytes(table))


def write_mjlab(path: Path, arrays: dict[str, np.ndarray]) -> None:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _atomic_bytes(path, buf.getvalue())


class _NumpyOnlyUnpickler(pickle.Unpickler):
    """Unpickles plain containers and numpy arrays; refuses every other class a pickle names."""

    ALLOWED = {
        ("numpy.core.multiarray", "_reconstruct"), ("numpy._core.multiarray", "_reconstruct"),
        ("numpy.core.multiarray", "scalar"), ("numpy._core.multiarray", "scalar"),
        ("numpy", "ndarray"), ("numpy", "dtype"),
    }

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) not in self.ALLOWED:
            raise pickle.UnpicklingError(f"refusing {module}.{name}")
        return super().find_class(module, name)


@dataclass(frozen=True)
class TrackerMotion:
    """What a tracker reads back from a file: root pose (wxyz here) and joints in robot order."""

    fps: float
    root_pos_m: np.ndarray  # (T, 3)
    root_quat_wxyz: np.ndarray  # (T, 4)
    dof_pos_rad: np.ndarray  # (T, n)
    extra: dict[str, Any]


def read_gmr(path: Path) -> TrackerMotion:
    """A GMR motion pickle, numpy arrays only (anything else in it is refused)."""
    try:
        with Path(path).open("rb") as f:
            d = _NumpyOnlyUnpickler(f).load()
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ValueError) as exc:
        raise InputError(f"{Path(path).name}: not a GMR motion pickle ({exc})") from None
    keys = ("fps", "root_pos", "root_rot", "dof_pos", "local_body_pos", "link_body_list")
    if not isinstance(d, dict) or any(k not in d for k in keys):
        raise InputError(f"{Path(path).name}: a GMR motion pickle holds a dict with {', '.join(keys)}")
    return TrackerMotion(float(d["fps"]), np.asarray(d["root_pos"], float),
                         xyzw_to_wxyz(np.asarray(d["root_rot"], float)), np.asarray(d["dof_pos"], float),
                         {k: d[k] for k in ("local_body_pos", "link_body_list")})


def read_beyondmimic(path: Path, fps: float, n_joints: int) -> TrackerMotion:
    """A BeyondMimic CSV (no header, no time: the rate is the reader's to know)."""
    try:
        table = np.loadtxt(path, delimiter=",", ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(f"{Path(path).name}: not a numeric CSV ({exc})") from None
    if table.shape[1] != 7 + n_joints:
        raise InputError(f"{Path(path).name}: {table.shape[1]} columns, expected 7 + {n_joints}")
    return TrackerMotion(float(fps), table[:, 0:3], xyzw_to_wxyz(table[:, 3:7]), table[:, 7:], {})


def read_mjlab(path: Path) -> TrackerMotion:
    """An mjlab motion npz; root pose is body 0's world pose."""
    from solvers.trajectory import read_npz

    d = read_npz(path)
    keys = ("fps", "joint_pos", "joint_vel", "body_pos_w", "body_quat_w", "body_lin_vel_w", "body_ang_vel_w")
    missing = [k for k in keys if k not in d]
    if missing:
        raise InputError(f"{Path(path).name}: not an mjlab motion (missing {', '.join(missing)})")
    return TrackerMotion(float(np.asarray(d["fps"]).reshape(-1)[0]), d["body_pos_w"][:, 0],
                         d["body_quat_w"][:, 0], d["joint_pos"], d)


# ----------------------------------------------------------------------------------------------
# The project's own layout (named columns)


def trajectory_table(motion: Motion | RobotTrajectory) -> tuple[list[str], np.ndarray]:
    """Column names and the (T, 8 + J) table: time, base position, base quaternion wxyz, joints."""
    n = int(np.asarray(motion.time_s).shape[0])
    names = list(BASE_COLUMNS) + [f"{j}_rad" for j in motion.joint_names]  # units in every name
    table = np.column_stack([
        np.asarray(motion.time_s, float),
        np.asarray(motion.base_pos_m, float),
        np.asarray(motion.base_quat_wxyz, float),
        np.asarray(motion.joints_rad, float).reshape(n, -1),
    ])
    return names, table


def write_csv(path: Path, names: list[str], table: np.ndarray) -> None:
    _atomic_bytes(path, _csv_bytes(table, ",".join(names)))


def write_npz(path: Path, names: list[str], table: np.ndarray, joint_names: list[str]) -> None:
    buf = io.BytesIO()
    arrays = {name: table[:, i] for i, name in enumerate(names)}
    np.savez(buf, columns=np.asarray(names), joint_names=np.asarray(joint_names), table=table, **arrays)
    _atomic_bytes(path, buf.getvalue())


def _atomic_bytes(path: Path, data: bytes) -> None:
    from solvers.session.files import atomic_write

    atomic_write(path, lambda f: f.write(data))


# ----------------------------------------------------------------------------------------------
# One call per export


@dataclass(frozen=True)
class ExportResult:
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


def rebuild_world_bodies(read: TrackerMotion, kin: RobotKinematics) -> np.ndarray:
    """World body positions (T, B, 3) a tracker's FK makes of a file's root pose and joints."""
    pos, _ = kin.body_poses(read.root_pos_m, read.root_quat_wxyz, read.dof_pos_rad)
    return pos
