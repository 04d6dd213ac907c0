"""One recorded (or generated) human demonstration: markers, force plates and sit-to-stand events.

Frames and units (after :func:`load_clip`):
- World frame: Z up, X forward (the direction the person rises toward), Y to the person's left,
  origin on the floor midway between the ankles at the first frame.
- Positions in metres, forces in newtons, moments in newton-metres, times in seconds from the first
  frame of the clip.
- ``ForcePlate.force_n`` is the force the plate exerts on the person (the ground reaction, +Z when
  loaded). ``ForcePlate.moment_nm`` is the free moment about the plate's COP, in the world frame
  (only its Z component is non-zero for an ideal plate), so that the moment about the world origin is
  ``cop x force + moment``.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import os
import stat
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from solvers.errors import InputError

log = logging.getLogger(__name__)

# Below this vertical load (N) a plate's COP is meaningless and is reported as NaN.
COP_MIN_FORCE_N = 20.0
# Clip and force files past this size are refused before reading. Real recordings are a few MB, and
# readers hold the whole file in memory (a TRC costs about twice its size).
MAX_CLIP_FILE_BYTES = 256 * 1024 * 1024
# A coordinate farther than this from the file's origin (m, after unit conversion) is a garbage
# sample (e.g. a +-3e38 fill value), not a lab: it is treated as a gap.
MAX_MARKER_COORD_M = 100.0
# A plate sample beyond this force (N, about 10 tonnes) is corrupt and counts as unloaded.
MAX_PLATE_FORCE_N = 1e5
# Sampling rates outside this range (Hz) are header corruption, not a recording.
MIN_RATE_HZ = 1.0
MAX_RATE_HZ = 100_000.0


def check_input_file(path: str | Path, what: str = "clip file", max_bytes: int = MAX_CLIP_FILE_BYTES) -> Path:
    """The path, if it names a non-empty regular file of at most ``max_bytes``; InputError otherwise.

    Runs before any reader opens the file: a FIFO would block the reader forever, and a huge (or
    sparse) file would be read into memory in full.
    """
    p = Path(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise InputError(f"{what} not found: {p}") from None
    except OSError as exc:
        raise InputError(f"{what} {p}: {exc.strerror or exc}") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{what} {p} is a folder, expected a file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{what} {p} is not a regular file (a pipe, socket or device cannot be read)")
    if st.st_size == 0:
        raise InputError(f"{what} {p.name} is empty")
    if st.st_size > max_bytes:
        raise InputError(f"{what} {p.name} is {st.st_size / 2**20:.0f} MB, over the "
                         f"{max_bytes / 2**20:.0f} MB limit for one clip file")
    return p


def check_rate(rate_hz: float, what: str) -> float:
    """The rate as a float if it is finite and within [MIN_RATE_HZ, MAX_RATE_HZ]; InputError otherwise."""
    try:
        r = float(rate_hz)
    except (TypeError, ValueError):
        raise InputError(f"{what} is {rate_hz!r}, not a number") from None
    if not math.isfinite(r) or not MIN_RATE_HZ <= r <= MAX_RATE_HZ:
        raise InputError(f"{what} is {r:g} Hz; expected a sampling rate between {MIN_RATE_HZ:g} and "
                         f"{MAX_RATE_HZ:g} Hz")
    return r


def invalidate_absurd(xyz_m: np.ndarray, valid: np.ndarray) -> int:
    """Mark non-finite or absurdly far samples of (T,M,3) markers as gaps (NaN, invalid), in place.

    Returns how many valid samples were turned into gaps.
    """
    with np.errstate(invalid="ignore"):
        sane = np.all(np.isfinite(xyz_m) & (np.abs(xyz_m) <= MAX_MARKER_COORD_M), axis=2)
    dropped = int(np.count_nonzero(valid & ~sane))
    valid &= sane
    xyz_m[~valid] = np.nan
    return dropped


@dataclass
class ForcePlate:
    """One force plate, sampled at its own rate, in the world frame.

    ``corners_m`` (4,3) are the plate's surface corners. ``role`` is 'chair' (under the chair),
    'feet' (under the feet), 'unknown', or 'external' for a force applied elsewhere on the body.

    ``applied_to`` says what the file states the force acts on: 'ground' (a floor plate; its role
    comes from the data), 'feet' (the file names a foot, e.g. OpenSim's ``R_ground_force_*``),
    'chair' (the file names the seat, ``chair_force_*``), or the name of another body segment (e.g.
    'pelvis' for an assistive device), which is never the feet or the chair plate.
    """

    name: str
    rate_hz: float
    force_n: np.ndarray
    moment_nm: np.ndarray
    cop_m: np.ndarray
    corners_m: np.ndarray
    role: str = "unknown"
    applied_to: str = "ground"

    @property
    def n_samples(self) -> int:
        return int(self.force_n.shape[0])

    @property
    def time_s(self) -> np.ndarray:
        return np.arange(self.n_samples) / self.rate_hz

    def moment_about_origin_nm(self) -> np.ndarray:
        """(N,3) moment of the plate wrench about the world origin (N m); zero where the COP is NaN."""
        cop = np.nan_to_num(self.cop_m)
        return np.cross(cop, self.force_n) + self.moment_nm

    def transformed(self, rotation: np.ndarray, translation: np.ndarray) -> "ForcePlate":
        """The same plate in a new frame, ``x_new = R x_old + t``."""
        r = np.asarray(rotation)
        return dataclasses.replace(
            self,
            force_n=self.force_n @ r.T,
            moment_nm=self.moment_nm @ r.T,
            cop_m=self.cop_m @ r.T + translation,
            corners_m=self.corners_m @ r.T + translation,
        )

    def trimmed(self, t0_s: float, t1_s: float) -> "ForcePlate":
        i0 = int(round(t0_s * self.rate_hz))
        i1 = int(round(t1_s * self.rate_hz))
        sl = slice(max(i0, 0), max(min(i1, self.n_samples), 0))
        return dataclasses.replace(
            self, force_n=self.force_n[sl], moment_nm=self.moment_nm[sl], cop_m=self.cop_m[sl]
        )


def merge_plates(plates: list[ForcePlate], name: str) -> ForcePlate:
    """One plate carrying the summed wrench of plates sampled alike (same rate and length, same frame).

    The wrench stays exact: the moment about the origin is the sum of the plates'. The COP is the
    force-weighted mean of the loaded plates' COPs, and the moment is the rest about it.
    """
    n = plates[0].n_samples
    force = sum(p.force_n for p in plates)
    moment_origin = sum(p.moment_about_origin_nm() for p in plates)
    w = np.stack([np.where(np.isfinite(p.cop_m[:, 0]), np.linalg.norm(p.force_n, axis=1), 0.0) for p in plates])
    cops = np.stack([np.nan_to_num(p.cop_m) for p in plates])
    wsum = w.sum(axis=0)
    cop = np.full((n, 3), np.nan)
    loaded = (wsum > 0) & (np.linalg.norm(force, axis=1) > COP_MIN_FORCE_N)
    cop[loaded] = np.einsum("ft,ftk->tk", w[:, loaded], cops[:, loaded]) / wsum[loaded, None]
    moment = moment_origin - np.cross(np.nan_to_num(cop), force)
    corners = np.concatenate([p.corners_m for p in plates])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    outline = np.array([[hi[0], hi[1], hi[2]], [lo[0], hi[1], hi[2]], [lo[0], lo[1], lo[2]], [hi[0], lo[1], lo[2]]])
    roles = {p.role for p in plates}
    applied = {p.applied_to for p in plates}
    return ForcePlate(name=name, rate_hz=plates[0].rate_hz, force_n=force, moment_nm=moment, cop_m=cop,
                      corners_m=outline, role=roles.pop() if len(roles) == 1 else "unknown",
                      applied_to=applied.pop() if len(applied) == 1 else "ground")


def cop_from_wrench(force_n: np.ndarray, moment_origin_nm: np.ndarray, height_m: float = 0.0,
                    min_force_n: float = COP_MIN_FORCE_N) -> np.ndarray:
    """(N,3) COP on the horizontal plane z=height_m of a wrench given about the world origin.

    NaN where the vertical force is below ``min_force_n``.
    """
    f = np.asarray(force_n, float)
    m = np.asarray(moment_origin_nm, float)
    fz = f[:, 2]
    ok = fz > min_force_n
    safe = np.where(ok, fz, 1.0)
    cop = np.stack(
        [(height_m * f[:, 0] - m[:, 1]) / safe, (m[:, 0] + height_m * f[:, 1]) / safe,
         np.full_like(fz, height_m)], axis=1)
    cop[~ok] = np.nan
    return cop


@dataclass
class Clip:
    """Markers (T,M,3, m, world frame), force plates and events of one demonstration."""

    markers: np.ndarray
    labels: list[str]
    valid: np.ndarray
    rate_hz: float
    plates: list[ForcePlate] = field(default_factory=list)
    events: dict[str, float] = field(default_factory=dict)
    source: str = ""
    landmarks: dict[str, int] = field(default_factory=dict)
    marker_set: str = ""
    # Seconds of the original recording at this clip's first frame (non-zero after events.select_rise).
    time_offset_s: float = 0.0
    # Marker columns whose gaps were too long to fill (label -> list of (start_s, end_s)).
    long_gaps: dict[str, list[tuple[float, float]]] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.markers.shape[0])

    @property
    def time_s(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.rate_hz

    @property
    def duration_s(self) -> float:
        return (self.n_frames - 1) / self.rate_hz if self.n_frames else 0.0

    def has(self, landmark: str) -> bool:
        return landmark in self.landmarks

    def marker(self, landmark: str) -> np.ndarray:
        """(T,3) trajectory of a landmark (m, world). Raises InputError if the set lacks it."""
        if landmark not in self.landmarks:
            raise InputError(f"clip {Path(self.source).name!r} has no marker for landmark {landmark!r}")
        return self.markers[:, self.landmarks[landmark], :]

    def plate(self, role: str) -> ForcePlate | None:
        for p in self.plates:
            if p.role == role:
                return p
        return None

    def combined_wrench(self) -> tuple[np.ndarray, np.ndarray, float]:
        """Sum of all plate wrenches: force (N,3) N, moment about the world origin (N,3) N m, rate."""
        if not self.plates:
            raise InputError(f"clip {Path(self.source).name!r} has no force plates")
        rate = self.plates[0].rate_hz
        n = min(p.n_samples for p in self.plates)
        force = np.zeros((n, 3))
        moment = np.zeros((n, 3))
        for p in self.plates:
            if abs(p.rate_hz - rate) > 1e-6:
                raise InputError("force plates with different rates cannot be combined")
            force += p.force_n[:n]
            moment += p.moment_about_origin_nm()[:n]
        return force, moment, rate

    def combined_cop(self) -> tuple[np.ndarray, np.ndarray]:
        """Combined COP of all plates on the floor (N,3, m; NaN where unloaded) and total force (N,3, N)."""
        force, moment, _ = self.combined_wrench()
        return cop_from_wrench(force, moment), force

    def trimmed(self, f0: int, f1: int, detect=None) -> "Clip":
        """Frames [f0, f1) as a new clip, plates cut to the same time span."""
        t0, t1 = f0 / self.rate_hz, f1 / self.rate_hz
        out = dataclasses.replace(
            self,
            markers=self.markers[f0:f1].copy(),
            valid=self.valid[f0:f1].copy(),
            plates=[p.trimmed(t0, t1) for p in self.plates],
            events={},
            time_offset_s=self.time_offset_s + t0,
        )
        if detect is not None:
            out.events = detect(out)
        return out


def honour_applied_to(clip: Clip) -> None:
    """Give plates whose file names the body they act on the matching role, in place.

    A force the file puts on the feet is the feet plate, one it names after the seat (``chair_*``,
    ``seat_*``) the chair plate; one on any other segment is 'external', so that it is never taken
    as the feet or the chair plate whatever its COP looks like.
    """
    for p in clip.plates:
        if p.applied_to in ("feet", "chair"):
            p.role = p.applied_to
        elif p.applied_to != "ground":
            p.role = "external"


def merge_feet_plates(clip: Clip) -> None:
    """Sum several plates under the feet (one per foot) into one feet plate, in place.

    The pipeline reads one feet plate; taking the first would drop the other foot's load.
    """
    feet = [p for p in clip.plates if p.role == "feet"]
    if len(feet) < 2:
        return
    if len({(p.rate_hz, p.n_samples) for p in feet}) > 1:
        log.warning("%s: %d plates are under the feet but sampled differently; only %s is used as the "
                    "feet plate", Path(clip.source).name, len(feet), feet[0].name)
        for p in feet[1:]:
            p.role = "unknown"
        return
    merged = merge_plates(feet, name="+".join(p.name for p in feet))
    merged.role = "feet"
    rest = [p for p in clip.plates if p.role != "feet"]
    clip.plates = [merged] + rest


# Gaps up to this long are filled by cubic interpolation; longer ones are flagged and left NaN.
MAX_FILL_GAP_S = 0.2


def fill_marker_gaps(clip: Clip, max_gap_s: float = MAX_FILL_GAP_S, context: int = 15) -> Clip:
    """Fill short interior gaps of each marker in place.

    Each gap gets a cubic least-squares fit through up to ``context`` valid samples on either side
    (a fit, not an interpolating spline, so marker noise at the gap edges does not make it swing).
    Longer gaps and gaps at the ends stay NaN, stay invalid, and are listed in ``clip.long_gaps``.
    """
    t = clip.time_s
    max_len = int(round(max_gap_s * clip.rate_hz))
    for j, label in enumerate(clip.labels):
        ok = clip.valid[:, j]
        if ok.all():
            continue
        if not ok.any():
            clip.long_gaps[label] = [(0.0, clip.duration_s)]
            continue
        edges = np.diff(np.concatenate([[0], (~ok).astype(int), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        good = np.flatnonzero(ok)
        for s, e in zip(starts, ends):
            before = good[good < s][-context:]
            after = good[good >= e][:context]
            if s > 0 and e < clip.n_frames and e - s <= max_len and len(before) >= 2 and len(after) >= 2:
                idx = np.concatenate([before, after])
                tc = t[idx].mean()
                deg = min(3, len(idx) - 1)
                coef = np.polyfit(t[idx] - tc, clip.markers[idx, j, :], deg)
                tt = t[s:e] - tc
                clip.markers[s:e, j, :] = np.stack([np.polyval(coef[:, k], tt) for k in range(3)], axis=1)
                clip.valid[s:e, j] = True
            else:
                clip.long_gaps.setdefault(label, []).append((float(t[s]), float(t[e - 1])))
    return clip
