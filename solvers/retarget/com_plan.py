"""A COM plan that a joint-PD robot can follow: the scaled human COM, made ZMP-feasible.

The paper makes the scaled human COM a HARD IK target. A person carries momentum through seat-off
that a PD-tracked robot does not have, so on real recordings that target asks for a ZMP far
outside the feet. This module turns the human COM into a target that is dynamically feasible by
construction (the paper's outlook: "additional constraints such as ZMP trajectory"):

- the height path ``z(t)`` is fixed first (the human's height changes, from the robot's own seated
  COM height, rising monotonically once off the seat, below the robot's straight-leg height, and
  smooth to the jerk);
- with ``z`` fixed the cart-table ZMP ``p = x - (z - z_floor) x'' / (z'' + g)`` is linear in the
  horizontal COM, so one QP per horizontal axis over the whole rise follows the human COM, keeps
  the ZMP inside the shrunk sole box after seat-off (and, on the seat too, never past the feet's
  far edge), pulls it toward the middle of the soles,
  keeps the capture point inside it too (the robot can always stop over its feet), penalises
  jerk, and starts and ends at rest;
- where no plan exists at the human's timing the same QP is solved on a slower clock: the smallest
  slow-down that is feasible is returned as ``time_scale``.

The function is pure: numpy arrays and small dataclasses in, a :class:`ComPlan` out.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.errors import InputError
from solvers.trajectory import pace

GRAVITY = GRAVITY_M_S2
# Tried in order; full speed first. Past 1.5x the motion no longer looks like the demonstration,
# but a slower plan that stands is still more useful than a fast one that falls.
TIME_SCALES: tuple[float, ...] = (1.0, 1.1, 1.2, 1.3, 1.4, 1.5, 1.75, 2.0, 2.5, 3.0)
# Set-up changes tried when no clock is slow enough (m): a chair and a foot placement are set to the
# centimetre, and past 20 cm it is another chair, not an adjustment.
REMEDY_STEPS_M: tuple[float, ...] = tuple(round(0.02 * k, 2) for k in range(1, 11))


@dataclass(frozen=True)
class SoleBox:
    """Axis-aligned bounds of the feet's support polygon on the floor (world, m)."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @staticmethod
    def from_polygon(polygon: np.ndarray) -> "SoleBox":
        p = np.asarray(polygon, float)
        return SoleBox(float(p[:, 0].min()), float(p[:, 0].max()), float(p[:, 1].min()),
                       float(p[:, 1].max()))

    def shrunk(self, margin_m: float) -> "SoleBox":
        mx = min(margin_m, 0.45 * (self.x_max - self.x_min))
        my = min(margin_m, 0.45 * (self.y_max - self.y_min))
        return SoleBox(self.x_min + mx, self.x_max - mx, self.y_min + my, self.y_max - my)

    def centre(self) -> np.ndarray:
        return np.array([0.5 * (self.x_min + self.x_max), 0.5 * (self.y_min + self.y_max)])

    def signed_margin(self, xy: np.ndarray) -> np.ndarray:
        """(N,) distance inside the box (m): > 0 inside, < 0 outside (the box's own L-inf measure)."""
        xy = np.atleast_2d(xy)
        return np.minimum.reduce([xy[:, 0] - self.x_min, self.x_max - xy[:, 0],
                                  xy[:, 1] - self.y_min, self.y_max - xy[:, 1]])


@dataclass(frozen=True)
class RobotSummary:
    """What the plan needs to know of the robot (world, m)."""

    seated_com_m: np.ndarray  # (3,) COM in the sitting posture
    standing_com_height_max_m: float  # highest COM the robot reaches with its feet where they are
    soles: SoleBox  # support of both feet once off the seat
    floor_z_m: float = 0.0


@dataclass(frozen=True)
class ComPlanSettings:
    """Weights are relative to 1 on following the reference COM (m^2 per frame)."""

    zmp_margin_m: float = 0.02  # the ZMP stays this far inside the sole box after seat-off
    zmp_centre_weight: float = 10.0  # pulls the ZMP toward the middle of the soles after seat-off
    jerk_weight: float = 1e-5  # on (m/s^3)^2
    height_jerk_weight: float = 1e-5
    height_below_max_m: float = 0.015  # straight knees are singular for the IK
    time_scales: tuple[float, ...] = TIME_SCALES


