"""The Newton check of the human model (kinetic against kinematic COM).

Wherever the whole body stands on measured plates, ``m (c'' + g) = sum F``. Its residual (% of body
weight) and the COM against the ground force integrated twice over a short standing window test the
COM without any truth; the residual also joins the COP in the mass fit
(:mod:`solvers.human.mass_scaling`).
"""
from __future__ import annotations

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.human.clip import Clip
from solvers.human.segment_dynamics import SG_WINDOW_S, SegmentTerms, savgol_at_rate

# Length of the standing-phase window over which the GRF is integrated twice.
GRF_INTEGRAL_WINDOW_S = 0.75


def whole_body_on_plates(clip: Clip, beyond: np.ndarray) -> tuple[np.ndarray, str]:
    """Frames (T,) where every external force on the body is measured, and which ones those are.

    With a chair plate and a feet plate that is every frame; with feet plates only, the frames from
    seat-off + 0.05 s on (before that the chair carries load nobody measures). Frames within half a
    derivative window of either end, or past the plates, never count.
    """
    t = clip.time_s
    mask = ~beyond
    if clip.plate("chair") is not None:
        label = "all"
    else:
        label = "after_seat_off"
        so = clip.events.get("seat_off")
        if so is None:
            # Without a seat-off time the feet plate alone is trusted only if the person never sat.
            so = 0.0 if not clip.events else clip.duration_s
        mask &= t >= so + 0.05
    edge = int(round(0.5 * SG_WINDOW_S * clip.rate_hz))
    mask[:edge] = False
    if edge:
        mask[-edge:] = False
    return mask, label


def newton_residual_n(terms: SegmentTerms, masses: np.ndarray, force_meas_n: np.ndarray) -> np.ndarray:
    """(T,3) N: ``m (c'' + g) - sum F``, the force the plates did not explain."""
    return (masses[:, None, None] * terms.force).sum(0) - force_meas_n


def residual_force_rms_pct_bw(residual_n: np.ndarray, mask: np.ndarray, mass_kg: float) -> float:
    """RMS of the 3-D force residual over the masked frames, in % of body weight (NaN if none)."""
    if not mask.any():
        return float("nan")
    rms = np.sqrt(np.mean(np.sum(residual_n[mask] ** 2, axis=1)))
    return float(100.0 * rms / (mass_kg * GRAVITY_M_S2))


def standing_window(clip: Clip, mask: np.ndarray, window_s: float = GRF_INTEGRAL_WINDOW_S) -> np.ndarray:
    """(T,) the first ``window_s`` of contiguous whole-body-on-plates frames after seat-off."""
    t = clip.time_s
    so = clip.events.get("seat_off", 0.0 if clip.plate("chair") is None else None)
    out = np.zeros_like(mask)
    if so is None:
        return out
    idx = np.flatnonzero(mask & (t >= so + 0.05))
    if len(idx) < 3:
        return out
    k0 = idx[0]
    k1 = k0
    while k1 + 1 < len(mask) and mask[k1 + 1] and t[k1 + 1] - t[k0] <= window_s + 1e-9:
        k1 += 1
    out[k0:k1 + 1] = True
    return out


def com_vs_grf_integral_rms_m(com_m: np.ndarray, force_meas_n: np.ndarray, mass_kg: float, rate_hz: float,
                              window: np.ndarray) -> float:
    """Horizontal RMS (m) between the kinematic COM and the double-integrated ground force.

    ``F_xy / m`` is integrated twice (trapezoid) from the kinematic COM's position and velocity at
    the window's first frame; a short window keeps the drift of double integration small.
    """
    idx = np.flatnonzero(window)
    if len(idx) < 3:
        return float("nan")
    sl = slice(idx[0], idx[-1] + 1)
    dt = 1.0 / rate_hz
    v0 = savgol_at_rate(com_m, rate_hz, deriv=1)[idx[0], :2]
    a = force_meas_n[sl, :2] / mass_kg
    v = v0 + np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * (a[1:] + a[:-1]) * dt, axis=0)])
    p = com_m[idx[0], :2] + np.vstack([np.zeros((1, 2)), np.cumsum(0.5 * (v[1:] + v[:-1]) * dt, axis=0)])
    d = p - com_m[sl, :2]
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))

