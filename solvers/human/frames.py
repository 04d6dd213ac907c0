"""World-frame normalisation: Z up, X forward (direction of rising), Y left, origin on the floor
midway between the ankles at the first frame.

Up comes from the plates (a ground reaction points up) or, without plates, from the markers (head and
trunk above the feet), snapped to the nearest file axis. Forward comes from pelvis travel: standing
pelvis minus seated pelvis for a rise, last minus first frame otherwise, and the pelvis's own
anterior direction (ASIS ahead of PSIS) if the pelvis barely moves.
"""
from __future__ import annotations

import logging

import numpy as np

from solvers.human.clip import Clip
from solvers.errors import InputError

log = logging.getLogger(__name__)

# Height of a foot marker's centre above the floor (m) when the floor must be found from markers.
FOOT_MARKER_HEIGHT_M = 0.01
_TOP = ("c7", "clavicle", "sternum", "shoulder_l", "shoulder_r", "head_front_l", "head_front_r")
_FEET = ("ankle_lat_l", "ankle_lat_r", "heel_l", "heel_r", "toe_l", "toe_r")
_PELVIS = ("asis_l", "asis_r", "psis_l", "psis_r", "sacrum")


def _mean_of(clip: Clip, names: tuple[str, ...]) -> np.ndarray:
    """(T,3) mean of the listed landmarks present in the clip (NaN where none is valid)."""
    cols = [clip.landmarks[n] for n in names if n in clip.landmarks]
    if not cols:
        raise InputError(f"{clip.source}: none of the landmarks {', '.join(names)} is present")
    with np.errstate(all="ignore"), _quiet():
        return np.nanmean(clip.markers[:, cols, :], axis=1)


class _quiet:
    def __enter__(self):
        import warnings

        self._w = warnings.catch_warnings()
        self._w.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)

    def __exit__(self, *exc):
        self._w.__exit__(*exc)


def snap_to_axis(v: np.ndarray) -> np.ndarray:
    """The signed coordinate axis nearest to vector v."""
    e = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    e[k] = np.sign(v[k]) or 1.0
    return e


def up_axis(clip: Clip) -> np.ndarray:
    """Unit up vector in the clip's current axes."""
    if clip.plates:
        total = sum(np.nansum(p.force_n, axis=0) for p in clip.plates)
        if np.linalg.norm(total) > 0:
            return snap_to_axis(total)
    with _quiet():
        v = np.nanmean(_mean_of(clip, _TOP) - _mean_of(clip, _FEET), axis=0)
    if not np.all(np.isfinite(v)):
        raise InputError(f"{clip.source}: cannot tell which way is up (no valid trunk and foot markers)")
    return snap_to_axis(v)


def _rotation_taking(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A proper rotation taking unit vector a onto unit vector b (both axis-aligned or general)."""
    a = a / np.linalg.norm(a)
    b = b / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1 + 1e-9:
        # Half turn about any axis orthogonal to a.
        axis = snap_to_axis(np.cross(a, [1.0, 0, 0]) if abs(a[0]) < 0.9 else np.cross(a, [0, 1.0, 0]))
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def forward_direction(pelvis: np.ndarray, clip: Clip) -> np.ndarray:
    """Horizontal unit forward vector (z-up axes) from pelvis travel."""
    ok = np.all(np.isfinite(pelvis), axis=1)
    p = pelvis[ok]
    if len(p) < 2:
        raise InputError(f"{clip.source}: no valid pelvis markers to find the forward direction")
    h = p[:, 2]
    lo, hi = np.percentile(h, [10, 90])
    if hi - lo > 0.15:
        d = p[h >= hi - 0.1 * (hi - lo)].mean(axis=0) - p[h <= lo + 0.1 * (hi - lo)].mean(axis=0)
    else:
        d = p[-5:].mean(axis=0) - p[:5].mean(axis=0)
    d[2] = 0.0
    if np.linalg.norm(d) < 0.03:
        front = _mean_of(clip, ("asis_l", "asis_r")) - _mean_of(clip, ("psis_l", "psis_r", "sacrum"))
        with _quiet():
            d = np.nanmean(front, axis=0)
        d[2] = 0.0
    return d / np.linalg.norm(d)


def normalise(clip: Clip) -> Clip:
    """Rotate and translate the clip (markers and plates) into the world frame, in place."""
    up = up_axis(clip)
    r_up = _rotation_taking(up, np.array([0.0, 0.0, 1.0]))
    markers = clip.markers @ r_up.T
    clip.markers = markers
    clip.plates = [p.transformed(r_up, np.zeros(3)) for p in clip.plates]
    pelvis = _mean_of(clip, _PELVIS)
    fwd = forward_direction(pelvis, clip)
    yaw = np.array([[fwd[0], fwd[1], 0.0], [-fwd[1], fwd[0], 0.0], [0.0, 0.0, 1.0]])
    clip.markers = clip.markers @ yaw.T
    clip.plates = [p.transformed(yaw, np.zeros(3)) for p in clip.plates]
    origin = _origin(clip)
    clip.markers = clip.markers - origin
    clip.plates = [p.transformed(np.eye(3), -origin) for p in clip.plates]
    _check_handedness(clip)
    return clip


def _origin(clip: Clip) -> np.ndarray:
    ankles = _mean_of(clip, ("ankle_lat_l", "ankle_lat_r", "ankle_med_l", "ankle_med_r"))
    ok = np.flatnonzero(np.all(np.isfinite(ankles), axis=1))
    if len(ok) == 0:
        raise InputError(f"{clip.source}: no valid ankle markers to place the origin")
    start = ankles[ok[: max(1, int(0.05 * clip.rate_hz))]].mean(axis=0)
    floor = np.nan
    floor_plates = [p for p in clip.plates if p.applied_to in ("ground", "feet")]
    if floor_plates:
        # The COP lies on the plate surface, which is the floor (C3D corners and .mot alike); a force
        # applied to another segment (an assistive device) acts above it.
        with _quiet():
            floor = float(np.nanmean([np.nanmedian(p.cop_m[:, 2]) for p in floor_plates]))
    if not np.isfinite(floor):
        cols = [clip.landmarks[n] for n in _FEET if n in clip.landmarks]
        with _quiet():
            floor = float(np.nanpercentile(clip.markers[:, cols, 2], 1)) - FOOT_MARKER_HEIGHT_M
    if not np.isfinite(floor):
        raise InputError(f"{clip.source}: cannot place the floor (no plate COP and no valid foot markers)")
    return np.array([start[0], start[1], floor])


def _check_handedness(clip: Clip) -> None:
    if "asis_l" in clip.landmarks and "asis_r" in clip.landmarks:
        with _quiet():
            dy = np.nanmean(clip.marker("asis_l")[:, 1] - clip.marker("asis_r")[:, 1])
        if dy < 0:
            log.warning("%s: left markers are on the -Y side; the file may be mirrored", clip.source)
