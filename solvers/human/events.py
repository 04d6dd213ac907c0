"""Sit-to-stand events and splitting a multi-cycle recording into single rises.

Events (seconds from the clip's first frame):
- ``onset``: the trunk starts to flex forward (upper-trunk forward speed passes 10 % of its peak),
- ``seat_off``: the chair plate unloads (below 1 % of body weight, at least 5 N) where there is a chair plate;
  with a feet plate only, the peak vertical foot force of the rise (where seat-off occurs,
  e.g. Etnyre & Thomas 2007); with markers only, the pelvis starting to rise (10 % of its peak
  upward speed),
- ``end_of_rise``: the pelvis's upward speed drops back below 10 % of its peak.

Splitting keeps each rise's seated phase: a piece starts once the person has settled on the seat
after the previous sit-down (pelvis still), at most :data:`SEATED_LEAD_S` before the rise moves, and
ends while the person stands still, before the next sit-down moves. ``only_rise`` cuts the one rise
of a recording that also holds a sit-down or a standing spell from its own seated phase.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.human.clip import Clip
from solvers.errors import InputError
from solvers.human.pelvis import (MIN_RISE_M, PELVIS_LANDMARKS, PelvisLevels, mean_landmarks, pelvis_height,
                                  pelvis_levels, pelvis_speed, smooth, still_mask)
from solvers.human.phases import classify_lows, label_phases
from solvers.human.rise_checks import KNEE_STANDING_MAX_DEG, FootStep, first_step, knee_flexion_deg

GRAVITY = GRAVITY_M_S2
_UPPER = ("c7", "clavicle", "shoulder_l", "shoulder_r", "head_front_l", "head_front_r", "sternum")
# Seated time kept before the rise starts to move, and standing time kept after it is still (s).
SEATED_LEAD_S = 1.0
STANDING_HOLD_S = 1.0
# While seated the pelvis markers stay within this of their height at seat-off (m): trunk flexion
# tilts the pelvis on the seat, which moves the marker centroid by a few cm.
SEATED_BAND_M = 0.05


def assign_plate_roles(clip: Clip) -> None:
    """Mark plates 'chair' (loaded while seated, COP well behind the ankles), 'feet' (under the
    ankles) or 'unknown', in place. Seated is the start of a rise and the end of a sit-down, so both
    ends are tried. Uses COPs, not corners, so .mot plates without corners work too."""
    ankles = mean_landmarks(clip, ("ankle_lat_l", "ankle_lat_r"))
    start = ankles[: max(1, int(0.1 * clip.rate_hz))].mean(axis=0)
    for p in clip.plates:
        n0 = max(1, int(0.3 * p.rate_hz))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean_cop = np.nanmean(p.cop_m[:, :2], axis=0)
            ends = [(float(np.mean(p.force_n[sl, 2])), np.nanmean(p.cop_m[sl, :2], axis=0))
                    for sl in (slice(0, n0), slice(-n0, None))]
        lo = p.corners_m[:, :2].min(axis=0) - 0.05
        hi = p.corners_m[:, :2].max(axis=0) + 0.05
        inside = bool(np.all(start[:2] >= lo) and np.all(start[:2] <= hi))
        near = bool(np.all(np.isfinite(mean_cop)) and np.linalg.norm(mean_cop - start[:2]) < 0.2)
        behind = any(load > 50.0 and np.isfinite(cop[0]) and cop[0] < start[0] - 0.12 for load, cop in ends)
        if behind:
            p.role = "chair"
        elif inside or near:
            p.role = "feet"
        else:
            p.role = "unknown"


def _first_below(v: np.ndarray, thr: float, start: int, step: int) -> int | None:
    i = start
    while 0 <= i < len(v):
        if v[i] < thr:
            return i
        i += step
    return None


def detect_events(clip: Clip) -> dict[str, float]:
    """Onset, seat-off and end of rise (s) for a clip holding one rise; keys only where found."""
    if clip.n_frames < 10:
        return {}
    rate = clip.rate_hz
    h = pelvis_height(clip)
    if np.ptp(h) < MIN_RISE_M:
        return {}
    vz = smooth(h, rate, deriv=1)
    k_peak = int(np.argmax(vz))
    peak = vz[k_peak]
    events: dict[str, float] = {}
    # Kinematic seat-off and end of rise from the pelvis's upward speed.
    k_so = _first_below(vz, 0.1 * peak, k_peak, -1)
    k_end = _first_below(vz, 0.1 * peak, k_peak, +1)
    if k_end is not None:
        events["end_of_rise"] = k_end / rate
    seat_off = None if k_so is None else (k_so + 1) / rate
    chair, feet = clip.plate("chair"), clip.plate("feet")
    if chair is not None:
        fz = smooth(chair.force_n[:, 2], chair.rate_hz, window_s=0.02)
        weight = _standing_weight(clip)
        loaded = np.flatnonzero(fz > max(5.0, 0.01 * weight))
        if len(loaded) and loaded[-1] < len(fz) - 1:
            seat_off = (loaded[-1] + 1) / chair.rate_hz
    elif feet is not None:
        t_end = events.get("end_of_rise", clip.duration_s)
        t_lo = max(0.0, (seat_off if seat_off is not None else 0.0) - 0.5)
        fz = smooth(feet.force_n[:, 2], feet.rate_hz, window_s=0.05)
        i0, i1 = int(t_lo * feet.rate_hz), int(t_end * feet.rate_hz)
        if i1 - i0 > 2:
            seat_off = (i0 + int(np.argmax(fz[i0:i1]))) / feet.rate_hz
    if seat_off is not None:
        events["seat_off"] = float(seat_off)
    # Onset: upper-trunk forward speed, searched back from its peak before seat-off.
    vx = smooth(mean_landmarks(clip, _UPPER)[:, 0], rate, deriv=1)
    lim = int(round((seat_off if seat_off is not None else k_peak / rate) * rate)) + 1
    lim = max(2, min(lim, len(vx)))
    k_fwd = int(np.argmax(vx[:lim]))
    if vx[k_fwd] > 0.05:
        k_on = _first_below(vx, 0.1 * vx[k_fwd], k_fwd, -1)
        if k_on is not None:
            events["onset"] = (k_on + 1) / rate
    return dict(sorted(events.items(), key=lambda kv: kv[1]))


def _standing_weight(clip: Clip) -> float:
    """Total vertical plate load over the last 0.3 s (N), a proxy for body weight."""
    if not clip.plates:
        return 0.0
    n = min(p.n_samples for p in clip.plates)
    total = sum(p.force_n[:n, 2] for p in clip.plates)
    k = max(1, int(0.3 * clip.plates[0].rate_hz))
    return float(np.mean(total[-k:]))


@dataclass(frozen=True)
class RiseSpan:
    """One rise of a recording, in frames: the piece [start, stop) and what it was cut from."""

    start: int
    stop: int
    crossing: int  # the pelvis passes midway between its sitting and standing heights
    seated_still: bool  # the piece starts with the pelvis still on the seat
    standing_still: bool  # the piece ends with the pelvis still, standing
    # The straighter knee's smallest flexion over the piece (deg; None: no knee markers).
    knee_flexion_min_deg: float | None = None
    # The step that ended the piece early (a foot left its place after the crossing), if any.
    step: FootStep | None = None
    # Where the feet are placed for the rise: their place as the rise begins to move (a step is
    # measured from there).
    feet_placed: int = 0

    @property
    def reaches_standing(self) -> bool:
        return self.knee_flexion_min_deg is None or self.knee_flexion_min_deg <= KNEE_STANDING_MAX_DEG


def _crossings(lv: PelvisLevels) -> tuple[list[int], list[int]]:
    above = lv.height > lv.mid
    ups = list(np.flatnonzero(~above[:-1] & above[1:]) + 1)
    downs = list(np.flatnonzero(above[:-1] & ~above[1:]) + 1)
    return ups, downs


def _trunk_onset(vx: np.ndarray, lower: int, upper: int) -> int:
    """Frame where the upper trunk's forward speed, back from its peak in [lower, upper), falls
    below 10 % of that peak (``upper`` if it never moves forward)."""
    if upper - lower < 2:
        return upper
    k = lower + int(np.argmax(vx[lower:upper]))
    if vx[k] <= 0.05:
        return upper
    on = _first_below(vx, 0.1 * vx[k], k, -1)
    return lower if on is None or on < lower else on + 1


def find_rises(clip: Clip) -> list[RiseSpan]:
    """Every sit-to-stand of the recording with its seated and standing phases (see module doc):
    the rises that reach standing (:attr:`RiseSpan.reaches_standing`)."""
    return [s for s in rise_attempts(clip) if s.reaches_standing]


def rise_attempts(clip: Clip) -> list[RiseSpan]:
    """Every rise from a seat, whether or not it is recorded up to standing."""
    if clip.n_frames < 10:
        return []
    lv = pelvis_levels(clip)
    if lv.high - lv.low < MIN_RISE_M:
        return []
    ups, downs = _crossings(lv)
    squat_ends = {low.stop for low in classify_lows(clip, lv.height, lv.mid) if low.kind == "squat"}
    still = still_mask(clip)
    speed = pelvis_speed(clip)
    trunk_vx = smooth(mean_landmarks(clip, _UPPER)[:, 0], clip.rate_hz, deriv=1)
    lead = int(round(SEATED_LEAD_S * clip.rate_hz))
    hold = int(round(STANDING_HOLD_S * clip.rate_hz))
    h, mid = lv.height, lv.mid
    knee = knee_flexion_deg(clip)
    spans: list[RiseSpan] = []
    for u in ups:
        prev_down = max([d for d in downs if d < u], default=None)
        next_down = min([d for d in downs if d > u], default=None)
        lower = 0 if prev_down is None else prev_down
        upper = clip.n_frames if next_down is None else next_down
        # A rise must start from sitting: the piece must reach the low level before the crossing.
        if h[lower:u].min() > lv.low + 0.25 * (lv.high - lv.low):
            continue
        if u in squat_ends:
            continue  # nothing but the feet carried the body down there: a squat, not a seat
        seated = np.flatnonzero(still[lower:u] & (h[lower:u] < mid)) + lower
        if len(seated):
            # The rise moves when the trunk flexes (often well before the pelvis does).
            moves = min(int(seated[-1]) + 1, _trunk_onset(trunk_vx, lower, u))
            start = max(int(seated[0]), moves - lead)
        elif prev_down is None:
            start = moves = 0
        else:
            # Sat down and rose again without ever keeping still: cut where it moved least.
            low = np.flatnonzero(h[lower:u] < mid) + lower
            start = moves = int(low[np.argmin(speed[low])])
        standing = np.flatnonzero(still[u:upper] & (h[u:upper] > mid)) + u
        if len(standing):
            stop = min(int(standing[-1]) + 1, int(standing[0]) + hold)
        elif next_down is None:
            stop = clip.n_frames
        else:
            high = np.flatnonzero(h[u:upper] > mid) + u
            stop = int(high[np.argmin(speed[high])]) + 1
        # The robot's plan keeps its feet where they are: the piece ends where a foot leaves the
        # place it had as the rise began to move (shuffling the feet on the seat before is no step).
        step = first_step(clip, moves, stop)
        if step is not None:
            stop = max(step.frame, start + 1)
        straightest = None  # the knees are bent on the seat: the piece's straightest is standing's
        if knee is not None and np.isfinite(knee[start:stop]).any():
            straightest = float(np.nanmin(knee[start:stop]))
        spans.append(RiseSpan(int(start), int(stop), int(u), bool(len(seated)),
                              bool(len(standing)) and step is None, straightest, step, int(moves)))
    return spans


def split_rises(clip: Clip) -> list[tuple[int, int]]:
    """Frame ranges [f0, f1) each holding one sit-to-stand: seated phase, the rise, standing still.

    A rise is an upward crossing of the pelvis height midway between sitting and standing levels.
    """
    return [(s.start, s.stop) for s in find_rises(clip)]


def select_rise(clip: Clip, i: int) -> Clip:
    """A trimmed copy of ``clip`` holding its i-th rise (see :func:`split_rises`), events detected
    on the piece.

    Times restart at 0; ``time_offset_s`` keeps where the piece started in the recording.
    """
    rises = split_rises(clip)
    if not 0 <= i < len(rises):
        raise InputError(f"rise {i} does not exist: the clip has {len(rises)} rise(s)")
    f0, f1 = rises[i]
    return clip.trimmed(f0, f1, detect=detect_events)


@dataclass(frozen=True)
class SeatedPhase:
    """What a one-rise clip records of sitting before seat-off (s)."""

    seated_from_s: float  # first frame of the seated stretch that ends at seat-off
    seated_lead_s: float  # seated time before seat-off actually recorded
    quiet_seated_s: float  # of which the pelvis is still
    starts_still: bool  # the clip's first frame is still

    def lead_in_needed_s(self, wanted_s: float = SEATED_LEAD_S) -> float:
        """Seated time a plan must add before the clip to have ``wanted_s`` of it."""
        return max(0.0, wanted_s - self.seated_lead_s)

    def to_json(self) -> dict:
        return {"seated_from_s": self.seated_from_s, "seated_lead_s": self.seated_lead_s,
                "quiet_seated_s": self.quiet_seated_s, "starts_still": self.starts_still}


def seated_phase(clip: Clip) -> SeatedPhase:
    """The seated stretch before seat-off: the frames, back from seat-off, whose pelvis height stays
    within :data:`SEATED_BAND_M` of its seat-off height. All zero if the clip has no seat-off."""
    t_so = clip.events.get("seat_off")
    still = still_mask(clip) if clip.n_frames >= 10 else np.zeros(clip.n_frames, bool)
    starts_still = bool(still[0]) if len(still) else False
    if t_so is None or clip.n_frames < 2:
        return SeatedPhase(0.0, 0.0, 0.0, starts_still)
    k_so = int(np.clip(round(t_so * clip.rate_hz), 0, clip.n_frames - 1))
    h = smooth(pelvis_height(clip), clip.rate_hz)
    off_seat = np.flatnonzero(h[:k_so] > h[k_so] + SEATED_BAND_M)
    k0 = int(off_seat[-1]) + 1 if len(off_seat) else 0
    return SeatedPhase(
        seated_from_s=k0 / clip.rate_hz,
        seated_lead_s=(k_so - k0) / clip.rate_hz,
        quiet_seated_s=float(still[k0:k_so].sum()) / clip.rate_hz,
        starts_still=starts_still,
    )


def _window_mean(x: np.ndarray, rate_hz: float, first: bool, span_s: float = 0.3) -> float:
    n = max(1, min(len(x), int(round(span_s * rate_hz))))
    return float(np.mean(x[:n] if first else x[-n:]))


def _feet_load_text(clip: Clip, lv: PelvisLevels) -> str:
    """', feet load falls from A % to B % of body weight' from the feet plate, or ''."""
    feet = clip.plate("feet")
    if feet is None or not clip.plates:
        return ""
    n = min(p.n_samples for p in clip.plates)
    total = sum(p.force_n[:n, 2] for p in clip.plates)
    # Standing, all the weight is on the plates: body weight from the frames above mid-height.
    t_plate = np.arange(n) / feet.rate_hz
    k = np.clip(np.round(t_plate * clip.rate_hz).astype(int), 0, clip.n_frames - 1)
    standing = lv.height[k] > lv.mid
    if not standing.any():
        return ""
    weight = float(np.median(total[standing]))
    if weight <= 0.0:
        return ""
    fz = feet.force_n[:n, 2]
    a = 100.0 * _window_mean(fz, feet.rate_hz, True) / weight
    b = 100.0 * _window_mean(fz, feet.rate_hz, False) / weight
    verb = "falls" if b < a else "rises"
    return f", feet load {verb} from {a:.0f} % to {b:.0f} % of body weight"


def require_rise(clip: Clip) -> None:
    """Raise InputError unless the clip holds at least one sit-to-stand.

    Says what was found instead: a sit-down (stand-to-sit), or motion without a rise (a static trial,
    walking)."""
    name = Path(clip.source).name or "clip"
    if clip.n_frames < 10:
        raise InputError(f"{name}: no sit-to-stand found: only {clip.n_frames} frames")
    if find_rises(clip):
        return
    short = rise_attempts(clip)
    if short:
        bent = min((s.knee_flexion_min_deg for s in short if s.knee_flexion_min_deg is not None), default=0.0)
        stepped = [s.step for s in short if s.step is not None]
        if stepped:
            raise InputError(
                f"{name}: the person steps off before standing up: {stepped[0].words(clip.rate_hz)}, with "
                f"the straighter knee still bent {bent:.0f}° (standing straightens it to under "
                f"{KNEE_STANDING_MAX_DEG:.0f}°); the robot's plan keeps its feet where they are, so it needs "
                f"a rise with the feet in place")
        ends = short[-1].stop >= clip.n_frames
        what = ("the recording ends before the person stands up" if ends and len(short) == 1 else
                "the person rises from the seat but never stands up")
        raise InputError(
            f"{name}: {what}: after the pelvis passes mid-height the straighter knee stays bent at least "
            f"{bent:.0f}° (standing straightens it to under {KNEE_STANDING_MAX_DEG:.0f}°); a rise must be "
            f"recorded up to standing")
    lv = pelvis_levels(clip)
    from solvers.human.phases import classify_lows, squat_reason

    squats = [low for low in classify_lows(clip, lv.height, lv.mid) if low.kind == "squat"] \
        if lv.high - lv.low >= MIN_RISE_M else []
    if squats:
        raise InputError(squat_reason(clip, squats))
    h = lv.height
    h0, h1 = _window_mean(h, clip.rate_hz, True), _window_mean(h, clip.rate_hz, False)
    pelvis = mean_landmarks(clip, PELVIS_LANDMARKS)
    travel = float(np.linalg.norm(pelvis[-1, :2] - pelvis[0, :2]))
    if lv.high - lv.low >= MIN_RISE_M and h0 - h1 >= MIN_RISE_M:
        raise InputError(
            f"{name}: this clip is a sit-down (stand-to-sit): pelvis falls {h0 - h1:.2f} m from "
            f"{h0:.2f} to {h1:.2f} m{_feet_load_text(clip, lv)}; expected a rise")
    if lv.high - lv.low < MIN_RISE_M:
        what = "walking?" if travel > 1.0 else "a static trial?"
        raise InputError(
            f"{name}: no sit-to-stand found: the pelvis height stays within {lv.high - lv.low:.2f} m "
            f"({lv.low:.2f}-{lv.high:.2f} m) and travels {travel:.2f} m horizontally ({what}); "
            f"a rise lifts it by more than {MIN_RISE_M:.2f} m")
    raise InputError(
        f"{name}: no sit-to-stand found: the pelvis moves between {lv.low:.2f} and {lv.high:.2f} m "
        f"but never rises from a seated level")


def only_rise(full: Clip) -> tuple[Clip, str] | None:
    """The one rise of a recording that also holds something else (it starts standing and sits
    down first, or sits down again after it), cut from its own seated phase, and a note saying
    what was left out; None when the recording is that rise alone. What comes before the rise's
    seated phase is no part of its plan: a sit-down in front of it asks the plan for a motion
    the rise does not have."""
    spans = find_rises(full)
    if len(spans) != 1:
        return None
    span = spans[0]
    labels = label_phases(full).labels
    before = {k for k in labels[: span.start] if k in ("standing", "sitting_down", "rising")}
    after = {k for k in labels[span.stop:] if k in ("sitting_down", "seated")}
    # Walking away after the rise (a timed up-and-go): the feet leave their places after the piece.
    step = None if span.stop >= full.n_frames else first_step(full, span.feet_placed, full.n_frames)
    if not before and not after and step is None:
        return None
    left = []
    if before:
        left.append(f"0.00-{span.start / full.rate_hz:.2f} s before it "
                    f"({' and '.join(k.replace('_', ' ') for k in sorted(before))})")
    if after or step is not None:
        what = [k.replace('_', ' ') for k in sorted(after)] + \
            ([f"a step: {step.words(full.rate_hz)}"] if step is not None else [])
        left.append(f"{span.stop / full.rate_hz:.2f}-{full.duration_s:.2f} s after it ({' and '.join(what)})")
    clip = full.trimmed(span.start, span.stop, detect=detect_events)
    return clip, (f"the recording holds one rise, planned from its own seated phase at "
                  f"{span.start / full.rate_hz:.2f} s; left out: {'; '.join(left)}")
