"""The plan of a clip around the per-frame IK (solvers.retarget.retargeter): the COM plan and its
seated pass, the solve over every frame, the pre-run checks on the result, and a slower plan when
a check refuses one.

The COM target is solvers.retarget.com_plan.plan_com: ZMP-feasible, on the slowest clock it
needs. Its seated phase must be reachable with the pelvis on the seat, so the plan is first
tracked SOFT through the seat phase, then re-planned with the seated COM pinned to what that pass
reached. The checks, each on the planner's own model (never the simulated true robot): the
multibody ZMP preview and the pivot model (``tipping``), the floor (``floor_clearance``), the
joint PD with the feet held (``held_feet``), its delay margin (``pd_stability``) and the free
rehearsal (``rehearsal``).

Each function takes the clip's ``Retargeter`` (solvers.retarget.retargeter, the per-frame IK,
which calls into this module and is not imported by it: its annotations here are names only).
The plan state kept on it between solves is the plan, the settings it was made with
(``_plan_key``) and the faster plans refused so far (``RefusedPlans``).
"""
from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pinocchio as pin

from solvers.geometry import signed_distance_inside
from solvers.retarget.centroidal import CentroidalPath, centroidal_path
from solvers.retarget.com_plan import ComPlan, RobotSummary, SoleBox, plan_com
from solvers.retarget.check_terms import (FLOOR, HELD_FEET, PD_DELAY, REHEARSAL, TIPPING, CheckContext,
                                          evaluate_checks)
from solvers.retarget.result import RetargetResult
from solvers.retarget.solved_frames import joint_speed_ratio, trajectory
from solvers.retarget.tasks.com import SEATED_PASS_WEIGHT
from solvers.trajectory import RobotTrajectory, pace

Progress = Callable[[int, int], None]
log = logging.getLogger("solvers.retarget.retargeter")
SEAT_PHASE_MARGIN_S = 0.15


@dataclass
class RefusedPlans:
    """The faster plans a solve refused, by the check that refused each (``check_terms``' names),
    each as (time scale, what the check found: the edge it tipped on, the body in the floor, ...),
    fastest first. Plans at ``scale`` or faster are not planned again (None: none was refused)."""

    scale: float | None = None
    by_check: dict[str, tuple[tuple[float, str], ...]] = field(default_factory=dict)
    # Faster plans that passed every check, but whose rehearsal stood on the edge of its feet (time
    # scale, the share of the stance with the COP 1 cm inside them, in words), fastest first.
    edge: tuple[tuple[float, str], ...] = ()

    def at(self, check: str) -> tuple[tuple[float, str], ...]:
        """The plans the check named ``check`` refused."""
        return self.by_check.get(check, ())

    @property
    def count(self) -> int:
        """How many plans were refused: the next pass is pass ``count + 1``."""
        return sum(len(refused) for refused in self.by_check.values()) + len(self.edge)

    def refuse(self, result: RetargetResult) -> str:
        """Record ``result``'s plan under the first check that refused it; the words why."""
        check = result.refusal()
        assert check is not None and check.slower_may_cure
        self.scale = result.time_scale
        self.by_check[check.name] = self.at(check.name) + ((result.time_scale, check.found),)
        return check.brief

    def stood_on_edge(self, result: RetargetResult) -> str:
        """Record ``result``'s plan as one whose rehearsal stood on the edge of its feet; the words."""
        assert result.rehearsal is not None and result.rehearsal.cop_inside_fraction is not None
        self.scale = result.time_scale
        # Floored, so a share just under the bar never reads as the bar itself.
        self.edge += ((result.time_scale, f"{int(100 * result.rehearsal.cop_inside_fraction)} %"),)
        return result.rehearsal.edge_warning()

    def keep_faster_than(self, time_scale: float) -> None:
        """Forget the plans slower than ``time_scale``: the search went back to a faster one."""
        self.by_check = {name: tuple(r for r in refused if r[0] < time_scale - 1e-9)
                         for name, refused in self.by_check.items()}
        self.edge = tuple(r for r in self.edge if r[0] < time_scale - 1e-9)


