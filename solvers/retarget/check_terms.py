"""The pre-run checks as terms, like mink's limits or mjlab's termination terms: each one
``evaluate(context, earlier) -> Check`` on a solved clip, run in the order of ``PRE_RUN_CHECKS``.

``solvers.retarget.planner`` evaluates them on every solve and keeps each finding on the
``RetargetResult``; ``read(result)`` gives the same Check back from that finding, so the verdict,
the summary and the slower-plan search judge one list (``RetargetResult.checks``). Adding a check is
adding a term here and the result field that keeps its finding.

The rollouts (the held-feet replay and the rehearsal) play the plan in MuJoCo, so they run only
when no check before them refuses it; the rehearsal only on a whole clip; the delay check only for
the joint PD, whose loops it judges. Every check is on the planner's own model of the robot, never
the simulated true robot. ``read`` takes the result by its field names only (result.py imports
this module).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from solvers.retarget.centroidal import CentroidalPath
from solvers.retarget.checks import Check, first_refusal
from solvers.retarget.com_plan import ComPlan
from solvers.retarget.floor_clearance import FloorClearance, floor_clearance
from solvers.retarget.held_feet import HeldFeetReplay, held_feet_replay
from solvers.retarget.rehearsal import Rehearsal, rehearse
from solvers.retarget.tipping import TipCheck, tipping_check
from solvers.robot.description import RobotDescription
from solvers.settings import SimSettings
from solvers.sim.pd_stability import DelayCheck, pd_check
from solvers.trajectory import RobotTrajectory

ZMP_PLAN, COM_TRACKING, JOINT_SPEEDS = "zmp_plan", "com_tracking", "joint_speeds"
FLOOR, TIPPING, HELD_FEET, PD_DELAY, REHEARSAL = "floor", "tipping", "held_feet", "pd_delay", "rehearsal"
# Planned joint speeds up to this far over the velocity limits are the IK's rounding, not a breach.
SPEED_TOLERANCE = 1e-6


@dataclass(frozen=True)
class CheckContext:
    """One solved clip as the checks see it: its frames so far and what they were solved with."""

    trajectory: RobotTrajectory  # the solved frames, with their multibody ZMP (planner.zmp_preview)
    path: CentroidalPath | None  # the IK motion's centroidal path; None: under 7 frames
    support_polygon: np.ndarray  # (K, 2) the feet's, world m
    seat_off_frame: int
    support_from_frame: int  # from here the feet alone carry the robot: seat-off and the seat's release
    plan: ComPlan | None  # None: the COM task is off (markers only)
    flagged_frames: tuple[int, ...]  # the frames whose hard COM the IK could not meet
    joint_speed_ratio_max: float  # planned joint speed over the limit the IK was given, worst frame
    desc: RobotDescription
    mass_model: str  # the plan's: the planner's robot that the rollouts play
    sim_settings: SimSettings  # what the motion will be played with
    whole_clip: bool  # every frame is solved
    cancelled: bool
    rehearse: bool  # the rehearsal is wanted (the retargeter's ``rehearse_plans``)


class CheckTerm(Protocol):
    """One pre-run check."""

    name: str

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        """Run the check on ``context``; ``earlier`` are the checks run before it, in order."""
        ...

    def read(self, result: RetargetResult) -> Check:
        """The Check of the finding ``result`` keeps."""
        ...


class ZmpPlanTerm:
    """The COM plan keeps its cart-table ZMP inside the soles after seat-off (com_plan.plan_com)."""

    name = ZMP_PLAN

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        plan = context.plan
        return self.judge(None if plan is None else plan.feasible, "" if plan is None else plan.reason)

    def read(self, result: RetargetResult) -> Check:
        return self.judge(result.plan_feasible, result.plan_reason)

    def judge(self, feasible: bool | None, reason: str) -> Check:
        # Markers only: no plan holds the balance, so nothing can pass it.
        why = "no COM plan (markers only)" if feasible is None else reason
        return Check(self.name, passed=bool(feasible), explanation=why, detail=feasible)


class ComTrackingTerm:
    """The IK met the COM plan on every frame."""

    name = COM_TRACKING

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        return self.judge(context.flagged_frames)

    def read(self, result: RetargetResult) -> Check:
        return self.judge(tuple(result.flagged_frames))

    def judge(self, flagged: tuple[int, ...]) -> Check:
        why = "" if not flagged else (f"the IK could not meet the COM plan on {len(flagged)} frame(s), "
                                      f"first at frame {flagged[0]}")
        return Check(self.name, passed=not flagged, explanation=why, detail=flagged)


class JointSpeedTerm:
    """The planned joint speeds stay within the velocity limits the IK was given (the URDF's times
    ``IKSettings.velocity_limit_scale``)."""

    name = JOINT_SPEEDS

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        return self.judge(context.joint_speed_ratio_max)

    def read(self, result: RetargetResult) -> Check:
        return self.judge(result.joint_speed_ratio_max)

    def judge(self, ratio_max: float) -> Check:
        # NaN (not measured) passes. A slower plan would lower these speeds, but the IK holds every
        # frame to these limits as hard ones, so a breach is its solve's, and no search starts.
        over = ratio_max > 1.0 + SPEED_TOLERANCE
        why = f"planned joint speeds reach {ratio_max:.2f}x the velocity limits" if over else ""
        return Check(self.name, passed=not over, explanation=why, detail=ratio_max)


class FloorTerm:
    """No body but the soles goes into the floor, as the PD holds the pose (floor_clearance)."""

    name = FLOOR

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        traj = context.trajectory
        floor = floor_clearance(context.desc, traj, context.mass_model) if traj.n_frames else None
        return self.judge(floor, traj, context.seat_off_frame)

    def read(self, result: RetargetResult) -> Check:
        return self.judge(result.floor, result.trajectory, result.seat_off_frame)

    def judge(self, floor: FloorClearance | None, traj: RobotTrajectory | None, seat_off_frame: int) -> Check:
        if floor is None:
            return Check(self.name, passed=None)
        if not floor.into_floor:
            return Check(self.name, passed=True, detail=floor)
        in_rise = touches_floor_in_rise(floor, traj, seat_off_frame)
        return Check(self.name, passed=False, slower_may_cure=in_rise, found=floor.body,
                     brief=f"the {floor.body} goes into the floor in the rise",
                     explanation=floor.reason(), detail=floor)


def touches_floor_in_rise(floor: FloorClearance, traj: RobotTrajectory | None, seat_off_frame: int) -> bool:
    """``floor``'s touch comes in the rise, whose poses follow the COM plan and so its clock; before
    seat-off the pose is the seated pass's, which a slower clock does not move."""
    if floor.time_s is None or traj is None:
        return False
    t = traj.time_s
    return len(t) > seat_off_frame >= 0 and floor.time_s >= float(t[seat_off_frame])