@dataclass
class ComPlan:
    """The COM target the IK tracks HARD, and how it was obtained."""

    com_target_m: np.ndarray  # (T,3) world
    zmp_m: np.ndarray  # (T,2) cart-table ZMP of the target
    zmp_margin_m: np.ndarray  # (T,) signed margin inside the unshrunk sole box; NaN while seated
    time_scale: float
    feasible: bool
    reason: str = ""
    tried: list[float] = field(default_factory=list)
    remedy: "Remedy | None" = None  # what would make an infeasible plan feasible

    @property
    def margin_min_m(self) -> float:
        m = self.zmp_margin_m[np.isfinite(self.zmp_margin_m)]
        return float(m.min()) if m.size else float("nan")


@dataclass(frozen=True)
class Remedy:
    """The smallest change of the set-up that the same planner finds feasible (m); None where no
    change up to the largest step tried is enough."""

    feet_back_m: float | None
    seat_higher_m: float | None
    time_scale: float  # the clock both were tried on

    def words(self) -> str:
        options = []
        if self.feet_back_m is not None:
            options.append(f"the feet {self.feet_back_m * 100:.0f} cm further back")
        if self.seat_higher_m is not None:
            options.append(f"a seat {self.seat_higher_m * 100:.0f} cm higher")
        if not options:
            return (f"neither the feet up to {REMEDY_STEPS_M[-1] * 100:.0f} cm further back nor a seat "
                    f"up to {REMEDY_STEPS_M[-1] * 100:.0f} cm higher would make it feasible")
        return f"it would plan {pace(self.time_scale)} with {' or '.join(options)}"


def reference_com(human_com_m: np.ndarray, robot: RobotSummary, sitting_frame: int,
                  seat_off_frame: int) -> np.ndarray:
    """The scaled human COM moved so that at the sitting frame it is the robot's own seated COM.

    The human sits elsewhere over the same seat; the robot follows the human's COM *changes*.
    Once off the seat the COM only rises (a human-like dip would sit the robot back down) and it
    stays below the robot's straight-leg height.
    """
    ref = np.asarray(human_com_m, float).copy()
    if ref.ndim != 2 or ref.shape[1] != 3 or not np.all(np.isfinite(ref)):
        raise InputError("the human COM must be a finite (T,3) array")
    f_sit = int(np.clip(sitting_frame, 0, len(ref) - 1))
    ref += robot.seated_com_m - ref[f_sit]
    so = int(np.clip(seat_off_frame, 0, len(ref) - 1))
    ref[so:, 2] = np.maximum.accumulate(ref[so:, 2])
    return ref


def _difference(n: int, order: int) -> np.ndarray:
    return np.diff(np.eye(n), order, axis=0)


def _first_derivative(n: int, dt: float) -> np.ndarray:
    """(n,n) central first difference; zero rows at the ends (the plan is at rest there)."""
    d1 = np.zeros((n, n))
    for i in range(1, n - 1):
        d1[i, i - 1], d1[i, i + 1] = -0.5, 0.5
    return d1 / dt


def _second_derivative(n: int, dt: float) -> np.ndarray:
    """(n,n) central second difference; one-sided rows at the ends (the plan is at rest there)."""
    d2 = np.zeros((n, n))
    for i in range(1, n - 1):
        d2[i, i - 1:i + 2] = (1.0, -2.0, 1.0)
    return d2 / dt**2


def _banded_gram(coeffs: np.ndarray, first_col: np.ndarray, n: int) -> np.ndarray:
    """(n,n) ``B^T B`` of a banded B whose row r holds ``coeffs[r, a]`` at column ``first_col[r] + a``.

    Summed band by band: the dense product costs O(n^3) and, on a loaded machine, waits on the BLAS
    thread pool for longer than the whole plan takes otherwise.
    """
    out = np.zeros((n, n))
    width = coeffs.shape[1]
    for a in range(width):
        for b in range(width):
            out[first_col + a, first_col + b] += coeffs[:, a] * coeffs[:, b]
    return out


