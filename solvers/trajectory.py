"""The retargeted robot motion, as the IK produces it and the simulation and exports consume it.

A trajectory read from a file is untrusted: MuJoCo segfaults on a NaN joint or a zero quaternion, and
placo silently propagates them. :func:`validate_trajectory` is the gate every trajectory passes before
it reaches either, and :func:`read_npz` is the only way a sidecar's arrays are read.
"""
from __future__ import annotations

import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solvers.errors import InputError

# A 3 s clip with its simulation traces is about 1 MB; a long multi-rise recording reaches tens of MB.
# Past this a sidecar is a zip bomb or a mistake, and loading it would take the memory of the machine.
MAX_NPZ_BYTES = 256 * 1024 * 1024
# A quaternion read from disk is normalised by the writer; one this far from unit length is corrupt.
QUAT_NORM_TOLERANCE = 1e-3
# Bounds no real motion reaches (positions in m, joint angles in rad); past them a finite number is
# still garbage that makes MuJoCo's contact search blow up.
MAX_ABS_POSITION_M = 1e3
MAX_ABS_JOINT_RAD = 100.0
MAX_FRAMES = 10_000_000
MAX_JOINTS = 1000


@dataclass
class RobotTrajectory:
    """Joint trajectory at the clip rate, by joint name, with the floating base.

    Frames: world (Z up, X forward, origin on the floor between the ankles). ``base_quat_wxyz`` is
    the root link orientation in MuJoCo/viser order. ``com_planned_m`` is the COM target the IK
    tracked (scaled human COM mapped to the robot); ``com_ik_m`` is the COM the IK achieved on its
    mass model. ``seat_off_s`` is the human's seat-off time, mapped to the trajectory's clock.
    """

    time_s: np.ndarray  # (T,)
    joint_names: list[str]
    joints_rad: np.ndarray  # (T, J)
    base_pos_m: np.ndarray  # (T, 3)
    base_quat_wxyz: np.ndarray  # (T, 4)
    com_planned_m: np.ndarray  # (T, 3)
    com_ik_m: np.ndarray  # (T, 3)
    seat_off_s: float
    flagged: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))  # (T,)
    zmp_m: np.ndarray | None = None  # (T, 3) planned multibody ZMP on the floor
    com_human_m: np.ndarray | None = None  # (T, 3) the human COM, in the human's world frame
    # The chair the plan sits on at frame 0: seat top height and front edge (world, m). None: the
    # robot's own chair.
    chair_seat_height_m: float | None = None
    chair_front_x_m: float | None = None

    @property
    def n_frames(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def rate_hz(self) -> float:
        """Frames per second (Hz), to 9 significant digits: time stamps k / rate carry rounding
        noise near 1e-13 in their differences, which printed 100 Hz as 99.99999999999991."""
        if self.n_frames < 2:
            return 0.0
        return float(f"{1.0 / np.median(np.diff(self.time_s)):.9g}")

    def validate(self, what: str = "trajectory") -> None:
        """Raise :class:`InputError` unless MuJoCo and placo can take this (see validate_trajectory)."""
        validate_trajectory(self, what)

    def joint(self, name: str) -> np.ndarray:
        return self.joints_rad[:, self.joint_names.index(name)]

    def arrays(self, prefix: str = "traj_") -> dict[str, np.ndarray]:
        """Flat arrays for an .npz sidecar."""
        out = {
            "time_s": self.time_s, "joints_rad": self.joints_rad, "base_pos_m": self.base_pos_m,
            "base_quat_wxyz": self.base_quat_wxyz, "com_planned_m": self.com_planned_m,
            "com_ik_m": self.com_ik_m, "seat_off_s": np.asarray(self.seat_off_s),
            "flagged": self.flagged, "joint_names": np.asarray(self.joint_names),
        }
        if self.zmp_m is not None:
            out["zmp_m"] = self.zmp_m
        if self.com_human_m is not None:
            out["com_human_m"] = self.com_human_m
        if self.chair_seat_height_m is not None and self.chair_front_x_m is not None:
            out["chair_m"] = np.array([self.chair_seat_height_m, self.chair_front_x_m])
        return {prefix + k: v for k, v in out.items()}

    @staticmethod
    def from_arrays(d: dict[str, np.ndarray], prefix: str = "traj_") -> RobotTrajectory:
        """The trajectory stored as ``prefix*`` arrays, validated (raises :class:`InputError`)."""
        def g(key: str) -> np.ndarray:
            if prefix + key not in d:
                raise InputError(f"trajectory: {prefix}{key} is missing")
            return np.asarray(d[prefix + key])

        def real(key: str) -> np.ndarray:
            a = g(key)
            if a.dtype.kind not in "fiu":
                raise InputError(f"trajectory: {prefix}{key} holds {a.dtype} values, expected numbers")
            return a.astype(float, copy=False)

        names = g("joint_names")
        if names.dtype.kind != "U" or names.ndim != 1:
            raise InputError(f"trajectory: {prefix}joint_names must be a list of names, got {names.dtype} "
                             f"of shape {names.shape}")
        seat_off = real("seat_off_s")
        if seat_off.size != 1:
            raise InputError(f"trajectory: {prefix}seat_off_s must be one number, got shape {seat_off.shape}")
        flagged = g("flagged")
        if flagged.dtype.kind not in "biu":
            raise InputError(f"trajectory: {prefix}flagged holds {flagged.dtype} values, expected booleans")
        trajectory = RobotTrajectory(
            time_s=real("time_s"), joint_names=[str(n) for n in names],
            joints_rad=real("joints_rad"), base_pos_m=real("base_pos_m"),
            base_quat_wxyz=real("base_quat_wxyz"),
            com_planned_m=real("com_planned_m"), com_ik_m=real("com_ik_m"),
            seat_off_s=float(seat_off.reshape(())), flagged=flagged.astype(bool),
            zmp_m=real("zmp_m") if prefix + "zmp_m" in d else None,
            com_human_m=real("com_human_m") if prefix + "com_human_m" in d else None,
        )
        if prefix + "chair_m" in d:
            chair = real("chair_m").reshape(-1)
            if chair.size != 2 or not np.all(np.isfinite(chair)) or not 0.1 <= chair[0] <= 1.5 \
                    or abs(chair[1]) > 2.0:
                raise InputError(f"trajectory: {prefix}chair_m must be a seat height in 0.1-1.5 m "
                                 f"and a front edge within 2 m, got {chair.tolist()}")
            trajectory.chair_seat_height_m, trajectory.chair_front_x_m = float(chair[0]), float(chair[1])
        validate_trajectory(trajectory)
        return trajectory


def validate_trajectory(t: RobotTrajectory, what: str = "trajectory") -> None:
    """Refuse a trajectory MuJoCo or placo cannot take: wrong shapes, NaN/inf, zero quaternions.

    Raises :class:`InputError` naming the array and the first bad frame. Display-only arrays
    (``zmp_m``, ``com_human_m``) may hold NaN where nothing was computed, but must have the shape.
    """
    time_s = np.asarray(t.time_s)
    if time_s.ndim != 1 or not 1 <= time_s.shape[0] <= MAX_FRAMES:
        raise InputError(f"{what}: time_s must be 1..{MAX_FRAMES} times, got shape {time_s.shape}")
    n, j = int(time_s.shape[0]), len(t.joint_names)
    if not 1 <= j <= MAX_JOINTS:
        raise InputError(f"{what}: expected 1..{MAX_JOINTS} joint names, got {j}")
    if len(set(t.joint_names)) != j or not all(isinstance(x, str) and x for x in t.joint_names):
        raise InputError(f"{what}: joint names must be distinct, non-empty names")
    _finite(time_s, "time_s", what, 1e9)
    if n > 1 and not np.all(np.diff(time_s) > 0):
        raise InputError(f"{what}: time_s is not strictly increasing")
    shapes = {"joints_rad": (n, j), "base_pos_m": (n, 3), "base_quat_wxyz": (n, 4),
              "com_planned_m": (n, 3), "com_ik_m": (n, 3)}
    bounds = {"joints_rad": MAX_ABS_JOINT_RAD, "base_quat_wxyz": 2.0}
    for key, shape in shapes.items():
        a = _shaped(getattr(t, key), key, shape, what)
        _finite(a, key, what, bounds.get(key, MAX_ABS_POSITION_M))
    norms = np.linalg.norm(np.asarray(t.base_quat_wxyz, float), axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUAT_NORM_TOLERANCE)
    if bad.size:
        raise InputError(f"{what}: base_quat_wxyz at frame {bad[0]} has norm {norms[bad[0]]:.6g}; "
                         f"a rotation quaternion has norm 1 (within {QUAT_NORM_TOLERANCE:g})")
    for key in ("zmp_m", "com_human_m"):
        a = getattr(t, key)
        if a is not None:
            a = _shaped(a, key, (n, 3), what)
            if np.any(np.isinf(a)) or np.any(np.abs(np.nan_to_num(a)) > MAX_ABS_POSITION_M):
                raise InputError(f"{what}: {key} holds infinite or out-of-range values")
    flagged = np.asarray(t.flagged)
    if flagged.shape not in ((n,), (0,)):
        raise InputError(f"{what}: flagged has shape {flagged.shape}, expected ({n},)")
    if not isinstance(t.seat_off_s, (int, float)) or math.isinf(t.seat_off_s):
        raise InputError(f"{what}: seat_off_s must be a finite number or NaN, got {t.seat_off_s!r}")


def _shaped(value: np.ndarray, key: str, shape: tuple[int, ...], what: str) -> np.ndarray:
    a = np.asarray(value)
    if a.shape != shape:
        raise InputError(f"{what}: {key} has shape {a.shape}, expected {shape}")
    if a.dtype.kind not in "fiu":
        raise InputError(f"{what}: {key} holds {a.dtype} values, expected numbers")
    return a


def _finite(a: np.ndarray, key: str, what: str, bound: float) -> None:
    a = np.asarray(a, float)
    bad = ~np.isfinite(a) | (np.abs(np.nan_to_num(a, nan=0.0, posinf=np.inf, neginf=np.inf)) > bound)
    if np.any(bad):
        frame = int(np.argwhere(bad)[0][0])
        value = a[np.unravel_index(int(np.flatnonzero(bad)[0]), a.shape)]
        raise InputError(f"{what}: {key} at frame {frame} is {float(value):g} "
                         f"(must be finite and within ±{bound:g})")


def read_npz(path: str | Path, max_bytes: int | None = None) -> dict[str, np.ndarray]:
    """All arrays of an .npz, after checking what the archive declares against ``max_bytes``.

    ``max_bytes`` defaults to :data:`MAX_NPZ_BYTES`. The declared uncompressed size of every member
    and the size its .npy header claims are both checked before anything is allocated, so a 1.6 MB zip bomb is refused instead of filling memory.
    Object arrays (pickles) are refused. Raises :class:`InputError` naming the file.
    """
    p = Path(path)
    max_bytes = MAX_NPZ_BYTES if max_bytes is None else max_bytes
    try:
        with zipfile.ZipFile(p) as zf:
            infos = zf.infolist()
            total = sum(i.file_size for i in infos)
            if total > max_bytes:
                raise InputError(f"{p.name}: the archive declares {total / 1e6:.0f} MB of arrays, over the "
                                 f"{max_bytes / 1e6:.0f} MB limit; refused")
            for info in infos:
                _check_member_header(zf, info, p.name)
        with np.load(p, allow_pickle=False) as npz:
            return {k: npz[k] for k in npz.files}
    except InputError:
        raise
    except (OSError, EOFError, zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, KeyError,
            NotImplementedError, RuntimeError) as exc:
        raise InputError(f"{p.name}: not a readable .npz ({type(exc).__name__}: {exc})") from None


def _check_member_header(zf: zipfile.ZipFile, info: zipfile.ZipInfo, label: str) -> None:
    if not info.filename.endswith(".npy"):
        return  # np.load returns such a member as raw bytes only when asked; we never ask
    with zf.open(info) as f:
        version = np.lib.format.read_magic(f)
        if version == (1, 0):
            shape, _, dtype = np.lib.format.read_array_header_1_0(f)
        elif version in ((2, 0), (3, 0)):
            shape, _, dtype = np.lib.format.read_array_header_2_0(f)
        else:
            raise InputError(f"{label}: {info.filename} has an unknown .npy version {version}")
    if dtype.hasobject:
        raise InputError(f"{label}: {info.filename} holds Python objects; refused")
    nbytes = math.prod(int(s) for s in shape) * dtype.itemsize
    if nbytes > info.file_size:
        raise InputError(f"{label}: {info.filename} claims {nbytes} bytes but stores {info.file_size}; "
                         "the file is corrupt")


def pace(time_scale: float) -> str:
    """How fast a plan of this time scale (its duration over the demonstration's) plays, in words."""
    if abs(time_scale - 1.0) < 1e-9:
        return "at the demonstration's speed"
    if time_scale > 1.0:
        return f"{time_scale:g}x slower than the demonstration"
    return f"{1.0 / time_scale:.3g}x faster than the demonstration"
