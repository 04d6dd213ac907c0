"""What a simulation or a planned ZMP path amounts to, in words a user reads.

The simulation's summary holds flags and reason codes; this module turns them, with the replay of
the base pose, into a headline ("Stood up", "Fell forwards at 1.30 s (base tilted 69 deg)", "Still
on or leaning on the chair") and a few detail lines. Numbers are computed here, never in studio/.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from solvers.quat import quat_wxyz_to_matrix, tilt_from_vertical_rad

ON_CHAIR = "still on or leaning on the chair"


@dataclass(frozen=True)
class SimOutcome:
    """``kind`` is one of stood / fell / on_chair / not_standing / cancelled / unknown."""

    kind: str
    headline: str
    details: list[str] = field(default_factory=list)
    fall_s: float | None = None


def _tilt_and_lean(quat_wxyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tilt of the body z axis from vertical (rad), and its forward (+x) component."""
    return tilt_from_vertical_rad(quat_wxyz), quat_wxyz_to_matrix(quat_wxyz)[..., 0, 2]


def fall_time_and_direction(traces: Mapping[str, Any], duration_s: float | None,
                            fall_s: float | None = None) -> tuple[float | None, str | None]:
    """When the robot fell (``fall_s`` as the simulation detected it, else the first replayed tilt
    out of bounds), and whether it went forwards or backwards."""
    # Imported here: solvers.sim.playback loads MuJoCo, which the studio's start-up does not need.
    from solvers.sim.playback import AFTER_FALL_S, FALL_TILT_RAD

    t = traces.get("replay_time_s")
    quat = traces.get("replay_base_quat_wxyz")
    # Without a detected time (older sessions), a body touched the floor or the base dropped
    # first, and the simulation ran on AFTER_FALL_S past that instant.
    fallback = None if duration_s is None else max(0.0, float(duration_s) - AFTER_FALL_S)
    if t is None or quat is None or len(t) == 0:
        return (fall_s if fall_s is not None else fallback), None
    t, quat = np.asarray(t, float), np.asarray(quat, float)
    tilt, lean = _tilt_and_lean(quat)
    if fall_s is None:
        bad = tilt > FALL_TILT_RAD
        fall_s = float(t[int(np.argmax(bad))]) if bad.any() else fallback
    # The last replayed pose shows where the fall went; the base's z axis leans that way.
    direction = "forwards" if lean[-1] > 0 else "backwards"
    return fall_s, direction


def sim_outcome(summary: Mapping[str, Any] | None, traces: Mapping[str, Any] | None = None) -> SimOutcome:
    """The simulation's outcome in words (headline plus detail lines)."""
    s = dict(summary or {})
    tr = dict(traces or {})
    if not s:
        return SimOutcome("unknown", "Not simulated yet")
    seat_off = s.get("seat_off_s")
    has_seat_off = isinstance(seat_off, (int, float)) and np.isfinite(seat_off)
    reason = str(s.get("not_standing_reason") or "")
    if s.get("stood_up"):
        details = [f"left the seat at {seat_off:.2f} s and stood balanced to the end"
                   if has_seat_off else "stood balanced to the end"]
        details += cop_lines(s)
        return SimOutcome("stood", "Stood up", details)
    if s.get("fell"):
        fall_s, direction = fall_time_and_direction(tr, s.get("duration_s"), s.get("fall_s"))
        why = str(s.get("fall_reason") or "lost balance")
        head = "Fell" + (f" {direction}" if direction else "")
        head += f" at {fall_s:.2f} s" if fall_s is not None else ""
        head += f" ({why})"
        details = [f"left the seat at {seat_off:.2f} s before falling" if has_seat_off
                   else "fell before leaving the seat"]
        return SimOutcome("fell", head, details, fall_s)
    if reason == "cancelled":
        return SimOutcome("cancelled", "Simulation cancelled", [])
    if ON_CHAIR in reason:
        others = [r.strip() for r in reason.split(",") if r.strip() and r.strip() != ON_CHAIR]
        details = ["the chair still carries weight at the end of the run: the robot did not stand up"]
        if others:
            details.append("also: " + ", ".join(others))
        return SimOutcome("on_chair", "Still on or leaning on the chair", details)
    details = [f"not standing and balanced at the end: {reason}" if reason else
               "not standing and balanced at the end"]
    tipping = end_of_run_tipping(s)
    if tipping:
        details.append(tipping)
        return SimOutcome("not_standing", "Did not stand up: tipping over as the run ends", details)
    return SimOutcome("not_standing", "Did not stand up", details)


def end_of_run_tipping(s: Mapping[str, Any]) -> str:
    """The line for a run that ends with the COM outside the feet and moving further out ("" else):
    the robot is going over, but the run stopped before it fell."""
    margin, speed = s.get("end_com_margin_m"), s.get("end_com_outward_speed_mps")
    if not (isinstance(margin, (int, float)) and isinstance(speed, (int, float))):
        return ""
    if not (margin < 0 and speed > 0):
        return ""
    where = str(s.get("end_com_side") or "outside the feet")
    return (f"as the run ends the COM is {-100 * margin:.1f} cm {where} and moving further out at "
            f"{100 * speed:.0f} cm/s: the robot is going over, the run stopped before it fell "
            "(a longer standing hold shows the fall: the Sim tab's Standing hold, or --hold)")


def cop_lines(s: Mapping[str, Any]) -> list[str]:
    """What the foot COP did during the stance, said as what it is."""
    out = []
    frac = s.get("cop_inside_1cm_fraction")
    if isinstance(frac, (int, float)):
        out.append(f"standing phase: the foot COP was at least 1 cm inside the feet {100 * frac:.0f} % "
                   "of the time")
    m = s.get("min_margin_m")
    if isinstance(m, (int, float)):
        if m <= 0.001:
            out.append("from seat-off on (the seat release included) the foot COP touched the edge of "
                       "the feet at least once: the feet were about to roll")
        else:
            out.append(f"from seat-off on the foot COP stayed at least {100 * m:.1f} cm inside the feet")
    return out


@dataclass(frozen=True)
class ZmpExcursion:
    """The worst planned-ZMP distance inside the feet (m, < 0 outside) from ``start_frame`` on."""

    worst_m: float
    worst_frame: int | None
    frames_outside: int


def zmp_excursion(zmp_m: np.ndarray | None, polygon: np.ndarray | None, start_frame: int) -> ZmpExcursion:
    """Planned multibody ZMP against the support polygon over every frame from seat-off on,
    the seat-release window included (the IK's own margin leaves that window out)."""
    from solvers.retarget.retargeter import signed_distance_inside

    if zmp_m is None or polygon is None or len(polygon) < 3:
        return ZmpExcursion(float("nan"), None, 0)
    z = np.asarray(zmp_m, float)[max(0, int(start_frame)):, :2]
    poly = np.asarray(polygon, float)
    d = np.array([signed_distance_inside(poly, p) if np.all(np.isfinite(p)) else np.nan for p in z])
    if not np.isfinite(d).any():
        return ZmpExcursion(float("nan"), None, 0)
    k = int(np.nanargmin(d))
    return ZmpExcursion(float(d[k]), int(start_frame) + k, int(np.sum(d < 0)))


__all__ = ["SimOutcome", "ZmpExcursion", "sim_outcome", "cop_lines", "fall_time_and_direction",
           "zmp_excursion"]
