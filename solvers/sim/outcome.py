"""What a simulation or a planned ZMP path amounts to: the ``SimResult`` of a playback, and its
outcome in words a user reads.

The simulation's summary holds flags and reason codes; this module turns them, with the replay of
the base pose, into a headline ("Stood up", "Fell forwards at 1.30 s (base tilted 69 deg)", "Still
on or leaning on the chair") and a few detail lines. Numbers are computed here, never in studio/.
It loads no simulator: the studio reads outcomes (and types results) without MuJoCo.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from solvers.geometry import signed_distance_inside
from solvers.quat import quat_wxyz_to_matrix, tilt_from_vertical_rad

# Base (pelvis) tilt from vertical beyond which the robot has fallen. A seated trunk flexion tilts
# the pelvis forward by up to about 0.85 rad, so the bound sits well above that. It is absolute, not
# relative to the plan: a plan's pelvis orientation may jump at the seat release.
FALL_TILT_RAD = 1.2
AFTER_FALL_S = 0.3  # keep simulating this long after a fall is detected, for the replay


# A torque this close to its drive's limit counts as saturated (reports and the studio's plot).
SATURATED_FRACTION = 0.99


@dataclass(frozen=True)
class EndOfRunCom:
    """Where the COM's ground projection is as the run ends, against the feet.

    ``margin_m`` is its signed distance inside the support polygon of the feet (< 0 outside),
    ``outward_speed_mps`` how fast that distance shrinks over the last ``analysis.STAND_WINDOW_S`` (> 0: moving
    out), and ``side`` where it is outside: "behind the heels", "in front of the toes" or "beside
    the feet" ("" when inside)."""

    margin_m: float
    outward_speed_mps: float
    side: str

    def summary(self) -> dict:
        return {"end_com_margin_m": self.margin_m, "end_com_outward_speed_mps": self.outward_speed_mps,
                "end_com_side": self.side}


@dataclass
class SimResult:
    """Traces (numpy arrays, SI, world frame) and outcomes of one playback.

    Traces are sampled at every control step: ``time_s`` (N,) from 0 at the first trajectory frame.
    ``com_true_m`` is MuJoCo's subtree COM; ``com_fk_identified_m`` / ``com_fk_cad_m`` the COM the
    robot would estimate by forward kinematics of its measured joint angles and base pose with the
    identified / CAD mass parameters. ``cop_m`` (N,3) is the combined foot COP on the floor (NaN
    while the feet carry under 5 % of body weight). ``joint_error_rad`` (N,J) is measured minus
    commanded angle, by ``joint_names``. ``replay_*`` hold the state decimated to the trajectory
    rate for a ghost replay.
    """

    joint_names: list[str]
    time_s: np.ndarray
    com_true_m: np.ndarray
    com_fk_identified_m: np.ndarray
    com_fk_cad_m: np.ndarray
    com_planned_m: np.ndarray
    cop_m: np.ndarray
    chair_force_n: np.ndarray
    foot_force_n: np.ndarray  # (N,2) normal force on the left / right sole
    joint_error_rad: np.ndarray
    margin_m: np.ndarray  # (N,) COP distance inside the loaded feet's support polygon (NaN if none)
    replay_time_s: np.ndarray
    replay_joints_rad: np.ndarray
    replay_base_pos_m: np.ndarray
    replay_base_quat_wxyz: np.ndarray
    stood_up: bool
    fell: bool
    fall_reason: str
    fall_s: float | None
    seat_off_s: float | None
    planned_seat_off_s: float
    min_margin_m: float | None
    com_track_rms_m: float
    cop_com_rms_m: float | None
    realtime_factor: float
    duration_s: float
    wall_s: float
    identified_model: str  # "identified", or "cad" when the identified URDF was missing
    cancelled: bool = False
    com_human_m: np.ndarray | None = None  # (N,3) human COM on the sim clock, if the trajectory has it
    # Share of the stance (seat-off + seat release to the end, chair unloaded) with the COP at least
    # COP_INSIDE_MARGIN_M inside the loaded feet; None when it fell, never left the seat or was cancelled.
    cop_inside_1cm_fraction: float | None = None
    # Where the COM is against the feet as a run that neither stood nor fell ends (None otherwise).
    end_com: EndOfRunCom | None = None
    # Each drive's |torque| over its limit (M, nu), the peak of each TORQUE_TRACE_S window, at
    # ``torque_time_s``; columns by ``actuator_names``. None for a run that recorded none.
    torque_time_s: np.ndarray | None = None
    torque_over_limit: np.ndarray | None = None
    actuator_names: list[str] = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """The CLI's figures, plus why it fell or why it is not counted as standing."""
        return {
            "stood_up": bool(self.stood_up),
            "fell": bool(self.fell),
            "fall_reason": self.fall_reason,
            "fall_s": _opt(self.fall_s),
            "seat_off_s": _opt(self.seat_off_s),
            "com_track_rms_m": float(self.com_track_rms_m),
            "cop_com_rms_m": _opt(self.cop_com_rms_m),
            "min_margin_m": _opt(self.min_margin_m),
            "cop_inside_1cm_fraction": _opt(self.cop_inside_1cm_fraction),
            "realtime_factor": float(self.realtime_factor),
            "duration_s": float(self.duration_s),
            "not_standing_reason": str(self.extra.get("not_standing_reason", "")),
            "both_feet_down_share_end": _opt(self.extra.get("both_feet_down_share_end")),
            **({} if self.end_com is None else self.end_com.summary()),
        }


def _opt(x: float | None) -> float | None:
    return None if x is None or not np.isfinite(x) else float(x)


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
    down = s.get("both_feet_down_share_end")
    if isinstance(down, (int, float)) and down < 1.0:
        # A sole that leaves the floor now and then in the last half second: under a PD loop near
        # its delay limit the robot stands, but its soles chatter.
        out.append(f"in the last 0.5 s both feet were down {100 * down:.0f} % of the time: the soles "
                   "chatter")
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
    if zmp_m is None or polygon is None or len(polygon) < 3:
        return ZmpExcursion(float("nan"), None, 0)
    z = np.asarray(zmp_m, float)[max(0, int(start_frame)):, :2]
    poly = np.asarray(polygon, float)
    d = np.array([signed_distance_inside(poly, p) if np.all(np.isfinite(p)) else np.nan for p in z])
    if not np.isfinite(d).any():
        return ZmpExcursion(float("nan"), None, 0)
    k = int(np.nanargmin(d))
    return ZmpExcursion(float(d[k]), int(start_frame) + k, int(np.sum(d < 0)))


__all__ = ["AFTER_FALL_S", "EndOfRunCom", "FALL_TILT_RAD", "SimOutcome", "SimResult", "ZmpExcursion",
           "sim_outcome", "cop_lines", "fall_time_and_direction", "zmp_excursion"]