def _settings_key(rt: "Retargeter") -> tuple:
    return (rt.settings.com_mode, tuple(sorted(rt.marker_weights.items())))


def plan_is_stale(rt: "Retargeter") -> bool:
    """The COM mode or a marker weight changed since the last plan (or none was made)."""
    return _settings_key(rt) != rt._plan_key


def ensure_plan(rt: "Retargeter") -> None:
    """(Re)plan when the COM mode or a marker weight changed since the last plan: the seated
    phase of the plan is what the seat-aware pass reached with those weights."""
    key = _settings_key(rt)
    if key == rt._plan_key:
        return
    rt._plan_key = key
    rt.q_seated = np.zeros((0, rt.robot.model.nq))
    if rt.settings.com_mode == "off":
        # Markers only: no COM in any pass. The reference is kept for display only.
        rt.plan = None
        rt.set_time_scale(rt.time_scale if rt.fixed_time_scale is None else rt.fixed_time_scale)
        rt.com_target = rt.com_human_robot.copy()
    else:
        rt.plan = plan_com_for(rt)
        rt.com_target = rt.plan.com_target_m


def time_scales(rt: "Retargeter") -> tuple[float, ...]:
    """The clocks the next plan may take: the fixed one, else those slower than every refused plan."""
    if rt.fixed_time_scale is not None:
        return (float(rt.fixed_time_scale),)
    if rt.refused.scale is None:
        return rt.plan_settings.time_scales
    return tuple(s for s in rt.plan_settings.time_scales if s > rt.refused.scale + 1e-9)


def robot_summary(rt: "Retargeter") -> RobotSummary:
    """What the COM plan needs of this robot, from the IK model in its sitting posture."""
    rt.robot.state.q = rt.q_sit.copy()
    rt.robot.update_kinematics()
    soles = np.array([rt.robot.get_T_world_frame(f)[:3, 3] for f in rt.desc.sole_frames])
    floor_z = float(soles[:, 2].mean())
    return RobotSummary(seated_com_m=rt.robot.com_world().copy(),
                        standing_com_height_max_m=floor_z + robot_max_com_z(rt),
                        soles=SoleBox.from_polygon(rt.desc.support_polygon(soles)),
                        floor_z_m=floor_z)


def robot_max_com_z(rt: "Retargeter") -> float:
    """COM height of the IK model standing straight with the feet where they are."""
    model = rt.robot.model
    data = model.createData()
    q = pin.neutral(model)
    pin.framesForwardKinematics(model, data, q)
    soles = [data.oMf[model.getFrameId(f)].translation for f in rt.desc.sole_frames]
    return float(pin.centerOfMass(model, data, q)[2] - np.mean([s[2] for s in soles]))


def plan_com_for(rt: "Retargeter") -> ComPlan:
    """The feasible COM plan (com_plan.plan_com), made consistent with the seat.

    A human-like COM path during trunk flexion is not always reachable with the pelvis on the
    seat, so the first plan is tracked SOFT through the seated phase with the seat as planned;
    the second plan pins the seated phase to what that pass reached and re-plans the rest.
    """
    summary = robot_summary(rt)
    # The robot starts every clip in its sitting posture: that is where the plan starts too.
    f_sit = 0
    human = rt.com_human_robot
    scales = time_scales(rt)
    # This first plan is always re-planned below: what would make it feasible is asked there.
    plan = plan_com(human, rt.clip_rate_hz, f_sit, rt.seat_off_frame, summary,
                    rt.plan_settings, time_scales=scales, suggest=False)
    # Pin the seated phase to what the seat pass reached at the plan's clock; once more if
    # pinning it asked for a slower clock, since the seat pass depends on it.
    for _ in range(2):
        scale = plan.time_scale
        rt.set_time_scale(scale)
        reached = seated_pass(rt, plan.com_target_m)
        plan = plan_com(human, rt.clip_rate_hz, f_sit, rt.seat_off_frame, summary,
                        rt.plan_settings, seated_com_m=reached[: rt.seat_off_frame],
                        time_scales=tuple(s for s in scales if s >= scale))
        if plan.time_scale == scale:
            break
    rt.set_time_scale(plan.time_scale)
    rt.robot.state.q = rt.q_sit.copy()
    rt.robot.update_kinematics()
    rt.com.configure(rt.settings.com_mode)
    return plan


