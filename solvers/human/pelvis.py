"""The pelvis as a signal: its height, speed and stillness, and its sitting and standing levels.

The markers' pelvis centroid is what tells sitting from standing. Events (seat-off, the split into
rises), motion phases and the body mass's seat-free frames all read these few signals, so they
live here, below all three.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from solvers.filters import savgol_filter
from solvers.human.clip import Clip

PELVIS_LANDMARKS = ("asis_l", "asis_r", "psis_l", "psis_r", "sacrum")

# A rise raises the pelvis by more than this (m).
MIN_RISE_M = 0.12
# The pelvis counts as still below this speed (m/s): a seated or standing person sways by a few cm/s.
QUIET_SPEED_M_S = 0.05
# ... for at least this long (s), so that a speed minimum in passing is not taken for stillness.
MIN_STILL_S = 0.1


def mean_landmarks(clip: Clip, names: tuple[str, ...]) -> np.ndarray:
    """(T,3) centroid of the named landmarks the clip has (m, world), short gaps interpolated."""
    cols = [clip.landmarks[n] for n in names if n in clip.landmarks]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        x = np.nanmean(clip.markers[:, cols, :], axis=1)
    ok = np.all(np.isfinite(x), axis=1)
    if not ok.all() and ok.sum() >= 2:
        t = np.arange(len(x))
        x = np.stack([np.interp(t, t[ok], x[ok, k]) for k in range(3)], axis=1)
    return x


def smooth(x: np.ndarray, rate_hz: float, deriv: int = 0, window_s: float = 0.15) -> np.ndarray:
    """A Savitzky-Golay (cubic) smoothing or derivative of ``x`` along time, its window shrunk to
    short signals."""
    w = max(5, int(round(window_s * rate_hz)) | 1)
    if len(x) <= w:
        w = (len(x) - 1) | 1 if len(x) % 2 == 0 else len(x) - 2 if len(x) > 4 else len(x)
        if w < 5:
            return np.gradient(x, 1 / rate_hz, axis=0) if deriv else x
    return savgol_filter(x, w, 3, deriv=deriv, delta=1 / rate_hz, axis=0)


def pelvis_height(clip: Clip) -> np.ndarray:
    """(T,) height of the pelvis markers' centroid (m)."""
    return mean_landmarks(clip, PELVIS_LANDMARKS)[:, 2]


def pelvis_speed(clip: Clip) -> np.ndarray:
    """(T,) speed of the pelvis markers' centroid (m/s), Savitzky-Golay smoothed."""
    return np.linalg.norm(smooth(mean_landmarks(clip, PELVIS_LANDMARKS), clip.rate_hz, deriv=1), axis=1)


def still_mask(clip: Clip) -> np.ndarray:
    """(T,) frames where the pelvis has been or stays below :data:`QUIET_SPEED_M_S` for at least
    :data:`MIN_STILL_S`."""
    slow = pelvis_speed(clip) < QUIET_SPEED_M_S
    min_len = max(1, int(round(MIN_STILL_S * clip.rate_hz)))
    out = np.zeros_like(slow)
    edges = np.diff(np.concatenate([[0], slow.astype(int), [0]]))
    for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
        if b - a >= min_len:
            out[a:b] = True
    return out


@dataclass(frozen=True)
class PelvisLevels:
    """The pelvis height over a recording and its sitting and standing levels."""

    height: np.ndarray  # smoothed pelvis height (m)
    low: float  # sitting level (m)
    high: float  # standing level (m)

    @property
    def mid(self) -> float:
        return 0.5 * (self.low + self.high)


def pelvis_levels(clip: Clip) -> PelvisLevels:
    """The smoothed pelvis height, sitting at its 5th percentile and standing at its 95th."""
    h = smooth(pelvis_height(clip), clip.rate_hz)
    lo, hi = np.percentile(h, [5, 95])
    return PelvisLevels(h, float(lo), float(hi))


__all__ = ["PELVIS_LANDMARKS", "MIN_RISE_M", "QUIET_SPEED_M_S", "MIN_STILL_S", "PelvisLevels", "mean_landmarks",
           "smooth", "pelvis_height", "pelvis_speed", "still_mask", "pelvis_levels"]
