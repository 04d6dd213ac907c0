"""A COM plan that a joint-PD robot can follow: the scaled human COM, made ZMP-feasible.

The paper makes the scaled human COM a HARD IK target. A person carries momentum through seat-off
that a PD-tracked robot does not have, so on real recordings that target asks for a ZMP far
outside the feet. This module turns the human COM into a target that is dynamically feasible by
construction (the paper's outlook: "additional constraints such as ZMP trajectory"):

- the height path ``z(t)`` is fixed first (the human's height changes, from the robot's own seated
  COM height, rising monotonically once off the seat, below the robot's straight-leg height, and
  smooth to the jerk);
- with ``z`` fixed the cart-table ZMP ``p = x - (z - z_floor) x'' / (z'' + g)`` is linear in the
  horizontal COM, so one QP per horizontal axis over the whole rise (solvers.retarget.com_axis_qp)
  follows the human COM, keeps the ZMP inside the shrunk sole box after seat-off (and, on the
  seat too, never past the feet's far edge), pulls it toward the middle of the soles, keeps the
  capture point inside it too (the robot can always stop over its feet), penalises jerk, and
  starts and ends at rest;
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
from solvers.retarget.com_axis_qp import solve_axis
from solvers.retarget.finite_differences import (banded_gram, difference, jerk_band, rest_rows,
                                                 second_derivative, second_difference_of)
from solvers.trajectory import pace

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
    # Off the seat the feet carry at least this share of the weight: the height never decelerates
    # faster than (1 - share) g, so the soles stay loaded and keep their ankle torque (0: only
    # that the feet do not have to pull on the floor).
    min_feet_load_share: float = 0.5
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
    hess = np.eye(n) + settings.height_jerk_weight * banded_gram(*jerk_band(n, dt), n)
    grad = z_ref.copy()
    # At rest at both ends through a stiff penalty.
    for i, j in rest_rows(n, set(fixed or ())):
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
    if seat_off is not None and 0 < seat_off < n - 2:
        decel_max = (1.0 - settings.min_feet_load_share) * GRAVITY_M_S2
        if np.any(np.diff(z[seat_off - 1:]) < -HEIGHT_DESCENT_TOLERANCE_M):
            z = _rising_height_qp(z_ref, settings.height_jerk_weight, fixed or {}, seat_off, dt)
        # A fit clipped at z_max stops where it meets it; where it would stop harder than the feet
        # can brake it, they would have to pull on the floor: only then is z_max a bound of the
        # fit, with the braking. A plan that needs neither is left as the fit makes it.
        if np.any(second_difference_of(np.minimum(z, z_max), dt)[seat_off:-1] < -decel_max):
            z = _rising_height_qp(z_ref, settings.height_jerk_weight, fixed or {}, seat_off, dt,
                                  (z_max, decel_max))
    return np.minimum(z, z_max)


# A sink smaller than this after seat-off is rounding, not a motion.
HEIGHT_DESCENT_TOLERANCE_M = 1e-6


def _rising_height_qp(z_ref: np.ndarray, jerk_weight: float, fixed: dict[int, float], seat_off: int,
                      dt: float, braked: tuple[float, float] | None = None) -> np.ndarray:
    """The height fit of :func:`height_path` with ``z[k+1] >= z[k]`` from the last seated frame on,
    and, with ``braked = (z_max, decel_max_m_s2)``, off the seat ``z <= z_max`` and
    ``z'' >= -decel_max_m_s2`` too (the feet keep their load).

    Pinned frames and the frames held at rest at both ends are substituted out, and a bound that
    they leave repeated or empty is dropped: the dual active-set solver fails on linearly
    dependent active constraints, and a stiff penalty for the rest would make it ill-conditioned."""
    import placo

    n = len(z_ref)
    column, z_known = _height_unknowns(n, fixed)  # z = v[column] (column >= 0), else z_known
    n_unknown = int(column.max()) + 1
    unknown = np.flatnonzero(column >= 0)

    def rows_of(full_rows: np.ndarray, target: np.ndarray, dedupe: bool = True
                ) -> tuple[placo.Expression, np.ndarray]:
        """``full_rows @ z - target`` over the unknown heights, without the rows the known
        frames fix already (and, with ``dedupe``, without repeats)."""
        a = np.zeros((len(full_rows), n_unknown))
        np.add.at(a.T, column[unknown], full_rows[:, unknown].T)
        b = full_rows @ z_known - target
        keep = np.any(a != 0.0, axis=1)
        if dedupe:
            seen: set[bytes] = set()
            for i in np.flatnonzero(keep):
                row = np.append(a[i], b[i]).tobytes()
                keep[i] = row not in seen
                seen.add(row)
        expr = placo.Expression()
        expr.A = a[keep]
        expr.b = b[keep]
        return expr, keep

    problem = placo.Problem()
    heights = problem.add_variable(n_unknown)
    fit, _ = rows_of(np.vstack([np.eye(n), np.sqrt(jerk_weight) * difference(n, 3) / dt**3]),
                     np.concatenate([z_ref, np.zeros(n - 3)]), dedupe=False)
    problem.add_constraint(fit == np.zeros(fit.rows())).configure("soft", 1.0)
    bounds = [(difference(n, 1)[seat_off - 1:], 0.0)]
    if braked is not None:
        z_max, decel_max_m_s2 = braked
        bounds += [(-np.eye(n)[seat_off:], -z_max), (second_derivative(n, dt)[seat_off:n - 1], -decel_max_m_s2)]
    for full_rows, lower in bounds:
        expr, keep = rows_of(full_rows, np.full(len(full_rows), lower))
        if keep.any():
            problem.add_constraint(expr >= np.zeros(int(keep.sum())))
    problem.solve()
    z = z_known.copy()
    z[unknown] = np.asarray(heights.value, float)[column[unknown]]
    return z


def _height_unknowns(n: int, fixed: dict[int, float]) -> tuple[np.ndarray, np.ndarray]:
    """``(column, z_known)``: each frame's unknown height ``v[column]`` (-1: known, ``z_known``),
    the pinned frames known, and the first and last three frames each one unknown (at rest)."""
    group = np.arange(n)
    for i, j in ((1, 0), (2, 1), (n - 2, n - 1), (n - 3, n - 2)):
        if i not in fixed:  # a pinned frame keeps its own height
            group[i] = group[j]
    known = {int(i): float(z) for i, z in fixed.items()}  # pinned frames are their own group
    unknowns = sorted(set(group.tolist()) - set(known))
    index = {g: c for c, g in enumerate(unknowns)}
    column = np.full(n, -1)
    z_known = np.zeros(n)
    for k in range(n):
        g = int(group[k])
        if g in known:
            z_known[k] = known[g]
        else:
            column[k] = index[g]
    return column, z_known


def cart_table_zmp(com_m: np.ndarray, dt: float, floor_z_m: float = 0.0) -> np.ndarray:
    """(T,2) cart-table ZMP of a COM path, with the same discretisation as the plan."""
    n = len(com_m)
    d2 = second_derivative(n, dt)
    acc = d2 @ com_m
    h = com_m[:, 2] - floor_z_m
    scale = h / (acc[:, 2] + GRAVITY_M_S2)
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
            out[:, axis] = solve_axis(ref[:, axis], z - floor_z, dt, lo, hi, c, so, settings, fixed,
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
