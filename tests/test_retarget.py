"""Retargeting: the COM is hard, markers are soft, the seat holds, infeasible frames are flagged."""
from __future__ import annotations

import numpy as np
import pytest

from solvers.retarget.alignment import Alignment, align
from solvers.retarget.clip_targets import marker_group
from solvers.human.loading import load_clip
from solvers.human.segment_model import estimate_human
from solvers.retarget.planner import solve_clip
from solvers.retarget.retargeter import Retargeter, signed_distance_inside
from solvers.retarget.solved_frames import seat_penetration_max_m, trajectory
from solvers.settings import IKSettings

NATURAL = "assets/clips/sts_natural.c3d"


@pytest.fixture(scope="module")
def natural(cb):
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    clip = load_clip(root / NATURAL)
    human = estimate_human(clip)
    return clip, human, align(clip, human, cb)


def _retargeter(cb, natural, **settings) -> Retargeter:
    clip, human, alignment = natural
    return Retargeter(clip, human, cb, alignment, IKSettings(**settings))


def _solve_until(r: Retargeter, last: int) -> None:
    for f in range(last + 1):
        r.solve_frame(f)


def test_alignment_is_plain_data_that_round_trips(natural):
    _, _, alignment = natural
    back = Alignment.from_json(alignment.to_json())
    assert back.sitting_frame == alignment.sitting_frame
    assert set(back.marker_offsets) == set(alignment.marker_offsets)
    p = np.array([[0.1, 0.2, 0.3]])
    np.testing.assert_allclose(back.human_to_robot(p), alignment.human_to_robot(p))
    assert 0.8 < alignment.scale < 1.0  # 1.58 m robot vs a 1.70 m demonstrator


def test_hard_com_holds_within_a_millimetre_while_markers_pull_elsewhere(cb, natural):
    r = _retargeter(cb, natural)
    r.set_weight("arms", 50.0)  # markers pull hard; the COM must not give
    r.set_weight("trunk", 50.0)
    _solve_until(r, 140)
    errors = [r.reports[f].com_error_m for f in range(141)]
    rms = [r.reports[f].marker_rms_m for f in range(141)]
    assert max(errors) < 1e-3
    assert max(rms) > 0.01  # the markers really are not all met


@pytest.mark.parametrize("group", ["head", "legs"])
def test_raising_a_group_weight_lowers_that_groups_error(cb, natural, group):
    frame = 200  # standing: the COM and the feet leave the markers room to move

    def group_error(weight: float) -> float:
        r = _retargeter(cb, natural)
        r.set_weight(group, weight)
        _solve_until(r, frame)
        virtual, target, labels = r.marker_points(frame)
        members = [i for i, lb in enumerate(labels) if marker_group(r.clip, lb) == group]
        return float(np.sqrt(np.mean(np.sum((virtual[members] - target[members]) ** 2, axis=1))))

    errors = [group_error(w) for w in (0.1, 1.0, 10.0, 50.0)]
    assert all(later < earlier for earlier, later in zip(errors, errors[1:])), errors
    assert errors[-1] < 0.7 * errors[0], errors


def test_off_mode_lets_the_com_drift_from_the_target(cb, natural):
    r = _retargeter(cb, natural, com_mode="off")
    _solve_until(r, 200)
    com = trajectory(r, 201).com_ik_m
    assert np.max(np.linalg.norm(com - r.com_target[:201], axis=1)) > 0.01


def test_an_infeasible_com_target_is_flagged_not_raised(cb, natural):
    r = _retargeter(cb, natural)
    _solve_until(r, 199)
    r.com_target[200] = r.com_target[199] + np.array([1.0, 0.0, 0.0])  # 1 m in front of the feet
    report = r.solve_frame(200)
    assert report.flagged and report.retried
    assert report.message
    assert np.all(np.isfinite(r.q_frames[200]))


def test_step_reports_before_and_after(cb, natural):
    r = _retargeter(cb, natural)
    report = r.step(0)
    assert report.before is not None and set(report.before) == {"com_error_m", "marker_rms_m", "marker_max_m"}


@pytest.mark.slow
def test_built_in_clip_solves_without_flags_and_keeps_the_pelvis_out_of_the_seat(cb, natural):
    r = _retargeter(cb, natural)
    result = solve_clip(r)
    summary = result.summary()
    assert summary["com_error_max_m"] <= 1e-3
    assert summary["flagged_frames"] == []
    assert seat_penetration_max_m(r) <= 0.005
    assert result.trajectory.n_frames == natural[0].n_frames


def test_signed_distance_inside_a_square():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert signed_distance_inside(square, np.array([0.5, 0.5])) == pytest.approx(0.5)
    assert signed_distance_inside(square, np.array([1.5, 0.5])) == pytest.approx(-0.5)


def test_a_time_scale_is_said_the_right_way_round() -> None:
    """A time scale is the plan's duration over the demonstration's: below 1 it is faster."""
    from solvers.trajectory import pace
    from studio.words import plan_verdict

    assert pace(1.0) == "at the demonstration's speed"
    assert pace(1.4) == "1.4x slower than the demonstration"
    assert pace(0.85) == "1.18x faster than the demonstration"
    _, lines = plan_verdict({"verdict": "feasible", "feasible": True, "time_scale": 0.85})
    assert "time scale **0.85x**: played 1.18x faster than the demonstration" in lines


def _bare_result(**fields):
    """A RetargetResult with no frames: enough for its verdict and summary."""
    from solvers.retarget.retargeter import RetargetResult

    return RetargetResult(trajectory=None, reports=[], zmp_margin_m=np.zeros(0), support_polygon=np.zeros((0, 2)),
                          seat_off_frame=0, fps=0.0, joint_speed_ratio_max=0.5, **fields)