def seat_phase_end(rt: "Retargeter") -> int:
    """Last frame planned by the seat-aware pass: seat-off, the release, and a short margin."""
    extra = int(round(SEAT_PHASE_MARGIN_S * rt.rate_hz))
    return min(rt.n_frames - 1, rt.seat_off_frame + rt.release_frames() + extra)


def seated_pass(rt: "Retargeter", com_target: np.ndarray) -> np.ndarray:
    """Solve the seat phase (frames up to ``seat_phase_end``) with the seat as it is planned
    (HARD, then released, then one-sided) and the COM SOFT toward ``com_target``. Returns the
    COM reached."""
    last = seat_phase_end(rt)
    reached = np.zeros((last + 1, 3))
    rt.q_seated = np.zeros((last + 1, rt.robot.model.nq))
    rt.com.configure_soft(SEATED_PASS_WEIGHT)
    rt.robot.state.q = rt.q_sit.copy()
    rt.robot.update_kinematics()
    rt.seat.reset()
    for f in range(last + 1):
        rt.set_frame_targets(f, com_target[f])
        if f > 0:  # frame 0 is the sitting posture itself
            rt.iterate(rt.settings.iterations)
        reached[f] = rt.robot.com_world()
        rt.q_seated[f] = rt.robot.state.q
        if f == rt.seat_off_frame:
            rt.pelvis.record_seat_off()
    rt.seat.reset()
    return reached


def slower_plan_may_help(rt: "Retargeter", result: RetargetResult) -> bool:
    """The first check that refuses the solved plan is one a slower plan may pass
    (``Check.slower_may_cure``: it tips over, the joint PD cannot follow it with the feet held, it
    puts a body into the floor after seat-off, or its rehearsal falls with no leg loop unstable at
    the delay), and a slower one the plan may choose exists: a slower rise needs less angular
    momentum, so less floor moment beyond the feet, slower swings, which the PD lags less, and
    another COM path through the rise, so other poses."""
    if rt.fixed_time_scale is not None or rt.settings.com_mode == "off":
        return False
    refusal = result.refusal()
    if refusal is None or not refusal.slower_may_cure:
        return False
    return any(s > result.time_scale + 1e-9 for s in rt.plan_settings.time_scales)


# A plan that stood on the edge of its feet is tried slower up to this: past 1.5x the motion no
# longer looks like the demonstration (com_plan.TIME_SCALES).
EDGE_SEARCH_MAX_SCALE = 1.5


def on_edge(result: RetargetResult) -> bool:
    """Every check passed, but the rehearsal stood on the edge of its feet (``Rehearsal.on_edge``)."""
    return result.refusal() is None and result.rehearsal is not None and result.rehearsal.on_edge()


def slower_plan_may_stand_better(rt: "Retargeter", result: RetargetResult) -> bool:
    """The plan stood in its rehearsal on the edge of its feet, and a slower one within
    ``EDGE_SEARCH_MAX_SCALE`` may stand better: a slower rise carries less momentum through
    seat-off for the soles to stop, and the ankles, limited by what the soles carry, lag it less."""
    if rt.fixed_time_scale is not None or rt.settings.com_mode == "off" or not on_edge(result):
        return False
    return any(result.time_scale + 1e-9 < s <= EDGE_SEARCH_MAX_SCALE + 1e-9 for s in rt.plan_settings.time_scales)


