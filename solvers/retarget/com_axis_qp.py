"""One horizontal axis of the COM plan: the QP that keeps the cart-table ZMP and the capture point
inside the soles.

With the COM height ``h`` above the floor fixed (solvers.retarget.com_plan.height_path), the
cart-table ZMP ``p = x - h x'' / (h'' + g)`` and the capture point ``x + x' / omega`` are linear
in the horizontal COM ``x`` of one axis. The QP over the whole clip follows the reference COM,
penalises jerk and pulls the ZMP toward the middle of the soles after seat-off; it holds both
points between the bounds ``lo`` and ``hi`` after seat-off, and behind the feet's far edge on the
seat (:func:`_seated_rows`); it starts and ends at rest and keeps the frames pinned to what the
seated pass reached. ``solve_axis`` solves it as a banded linear system where no bound binds,
and with placo's QP where one does.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.retarget.finite_differences import (banded_gram, banded_transpose_times, difference,
                                                 first_derivative, first_difference_of, jerk_band, rest_rows,
                                                 second_derivative, second_difference_of)


class AxisWeights(Protocol):
    """The weights the axis QP reads (``ComPlanSettings`` has them), relative to 1 on following the
    reference COM (m^2 per frame)."""

    @property
    def jerk_weight(self) -> float: ...  # on (m/s^3)^2

    @property
    def zmp_centre_weight(self) -> float: ...  # on the ZMP's distance from the soles' middle, after seat-off


@dataclass(frozen=True)
class _AxisEqualities:
    """The axis QP's hard equations ``rows x = rhs`` besides the pinned frames ``fixed``."""

    rows: np.ndarray  # (m,n)
    rhs: np.ndarray  # (m,)
    fixed: dict[int, float]


def _axis_equalities(n: int, seat_off: int, fixed: dict[int, float] | None) -> _AxisEqualities:
    pinned = dict(fixed or {})
    rows: list[np.ndarray] = []
    rhs: list[float] = []
    for i, j in rest_rows(n, set(pinned)):
        r = np.zeros(n)
        r[i], r[j] = 1.0, -1.0
        rows.append(r)
        rhs.append(0.0)
    if _continues_seated_path(n, seat_off, pinned):
        # The COM leaves the seat with the velocity and acceleration the seated phase gave it:
        # the first free frame continues the pinned path with zero jerk.
        s0 = seat_off
        r = np.zeros(n)
        r[s0] = 1.0
        rows.append(r)
        rhs.append(3 * pinned[s0 - 1] - 3 * pinned[s0 - 2] + pinned[s0 - 3])
    return _AxisEqualities(np.array(rows).reshape(len(rows), n), np.array(rhs), pinned)


def _continues_seated_path(n: int, seat_off: int, fixed: dict[int, float]) -> bool:
    """Whether the first free frame is fixed too, by continuing the pinned seated path."""
    return len(fixed) >= 3 and max(fixed) + 1 == seat_off < n


def _equality_qp(hess: np.ndarray, grad: np.ndarray, eq: _AxisEqualities) -> np.ndarray:
    """argmin ``0.5 x'Hx + g'x`` subject to ``eq``: pinned frames eliminated, the rest by KKT."""
    n = len(grad)
    pinned = np.array(sorted(eq.fixed), dtype=int)
    free = np.setdiff1d(np.arange(n), pinned)
    x = np.zeros(n)
    x[pinned] = [eq.fixed[i] for i in pinned]
    g_free = grad[free] + hess[np.ix_(free, pinned)] @ x[pinned]
    e_free = eq.rows[:, free]
    e_rhs = eq.rhs - eq.rows[:, pinned] @ x[pinned]
    nf, m = len(free), len(e_rhs)
    kkt = np.zeros((nf + m, nf + m))
    kkt[:nf, :nf] = hess[np.ix_(free, free)]
    kkt[:nf, nf:] = e_free.T
    kkt[nf:, :nf] = e_free
    x[free] = np.linalg.solve(kkt, np.concatenate([-g_free, e_rhs]))[:nf]
    return x