class _UnstablePD:
    """A PD check whose loops are unstable at the delay (its warning is the verdict's caveat)."""

    margin_s, margin_joint, unstable = 0.004, "knee", ()

    @staticmethod
    def warning() -> str:
        return "the knee's PD loop is unstable at a 5 ms delay"


def test_the_verdict_is_data_beside_its_english() -> None:
    """The summary says what kind of verdict it is and gives the verdict without the PD's caveat,
    so that the page reads fields (issue 27); the English verdict is unchanged."""
    from studio.words import plan_verdict

    cases = {"no_plan": _bare_result(plan_feasible=None, pd=_UnstablePD()),
             "feasible": _bare_result(plan_feasible=True, planned_margin_min_m=0.05, pd=_UnstablePD()),
             "infeasible": _bare_result(plan_feasible=False, plan_reason="the ZMP leaves the feet")}
    for kind, result in cases.items():
        s = result.summary()
        assert s["verdict_kind"] == kind == result.verdict_kind
        assert s["verdict"].startswith(s["verdict_headline"]) and " · but " not in s["verdict_headline"]
        head, lines = plan_verdict(s)
        assert head[0] == {"no_plan": "⚠", "feasible": "⚠", "infeasible": "✗"}[kind], head
        assert head.endswith(s["verdict_headline"][1:])
    assert cases["no_plan"].summary()["verdict"].endswith(" · but " + _UnstablePD.warning())
    assert plan_verdict(cases["feasible"].summary())[1][0] == "⚠ **The knee's PD loop is unstable at a 5 ms delay**"
    # A summary saved before the fields (an older session): its kind from ``feasible``.
    assert plan_verdict({"verdict": "feasible at the demonstration's speed", "feasible": True})[0].startswith("✓")


def test_the_verdict_panel_says_the_pd_replay_ran_and_with_what() -> None:
    from studio.words import plan_verdict

    base = {"verdict": "feasible at the demonstration's speed", "feasible": True, "time_scale": 1.0}
    _, lines = plan_verdict({**base, "held_feet_fall": None, "held_feet_settings": ""})
    assert "joint PD replay with the feet held (the default PD): follows the motion" in lines
    _, lines = plan_verdict({**base, "held_feet_fall": None, "held_feet_settings": "gain scale 0.75"})
    assert "joint PD replay with the feet held (gain scale 0.75): follows the motion" in lines
    # Not run (another check refused the plan first), or an older session: no line.
    assert not any("replay" in line for line in plan_verdict(base)[1])
    assert not any("replay" in line for line in plan_verdict(
        {**base, "held_feet_fall": None, "held_feet_settings": None})[1])



def test_a_rehearsal_on_the_edge_of_the_feet_is_the_verdicts_caveat() -> None:
    """The rehearsal's share of the stance with the COP 1 cm inside the feet predicts the run's
    (within 0.22 on the 40 shared rises): under STANDING_COP_SHARE the verdict says so before the
    run, on a line of its own in the page."""
    from solvers.retarget.rehearsal import STANDING_COP_SHARE, Rehearsal
    from studio.words import plan_verdict

    def rehearsed(share):
        return Rehearsal(stood_up=True, fell=False, fall_s=None, what="", mass_model="identified",
                         cop_inside_fraction=share)

    edge = _bare_result(plan_feasible=True, planned_margin_min_m=0.05, rehearsal=rehearsed(0.31))
    well = _bare_result(plan_feasible=True, planned_margin_min_m=0.05, rehearsal=rehearsed(STANDING_COP_SHARE))
    assert edge.feasible and edge.verdict_kind == "feasible"
    assert edge.verdict().endswith(" · but in the rehearsal it stands on the edge of its feet: the COP is "
                                   "1 cm inside them on 31 % of the stance")
    assert edge.verdict_headline() == well.verdict() == well.verdict_headline()
    assert edge.summary()["edge_warning"].startswith("in the rehearsal") and well.summary()["edge_warning"] is None
    head, lines = plan_verdict(edge.summary())
    assert head.startswith("⚠ Feasible") and "edge of its feet" not in head
    assert any("edge of its feet" in line for line in lines)
    assert plan_verdict(well.summary())[0].startswith("✓")
    # A rehearsal that fell or did not stand says how, not where its COP was.
    fell = Rehearsal(stood_up=False, fell=True, fall_s=1.0, what="base tilted", mass_model="identified",
                     cop_inside_fraction=None)
    assert not fell.on_edge() and fell.edge_warning() == ""


def test_the_joint_pd_delay_check_judges_only_a_joint_pd_run(cb, natural, monkeypatch) -> None:
    """Under the id controller there are no joint PD loops: its verdict carries no PD caveat, and
    an unstable PD loop cannot stop the search for a slower plan that the id rehearsal stands."""
    from solvers.retarget import check_terms, planner
    from solvers.settings import SimSettings

    calls: list[str] = []
    monkeypatch.setattr(check_terms, "pd_check", lambda desc, settings, mass_model: calls.append(settings.controller) or _UnstablePD())
    monkeypatch.setattr(check_terms, "held_feet_replay", lambda *a, **k: None)
    clip, human, alignment = natural
    for controller in ("pd", "id"):
        r = Retargeter(clip, human, cb, alignment, IKSettings(), sim_settings=SimSettings(controller=controller))
        r.rehearse_plans = False
        _solve_until(r, 5)
        result = planner.clip_result(r)
        assert (result.pd is None) == (controller == "id")
    assert calls == ["pd"]
