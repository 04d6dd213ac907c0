"""Force plates against the markers: which way each says is up, and whether the COP lies under the feet.

A TRC and its GRF .mot are written by different tools, and they can disagree on the vertical (an
OpenSim TRC stands along Y while a lab's .mot may keep Z up) or label columns wrongly (millimetres or
moments in the ``*_p[xyz]`` columns). Both are checked against what the markers show:

- up from the markers: trunk and head above the feet; up from the plates: a ground reaction points
  up. If they disagree, the plates alone are turned by the proper axis permutation that takes their
  up onto the markers' and puts their COP under the feet, or the pair is refused.
- in stance (pelvis high, the plates carrying most of the standing load) the COP lies within
  :data:`COP_FEET_BOUND_M` of the feet centroid, horizontally.

Everything here works in the markers' file axes (plates already in them, or being turned into them),
with positions in m and forces in N; the checks are the same in any axes sharing the markers' up. Messages name the force source as the caller
describes it (e.g. ``"s4_STS1.mot"``) and the markers likewise (``"the TRC"``).
"""
from __future__ import annotations

import itertools
import logging
from dataclasses import dataclass

import numpy as np

from solvers.errors import InputError
from solvers.human.clip import COP_MIN_FORCE_N, MAX_PLATE_FORCE_N, ForcePlate

log = logging.getLogger(__name__)

# Horizontal distance (m) the stance COP may lie from the feet centroid (the mean of heel, ankle and
# toe markers). The COP can sit anywhere from heel to toe, half a foot length (about 0.13 m) from the
# midfoot, and under either foot when one carries the load, half a stance width (about 0.15 m) to the
# side: together about 0.2 m. Plate-to-marker registration and skin markers add a few cm. Checked,
# not chosen, on data: the six clips with plates that read today stay within 0.17 m in every stance
# frame (medians 0.01-0.06 m), and the wrong turns of s4_STS1's plates put its COP 0.9-1.3 m away.
COP_FEET_BOUND_M = 0.3
# A plate's vertical is trusted when this share of |F| lies along one file axis in loaded samples:
# 0.9 is a mean tilt of 26 degrees, a friction demand of 0.5 sustained over the whole recording that
# rising, sitting or standing never makes (the clips that read today have 0.989-0.9996).
VERTICAL_SHARE_MIN = 0.9
# Stance: the plates carry more than this fraction of the standing load (their median vertical load
# while the pelvis is in the upper half of its range), so the COP is the feet's, not a chair's.
STANCE_LOAD_FRACTION = 0.5
# The stance test needs at least this much stance (s) to be a median over many samples, not one.
MIN_STANCE_S = 0.1
# COP columns beyond this distance (m) from the file's origin, and beyond every marker, are not
# metres: no lab puts a person standing on a plate that far from both.
COP_NOT_METRES_M = 5.0
MM_PER_M = 1000.0
# Moments scale with the force, a point of application does not: the lever |p|/|F| of moments is at
# least this many times steadier (relative spread) than |p| itself, and the reverse for a COP. On
# s4_STS1 a COP's |p| is 14-36x steadier than |p|/|F| and moments' lever 6-13x steadier than |p|.
STEADIER_FACTOR = 2.0
# When two turns of the plates both put the COP under the feet (the lab's origin within about 0.2 m of
# the feet), the nearer must be this many times nearer to be taken: closer than that, the difference
# is within the COP's own heel-to-toe wander and the choice would be a guess.
CLEAR_TURN_FACTOR = 2.0


@dataclass(frozen=True)
class FeetTrack:
    """What the markers say about standing, in the caller's axes.

    ``feet_m`` (T,3) is the feet centroid (m), ``pelvis_height_m`` (T,) the pelvis along ``up``
    (m), ``up`` the markers' unit up vector and ``rate_hz`` the marker rate.
    """

    feet_m: np.ndarray
    pelvis_height_m: np.ndarray
    up: np.ndarray
    rate_hz: float


