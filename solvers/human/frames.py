"""World-frame normalisation: Z up, X forward (direction of rising), Y left, origin on the floor
midway between the ankles at the first frame.

Up comes from the markers (head and trunk above the feet), snapped to the nearest file axis; the
plates' own up (a ground reaction points up) must agree, or they are turned to match or refused (see
:mod:`solvers.human.plate_frames`), and their stance COP must lie under the feet. Forward comes from
pelvis travel: standing pelvis minus seated pelvis for a rise, last minus first frame otherwise, and
the pelvis's own anterior direction (ASIS ahead of PSIS) if the pelvis barely moves.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from solvers.human.clip import Clip
from solvers.errors import InputError
from solvers.human.plate_frames import (FeetTrack, Sources, agree_plates_with_markers, check_cop_under_feet,
                                        plates_up, snap_to_axis)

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


def marker_up_axis(clip: Clip) -> np.ndarray:
    """Unit up vector (the clip's current axes) from the markers: trunk and head above the feet."""
    with _quiet():
        v = np.nanmean(_mean_of(clip, _TOP) - _mean_of(clip, _FEET), axis=0)
    if not np.all(np.isfinite(v)):
        raise InputError(f"{clip.source}: cannot tell which way is up (no valid trunk and foot markers)")
    return snap_to_axis(v)


def up_axis(clip: Clip) -> np.ndarray:
    """Unit up vector in the clip's current axes: the plates' (a ground reaction points up) if they
    carry a load, else the markers'. :func:`normalise` checks the two against each other."""
    up = plates_up(clip.plates)
    return marker_up_axis(clip) if up is None else up


def _feet_track(clip: Clip, up: np.ndarray) -> FeetTrack:
    """Feet centroid and pelvis height (m) along ``up`` in the clip's current axes."""
    return FeetTrack(feet_m=_mean_of(clip, _FEET), pelvis_height_m=_mean_of(clip, _PELVIS) @ up, up=up,
                     rate_hz=clip.rate_hz)


def _sources(clip: Clip, force_file: str | None) -> Sources:
    if force_file is not None:
        return Sources(force_file=force_file, forces="the .mot", markers="the TRC")
    return Sources(force_file=Path(clip.source).name, forces="the plate data", markers="the recording")


def _agreed_up(clip: Clip, sources: Sources) -> np.ndarray:
    """Up in the clip's current axes; plates whose up disagrees with the markers' are turned to
    match (clip.plates replaced) or refused. Without usable trunk, foot or pelvis markers the plates'
    up is taken as it is."""
    up_p = plates_up(clip.plates)
    if up_p is None:
        return marker_up_axis(clip)
    try:
        up_m = marker_up_axis(clip)
        track = _feet_track(clip, up_m)
    except InputError:
        return up_p
    clip.plates = agree_plates_with_markers(clip.plates, track, sources)
    return up_m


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


def normalise(clip: Clip, force_file: str | None = None) -> Clip:
    """Rotate and translate the clip (markers and plates) into the world frame, in place.

    ``force_file`` names the separate force file (a TRC's .mot) the plates came from, for messages;
    None when they came with the markers (a C3D).
    """
    sources = _sources(clip, force_file)
    up = _agreed_up(clip, sources)
    _check_stance_cop(clip, up, sources)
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


def _check_stance_cop(clip: Clip, up: np.ndarray, sources: Sources) -> None:
    """Refuse plates whose stance COP is not under the feet (the clip's current axes, plates already
    in the markers' axes, ``up`` their shared up); skipped without markers to tell stance and feet by.
    Runs before the origin moves, so the COP columns keep the file's values for the diagnosis."""
    if not clip.plates:
        return
    try:
        track = _feet_track(clip, up)
    except InputError:
        return
    check_cop_under_feet(clip.plates, track, sources)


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