# The fast path counts the hard bounds as inactive only this far inside them (m): closer, the QP
# solver decides.
INACTIVE_BOUND_MARGIN_M = 1e-9


def solve_axis(ref: np.ndarray, h: np.ndarray, dt: float, lo: float, hi: float, centre: float,
               seat_off: int, settings: AxisWeights, fixed: dict[int, float] | None,
               hard: bool, far_side: int = 0) -> np.ndarray:
    """One horizontal axis of the QP, given the COM height ``h`` above the floor (T,). Raises
    RuntimeError when the hard ZMP bounds cannot hold.

    ``far_side`` (+1: ``hi``, -1: ``lo``, 0: neither) is the bound on the far side of the feet
    from the seat, which holds on the seat too (:func:`_seated_rows`).

    The costs and equations alone make a banded linear system. When its solution keeps the ZMP
    and the capture point strictly inside the bounds, it is the QP's unique optimum; placo's QP,
    five to twenty times slower at these sizes, runs only when a bound binds (the centring cost
    keeps the ZMP well inside the soles on the clips the plan was tuned on).
    """
    import placo

    n = len(ref)
    after = np.arange(seat_off, n)
    z_dd = second_difference_of(h, dt)
    lean = h / (z_dd + GRAVITY_M_S2)
    omega = np.sqrt(GRAVITY_M_S2 / np.maximum(h, 1e-3))
    # placo's QP adds this Tikhonov term; the fast path adds the same so both have one optimum.
    regularisation = placo.Problem().regularization
    hess = (1.0 + regularisation) * np.eye(n) + settings.jerk_weight * banded_gram(*jerk_band(n, dt), n)
    grad = -np.asarray(ref, float)
    if after.size:
        # ZMP row i: x_i - lean_i (x_{i-1} - 2 x_i + x_{i+1}) / dt^2, with no second difference
        # at the ends. The band is laid out over one padding column each side, cut off after.
        c = np.where((after > 0) & (after < n - 1), lean[after] / dt**2, 0.0)
        band = np.stack([-c, 1.0 + 2.0 * c, -c], axis=1)
        # Best effort when no time scale is feasible: the bounds become a stiff centring cost, so
        # the returned plan shows how far outside the soles the ZMP has to go.
        weight = settings.zmp_centre_weight + (0.0 if hard else 1e3)
        hess += weight * banded_gram(band, after, n + 2)[1:-1, 1:-1]
        grad -= weight * centre * banded_transpose_times(band, after, n + 2, np.ones(after.size))[1:-1]
    eq = _axis_equalities(n, seat_off, fixed)
    x = _equality_qp(hess, grad, eq)
    if not hard or not after.size:
        return x
    zmp = x - lean * second_difference_of(x, dt)
    capture = x + first_difference_of(x, dt) / omega
    inside = np.concatenate([zmp[after], capture[after]])
    seated = _seated_rows(n, seat_off, eq.fixed) if far_side else np.zeros(0, int)
    beyond = far_side * (np.concatenate([zmp[seated], capture[seated]]) - (hi if far_side > 0 else lo))
    if np.all(inside > lo + INACTIVE_BOUND_MARGIN_M) and np.all(inside < hi - INACTIVE_BOUND_MARGIN_M) \
            and np.all(beyond < -INACTIVE_BOUND_MARGIN_M):
        return x
    return _solve_axis_qp(ref, h, dt, lo, hi, centre, seat_off, settings, eq, far_side)


