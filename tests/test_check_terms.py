"""The pre-run checks as terms: the result judges the Checks the planner evaluated, the first that
refuses is the verdict's, a warning never refuses, and the rollouts wait for the cheap checks."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from solvers.retarget import check_terms, planner
from solvers.retarget.check_terms import (FLOOR, HELD_FEET, PD_DELAY, PRE_RUN_CHECKS, TIPPING, CheckContext,
                                          HeldFeetTerm, RehearsalTerm)
from solvers.retarget.checks import Check
from solvers.retarget.floor_clearance import FloorClearance
from solvers.retarget.held_feet import HeldFeetReplay
from solvers.retarget.result import RetargetResult
from solvers.retarget.tipping import TipCheck
from solvers.settings import SimSettings
from solvers.trajectory import RobotTrajectory

ROOT = Path(__file__).resolve().parents[1]
TIPS = TipCheck(tips_over=True, edge="heels", tip_over_s=1.4, angle_max_rad=0.3, outside_max_m=0.1,
                outside_s=1.2)


def _trajectory(n: int = 3) -> RobotTrajectory:
    return RobotTrajectory(time_s=np.arange(n) / 100.0, joint_names=["j"], joints_rad=np.zeros((n, 1)),
                           base_pos_m=np.zeros((n, 3)), base_quat_wxyz=np.tile([1.0, 0, 0, 0], (n, 1)),
                           com_planned_m=np.zeros((n, 3)), com_ik_m=np.zeros((n, 3)), seat_off_s=0.0)


def _result(**findings) -> RetargetResult:
    return RetargetResult(trajectory=_trajectory(), reports=[], zmp_margin_m=np.full(3, np.nan),
                          support_polygon=np.zeros((0, 2)), seat_off_frame=1, fps=1.0, plan_feasible=True,
                          planned_margin_min_m=0.02, joint_speed_ratio_max=0.5, **findings)


def test_the_result_judges_the_checks_the_planner_evaluated(monkeypatch) -> None:
    """``read`` gives back, from the result's fields, the very Checks ``evaluate`` made."""
    from solvers.pipeline import retarget_clip

    evaluated: list[tuple[Check, ...]] = []

    def recording(context: CheckContext) -> tuple[Check, ...]:
        evaluated.append(check_terms.evaluate_checks(context))
        return evaluated[-1]

    monkeypatch.setattr(planner, "evaluate_checks", recording)
    result = retarget_clip(ROOT / "assets" / "clips" / "sts_natural.c3d", "cb").result
    assert result.checks == evaluated[-1]
    assert [c.name for c in result.checks] == [term.name for term in PRE_RUN_CHECKS]
    assert all(c.passed for c in result.checks) and result.feasible and result.refusal() is None


def test_the_verdict_names_the_first_check_that_refuses() -> None:
    """The floor comes before tipping: with both failing, the floor is the refusal, and neither
    lets the plan count as statically feasible; a held-feet fall alone still does."""
    floor = FloorClearance(-0.01, "r_hand", 0.02, -0.01)
    both = _result(floor=floor, tip=TIPS)
    assert both.refusal() is not None and both.refusal().name == FLOOR
    assert both.verdict() == f"infeasible: {floor.reason()}"
    assert not both.statically_feasible and not both.feasible
    assert _result(tip=TIPS).refusal().name == TIPPING
    held = _result(held=HeldFeetReplay(1.2, "r_hand touched the floor"))
    assert held.statically_feasible and held.refusal().name == HELD_FEET and not held.feasible


def test_a_check_that_only_warns_never_refuses() -> None:
    class UnstablePD:
        unstable = ("knee",)

        @staticmethod
        def warning() -> str:
            return "the knee's PD loop is unstable at a 5 ms delay"

    result = _result(pd=UnstablePD())
    pd = next(c for c in result.checks if c.name == PD_DELAY)
    assert pd.warned and not pd.refused and result.feasible
    assert result.verdict().endswith(" · but the knee's PD loop is unstable at a 5 ms delay")


def test_the_rollouts_wait_for_the_cheap_checks(monkeypatch) -> None:
    """Neither MuJoCo rollout plays a plan an earlier check refused."""
    def played(*args, **kwargs):
        raise AssertionError("a refused plan was played")

    monkeypatch.setattr(check_terms, "held_feet_replay", played)
    monkeypatch.setattr(check_terms, "rehearse", played)
    context = CheckContext(trajectory=_trajectory(), path=None, support_polygon=np.zeros((0, 2)),
                           seat_off_frame=1, support_from_frame=2, plan=None, flagged_frames=(),
                           joint_speed_ratio_max=0.5, desc=None, mass_model="identified",
                           sim_settings=SimSettings(), whole_clip=True, cancelled=False, rehearse=True)
    refused = (Check(TIPPING, passed=False, slower_may_cure=True),)
    assert HeldFeetTerm().evaluate(context, refused).passed is None
    assert RehearsalTerm().evaluate(context, refused).passed is None


@pytest.mark.parametrize("term", PRE_RUN_CHECKS, ids=lambda term: term.name)
def test_a_check_with_no_finding_reads_as_passed_or_not_run(term) -> None:
    """A result with every check passed or not run is feasible, whatever the term."""
    check = term.read(_result())
    assert check.name == term.name and check.passed in (True, None) and not check.reason()