def _banded_transpose_times(coeffs: np.ndarray, first_col: np.ndarray, n: int, v: np.ndarray) -> np.ndarray:
    """(n,) ``B^T v`` of the banded B of :func:`_banded_gram`."""
    out = np.zeros(n)
    for a in range(coeffs.shape[1]):
        out[first_col + a] += coeffs[:, a] * v
    return out


def _jerk_band(n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Band of the third difference over ``dt**3`` (rows as :func:`_difference` (n, 3))."""
    row = np.array([-1.0, 3.0, -3.0, 1.0]) / dt**3
    return np.tile(row, (n - 3, 1)), np.arange(n - 3)


def _second_difference_of(x: np.ndarray, dt: float) -> np.ndarray:
    """``_second_derivative(n, dt) @ x`` without the dense matrix."""
    out = np.zeros_like(x, dtype=float)
    out[1:-1] = (x[:-2] - 2.0 * x[1:-1] + x[2:]) / dt**2
    return out


def _first_difference_of(x: np.ndarray, dt: float) -> np.ndarray:
    """``_first_derivative(n, dt) @ x`` without the dense matrix."""
    out = np.zeros_like(x, dtype=float)
    out[1:-1] = 0.5 * (x[2:] - x[:-2]) / dt
    return out


def _rest_rows(n: int, pinned: set[int]) -> list[tuple[int, int]]:
    """At rest at both ends: the first and last three samples equal; a pair that is pinned already
    needs no equation."""
    return [(i, j) for i, j in ((0, 1), (1, 2), (n - 1, n - 2), (n - 2, n - 3))
            if not (i in pinned and j in pinned)]


def height_path(z_ref: np.ndarray, dt: float, z_max: float, settings: ComPlanSettings,
                fixed: dict[int, float] | None = None, seat_off: int | None = None) -> np.ndarray:
    """Jerk-regularised fit of the COM height, at rest at both ends, below ``z_max``, and never
    going down from ``seat_off`` on.

    ``fixed`` pins frames to given heights (for the seated phase the IK could reach). Off the seat
    nothing holds the buttock up: a COM that sinks sits the robot back down on the seat edge, and
    the jolt of that second contact tips it forward. The seated pass often ends leaning forward
    with the COM still sinking, and a jerk-smooth continuation of that would carry the sink past
    seat-off, so the rise is held to a height that only grows.
    """
    n = len(z_ref)
    z_ref = np.minimum(z_ref, z_max)
    if n < 8:
        return z_ref.copy()
    hess = np.eye(n) + settings.height_jerk_weight * _banded_gram(*_jerk_band(n, dt), n)
    grad = z_ref.copy()
    # At rest at both ends through a stiff penalty.
    for i, j in _rest_rows(n, set(fixed or ())):
        hess[i, i] += 1e8
        hess[j, j] += 1e8
        hess[i, j] -= 1e8
        hess[j, i] -= 1e8
    if not fixed:
        z = np.linalg.solve(hess, grad)
    else:
        # Pinned frames are eliminated, so they hold exactly: the IK tracks this height HARD.
        pinned = np.array(sorted(fixed))
        free = np.setdiff1d(np.arange(n), pinned)
        z = np.zeros(n)
        z[pinned] = [fixed[i] for i in pinned]
        rhs = grad[free] - hess[np.ix_(free, pinned)] @ z[pinned]
        z[free] = np.linalg.solve(hess[np.ix_(free, free)], rhs)
    if seat_off is not None and 0 < seat_off < n and \
            np.any(np.diff(z[seat_off - 1:]) < -HEIGHT_DESCENT_TOLERANCE_M):
        z = _rising_height_qp(z_ref, hess, fixed or {}, seat_off)
    return np.minimum(z, z_max)


# A sink smaller than this after seat-off is rounding, not a motion.
HEIGHT_DESCENT_TOLERANCE_M = 1e-6


def _rising_height_qp(z_ref: np.ndarray, hess: np.ndarray, fixed: dict[int, float],
                      seat_off: int) -> np.ndarray:
    """The height fit of :func:`height_path` with ``z[k+1] >= z[k]`` from the last seated frame on."""
    import placo

    n = len(z_ref)
    problem = placo.Problem()
    z = problem.add_variable(n)
    # 0.5 z'Hz - z_ref'z as a least-squares cost: H = L L' (H is positive definite).
    chol = np.linalg.cholesky(hess)
    cost = placo.Expression()
    cost.A = chol.T
    cost.b = np.zeros(n)
    problem.add_constraint(cost == np.linalg.solve(chol, z_ref)).configure("soft", 1.0)
    rise = placo.Expression()
    rise.A = _difference(n, 1)[seat_off - 1:]
    rise.b = np.zeros(n - seat_off)
    problem.add_constraint(rise >= np.zeros(n - seat_off))
    if fixed:
        idx = np.array(sorted(fixed))
        pinned = placo.Expression()
        pinned.A = np.eye(n)[idx]
        pinned.b = np.zeros(idx.size)
        problem.add_constraint(pinned == np.array([fixed[i] for i in idx]))
    problem.solve()
    return np.asarray(z.value, float).copy()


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
    for i, j in _rest_rows(n, set(pinned)):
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


def _solve_axis(ref: np.ndarray, h: np.ndarray, dt: float, lo: float, hi: float, centre: float,
                seat_off: int, settings: ComPlanSettings, fixed: dict[int, float] | None,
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
    z_dd = _second_difference_of(h, dt)
    lean = h / (z_dd + GRAVITY)
    omega = np.sqrt(GRAVITY / np.maximum(h, 1e-3))
    # placo's QP adds this Tikhonov term; the fast path adds the same so both have one optimum.
    regularisation = placo.Problem().regularization
    hess = (1.0 + regularisation) * np.eye(n) + settings.jerk_weight * _banded_gram(*_jerk_band(n, dt), n)
    grad = -np.asarray(ref, float)
    if after.size:
        # ZMP row i: x_i - lean_i (x_{i-1} - 2 x_i + x_{i+1}) / dt^2, with no second difference
        # at the ends. The band is laid out over one padding column each side, cut off after.
        c = np.where((after > 0) & (after < n - 1), lean[after] / dt**2, 0.0)
        band = np.stack([-c, 1.0 + 2.0 * c, -c], axis=1)
        # Best effort when no time scale is feasible: the bounds become a stiff centring cost, so
        # the returned plan shows how far outside the soles the ZMP has to go.
        weight = settings.zmp_centre_weight + (0.0 if hard else 1e3)
        hess += weight * _banded_gram(band, after, n + 2)[1:-1, 1:-1]
        grad -= weight * centre * _banded_transpose_times(band, after, n + 2, np.ones(after.size))[1:-1]
    eq = _axis_equalities(n, seat_off, fixed)
    x = _equality_qp(hess, grad, eq)
    if not hard or not after.size:
        return x
    zmp = x - lean * _second_difference_of(x, dt)
    capture = x + _first_difference_of(x, dt) / omega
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
                   seat_off: int, settings: ComPlanSettings, eq: _AxisEqualities,
                   far_side: int = 0) -> np.ndarray:
    """The axis QP with its hard ZMP and capture-point bounds, solved by placo."""
    import placo

    n = len(ref)
    z_dd = _second_derivative(n, dt) @ h
    h = h[:, None]
    zmp_map = np.eye(n) - (h / (z_dd[:, None] + GRAVITY)) * _second_derivative(n, dt)
    after = np.arange(seat_off, n)
    problem = placo.Problem()
    x = problem.add_variable(n)
    problem.add_constraint(x.expr() == ref).configure("soft", 1.0)
    jerk = placo.Expression()
    jerk.A = _difference(n, 3) / dt**3
    jerk.b = np.zeros(n - 3)
    problem.add_constraint(jerk == np.zeros(n - 3)).configure("soft", settings.jerk_weight)
    zmp = placo.Expression()
    zmp.A = zmp_map[after]
    zmp.b = np.zeros(after.size)
    problem.add_constraint(zmp == np.full(after.size, centre)).configure("soft", settings.zmp_centre_weight)
    # The capture point x + x'/omega stays inside too: off the seat the robot must always be able
    # to come to rest over its feet, since joint PD cannot carry momentum the way a person does
    # through seat-off.
    omega = np.sqrt(GRAVITY / np.maximum(h[:, 0], 1e-3))
    capture = placo.Expression()
    capture.A = (np.eye(n) + _first_derivative(n, dt) / omega[:, None])[after]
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
        for rows_map in (zmp_map, np.eye(n) + _first_derivative(n, dt) / omega[:, None]):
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


def cart_table_zmp(com_m: np.ndarray, dt: float, floor_z_m: float = 0.0) -> np.ndarray:
    """(T,2) cart-table ZMP of a COM path, with the same discretisation as the plan."""
    n = len(com_m)
    d2 = _second_derivative(n, dt)
    acc = d2 @ com_m
    h = com_m[:, 2] - floor_z_m
    scale = h / (acc[:, 2] + GRAVITY)
    return com_m[:, :2] - scale[:, None] * acc[:, :2]


def plan_com(human_com_m: np.ndarray, rate_hz: float, sitting_frame: int, seat_off_frame: int,
             robot: RobotSummary, settings: ComPlanSettings = ComPlanSettings(),
             seated_com_m: np.ndarray | None = None, time_scales: tuple[float, ...] | None = None,
             suggest: bool = True) -> ComPlan:
    """The feasible COM target over the clip's frames, at the smallest feasible slow-down.

    ``seated_com_m`` (S,3), if given, pins the first S frames to a COM the seated robot is known to
    reach (the IK's seat-aware pass); the plan then starts from exactly there. Where no clock is
    slow enough, ``suggest`` also finds what set-up change would plan (``ComPlan.remedy``).
    """
    if not np.isfinite(rate_hz) or rate_hz <= 0:
        raise InputError(f"clip rate must be a positive number, got {rate_hz!r}")
    n = len(human_com_m)
    if n < 8:
        raise InputError(f"the clip has {n} frames; a COM plan needs at least 8")
    ref = reference_com(human_com_m, robot, sitting_frame, seat_off_frame)
    so = int(np.clip(seat_off_frame, 1, n - 1))
    z_max = robot.standing_com_height_max_m - settings.height_below_max_m
    # The robot starts in its sitting posture: the plan starts exactly at its seated COM.
    fixed_xyz = (np.asarray(robot.seated_com_m, float)[None] if seated_com_m is None
                 else np.asarray(seated_com_m, float))
    scales = tuple(time_scales if time_scales is not None else settings.time_scales)
    forward = forward_axis(robot)
    tried: list[float] = []
    for scale in scales:
        tried.append(scale)
        dt = scale / rate_hz
        com = _plan_at(ref, dt, so, robot.soles, z_max, robot.floor_z_m, settings, fixed_xyz, hard=True,
                       forward=forward)
        if com is not None:
            return _finish(com, dt, so, robot, scale, True, tried)
    scale = scales[-1]
    dt = scale / rate_hz
    com = _plan_at(ref, dt, so, robot.soles, z_max, robot.floor_z_m, settings, fixed_xyz, hard=False,
                   forward=forward)
    assert com is not None
    plan = _finish(com, dt, so, robot, scale, False, tried)
    worst = int(np.nanargmin(np.where(np.isfinite(plan.zmp_margin_m), plan.zmp_margin_m, np.inf)))
    plan.reason = (f"no COM path keeps the ZMP {settings.zmp_margin_m * 100:.0f} cm inside the soles"
                   f" even {scale:g}x slower: at best it leaves them by "
                   f"{-min(plan.margin_min_m, 0) * 100:.1f} cm at frame {worst}")
    if suggest:
        plan.remedy = what_would_plan(ref, dt, so, robot, settings, fixed_xyz, scale)
        plan.reason += f"; {plan.remedy.words()}"
    return plan


def forward_axis(robot: RobotSummary) -> tuple[int, float]:
    """The floor axis (0 x, 1 y) and sign along which the seated COM must travel to the soles."""
    travel = robot.soles.centre() - np.asarray(robot.seated_com_m, float)[:2]
    axis = int(np.argmax(np.abs(travel)))
    return axis, float(np.sign(travel[axis]) or 1.0)


def feet_moved_back(robot: RobotSummary, distance_m: float) -> RobotSummary:
    """The same robot with its feet ``distance_m`` closer to the seat (the seated COM stays)."""
    axis, sign = forward_axis(robot)
    shift = np.zeros(2)
    shift[axis] = -sign * distance_m
    b = robot.soles
    soles = SoleBox(b.x_min + shift[0], b.x_max + shift[0], b.y_min + shift[1], b.y_max + shift[1])
    return RobotSummary(robot.seated_com_m, robot.standing_com_height_max_m, soles, robot.floor_z_m)


def what_would_plan(ref: np.ndarray, dt: float, so: int, robot: RobotSummary, settings: ComPlanSettings,
                    fixed_xyz: np.ndarray | None, time_scale: float) -> Remedy:
    """The smallest foot move toward the seat, and separately the smallest seat raise, for which the
    same QP finds a plan on the ``time_scale`` clock.

    A higher seat lifts the seated COM (and with it the whole reference, which follows the human's
    COM changes from there) by the same height; the standing height and the feet stay. Both are
    answers of the cart-table planner: the IK still has to reach the posture they imply.
    """
    def feasible(r: RobotSummary, lift_m: float) -> bool:
        lifted = ref + np.array([0.0, 0.0, lift_m])
        fixed = None if fixed_xyz is None else fixed_xyz + np.array([0.0, 0.0, lift_m])
        z_max = r.standing_com_height_max_m - settings.height_below_max_m
        if lifted[0, 2] >= z_max:
            return False
        return _plan_at(lifted, dt, so, r.soles, z_max, r.floor_z_m, settings, fixed,
                        hard=True, forward=forward) is not None

    forward = forward_axis(robot)  # the seat stays behind the feet however far they move

    back = smallest_step(lambda d: feasible(feet_moved_back(robot, d), 0.0))
    higher = smallest_step(lambda h: feasible(robot, h))
    return Remedy(feet_back_m=back, seat_higher_m=higher, time_scale=time_scale)


def smallest_step(works: Callable[[float], bool], steps: tuple[float, ...] = REMEDY_STEPS_M
                  ) -> float | None:
    """The first of ``steps`` for which ``works``, by bisection. It assumes that a larger change
    (feet nearer the seated COM, a higher seat) never undoes what a smaller one made work."""
    if not works(steps[-1]):
        return None
    lo, hi = -1, len(steps) - 1  # steps[hi] works; steps[lo] is not known to
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if works(steps[mid]):
            hi = mid
        else:
            lo = mid
    return steps[hi]


def _plan_at(ref: np.ndarray, dt: float, so: int, soles: SoleBox, z_max: float,
             floor_z: float, settings: ComPlanSettings, fixed_xyz: np.ndarray | None, hard: bool,
             forward: tuple[int, float]) -> np.ndarray | None:
    """The COM plan on one clock (None: the hard bounds cannot hold). ``forward`` is the floor
    axis and sign from the seat to the feet (:func:`forward_axis`)."""
    n = len(ref)
    box, centre = soles.shrunk(settings.zmp_margin_m), soles.centre()
    fixed_z = None if fixed_xyz is None else {i: float(fixed_xyz[i, 2]) for i in range(len(fixed_xyz))}
    z = height_path(ref[:, 2], dt, z_max, settings, fixed_z, seat_off=so)
    out = np.zeros((n, 3))
    out[:, 2] = z
    bounds = ((box.x_min, box.x_max, centre[0]), (box.y_min, box.y_max, centre[1]))
    for axis, (lo, hi, c) in enumerate(bounds):
        fixed = None if fixed_xyz is None else {i: float(fixed_xyz[i, axis]) for i in range(len(fixed_xyz))}
        far_side = int(forward[1]) if axis == forward[0] else 0
        try:
            out[:, axis] = _solve_axis(ref[:, axis], z - floor_z, dt, lo, hi, c, so, settings, fixed,
                                       hard, far_side)
        except RuntimeError:
            if hard:
                return None
            raise
    return out


def _finish(com: np.ndarray, dt: float, so: int, robot: RobotSummary, scale: float, feasible: bool,
            tried: list[float]) -> ComPlan:
    zmp = cart_table_zmp(com, dt, robot.floor_z_m)
    margin = np.full(len(com), np.nan)
    margin[so:] = robot.soles.signed_margin(zmp[so:])
    return ComPlan(com_target_m=com, zmp_m=zmp, zmp_margin_m=margin, time_scale=scale,
                   feasible=feasible, tried=list(tried))


__all__ = ["ComPlan", "ComPlanSettings", "Remedy", "RobotSummary", "SoleBox", "plan_com", "reference_com",
           "what_would_plan", "feet_moved_back",
           "height_path", "cart_table_zmp", "TIME_SCALES"]