@dataclass(frozen=True)
class Sources:
    """How messages name the two sources: e.g. ``Sources("s4_STS1.mot", "the .mot", "the TRC")``."""

    force_file: str
    forces: str
    markers: str


def axis_name(axis: np.ndarray) -> str:
    """'X', 'Y', 'Z' for a positive unit axis, '-X' ... for a negative one."""
    k = int(np.argmax(np.abs(axis)))
    return ("-" if axis[k] < 0 else "") + "XYZ"[k]


def snap_to_axis(v: np.ndarray) -> np.ndarray:
    """The signed coordinate axis nearest to vector v."""
    e = np.zeros(3)
    k = int(np.argmax(np.abs(v)))
    e[k] = np.sign(v[k]) or 1.0
    return e


def plates_up(plates: list[ForcePlate]) -> np.ndarray | None:
    """The file axis the summed plate force points along (a ground reaction points up), or None."""
    if not plates:
        return None
    total = sum(np.nansum(p.force_n, axis=0) for p in plates)
    return snap_to_axis(total) if np.linalg.norm(total) > 0 else None


def vertical_share(plates: list[ForcePlate], axis: np.ndarray) -> float:
    """Share of |F| along ``axis`` over the loaded samples of all plates (1 = purely along it)."""
    along = total = 0.0
    for p in plates:
        f = np.nan_to_num(p.force_n)
        norm = np.linalg.norm(f, axis=1)
        loaded = norm > COP_MIN_FORCE_N
        along += float(np.abs(f[loaded] @ axis).sum())
        total += float(norm[loaded].sum())
    return along / total if total > 0 else 0.0


def proper_turns_taking(a: np.ndarray, b: np.ndarray) -> list[np.ndarray]:
    """The four proper rotations that permute (and flip) axes and take unit axis a onto unit axis b."""
    turns = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            r = np.zeros((3, 3))
            r[range(3), perm] = signs
            if np.linalg.det(r) > 0 and np.allclose(r @ a, b):
                turns.append(r)
    return turns


