"""Motion phases of a recording: standing, sitting down, seated, rising, or other.

A sit-to-stand needs a seat, and a seat is what carries the body where the feet cannot. The
test is physical, not a pelvis-height band: with the feet alone carrying the body, the ground
reaction acts at the whole-body ZMP of the marker model (the simulated COP of
``solvers.human.segment_dynamics``: COM plus the segments' acceleration and angular-momentum terms).
That point must lie over the feet. Where it lies behind the heels by more than the model's own
error (:data:`SEAT_EVIDENCE_M`) for :data:`SEAT_EVIDENCE_S`, something behind the feet, a seat,
carries part of the weight. A chair plate, where there is one, says so directly.

Each low stretch of the pelvis (below midway between its sitting and standing levels) is then:
- a **seat** when that evidence is there;
- a **squat** (no seat) when it is fully recorded (the person goes down into it) and the feet-only
  ZMP never leaves the feet;
- **unseen** when the recording starts in it (a crop that begins at or after seat-off, such as the
  vaila rise): nothing can tell, and the rise is taken as one, with a note.

The two numbers come from anatomy and the model's error, and were checked, not fitted, on the shared
recordings (``tests/test_phases.py``): the seated stretches of labval, labval-asym and s4_STS1 put
the feet-only ZMP 8-37 cm behind the heel markers, the five s4_squats1 bottoms keep it 8-11 cm
ahead of them.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solvers.human.clip import Clip
from solvers.human.pelvis import MIN_RISE_M, pelvis_levels, smooth, still_mask

# The heel marker sits on the back of the calcaneus, within 1-2 cm of the sole's rear edge; the
# de Leva COM of a scaled model is 1-2 cm off (the README's COM errors are 4-10 mm on the
# demonstrator). A feet-only ZMP this far behind the heels cannot be carried by the feet.
SEAT_EVIDENCE_M = 0.04
# ... for at least this long (s): a seat carries the body for a while, a stumble passes.
SEAT_EVIDENCE_S = 0.1
# Without heel markers, the heel's rear edge is this far behind the lateral malleolus (m): about a
# quarter of a 0.25 m foot.
HEEL_BEHIND_ANKLE_M = 0.06
# A chair plate carrying more than this share of the total plate load is a seat in use.
CHAIR_LOAD_SHARE = 0.05
# The pelvis moves vertically when its speed passes this share of the recording's peak speed.
MOVING_SHARE = 0.1

PHASE_KINDS = ("standing", "sitting_down", "seated", "rising", "other")


@dataclass(frozen=True)
class LowStretch:
    """One stretch of frames [start, stop) with the pelvis below mid-height, and what holds it up."""

    start: int
    stop: int
    kind: str  # "seat", "squat" or "unseen"
    zmp_behind_heel_max_m: float  # deepest the feet-only ZMP goes behind the heels (m; < 0: ahead)
    seat_evidence_s: float  # time with the ZMP beyond SEAT_EVIDENCE_M behind (or the chair loaded)


@dataclass(frozen=True)
class Phase:
    kind: str
    start_s: float
    end_s: float

    def to_json(self) -> dict:
        return {"kind": self.kind, "start_s": self.start_s, "end_s": self.end_s}


@dataclass(frozen=True)
class MotionPhases:
    """Per-frame phase labels of a recording and the low stretches they came from."""

    labels: tuple[str, ...]  # (T,) one of PHASE_KINDS per frame
    phases: tuple[Phase, ...]  # consecutive runs of one label
    lows: tuple[LowStretch, ...]
    rate_hz: float
    pelvis_range_m: float

    def to_json(self) -> dict:
        return {"phases": [p.to_json() for p in self.phases],
                "lows": [{"start_s": low.start / self.rate_hz, "end_s": low.stop / self.rate_hz,
                          "kind": low.kind, "zmp_behind_heel_max_m": low.zmp_behind_heel_max_m,
                          "seat_evidence_s": low.seat_evidence_s} for low in self.lows]}


def _mean_of(clip: Clip, names: tuple[str, ...]) -> np.ndarray | None:
    cols = [clip.landmarks[n] for n in names if n in clip.landmarks]
    if not cols:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(clip.markers[:, cols, :], axis=1)


def heel_x(clip: Clip) -> np.ndarray | None:
    """(T,) forward position of the support's rear edge (m, world): the rearmost heel marker, or
    the rearmost ankle less :data:`HEEL_BEHIND_ANKLE_M`; None without foot markers."""
    heels = [clip.marker(n)[:, 0] for n in ("heel_l", "heel_r") if clip.has(n)]
    if not heels:
        heels = [clip.marker(n)[:, 0] - HEEL_BEHIND_ANKLE_M for n in ("ankle_lat_l", "ankle_lat_r")
                 if clip.has(n)]
    if not heels:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmin(np.stack(heels), axis=0)


def feet_only_zmp(clip: Clip) -> np.ndarray | None:
    """(T,3) whole-body ZMP on the floor of the marker model (m, world): where the ground reaction
    would act if the feet carried the whole body. None if the model cannot be built."""
    from solvers.errors import InputError
    from solvers.human.segment_dynamics import com_and_cop, segment_terms
    from solvers.human.segments import DE_LEVA
    from solvers.human.skeleton import joint_centres

    try:
        jc = joint_centres(clip)
    except (InputError, KeyError, ValueError):
        return None
    if any(not np.all(np.isfinite(v)) for v in jc.values()):
        return None
    terms = segment_terms(jc, clip.rate_hz, DE_LEVA)
    # Segment mass fractions fix the ZMP whatever the total mass is.
    _, zmp = com_and_cop(terms, np.array([seg.mass_fraction for seg in DE_LEVA]))
    return zmp


def _chair_share(clip: Clip) -> np.ndarray | None:
    """(T,) share of the total plate load on the chair plate at the marker frames, or None."""
    chair = clip.plate("chair")
    if chair is None or not clip.plates:
        return None
    n = min(p.n_samples for p in clip.plates)
    total = sum(p.force_n[:n, 2] for p in clip.plates)
    share = np.where(total > 1.0, chair.force_n[:n, 2] / np.maximum(total, 1.0), 0.0)
    k = np.clip(np.round(clip.time_s * chair.rate_hz).astype(int), 0, n - 1)
    return share[k]


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist()))


def _longest_run(mask: np.ndarray) -> int:
    return max((b - a for a, b in _runs(mask)), default=0)


def classify_lows(clip: Clip, height: np.ndarray, mid: float) -> list[LowStretch]:
    """Each stretch with the pelvis below ``mid``: a seat, a squat or unseen (see module doc)."""
    zmp = feet_only_zmp(clip)
    heel = heel_x(clip)
    chair = _chair_share(clip)
    behind = np.full(clip.n_frames, np.nan) if zmp is None or heel is None else heel - zmp[:, 0]
    need = max(1, int(round(SEAT_EVIDENCE_S * clip.rate_hz)))
    out: list[LowStretch] = []
    for a, b in _runs(height < mid):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            deepest = float(np.nanmax(behind[a:b])) if np.isfinite(behind[a:b]).any() else float("nan")
        evidence = np.nan_to_num(behind[a:b], nan=-np.inf) > SEAT_EVIDENCE_M
        if chair is not None:
            evidence |= chair[a:b] > CHAIR_LOAD_SHARE
        seat_s = float(evidence.sum()) / clip.rate_hz
        if _longest_run(evidence) >= need:
            kind = "seat"
        elif a == 0 or not np.isfinite(deepest):
            # Begins in the recording's first frame (a crop), or nothing to judge by.
            kind = "unseen"
        else:
            kind = "squat"
        out.append(LowStretch(a, b, kind, deepest, seat_s))
    return out


def label_phases(clip: Clip) -> MotionPhases:
    """Per-frame phase labels (see module doc). A recording whose pelvis never changes level is
    all "standing" where still and "other" where it moves (a static trial, a walk)."""
    n = clip.n_frames
    if n < 10:
        return MotionPhases(("other",) * n, _phase_runs(["other"] * n, clip.rate_hz), (), clip.rate_hz, 0.0)
    lv = pelvis_levels(clip)
    still = still_mask(clip)
    if lv.high - lv.low < MIN_RISE_M:
        labels = ["standing" if s else "other" for s in still]
        return MotionPhases(tuple(labels), _phase_runs(labels, clip.rate_hz), (), clip.rate_hz,
                            lv.high - lv.low)
    lows = classify_lows(clip, lv.height, lv.mid)
    vz = smooth(lv.height, clip.rate_hz, deriv=1)
    moving = np.abs(vz) > MOVING_SHARE * float(np.percentile(np.abs(vz), 99))
    labels = ["standing"] * n
    for low in lows:
        labels[low.start:low.stop] = ["seated" if low.kind != "squat" else "other"] * (low.stop - low.start)
    above = lv.height > lv.mid
    for c in np.flatnonzero(above[1:] != above[:-1]) + 1:
        # A transition is the vertical movement through mid-height, out to where it stops.
        a, b = int(c), int(c)
        while a > 0 and moving[a - 1]:
            a -= 1
        while b < n and moving[b]:
            b += 1
        low = next((lw for lw in lows if lw.start - 1 <= c <= lw.stop), None)
        if low is not None and low.kind == "squat":
            kind = "other"
        else:
            kind = "rising" if above[c] else "sitting_down"
        labels[a:max(b, c + 1)] = [kind] * (max(b, c + 1) - a)
    return MotionPhases(tuple(labels), _phase_runs(labels, clip.rate_hz), tuple(lows), clip.rate_hz,
                        lv.high - lv.low)


def _phase_runs(labels: list[str], rate_hz: float) -> tuple[Phase, ...]:
    out: list[Phase] = []
    start = 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            out.append(Phase(labels[start], start / rate_hz, k / rate_hz))
            start = k
    return tuple(out)


def squat_reason(clip: Clip, lows: list[LowStretch]) -> str:
    """Why the recording's low stretches are squats, in words (for a refusal)."""
    name = Path(clip.source).name or "clip"
    ahead = [-low.zmp_behind_heel_max_m for low in lows]
    times = ", ".join(f"{low.start / clip.rate_hz:.1f}-{low.stop / clip.rate_hz:.1f} s" for low in lows)
    return (f"{name}: squats, not a sit-to-stand: at the bottom of {len(lows)} descent(s) ({times}) "
            f"nothing but the feet carries the body: the whole-body ZMP of the marker model stays "
            f"{min(ahead) * 100:.0f}-{max(ahead) * 100:.0f} cm ahead of the heels, and a seat "
            f"would put it more than {SEAT_EVIDENCE_M * 100:.0f} cm behind them")


__all__ = ["PHASE_KINDS", "LowStretch", "Phase", "MotionPhases", "label_phases", "classify_lows",
           "feet_only_zmp", "heel_x", "squat_reason", "SEAT_EVIDENCE_M", "SEAT_EVIDENCE_S"]
