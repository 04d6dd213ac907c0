"""Sit-to-stand events and splitting a multi-cycle recording into single rises.

Events (seconds from the clip's first frame):
- ``onset``: the trunk starts to flex forward (upper-trunk forward speed passes 10 % of its peak),
- ``seat_off``: the chair plate unloads (below 1 % of body weight, at least 5 N) where there is a chair plate;
  with a feet plate only, the peak vertical foot force of the rise (where seat-off occurs,
  e.g. Etnyre & Thomas 2007); with markers only, the pelvis starting to rise (10 % of its peak
  upward speed),
- ``end_of_rise``: the pelvis's upward speed drops back below 10 % of its peak.
"""
from __future__ import annotations

import numpy as np
from scipy.signal import savgol_filter

from solvers.clip import Clip

GRAVITY = 9.81
_PELVIS = ("asis_l", "asis_r", "psis_l", "psis_r", "sacrum")
_UPPER = ("c7", "clavicle", "shoulder_l", "shoulder_r", "head_front_l", "head_front_r", "sternum")
# A rise raises the pelvis by more than this (m).
MIN_RISE_M = 0.12


def _mean_landmarks(clip: Clip, names: tuple[str, ...]) -> np.ndarray:
    import warnings

    cols = [clip.landmarks[n] for n in names if n in clip.landmarks]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        x = np.nanmean(clip.markers[:, cols, :], axis=1)
    ok = np.all(np.isfinite(x), axis=1)
    if not ok.all() and ok.sum() >= 2:
        t = np.arange(len(x))
        x = np.stack([np.interp(t, t[ok], x[ok, k]) for k in range(3)], axis=1)
    return x


def _smooth(x: np.ndarray, rate_hz: float, deriv: int = 0, window_s: float = 0.15) -> np.ndarray:
    w = max(5, int(round(window_s * rate_hz)) | 1)
    if len(x) <= w:
        w = (len(x) - 1) | 1 if len(x) % 2 == 0 else len(x) - 2 if len(x) > 4 else len(x)
        if w < 5:
            return np.gradient(x, 1 / rate_hz, axis=0) if deriv else x
    return savgol_filter(x, w, 3, deriv=deriv, delta=1 / rate_hz, axis=0)


def pelvis_height(clip: Clip) -> np.ndarray:
    """(T,) height of the pelvis markers' centroid (m)."""
    return _mean_landmarks(clip, _PELVIS)[:, 2]


def assign_plate_roles(clip: Clip) -> None:
    """Mark plates 'chair' (loaded at the start, COP well behind the ankles), 'feet' (under the
    ankles) or 'unknown', in place. Uses the early COP, so .mot plates without corners work too."""
    import warnings

    ankles = _mean_landmarks(clip, ("ankle_lat_l", "ankle_lat_r"))
    start = ankles[: max(1, int(0.1 * clip.rate_hz))].mean(axis=0)
    for p in clip.plates:
        n0 = max(1, int(0.3 * p.rate_hz))
        loaded_at_start = float(np.mean(p.force_n[:n0, 2])) > 50.0
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            early_cop = np.nanmean(p.cop_m[:n0, :2], axis=0)
            mean_cop = np.nanmean(p.cop_m[:, :2], axis=0)
        lo = p.corners_m[:, :2].min(axis=0) - 0.05
        hi = p.corners_m[:, :2].max(axis=0) + 0.05
        inside = bool(np.all(start[:2] >= lo) and np.all(start[:2] <= hi))
        near = bool(np.all(np.isfinite(mean_cop)) and np.linalg.norm(mean_cop - start[:2]) < 0.2)
        if loaded_at_start and np.isfinite(early_cop[0]) and early_cop[0] < start[0] - 0.12:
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
    vz = _smooth(h, rate, deriv=1)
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
        fz = _smooth(chair.force_n[:, 2], chair.rate_hz, window_s=0.02)
        weight = _standing_weight(clip)
        loaded = np.flatnonzero(fz > max(5.0, 0.01 * weight))
        if len(loaded) and loaded[-1] < len(fz) - 1:
            seat_off = (loaded[-1] + 1) / chair.rate_hz
    elif feet is not None:
        t_end = events.get("end_of_rise", clip.duration_s)
        t_lo = max(0.0, (seat_off if seat_off is not None else 0.0) - 0.5)
        fz = _smooth(feet.force_n[:, 2], feet.rate_hz, window_s=0.05)
        i0, i1 = int(t_lo * feet.rate_hz), int(t_end * feet.rate_hz)
        if i1 - i0 > 2:
            seat_off = (i0 + int(np.argmax(fz[i0:i1]))) / feet.rate_hz
    if seat_off is not None:
        events["seat_off"] = float(seat_off)
    # Onset: upper-trunk forward speed, searched back from its peak before seat-off.
    vx = _smooth(_mean_landmarks(clip, _UPPER)[:, 0], rate, deriv=1)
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


def split_rises(clip: Clip) -> list[tuple[int, int]]:
    """Frame ranges [f0, f1) each holding one sit-to-stand: some sitting, the rise, some standing.

    A rise is an upward crossing of the pelvis height midway between sitting and standing levels;
    pieces are cut midway between a rise and the neighbouring sit-downs.
    """
    h = _smooth(pelvis_height(clip), clip.rate_hz)
    lo, hi = np.percentile(h, [5, 95])
    if hi - lo < MIN_RISE_M:
        return []
    mid = 0.5 * (lo + hi)
    above = h > mid
    ups = list(np.flatnonzero(~above[:-1] & above[1:]) + 1)
    downs = list(np.flatnonzero(above[:-1] & ~above[1:]) + 1)
    rises: list[tuple[int, int]] = []
    for u in ups:
        prev_down = max([d for d in downs if d < u], default=None)
        next_down = min([d for d in downs if d > u], default=None)
        f0 = 0 if prev_down is None else (prev_down + u) // 2
        f1 = clip.n_frames if next_down is None else (u + next_down) // 2
        # A rise must start from sitting: the piece must reach the low level before the crossing.
        if h[f0:u].min() > lo + 0.25 * (hi - lo):
            continue
        rises.append((int(f0), int(f1)))
    return rises