def _samples_at_frames(plate: ForcePlate, n_frames: int, rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Plate sample index at each marker frame (both start at the clip's first frame) and which exist."""
    idx = np.round(np.arange(n_frames) * plate.rate_hz / rate_hz).astype(int)
    ok = idx < plate.n_samples
    return np.minimum(idx, plate.n_samples - 1), ok


def stance_cop(plates: list[ForcePlate], track: FeetTrack,
               rotation: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Combined floor-plate COP and feet centroid (K,3 each, m) at the stance frames.

    ``rotation`` turns the plates first (``x -> R x``). Only forces on the floor (``applied_to``
    'ground' or 'feet') count; a force applied to another segment does not act under the feet.
    Stance frames: pelvis in the upper half of its range, and the plates carrying more than
    :data:`STANCE_LOAD_FRACTION` of their median load over the high-pelvis frames.
    """
    r = np.eye(3) if rotation is None else rotation
    floor = [p for p in plates if p.applied_to in ("ground", "feet")]
    n = len(track.pelvis_height_m)
    weighted = np.zeros((n, 3))
    load = np.zeros(n)
    seen = np.ones(n, bool)
    for p in floor:
        if p.n_samples == 0:
            continue
        idx, ok = _samples_at_frames(p, n, track.rate_hz)
        fz = np.nan_to_num(p.force_n[idx] @ r.T @ track.up)
        cop = p.cop_m[idx] @ r.T
        w = np.where(np.all(np.isfinite(cop), axis=1) & ok, np.clip(fz, 0.0, None), 0.0)
        weighted += w[:, None] * np.nan_to_num(cop)
        load += w
        seen &= ok
    h = track.pelvis_height_m
    feet_ok = np.all(np.isfinite(track.feet_m), axis=1) & np.isfinite(h)
    empty = np.empty((0, 3))
    if not floor or not feet_ok.any():
        return empty, empty
    lo, hi = np.percentile(h[feet_ok], [5, 95])
    high = feet_ok & seen & (h >= lo + 0.5 * (hi - lo))
    if not high.any():
        return empty, empty
    standing_load = float(np.median(load[high]))
    stance = high & (load > max(COP_MIN_FORCE_N, STANCE_LOAD_FRACTION * standing_load))
    if np.count_nonzero(stance) < MIN_STANCE_S * track.rate_hz:
        return empty, empty
    return weighted[stance] / load[stance, None], track.feet_m[stance]


def cop_feet_distance_m(plates: list[ForcePlate], track: FeetTrack,
                        rotation: np.ndarray | None = None) -> float | None:
    """Median horizontal distance (m) of the stance COP from the feet centroid; None without stance."""
    cop, feet = stance_cop(plates, track, rotation)
    if not len(cop):
        return None
    d = cop - feet
    d -= np.outer(d @ track.up, track.up)
    return float(np.median(np.linalg.norm(d, axis=1)))


def _turned(plates: list[ForcePlate], rotation: np.ndarray) -> list[ForcePlate]:
    return [p.transformed(rotation, np.zeros(3)) for p in plates]


def agree_plates_with_markers(plates: list[ForcePlate], track: FeetTrack,
                              sources: Sources) -> list[ForcePlate]:
    """The plates in the markers' axes: as they are when both agree on up, else turned (with a warning).

    Refuses (InputError) when the plates' vertical is not one clear axis, or when no proper axis
    permutation taking the plates' up onto the markers' puts their stance COP within
    :data:`COP_FEET_BOUND_M` of the feet, or when two do equally well.
    """
    up_p = plates_up(plates)
    if up_p is None or np.allclose(up_p, track.up):
        return plates
    share = vertical_share(plates, up_p)
    head = (f"{sources.force_file}: its forces point along {axis_name(up_p)} but {sources.markers}'s "
            f"markers stand along {axis_name(track.up)}")
    if share < VERTICAL_SHARE_MIN:
        raise InputError(f"{head}, and only {share:.0%} of the force lies along {axis_name(up_p)} "
                         f"(a ground reaction is at least {VERTICAL_SHARE_MIN:.0%} vertical), so "
                         f"{sources.forces}'s vertical cannot be told")
    scored = []
    for r in proper_turns_taking(up_p, track.up):
        d = cop_feet_distance_m(plates, track, r)
        if d is not None:
            scored.append((d, r))
    if not scored:
        raise InputError(f"{head}, and the plates carry no load while the person stands, so no turn "
                         f"of them can be checked against the feet")
    scored.sort(key=lambda s: s[0])
    best_m, best = scored[0]
    if best_m > COP_FEET_BOUND_M:
        raise InputError(f"{head}, and no turn of the plates puts their COP under the feet (nearest "
                         f"{best_m:.1f} m away); {sources.forces} does not belong to {sources.markers} "
                         f"or its axes are not OpenSim's")
    if len(scored) > 1 and scored[1][0] <= COP_FEET_BOUND_M and scored[1][0] < CLEAR_TURN_FACTOR * best_m:
        raise InputError(f"{head}, and two turns of the plates put their COP under the feet "
                         f"({best_m:.2f} m and {scored[1][0]:.2f} m away), so their horizontal axes "
                         f"cannot be told apart; write {sources.forces} in {sources.markers}'s axes")
    log.warning("%s: %s's vertical is %s while %s's is %s; its forces were turned to match (stance "
                "COP %.2f m from the feet)", sources.force_file, sources.forces, axis_name(up_p),
                sources.markers, axis_name(track.up), best_m)
    return _turned(plates, best)


def _relative_spread(v: np.ndarray) -> float:
    mean = float(np.mean(v))
    return float(np.std(v)) / mean if mean > 0 else float("inf")


def looks_like_moments(cop: np.ndarray, force: np.ndarray) -> bool:
    """True when loaded |cop| scales with |F| (a lever: moments) rather than staying put (a point)."""
    r = np.linalg.norm(cop, axis=1)
    f = np.linalg.norm(force, axis=1)
    ok = np.isfinite(r) & (f > COP_MIN_FORCE_N) & (r > 0)
    if np.count_nonzero(ok) < 2:
        return False
    return STEADIER_FACTOR * _relative_spread(r[ok] / f[ok]) < _relative_spread(r[ok])


def check_cop_under_feet(plates: list[ForcePlate], track: FeetTrack, sources: Sources) -> None:
    """Refuse (InputError) plates whose stance COP lies beyond :data:`COP_FEET_BOUND_M` of the feet.

    Runs on plates already in the markers' axes; says what the COP columns look like when it can.
    """
    d = cop_feet_distance_m(plates, track)
    if d is None or d <= COP_FEET_BOUND_M:
        return
    cop, _ = stance_cop(plates, track)
    floor = [p for p in plates if p.applied_to in ("ground", "feet")]
    if any(looks_like_moments(p.cop_m, p.force_n) for p in floor):
        cause = "its COP columns scale with the force, as moments do, not a point of application"
    elif np.nanmax(np.abs(cop)) > COP_NOT_METRES_M:
        cause = f"its COP reaches {np.nanmax(np.abs(cop)):.0f} m, which is not metres"
    else:
        cause = f"{sources.forces} does not belong to {sources.markers} or is offset from its origin"
    raise InputError(f"{sources.force_file}: in stance its COP lies {d:.2f} m from the foot markers "
                     f"(a foot's COP stays within {COP_FEET_BOUND_M:g} m of them); {cause}")


def cop_length_scale(cop: np.ndarray, force: np.ndarray, marker_norms_m: np.ndarray | None,
                     force_file: str) -> float:
    """Metres per unit of a force file's COP columns: 1, or 1/1000 where they are clearly millimetres.

    ``cop`` and ``force`` (N,3) pool the loaded samples of every force in the file (file units, N);
    ``marker_norms_m`` are the valid markers' distances from the file's origin (m; None skips the
    check). Columns whose median loaded distance is beyond both :data:`COP_NOT_METRES_M` and every
    marker (plus :data:`COP_FEET_BOUND_M`) are not metres: they are millimetres if, divided by 1000,
    they fall among the markers' distances and do not scale with the force; moments if they scale
    with the force (refused); anything else is refused naming the values.
    """
    if marker_norms_m is None or not len(marker_norms_m):
        return 1.0
    with np.errstate(invalid="ignore"):
        f = np.linalg.norm(force, axis=1)
        r = np.linalg.norm(cop, axis=1)
        loaded = np.isfinite(r) & np.isfinite(f) & (f > COP_MIN_FORCE_N) & (f <= MAX_PLATE_FORCE_N)
    if np.count_nonzero(loaded) < 2:
        return 1.0
    typical = float(np.median(r[loaded]))
    near, far = np.percentile(marker_norms_m, [1, 99])
    if typical <= max(COP_NOT_METRES_M, far + COP_FEET_BOUND_M):
        return 1.0
    head = (f"{force_file}: its COP columns lie a median {typical:.0f} units from the origin in loaded "
            f"samples, while every marker lies within {far:.1f} m of it")
    if looks_like_moments(cop[loaded], force[loaded]):
        lever = float(np.median(r[loaded] / f[loaded]))
        raise InputError(f"{head}; they scale with the force (a steady lever |p|/|F| of about "
                         f"{lever:.2g} m), as moments do: the *_px/py/pz columns must hold the point of "
                         f"application in metres")
    if near - COP_FEET_BOUND_M <= typical / MM_PER_M <= far + COP_FEET_BOUND_M:
        log.warning("%s: its COP columns are in millimetres (they read %.0f from the origin where the "
                    "markers lie within %.1f m); they were converted to metres", force_file, typical, far)
        return 1.0 / MM_PER_M
    raise InputError(f"{head}; read as metres or as millimetres they do not lie among the markers")