def _seated_rows(n: int, seat_off: int, fixed: dict[int, float]) -> np.ndarray:
    """The frames before seat-off whose ZMP row has a free sample.

    On the seat the ZMP may lie between the seat and the feet, since the seat carries part of the
    weight, but never beyond the feet's far edge: nothing is there to push back. A plan bounded
    only from seat-off can brake the COM in the frames just before it and put the ZMP past the
    toes there, where a joint-PD robot has already left the seat.

    Frames pinned to what the seated pass reached are left out: that pass tracks the first,
    bounded plan, and the second difference of its COM is dominated by the IK's frame-to-frame
    jitter (0.1-1 mm zigzags read as a ZMP tens of cm away on a COM that is at rest).
    """
    determined = set(fixed)
    if _continues_seated_path(n, seat_off, fixed):
        determined.add(seat_off)
    rows = [i for i in range(1, min(seat_off, n - 1))
            if not {i - 1, i, i + 1} <= determined]
    return np.array(rows, dtype=int)


def _solve_axis_qp(ref: np.ndarray, h: np.ndarray, dt: float, lo: float, hi: float, centre: float,
                   seat_off: int, settings: AxisWeights, eq: _AxisEqualities,
                   far_side: int = 0) -> np.ndarray:
    """The axis QP with its hard ZMP and capture-point bounds, solved by placo."""
    import placo

    n = len(ref)
    z_dd = second_derivative(n, dt) @ h
    h = h[:, None]
    zmp_map = np.eye(n) - (h / (z_dd[:, None] + GRAVITY_M_S2)) * second_derivative(n, dt)
    after = np.arange(seat_off, n)
    problem = placo.Problem()
    x = problem.add_variable(n)
    problem.add_constraint(x.expr() == ref).configure("soft", 1.0)
    jerk = placo.Expression()
    jerk.A = difference(n, 3) / dt**3
    jerk.b = np.zeros(n - 3)
    problem.add_constraint(jerk == np.zeros(n - 3)).configure("soft", settings.jerk_weight)
    zmp = placo.Expression()
    zmp.A = zmp_map[after]
    zmp.b = np.zeros(after.size)
    problem.add_constraint(zmp == np.full(after.size, centre)).configure("soft", settings.zmp_centre_weight)
    # The capture point x + x'/omega stays inside too: off the seat the robot must always be able
    # to come to rest over its feet, since joint PD cannot carry momentum the way a person does
    # through seat-off.
    omega = np.sqrt(GRAVITY_M_S2 / np.maximum(h[:, 0], 1e-3))
    capture = placo.Expression()
    capture.A = (np.eye(n) + first_derivative(n, dt) / omega[:, None])[after]
    capture.b = np.zeros(after.size)
    problem.add_constraint(zmp <= np.full(after.size, hi))
    problem.add_constraint(zmp >= np.full(after.size, lo))
    problem.add_constraint(capture <= np.full(after.size, hi))
    problem.add_constraint(capture >= np.full(after.size, lo))
    seated = _seated_rows(n, seat_off, eq.fixed) if far_side else np.zeros(0, int)
    if seated.size:
        # On the seat, the far side of the feet only (see _seated_rows).
        sign = float(far_side)
        bound = np.full(seated.size, sign * (hi if far_side > 0 else lo))
        for rows_map in (zmp_map, np.eye(n) + first_derivative(n, dt) / omega[:, None]):
            far = placo.Expression()
            far.A = sign * rows_map[seated]
            far.b = np.zeros(seated.size)
            problem.add_constraint(far <= bound)
    if len(eq.rhs):
        rows = placo.Expression()
        rows.A = eq.rows
        rows.b = np.zeros(len(eq.rhs))
        problem.add_constraint(rows == eq.rhs)
    if eq.fixed:
        idx = np.array(sorted(eq.fixed))
        pin_expr = placo.Expression()
        pin_expr.A = np.eye(n)[idx]
        pin_expr.b = np.zeros(idx.size)
        problem.add_constraint(pin_expr == np.array([eq.fixed[i] for i in idx]))
    problem.solve()
    return np.asarray(x.value, float).copy()


__all__ = ["AxisWeights", "INACTIVE_BOUND_MARGIN_M", "solve_axis"]
