"""Whether a rise is one the robot can be given: recorded up to standing, with the feet in place.

Two checks on the markers alone, for :mod:`solvers.human.events` to cut and refuse rises by:
- standing straightens the knees (:func:`knee_flexion_deg`, :data:`KNEE_STANDING_MAX_DEG`): a clip
  cut half way up, or a rise that sits back down, never does;
- the robot's plan keeps its feet where they are (:func:`first_step`, :data:`FOOT_STEP_M`): a rise
  ends where a foot leaves its place (walking off after standing, as in a timed up-and-go).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.errors import InputError
from solvers.human.clip import Clip

# Standing straightens the knees: a rise whose straighter knee never comes under this flexion (deg)
# is not recorded up to standing. Halfway between a chair's 90 degrees and straight legs, chosen
# from anatomy, not fitted: on every rise of the shared recordings the straighter knee reaches
# 0-21 degrees after the pelvis passes mid-height, and it is bent 72-104 degrees on the seat.
KNEE_STANDING_MAX_DEG = 45.0


# A foot marker this far (m, horizontally) from where it was as the rise began to move is a step,
# not a rise in place: half a short step. On every shared rise the foot markers stay within
# 2.3 cm of it (skin motion, marker noise and small slides of the sole), the built-ins and labval
# within 1.1 cm; chosen on those two, checked on labval-asym, s4_STS1 and vaila.
FOOT_STEP_M = 0.05
FOOT_LANDMARKS = tuple(f"{n}_{s}" for n in ("heel", "toe", "ankle_lat", "ankle_med", "metatarsal_1",
                                           "metatarsal_5") for s in ("l", "r"))
FOOT_REFERENCE_S = 0.05  # the place a foot is in: its median position this long either side


@dataclass(frozen=True)
class FootStep:
    """The first frame at which a foot marker left its place, and how far it went from there (m)."""

    frame: int
    landmark: str
    distance_m: float  # the marker's farthest from its place, from ``frame`` to the end looked at

    def words(self, rate_hz: float) -> str:
        side = {"l": "left", "r": "right"}[self.landmark[-1]]
        what = self.landmark[:-2].replace("_lat", "").replace("_med", "").replace("_", " ")
        return (f"the {side} {what} marker leaves its place at {self.frame / rate_hz:.2f} s and moves "
                f"{100 * self.distance_m:.0f} cm")


def first_step(clip: Clip, since: int, stop: int) -> FootStep | None:
    """The first frame in [since, stop) at which a foot marker is FOOT_STEP_M or more, horizontally,
    from its place at frame ``since``; None while the feet stay where they are."""
    half = max(1, int(round(FOOT_REFERENCE_S * clip.rate_hz)))
    best: FootStep | None = None
    for name in FOOT_LANDMARKS:
        if name not in clip.landmarks:
            continue
        xy = clip.markers[:, clip.landmarks[name], :2]
        around = xy[max(0, since - half):since + half + 1]
        around = around[np.all(np.isfinite(around), axis=1)]
        if len(around) == 0:
            continue
        with np.errstate(invalid="ignore"):
            away = np.linalg.norm(xy[since:stop] - np.median(around, axis=0), axis=1)
        hits = np.flatnonzero(away >= FOOT_STEP_M)
        if len(hits) and (best is None or since + hits[0] < best.frame):
            best = FootStep(since + int(hits[0]), name, float(np.nanmax(away[hits[0]:])))
    return best


def knee_flexion_deg(clip: Clip) -> np.ndarray | None:
    """(T,) flexion of the straighter knee (deg: 0 with the thigh and shank in line), from the hip,
    knee and ankle joint centres; None where the clip lacks the leg markers."""
    from solvers.human.skeleton import joint_centres

    try:
        jc = joint_centres(clip)
    except InputError:
        return None
    sides = []
    for s in ("l", "r"):
        thigh, shank = jc[f"hip_{s}"] - jc[f"knee_{s}"], jc[f"knee_{s}"] - jc[f"ankle_{s}"]
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.sum(thigh * shank, axis=1) / (np.linalg.norm(thigh, axis=1) * np.linalg.norm(shank, axis=1))
        sides.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.fmin(*sides)  # fmin takes the finite side where one is NaN, silently


__all__ = ["FOOT_LANDMARKS", "FOOT_STEP_M", "FootStep", "KNEE_STANDING_MAX_DEG", "first_step", "knee_flexion_deg"]