def solve_clip(rt: "Retargeter", progress: Progress | None = None, cancel: threading.Event | None = None,
               on_replan: Callable[[str], None] | None = None) -> RetargetResult:
    """Solve every frame in order. ``cancel`` stops early; solved frames are kept.

    Unless the time scale is fixed, a solved plan that tips the robot over (the pivot model of
    ``solvers.retarget.tipping``), that the joint PD cannot follow with the feet held
    (``solvers.retarget.held_feet``) or that puts a body into the floor after seat-off
    (``solvers.retarget.floor_clearance``) is re-planned at the next slower time scale and
    solved again, until one passes or none is left. Every call starts again from the fastest plan the
    COM plan allows: the weights may have changed since the last one. Each further pass
    starts ``progress`` again from 0; ``on_replan`` gets one line saying why, first.

    A plan that passes every check but whose rehearsal stands on the edge of its feet is tried
    slower too, up to ``EDGE_SEARCH_MAX_SCALE``; where no slower plan stands better, the fastest
    such plan is solved again and kept, with the rehearsal's caveat.
    """
    with rt._lock:
        if rt.refused.scale is not None:
            rt.refused = RefusedPlans()
            rt._plan_key = None
        edge_scale: float | None = None  # the fastest plan that stood on the edge of its feet
        while True:
            result = solve_pass(rt, progress, cancel)
            if result.cancelled:
                return result
            if slower_plan_may_stand_better(rt, result):
                edge_scale = result.time_scale if edge_scale is None else edge_scale
                why = rt.refused.stood_on_edge(result)
            elif edge_scale is not None:
                if result.refusal() is None and not on_edge(result):
                    return result
                return _solved_again_at(rt, edge_scale, progress, cancel, on_replan) or result
            elif slower_plan_may_help(rt, result):
                why = rt.refused.refuse(result)
            else:
                return fastest_rehearsed(rt, result, progress, cancel)
            rt._plan_key = None
            note = f"pass {rt.refused.count + 1}: {pace(result.time_scale)}, {why}; solving a slower plan"
            log.info("solve clip: %s", note)
            if on_replan is not None:
                on_replan(note)


def fastest_rehearsed(rt: "Retargeter", result: RetargetResult, progress: Progress | None,
                       cancel: threading.Event | None) -> RetargetResult:
    """Where the search ends on a plan whose rehearsal does not stand, and a faster plan already
    failed only its rehearsal, slowing down did not help: the fastest such plan (closest to
    the demonstration) is solved again and kept, its verdict naming the rehearsal."""
    refused = rt.refused
    if result.cancelled or not result.rehearsal_fails or not refused.at(REHEARSAL):
        return result
    fastest = refused.at(REHEARSAL)[0][0]
    if fastest >= result.time_scale - 1e-9:
        return result
    kept_fixed, kept_refused = rt.fixed_time_scale, refused.at(REHEARSAL)
    rt.fixed_time_scale, rt._plan_key = fastest, None
    try:
        # The slower passes stay named: each one's rehearsal did not stand either.
        refused.by_check[REHEARSAL] = tuple(r for r in kept_refused if r[0] > fastest + 1e-9) + \
            ((result.time_scale, result.rehearsal.what if result.rehearsal else ""),)
        again = solve_pass(rt, progress, cancel)
    finally:
        rt.fixed_time_scale = kept_fixed
    return again if not again.cancelled else result


def _solved_again_at(rt: "Retargeter", time_scale: float, progress: Progress | None,
                     cancel: threading.Event | None, on_replan: Callable[[str], None] | None
                     ) -> RetargetResult | None:
    """The plan at ``time_scale`` solved again and kept (None if cancelled): no slower plan stood
    better than that one, which stood on the edge of its feet."""
    note = f"no slower plan up to {pace(EDGE_SEARCH_MAX_SCALE)} stood better; keeping the one {pace(time_scale)}"
    log.info("solve clip: %s", note)
    if on_replan is not None:
        on_replan(note)
    kept_fixed = rt.fixed_time_scale
    rt.fixed_time_scale, rt._plan_key = time_scale, None
    rt.refused.keep_faster_than(time_scale)
    try:
        again = solve_pass(rt, progress, cancel)
    finally:
        rt.fixed_time_scale = kept_fixed
    return None if again.cancelled else again


