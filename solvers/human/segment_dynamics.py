"""The segments' motion as ground-wrench terms: per segment its COM, the ground force and the
moment its motion needs (per kg), the whole-body COM and simulated COP (multibody ZMP) for given
segment masses, and the measured plate wrench at the marker frames, smoothed alike.

The simulated COP is where the ground reaction that the model's motion needs crosses the floor:
    F = sum m_i (a_i + g z),  M_O = sum [c_i x m_i (a_i + g z) + dH_i/dt],
    cop_x = -M_y / F_z,  cop_y = M_x / F_z,
with dH_i/dt = I_i (u_i x u_i'') for a segment of unit axis u_i. Derivatives use Savitzky-Golay
filters; the measured COP is smoothed by the same filter so both see the same bandwidth.

Positions in metres in the clip's world frame (Z up); forces in N per kg of segment, moments
about the origin.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.errors import InputError
from solvers.filters import savgol_filter
from solvers.human.clip import Clip, cop_from_wrench
from solvers.human.segments import DE_LEVA, Segment
from solvers.human.skeleton import unit

SG_WINDOW_S = 0.21
SG_ORDER = 3


def savgol_at_rate(x: np.ndarray, rate_hz: float, deriv: int = 0, window_s: float = SG_WINDOW_S) -> np.ndarray:
    """``x`` (T, ...) smoothed (or its ``deriv``-th time derivative) by the model's Savitzky-Golay
    filter: order SG_ORDER over ``window_s`` at ``rate_hz``, shortened to fit a short clip."""
    w = int(round(window_s * rate_hz)) | 1
    w = min(w, (len(x) - 1) | 1 if len(x) % 2 == 0 else len(x))
    if w <= SG_ORDER + 1:
        raise InputError(f"clip too short ({len(x)} frames) for the derivative filter")
    return savgol_filter(x, w, SG_ORDER, deriv=deriv, delta=1.0 / rate_hz, axis=0)


@dataclass
class SegmentTerms:
    """Per-segment trajectories and the mass-linear terms of the ground wrench."""

    com: np.ndarray  # (S,T,3) segment COMs
    force: np.ndarray  # (S,T,3) ground force per unit mass: a + g z
    moment: np.ndarray  # (S,T,3) moment about the origin per unit mass
    names: list[str]


def segment_terms(jc: dict[str, np.ndarray], rate_hz: float,
                  segments: tuple[Segment, ...] = DE_LEVA) -> SegmentTerms:
    """COM, acceleration and angular-momentum-rate terms of each segment (per kg of segment)."""
    g = np.array([0.0, 0.0, GRAVITY_M_S2])
    # All segments go through each filter at once, as (T,S,3): the filter treats every column
    # alike, and one call instead of one per segment saves most of the estimate's time.
    prox = np.stack([jc[s.proximal] for s in segments], axis=1)
    dist = np.stack([jc[s.distal] for s in segments], axis=1)
    frac = np.array([s.com_fraction for s in segments])[None, :, None]
    c = prox + frac * (dist - prox)
    c_s = savgol_at_rate(c, rate_hz)
    a = savgol_at_rate(c, rate_hz, deriv=2)
    axis = dist - prox
    length = np.nanmedian(np.linalg.norm(axis, axis=2), axis=0)  # (S,)
    u = unit(savgol_at_rate(axis, rate_hz))
    u_dd = savgol_at_rate(unit(axis), rate_hz, deriv=2)
    inertia = (np.array([s.gyration for s in segments]) * length) ** 2
    hdot = inertia[None, :, None] * np.cross(u, u_dd)
    f = a + g
    moments = np.cross(c_s, f) + hdot
    return SegmentTerms(np.moveaxis(c_s, 1, 0).copy(), np.moveaxis(f, 1, 0).copy(),
                        np.moveaxis(moments, 1, 0).copy(), [s.name for s in segments])


def com_and_cop(terms: SegmentTerms, masses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Whole-body COM (T,3) and simulated COP on the floor (T,3) for segment masses (S,) kg."""
    m = masses[:, None, None]
    com = (m * terms.com).sum(0) / masses.sum()
    f = (m * terms.force).sum(0)
    mo = (m * terms.moment).sum(0)
    return com, cop_from_wrench(f, mo, min_force_n=-np.inf)


def plate_wrench_at_markers(clip: Clip) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Total plate force (T,3) N and moment about the origin (T,3) N m at the marker frames.

    Plates run at their own rate: each marker frame gets the box average of the plate samples inside
    its frame period, then the same Savitzky-Golay smoothing as the model terms, so that both see the
    same bandwidth. The third array (T,) flags marker frames past the plates' last sample.
    """
    force, moment, rate = clip.combined_wrench()
    t_plate = np.arange(len(force)) / rate
    t = clip.time_s
    half = 0.5 / clip.rate_hz
    cs_f = np.vstack([np.zeros((1, 3)), np.cumsum(force, axis=0)])
    cs_m = np.vstack([np.zeros((1, 3)), np.cumsum(moment, axis=0)])
    i0 = np.clip(np.searchsorted(t_plate, t - half), 0, len(force) - 1)
    i1 = np.clip(np.searchsorted(t_plate, t + half), 1, len(force))
    i1 = np.maximum(i1, i0 + 1)
    n = (i1 - i0)[:, None]
    f = savgol_at_rate((cs_f[i1] - cs_f[i0]) / n, clip.rate_hz)
    mo = savgol_at_rate((cs_m[i1] - cs_m[i0]) / n, clip.rate_hz)
    beyond = t > t_plate[-1] + 1e-9
    return f, mo, beyond


def measured_cop(clip: Clip) -> tuple[np.ndarray, np.ndarray]:
    """Combined plate COP (T,3) and vertical force (T,) at the marker frames, smoothed like the model."""
    f, mo, beyond = plate_wrench_at_markers(clip)
    cop = cop_from_wrench(f, mo, min_force_n=50.0)
    cop[beyond] = np.nan
    return cop, f[:, 2]

