"""The COM plan: ZMP-feasible by construction, the smallest slow-down, and no per-clip constants."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from solvers.retarget.com_plan import (ComPlanSettings, RobotSummary, SoleBox, cart_table_zmp, plan_com,
                              reference_com)

RATE_HZ = 100.0
SOLES = SoleBox(x_min=-0.07, x_max=0.17, y_min=-0.14, y_max=0.14)
ROBOT = RobotSummary(seated_com_m=np.array([-0.15, 0.0, 0.55]), standing_com_height_max_m=0.84,
                     soles=SOLES)


def human_rise(duration_s: float, seat_off_s: float, travel_m: float = 0.25) -> np.ndarray:
    """A smooth forward-and-up COM path from seated to standing (robot frame, m)."""
    t = np.arange(int(duration_s * RATE_HZ)) / RATE_HZ
    u = np.clip((t - 0.3) / (seat_off_s + 0.4 - 0.3), 0, 1)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    x = -0.15 + travel_m * s
    v = np.clip((t - seat_off_s) / 0.6, 0, 1)
    z = 0.55 + 0.25 * v**3 * (10 - 15 * v + 6 * v**2)
    return np.stack([x, np.zeros_like(x), z], axis=1)


def test_plan_keeps_the_zmp_inside_the_shrunk_soles_after_seat_off():
    human = human_rise(3.0, seat_off_s=1.0)
    plan = plan_com(human, RATE_HZ, 0, 100, ROBOT)
    assert plan.feasible and plan.time_scale == 1.0
    dt = plan.time_scale / RATE_HZ
    zmp = cart_table_zmp(plan.com_target_m, dt)
    inner = SOLES.shrunk(ComPlanSettings().zmp_margin_m)
    assert np.all(inner.signed_margin(zmp[100:]) >= -1e-6)
    assert plan.margin_min_m >= ComPlanSettings().zmp_margin_m - 1e-6
    # Starts at the robot's seated COM at rest, ends at rest.
    com = plan.com_target_m
    assert np.allclose(com[0], ROBOT.seated_com_m, atol=0.02)
    assert np.allclose(com[0], com[2], atol=1e-9) and np.allclose(com[-1], com[-3], atol=1e-9)
    # Smooth: the plan's jerk is far below the raw reference's.
    assert np.abs(np.diff(com[:, 0], 3)).max() < 1e-4


def test_the_raw_human_com_would_have_left_the_soles():
    """The same demonstration tracked as-is asks for a ZMP outside the feet: the plan is needed."""
    human = human_rise(2.0, seat_off_s=0.5, travel_m=0.32)
    ref = reference_com(human, ROBOT, 0, 50)
    raw = cart_table_zmp(ref, 1 / RATE_HZ)
    assert SOLES.signed_margin(raw[50:]).min() < 0
    plan = plan_com(human, RATE_HZ, 0, 50, ROBOT)
    assert plan.feasible


def test_pinned_seated_frames_hold_exactly():
    human = human_rise(3.0, seat_off_s=1.0)
    first = plan_com(human, RATE_HZ, 0, 100, ROBOT)
    seated = first.com_target_m[:100] + np.array([0.003, 0.0, -0.002])
    plan = plan_com(human, RATE_HZ, 0, 100, ROBOT, seated_com_m=seated)
    np.testing.assert_allclose(plan.com_target_m[:100], seated, atol=1e-8)


def test_the_com_never_sinks_after_seat_off_even_when_the_seated_pass_was_sinking():
    """The seat pass can end leaning forward with the COM still going down; continued smoothly,
    that sink ran 5 cm past seat-off and sat the robot back on the seat edge (vaila on a 0.58 m
    chair fell that way while the plan said feasible)."""
    human = human_rise(3.0, seat_off_s=1.0)
    first = plan_com(human, RATE_HZ, 0, 100, ROBOT)
    seated = first.com_target_m[:100].copy()
    # The last 0.3 s on the seat: the COM goes 3 cm down, faster and faster.
    seated[70:, 2] -= 0.03 * np.linspace(0.0, 1.0, 30) ** 2
    plan = plan_com(human, RATE_HZ, 0, 100, ROBOT, seated_com_m=seated)
    z = plan.com_target_m[:, 2]
    np.testing.assert_allclose(plan.com_target_m[:100], seated, atol=1e-8)
    assert np.diff(z[99:]).min() >= -1e-7
    assert plan.feasible and z[-1] > z[99] + 0.1  # and it still stands up


def test_the_smallest_feasible_slow_down_is_chosen():
    """A seated phase that ends fast toward the toes (the seat-aware pass reached it) cannot be
    stopped inside the soles at full speed; slower it can, and the first such scale is returned."""
    human = human_rise(3.0, seat_off_s=0.5)
    f = np.arange(50)
    seated = np.zeros((50, 3))
    seated[:, 0] = -0.15 + 0.2 * (f / 49.0) ** 2
    seated[:, 2] = 0.55
    plan = plan_com(human, RATE_HZ, 0, 50, ROBOT, seated_com_m=seated)
    assert plan.feasible and plan.time_scale > 1.0
    scales = ComPlanSettings().time_scales
    faster = scales[scales.index(plan.time_scale) - 1]
    assert not plan_com(human, RATE_HZ, 0, 50, ROBOT, seated_com_m=seated,
                        time_scales=(faster,)).feasible


def test_a_seated_com_behind_the_heel_at_seat_off_is_infeasible():
    """Seat-off on the first frame with the COM over the seat: no slow-down can help."""
    human = human_rise(2.0, seat_off_s=0.0)
    plan = plan_com(human, RATE_HZ, 0, 1, ROBOT, time_scales=(1.0, 1.5))
    assert not plan.feasible
    assert plan.reason.startswith("no COM path")


PLAN_SOURCES = ("solvers/retarget/com_plan.py", "solvers/retarget/lead_in.py", "solvers/retarget/retargeter.py")


@pytest.mark.parametrize("source", PLAN_SOURCES)
def test_no_plan_constant_names_a_clip(source):
    text = (Path(__file__).resolve().parents[1] / source).read_text().lower()
    for name in ("natural", "elderly", "labval", "vaila", "qualisys", "asym"):
        assert name not in text, f"{source} mentions {name!r}"


@pytest.fixture(scope="module")
def asym_rise(real_data):
    """A real rise the plan's settings were never chosen on (the asymmetric labval recording)."""
    from solvers.pipeline import retarget_clip

    return retarget_clip(real_data / "labval_sts_asym_5cycles.trc", rise_index=2)