def solve_pass(rt: "Retargeter", progress: Progress | None, cancel: threading.Event | None) -> RetargetResult:
    ensure_plan(rt)
    t0 = time.perf_counter()
    cancelled = False
    rt.solved[:] = False
    done = 0
    for f in range(rt.n_frames):
        if cancel is not None and cancel.is_set():
            cancelled = True
            break
        rt.solve_frame(f)
        done += 1
        if progress is not None and (f % 10 == 0 or f == rt.n_frames - 1):
            progress(f + 1, rt.n_frames)
    elapsed = time.perf_counter() - t0
    return clip_result(rt, fps=done / max(elapsed, 1e-9), cancelled=cancelled)


def clip_result(rt: "Retargeter", fps: float = float("nan"), cancelled: bool = False) -> RetargetResult:
    """The solved frames so far and every pre-run check on them (check_terms.PRE_RUN_CHECKS)."""
    n = int(np.argmin(rt.solved)) if not rt.solved.all() else rt.n_frames
    reports = [r for r in rt.reports[:n] if r is not None]
    traj = trajectory(rt, n)
    path = centroidal_path(rt.robot.model, rt.q_frames[:n], rt.rate_hz) if n >= 7 else None
    margin, polygon = zmp_preview(rt, traj, path)
    plan = rt.plan
    speed_ratio = joint_speed_ratio(rt, n)
    context = CheckContext(
        trajectory=traj, path=path, support_polygon=polygon, seat_off_frame=rt.seat_off_frame,
        support_from_frame=rt.seat_off_frame + rt.release_frames(), plan=plan,
        flagged_frames=tuple(r.frame for r in reports if r.flagged), joint_speed_ratio_max=speed_ratio,
        desc=rt.desc, mass_model=rt.settings.mass_model, sim_settings=rt.sim_settings,
        whole_clip=n == rt.n_frames, cancelled=cancelled, rehearse=rt.rehearse_plans)
    found = {check.name: check.detail for check in evaluate_checks(context)}
    return RetargetResult(
        trajectory=traj, reports=reports, zmp_margin_m=margin, support_polygon=polygon,
        seat_off_frame=rt.seat_off_frame, fps=fps, cancelled=cancelled,
        time_scale=rt.time_scale, plan_feasible=None if plan is None else plan.feasible,
        plan_reason="" if plan is None else plan.reason,
        planned_margin_min_m=float("nan") if plan is None else plan.margin_min_m,
        lead_in_s=float(rt.clip.events.get("lead_in_s", 0.0)), joint_speed_ratio_max=speed_ratio,
        chair_height_m=float(rt.posture.seat_height_m),
        human_chair_height_m=rt.desc.extra.get("human_chair_height_m"),
        tip=found[TIPPING], floor=found[FLOOR], held=found[HELD_FEET], pd=found[PD_DELAY],
        rehearsal=found[REHEARSAL], tipped_at=rt.refused.at(TIPPING), held_fell_at=rt.refused.at(HELD_FEET),
        floor_at=rt.refused.at(FLOOR), rehearsed_at=rt.refused.at(REHEARSAL), edge_at=rt.refused.edge)


def zmp_preview(rt: "Retargeter", traj: RobotTrajectory,
                path: CentroidalPath | None) -> tuple[np.ndarray, np.ndarray]:
    """Planned multibody ZMP on the IK mass model (``path``, None for under 7 frames) and its
    signed margin inside the feet."""
    soles = np.array([rt.robot.get_T_world_frame(f)[:3, 3] for f in rt.desc.sole_frames])
    polygon = rt.desc.support_polygon(soles)
    n = traj.n_frames
    margin = np.full(n, np.nan)
    if path is None:
        traj.zmp_m = np.full((n, 3), np.nan)
        return margin, polygon
    zmp = path.zmp_m()
    traj.zmp_m = zmp
    start = rt.seat_off_frame + rt.release_frames()
    for f in range(min(start, n), n):
        margin[f] = signed_distance_inside(polygon, zmp[f, :2])
    return margin, polygon