class TippingTerm:
    """The solved whole-body motion does not tip the robot over its sole edges (tipping)."""

    name = TIPPING

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        zmp = context.trajectory.zmp_m
        tip = None if context.path is None or zmp is None else \
            tipping_check(context.path, zmp, context.support_polygon, context.support_from_frame)
        return self.judge(tip)

    def read(self, result: RetargetResult) -> Check:
        return self.judge(result.tip)

    def judge(self, tip: TipCheck | None) -> Check:
        if tip is None:
            return Check(self.name, passed=None)
        return Check(self.name, passed=not tip.tips_over, slower_may_cure=True, found=tip.edge,
                     brief=f"the robot tips over its {tip.edge}", explanation=tip.reason(), detail=tip)


class HeldFeetTerm:
    """The controller follows the plan with the feet welded in place (held_feet)."""

    name = HELD_FEET

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        traj = context.trajectory
        if traj.n_frames < 2 or context.cancelled or first_refusal(earlier) is not None:
            return self.judge(None)
        return self.judge(held_feet_replay(context.desc, traj, context.sim_settings, context.mass_model))

    def read(self, result: RetargetResult) -> Check:
        return self.judge(result.held)

    def judge(self, held: HeldFeetReplay | None) -> Check:
        if held is None:
            return Check(self.name, passed=None, rollout=True)
        return Check(self.name, passed=not held.falls, slower_may_cure=True, rollout=True, found=held.what,
                     brief=f"the joint PD lags the motion and the {held.what}",
                     explanation=held.reason(), detail=held)


