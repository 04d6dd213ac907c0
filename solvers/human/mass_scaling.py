"""Automatic scaling of the segment masses against the measured COP (and, where the whole body
stands on plates, the Newton force residual), and whether the fitted factors can be trusted.

Scaling whose factors sit at their bounds, or that does not improve the COP, is reported as not
trusted and not applied (the table's masses stay).

Segment lengths are measured, not fitted. The COP and the force residual see the segments only
through the whole-body COM and its acceleration, i.e. through sums of ``m_i c_i``. Along a segment,
a length change moves ``c_i`` exactly as a change of its COM fraction does, and across segments the
nine mass factors already leave directions the data cannot tell apart (they need the pull towards
1). Length factors would add as many unobservable directions, and would also move the joint centres
away from the markers that define them. Marker-placement bias, which is what wrong lengths mostly
stand for, is absorbed instead by one horizontal model shift in the fit.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.human.segment_dynamics import SegmentTerms
from solvers.human.segments import DE_LEVA, Segment, group_index
from solvers.least_squares import bounded_least_squares

# Bounds of the automatic scaling, per segment mass fraction (symmetric segments share a factor).
MASS_SCALE_BOUNDS = (0.7, 1.3)
# The total mass from the plates (solvers.human.body_mass) may be refitted this much against the
# Newton residual.
TOTAL_MASS_SCALE_BOUNDS = (0.95, 1.05)
# A factor this close to a bound counts as clamped.
BOUND_TOLERANCE = 1e-3
# Scaling that lowers the COP RMS by less than this fraction did not earn its factors.
MIN_COP_IMPROVEMENT = 0.02
# Length that 100 % of body weight of force residual counts as in the fit (1 % BW ~ 2.5 mm of COP):
# marker noise alone leaves about 1 % BW, which must not outweigh the COP.
FORCE_RESIDUAL_WEIGHT_M = 0.25
# Largest horizontal shift of the model the COP fit may apply (m): markers misplaced by 1-2 cm move
# the model COM by about a centimetre; more says the marker set is wrong, not misplaced.
COM_OFFSET_BOUND_M = 0.03


def cop_rms(cop_sim: np.ndarray, cop_meas: np.ndarray, mask: np.ndarray) -> float:
    """Horizontal RMS (m) of simulated minus measured COP over the masked frames (NaN if none)."""
    if not mask.any():
        return float("nan")
    d = cop_sim[mask, :2] - cop_meas[mask, :2]
    return float(np.sqrt(np.mean(np.sum(d ** 2, axis=1))))


@dataclass(frozen=True)
class ScaleFit:
    """Result of :func:`fit_mass_scale`: per-group factors and the factor on the total mass."""

    factors: np.ndarray  # (G,) in group order
    total_mass_factor: float  # 1.0 unless the total mass was fitted
    com_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (2,) horizontal shift


def _group_sums(values: np.ndarray, weights: np.ndarray, gi: np.ndarray, n_groups: int) -> np.ndarray:
    """(G, ...) per group: the sum over its segments of ``weights`` (S,) times ``values`` (S, ...)."""
    out = np.zeros((n_groups,) + values.shape[1:])
    np.add.at(out, gi, weights.reshape((-1,) + (1,) * (values.ndim - 1)) * values)
    return out


def fit_mass_scale(terms: SegmentTerms, mass_kg: float, cop_meas: np.ndarray, mask: np.ndarray,
                   segments: tuple[Segment, ...] = DE_LEVA, regularisation: float = 0.01,
                   force_meas_n: np.ndarray | None = None, newton_mask: np.ndarray | None = None,
                   fit_total_mass: bool = False, fit_offset: bool = False) -> ScaleFit:
    """Per-group mass scale factors minimising the simulated-vs-measured COP error and, where the
    whole body stands on plates, the Newton force residual ``m (c'' + g) - sum F`` (least squares).

    The force residual enters in units of body weight times :data:`FORCE_RESIDUAL_WEIGHT_M`, so 1 %
    of body weight weighs as much as 1 cm of COP error. The segment factors move the COM acceleration
    (and so both terms); the total-mass factor (only with ``fit_total_mass``, within
    :data:`TOTAL_MASS_SCALE_BOUNDS`) moves only the residual. Segment factors stay within
    :data:`MASS_SCALE_BOUNDS`. A small pull towards 1 keeps groups neither term can see at their
    table values.

    With ``fit_offset`` a constant horizontal shift of the whole model (within
    :data:`COM_OFFSET_BOUND_M`) joins the fit. Markers misplaced on the skin shift the joint centres
    and so the model COM by a near-constant amount that no mass factor can represent (symmetric
    groups cannot move it sideways at all); without the shift the factors bend to absorb it. A
    shift moves the simulated COP by the same amount and leaves the Newton residual unchanged.

    The ground wrench is linear in the segment masses, so per-group sums of the segment terms give
    the residual and its exact Jacobian in closed form, and the dozen-variable problem is solved by
    :func:`solvers.least_squares.bounded_least_squares` (scipy.optimize costs more to import
    than the whole fit).
    """
    groups, gi = group_index(segments)
    n_groups = len(groups)
    n = int(mask.sum())
    fractions = np.array([s.mass_fraction for s in segments])
    fraction_sums = _group_sums(fractions, np.ones(len(segments)), gi, n_groups)  # (G,)
    # Ground force and moment per unit of each group's factor on the COP frames (G,n,3).
    force_g = _group_sums(terms.force[:, mask], fractions, gi, n_groups)
    moment_g = _group_sums(terms.moment[:, mask], fractions, gi, n_groups)
    target = cop_meas[mask, :2]
    lam = regularisation * np.sqrt(n)
    use_newton = force_meas_n is not None and newton_mask is not None and newton_mask.any()
    if use_newton:
        newton_g = _group_sums(terms.force[:, newton_mask], fractions, gi, n_groups).reshape(n_groups, -1)
        f_meas = force_meas_n[newton_mask].ravel()
        f_weight = FORCE_RESIDUAL_WEIGHT_M / (mass_kg * GRAVITY_M_S2)
    i_total = n_groups if fit_total_mass else None
    n_x = n_groups + int(fit_total_mass) + (2 if fit_offset else 0)

    def residual_and_jacobian(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        s = x[:n_groups]
        # The COP is a ratio of two mass-linear sums: the mass normalisation cancels.
        f_z = np.einsum("g,gt->t", s, force_g[:, :, 2])
        m_x = np.einsum("g,gt->t", s, moment_g[:, :, 0])
        m_y = np.einsum("g,gt->t", s, moment_g[:, :, 1])
        cop = np.stack([-m_y / f_z, m_x / f_z], axis=1)
        d_cop = np.stack([-moment_g[:, :, 1] - cop[:, 0] * force_g[:, :, 2],
                          moment_g[:, :, 0] - cop[:, 1] * force_g[:, :, 2]], axis=2) / f_z[:, None]
        shift = x[-2:] if fit_offset else np.zeros(2)
        parts = [(cop + shift - target).ravel()]
        jac_cop = np.zeros((2 * n, n_x))
        jac_cop[:, :n_groups] = d_cop.reshape(n_groups, -1).T
        if fit_offset:
            jac_cop[0::2, -2] = 1.0
            jac_cop[1::2, -1] = 1.0
        jacs = [jac_cop]
        if use_newton:
            total = x[i_total] if i_total is not None else 1.0
            norm = float(s @ fraction_sums)
            summed = np.einsum("g,gk->k", s, newton_g)
            per_kg = mass_kg / norm
            parts.append(f_weight * (per_kg * total * summed - f_meas))
            jac_newton = np.zeros((summed.size, n_x))
            jac_newton[:, :n_groups] = (f_weight * per_kg * total) * (
                newton_g - np.outer(fraction_sums, summed) / norm).T
            if i_total is not None:
                jac_newton[:, i_total] = f_weight * per_kg * summed
            jacs.append(jac_newton)
        parts.append(lam * (s - 1.0))
        jac_reg = np.zeros((n_groups, n_x))
        jac_reg[:, :n_groups] = lam * np.eye(n_groups)
        jacs.append(jac_reg)
        return np.concatenate(parts), np.vstack(jacs)

    lo = [MASS_SCALE_BOUNDS[0]] * n_groups + ([TOTAL_MASS_SCALE_BOUNDS[0]] if fit_total_mass else [])
    hi = [MASS_SCALE_BOUNDS[1]] * n_groups + ([TOTAL_MASS_SCALE_BOUNDS[1]] if fit_total_mass else [])
    if fit_offset:
        lo += [-COM_OFFSET_BOUND_M] * 2
        hi += [COM_OFFSET_BOUND_M] * 2
    x0 = np.ones(n_x)
    if fit_offset:
        x0[-2:] = 0.0
    x = bounded_least_squares(residual_and_jacobian, x0, np.array(lo), np.array(hi))
    return ScaleFit(factors=x[:n_groups], total_mass_factor=float(x[i_total]) if i_total is not None else 1.0,
                    com_offset_m=x[-2:].copy() if fit_offset else np.zeros(2))


def factors_at_bounds(fit: ScaleFit, groups: list[str]) -> list[str]:
    """Names of the factors within :data:`BOUND_TOLERANCE` of a bound ('total_mass' for the total)."""
    lo, hi = MASS_SCALE_BOUNDS
    tol = BOUND_TOLERANCE
    out = [g for g, v in zip(groups, fit.factors) if v <= lo + tol or v >= hi - tol]
    tlo, thi = TOTAL_MASS_SCALE_BOUNDS
    if fit.total_mass_factor != 1.0 and (fit.total_mass_factor <= tlo + tol or fit.total_mass_factor >= thi - tol):
        out.append("total_mass")
    if np.any(np.abs(fit.com_offset_m) >= COM_OFFSET_BOUND_M - 1e-4):
        out.append("com_offset")
    return out


def scaling_verdict(fit: ScaleFit, groups: list[str], cop_rms_before_m: float,
                    cop_rms_after_m: float) -> str | None:
    """Why the fitted scaling cannot be trusted, or None when it can.

    A factor at its bound says the fit wanted more than the bounds allow, so the model is missing
    something the factor only stands in for; a COP that does not improve by
    :data:`MIN_COP_IMPROVEMENT` says the factors were not needed for what they claim to explain.
    """
    reasons = []
    at = factors_at_bounds(fit, groups)
    if at:
        reasons.append(f"scale factors at their bounds: {', '.join(at)}")
    if not (cop_rms_after_m <= (1.0 - MIN_COP_IMPROVEMENT) * cop_rms_before_m):
        reasons.append(f"the COP fit did not improve by {MIN_COP_IMPROVEMENT:.0%} "
                       f"({1000 * cop_rms_before_m:.1f} -> {1000 * cop_rms_after_m:.1f} mm)")
    return "; ".join(reasons) or None