def test_planned_joint_speeds_hold_the_urdf_limits_on_every_frame(asym_rise):
    r = asym_rise.retargeter
    model = r.robot.model
    limits = np.array([model.velocityLimit[model.joints[model.getJointId(j)].idx_v]
                       for j in r.joint_names])
    q = asym_rise.result.trajectory.joints_rad
    speed = np.abs(np.diff(q, axis=0)) / np.diff(asym_rise.result.trajectory.time_s)[:, None]
    assert np.all(speed <= limits * (1 + 1e-6))


def test_a_real_rise_is_feasible_and_the_ik_meets_the_plan(asym_rise):
    res = asym_rise.result
    assert res.feasible, res.verdict()
    assert res.verdict().startswith("feasible")
    assert not res.flagged_frames
    assert max(r.com_error_m for r in res.reports) < 1e-3


@pytest.mark.slow
def test_the_identified_robot_stands_on_a_real_rise_it_was_not_tuned_on(asym_rise):
    from solvers.robot.registry import load_robot
    from solvers.settings import SimSettings
    from solvers.sim.playback import simulate

    summary = simulate(load_robot("cb"), asym_rise.result.trajectory, SimSettings()).summary()
    assert summary["stood_up"] and not summary["fell"]


def test_a_crop_that_starts_at_seat_off_gets_a_seated_lead_in(real_data):
    from solvers.pipeline import retarget_clip

    out = retarget_clip(real_data / "vaila_sts_rise.c3d")
    assert out.result.lead_in_s >= 0.9
    assert out.result.feasible, out.result.verdict()
    bare = retarget_clip(real_data / "vaila_sts_rise.c3d", lead_in=False)
    assert not bare.result.feasible
    assert bare.result.verdict().startswith("infeasible: ")


