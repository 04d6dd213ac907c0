"""The pivot model (solvers.retarget.tipping) on a one-body robot with synthetic ZMP traces."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from solvers.retarget.retargeter import RetargetResult
from solvers.retarget.centroidal import centroidal_path
from solvers.retarget.tipping import TipCheck, tipping_check
from solvers.trajectory import RobotTrajectory

RATE_HZ = 100.0
MASS_KG = 60.0
COM_HEIGHT_M = 0.9
INERTIA_KGM2 = np.diag([6.0, 5.0, 1.5])
HEEL_X_M, TOE_X_M = -0.08, 0.16
POLYGON = np.array([[HEEL_X_M, -0.14], [TOE_X_M, -0.14], [TOE_X_M, 0.14], [HEEL_X_M, 0.14]])


def one_body() -> pin.Model:
    model = pin.Model()
    root = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(root, pin.Inertia(MASS_KG, np.zeros(3), INERTIA_KGM2), pin.SE3.Identity())
    return model


def standing_still(n: int) -> np.ndarray:
    q = np.zeros((n, 7))
    q[:, 2] = COM_HEIGHT_M
    q[:, 6] = 1.0
    return q


def zmp_with_excursion(n: int, x_m: float, first: int, frames: int) -> np.ndarray:
    zmp = np.zeros((n, 3))
    zmp[first:first + frames, 0] = x_m
    return zmp


def test_a_zmp_held_behind_the_heels_tips_the_robot_over_when_the_pivot_says() -> None:
    n, first, outside = 200, 20, 0.05
    zmp = zmp_with_excursion(n, HEEL_X_M - outside, first, n - first)
    check = tipping_check(centroidal_path(one_body(), standing_still(n), RATE_HZ), zmp, POLYGON, start=0)
    assert check.tips_over and check.edge == "heels"
    assert check.outside_max_m == pytest.approx(outside)
    # A constant push d beyond the edge: theta = (d / z)(cosh(lam t) - 1), lam^2 = m g z / I_edge,
    # so the divergent component theta + theta' / lam = (d / z)(exp(lam t) - 1) passes the
    # COM-over-edge angle a / z (the COM a ahead of the edge) when exp(lam t) = 1 + a / d.
    lever = -HEEL_X_M
    i_edge = INERTIA_KGM2[1, 1] + MASS_KG * (lever**2 + COM_HEIGHT_M**2)
    lam = np.sqrt(MASS_KG * 9.81 * COM_HEIGHT_M / i_edge)
    expected_s = first / RATE_HZ + np.log(1 + lever / outside) / lam
    assert check.tip_over_s == pytest.approx(expected_s, abs=2.0 / RATE_HZ)
    assert "heels" in check.reason() and "likely to fall" in check.reason()


def test_a_short_excursion_lifts_the_heels_and_the_feet_land_flat_again() -> None:
    n = 200
    zmp = zmp_with_excursion(n, HEEL_X_M - 0.05, 20, 5)
    check = tipping_check(centroidal_path(one_body(), standing_still(n), RATE_HZ), zmp, POLYGON, start=0)
    assert not check.tips_over and check.reason() == ""
    assert 0.0 < check.angle_max_rad < np.radians(2.0)


def test_a_zmp_inside_the_soles_never_pivots() -> None:
    n = 100
    path = centroidal_path(one_body(), standing_still(n), RATE_HZ)
    check = tipping_check(path, np.zeros((n, 3)), POLYGON, start=0)
    assert not check.tips_over and check.angle_max_rad == 0.0 and check.outside_max_m == 0.0


def test_frames_before_the_start_are_on_the_seat_and_not_checked() -> None:
    n, first = 200, 20
    zmp = zmp_with_excursion(n, HEEL_X_M - 0.05, first, 100)
    q = standing_still(n)
    assert tipping_check(centroidal_path(one_body(), q, RATE_HZ), zmp, POLYGON, start=0).tips_over
    assert not tipping_check(centroidal_path(one_body(), q, RATE_HZ), zmp, POLYGON,
                             start=first + 100).tips_over


def test_pushing_past_the_toes_tips_it_forward() -> None:
    n = 200
    zmp = zmp_with_excursion(n, TOE_X_M + 0.05, 20, n - 20)
    check = tipping_check(centroidal_path(one_body(), standing_still(n), RATE_HZ), zmp, POLYGON, start=0)
    assert check.tips_over and check.edge == "toes"


def _result(tip: TipCheck | None) -> RetargetResult:
    n = 3
    traj = RobotTrajectory(time_s=np.arange(n) / RATE_HZ, joint_names=["j"], joints_rad=np.zeros((n, 1)),
                           base_pos_m=np.zeros((n, 3)), base_quat_wxyz=np.tile([1.0, 0, 0, 0], (n, 1)),
                           com_planned_m=np.zeros((n, 3)), com_ik_m=np.zeros((n, 3)), seat_off_s=0.0)
    return RetargetResult(trajectory=traj, reports=[], zmp_margin_m=np.full(n, np.nan),
                          support_polygon=POLYGON, seat_off_frame=1, fps=1.0, plan_feasible=True,
                          planned_margin_min_m=0.02, joint_speed_ratio_max=0.5, tip=tip)


def test_a_plan_that_tips_over_is_infeasible_and_the_verdict_says_why() -> None:
    tipping = TipCheck(tips_over=True, edge="heels", tip_over_s=1.39, angle_max_rad=0.33,
                       outside_max_m=0.115, outside_s=1.23)
    result = _result(tipping)
    assert not result.feasible
    assert result.verdict().startswith("infeasible: likely to fall")
    assert "11.5 cm beyond the heels at 1.23 s" in result.verdict()
    summary = result.summary()
    assert summary["tips_over"] is True and summary["tip_edge"] == "heels"
    assert summary["tip_over_s"] == pytest.approx(1.39)


def test_a_plan_whose_feet_stay_flat_stays_feasible() -> None:
    result = _result(TipCheck(tips_over=False, edge="heels", angle_max_rad=0.004, outside_max_m=0.05,
                              outside_s=1.0))
    assert result.feasible and result.verdict().startswith("feasible")
    assert result.summary()["tips_over"] is False


def test_a_rise_that_tips_at_its_own_speed_is_planned_slower_until_it_does_not(real_data, caplog) -> None:
    """labval rise 2 on a 0.16 m chair: at 1x the IK's whole-body motion pivots the robot over its
    heels (it fell backward in MuJoCo); the retargeter re-plans slower and says why."""
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings

    clip = real_data / "labval_sts_5cycles.trc"
    low = AlignmentSettings(chair_height_m=0.16)
    own_speed = retarget_clip(clip, alignment_settings=low, rise_index=2, time_scale=1.0).result
    assert own_speed.tips_over and not own_speed.feasible
    assert "likely to fall" in own_speed.verdict() and "heels" in own_speed.verdict()

    with caplog.at_level("INFO", logger="solvers.retarget.retargeter"):
        chosen = retarget_clip(clip, alignment_settings=low, rise_index=2).result
    # Each further pass says why it started (the studio shows it beside its restarted bar).
    passes = [r.getMessage() for r in caplog.records if "solve clip: pass" in r.getMessage()]
    assert len(passes) == len(chosen.tipped_at)
    assert passes[0] == ("solve clip: pass 2: at the demonstration's speed, the robot tips over its "
                         "heels; solving a slower plan")
    assert chosen.feasible and not chosen.tips_over and chosen.time_scale > 1.0
    assert chosen.tipped_at[0] == (1.0, "heels")
    assert all(scale < chosen.time_scale for scale, _ in chosen.tipped_at)
    assert "tips the robot over its heels" in chosen.verdict()
    assert chosen.summary()["tipped_at_time_scales"][0] == 1.0