class PdDelayTerm:
    """Every joint PD loop is stable at the simulation's delay (solvers.sim.pd_stability). A property
    of the controller, not of the plan: it warns and never refuses."""

    name = PD_DELAY

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        if context.sim_settings.controller != "pd":
            return self.judge(None)  # the id controller has no joint PD loops to judge
        return self.judge(pd_check(context.desc, context.sim_settings, context.mass_model))

    def read(self, result: RetargetResult) -> Check:
        return self.judge(result.pd)

    def judge(self, pd: DelayCheck | None) -> Check:
        if pd is None:
            return Check(self.name, passed=None, refuses=False)
        warning = pd.warning()
        return Check(self.name, passed=not warning, refuses=False, explanation=warning, detail=pd)


class RehearsalTerm:
    """The planner's robot, played free under the simulation settings, stands up (rehearsal)."""

    name = REHEARSAL

    def evaluate(self, context: CheckContext, earlier: tuple[Check, ...]) -> Check:
        pd = next((c.detail for c in earlier if c.name == PD_DELAY), None)
        if not (context.rehearse and context.whole_clip) or context.cancelled or \
                first_refusal(earlier) is not None:
            return self.judge(None, pd)
        return self.judge(rehearse(context.desc, context.trajectory, context.sim_settings,
                                   context.mass_model), pd)

    def read(self, result: RetargetResult) -> Check:
        return self.judge(result.rehearsal, result.pd)

    def judge(self, rehearsal: Rehearsal | None, pd: DelayCheck | None) -> Check:
        if rehearsal is None:
            return Check(self.name, passed=None, rollout=True)
        if not rehearsal.fails:
            return Check(self.name, passed=True, rollout=True, detail=rehearsal)
        # A leg loop unstable at this delay is the controller's, at any pace.
        slower = pd is None or not pd.unstable_legs
        return Check(self.name, passed=False, slower_may_cure=slower, rollout=True, found=rehearsal.what,
                     brief=f"the rehearsal on the planner's model does not stand ({rehearsal.what})",
                     explanation=rehearsal.reason(), detail=rehearsal)


# In the verdict's order: the first that refuses is the one it names.
PRE_RUN_CHECKS: tuple[CheckTerm, ...] = (ZmpPlanTerm(), ComTrackingTerm(), JointSpeedTerm(), FloorTerm(),
                                         TippingTerm(), HeldFeetTerm(), PdDelayTerm(), RehearsalTerm())


def evaluate_checks(context: CheckContext,
                    terms: tuple[CheckTerm, ...] = PRE_RUN_CHECKS) -> tuple[Check, ...]:
    """Every term on ``context``, in order, each seeing the checks before it."""
    checks: tuple[Check, ...] = ()
    for term in terms:
        checks += (term.evaluate(context, checks),)
    return checks


def read_checks(result: RetargetResult, terms: tuple[CheckTerm, ...] = PRE_RUN_CHECKS) -> tuple[Check, ...]:
    """The Checks of the findings ``result`` keeps, in the terms' order."""
    return tuple(term.read(result) for term in terms)


__all__ = ["CheckContext", "CheckTerm", "PRE_RUN_CHECKS", "evaluate_checks", "read_checks",
           "touches_floor_in_rise", "ZMP_PLAN", "COM_TRACKING", "JOINT_SPEEDS", "FLOOR", "TIPPING",
           "HELD_FEET", "PD_DELAY", "REHEARSAL"]