@pytest.mark.slow
def test_a_child_on_a_chair_scaled_far_above_the_robots_own_stands_up(real_data):
    """vaila's seat scaled by the leg-length ratio is 0.58 m, half again the robot's own chair;
    no band around the robot's chair is needed for the plan to be true there."""
    from solvers.pipeline import retarget_clip, simulate
    from solvers.robot.registry import load_robot
    from solvers.settings import SimSettings

    out = retarget_clip(real_data / "vaila_sts_rise.c3d")
    assert out.result.chair_height_m == pytest.approx(out.result.human_chair_height_m, abs=1e-3)
    assert out.result.chair_height_m > 1.4 * load_robot("cb").sitting_posture().seat_height_m
    assert out.result.feasible, out.result.verdict()
    sim = simulate(load_robot("cb"), out.result, SimSettings())
    assert sim.stood_up and not sim.fell, sim.summary()


def test_markers_only_runs_no_com_pass(real_data):
    from solvers.pipeline import retarget_clip
    from solvers.settings import IKSettings

    out = retarget_clip(real_data / "labval_sts_5cycles.trc", rise_index=0,
                        ik_settings=IKSettings(com_mode="off"))
    r = out.retargeter
    assert r.plan is None and len(r.q_seated) == 0
    assert out.result.plan_feasible is None
    assert "markers only" in out.result.verdict()


def test_where_no_clock_is_slow_enough_the_plan_names_the_smallest_set_up_change():
    """Feet 15 cm ahead of where a seated pass left the COM: no clock up to 2x plans it; the plan
    names the smallest foot move that does, and that move plans while 2 cm less does not."""
    from solvers.retarget.com_plan import feet_moved_back

    human = human_rise(2.0, seat_off_s=0.5, travel_m=0.32)
    seated = plan_com(human, RATE_HZ, 0, 50, ROBOT, time_scales=(1.0,)).com_target_m[:50]
    far = RobotSummary(ROBOT.seated_com_m, ROBOT.standing_com_height_max_m,
                       SoleBox(SOLES.x_min + 0.15, SOLES.x_max + 0.15, SOLES.y_min, SOLES.y_max))
    plan = plan_com(human, RATE_HZ, 0, 50, far, seated_com_m=seated, time_scales=(1.0, 2.0))
    assert not plan.feasible and plan.remedy is not None
    back = plan.remedy.feet_back_m
    assert back is not None and f"the feet {back * 100:.0f} cm further back" in plan.reason
    assert plan_com(human, RATE_HZ, 0, 50, feet_moved_back(far, back), seated_com_m=seated,
                    time_scales=(2.0,)).feasible
    assert not plan_com(human, RATE_HZ, 0, 50, feet_moved_back(far, back - 0.02), seated_com_m=seated,
                        time_scales=(2.0,)).feasible
    # The seat's answer is the planner's too: either none up to the largest step, or one that plans.
    assert plan.remedy.seat_higher_m is None or "cm higher" in plan.reason


def test_the_zmp_never_passes_the_toes_before_seat_off_either():
    """On the seat the ZMP may lie between the seat and the feet, never beyond the toes: a plan
    bounded only from seat-off braked the COM in the frames just before it, with the ZMP up to
    12 cm past the G1's toes where the PD robot had already left the seat (s4_STS1 rise 2)."""
    human = human_rise(2.5, seat_off_s=0.8, travel_m=0.45)
    so = 80
    plan = plan_com(human, RATE_HZ, 0, so, ROBOT)
    dt = plan.time_scale / RATE_HZ
    zmp = cart_table_zmp(plan.com_target_m, dt)
    inner = SOLES.shrunk(ComPlanSettings().zmp_margin_m)
    assert np.all(zmp[1:so, 0] <= inner.x_max + 1e-6)
    # The capture point too: the robot may leave the seat there and must be able to stop.
    vel = np.gradient(plan.com_target_m[:, 0], dt)
    omega = np.sqrt(9.81 / plan.com_target_m[:, 2])
    assert np.all((plan.com_target_m[:, 0] + vel / omega)[1:so] <= inner.x_max + 2e-3)
    # Behind the heels is allowed while seated: the seat carries the weight there.
    assert zmp[1, 0] < inner.x_min
