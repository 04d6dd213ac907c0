"""The held-feet replay (solvers.retarget.held_feet, solvers.sim.playback.held_feet_fall): the plan
played under the joint PD with both soles welded to the floor, so that only what the PD does to
the limbs can fail."""
from __future__ import annotations

import copy
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from solvers.retarget.held_feet import HeldFeetReplay, held_feet_replay
from solvers.retarget.planner import slower_plan_may_help
from solvers.robot.registry import load_robot
from solvers.settings import SimSettings
from solvers.sim.playback import _play

ROOT = Path(__file__).resolve().parents[1]



def _sole_travel_m(run, desc) -> float:
    s = run.scene.sensor
    return max(float(np.abs(run.sens[:, s[f"{site}_pos"]] - run.sens[0, s[f"{site}_pos"]]).max())
               for site in desc.sole_sites)


def test_the_welds_hold_the_soles_where_a_lean_drags_them_off(natural_session_plan) -> None:
    """Ankles pitched 0.6 rad forward over the last frames: free, the robot goes over its toes and
    its soles travel; held, they stay put (the welds meet the sole sites where they settled)."""
    traj, desc = natural_session_plan
    lean = copy.deepcopy(traj)
    ramp = np.clip((np.arange(lean.n_frames) - (lean.n_frames - 60)) / 40, 0.0, 1.0)
    for joint in ("l_ankle_pitch", "r_ankle_pitch"):
        lean.joints_rad[:, lean.joint_names.index(joint)] += 0.6 * ramp
    free = _play(desc, lean, SimSettings(), None, None, None)
    held = _play(desc, lean, SimSettings(), None, None, None, hold_feet=True)
    assert _sole_travel_m(free, desc) > 0.05
    assert _sole_travel_m(held, desc) < 0.005
    # The plain rise is the same with or without the welds: they only carry what the floor would.
    plain = _play(desc, traj, SimSettings(), None, None, None, hold_feet=True)
    assert plain.fall_idx is None and _sole_travel_m(plain, desc) < 0.002


def test_the_shipped_rise_is_followed_and_stays_feasible(natural_session_plan) -> None:
    traj, desc = natural_session_plan
    replay = held_feet_replay(desc, traj)
    assert not replay.falls and replay.reason() == ""


def test_a_fast_swing_the_pd_overshoots_onto_the_floor_is_refused_before_the_simulation() -> None:
    """CB, elderly skin-marker clip, 1.54x faster than the demonstration, on a 0.16 m chair: the
    plan swings the right hand down fast, above the floor even after the static sag, so the static
    checks pass. The arm PD overshoots the swing and MuJoCo scores "r_hand touched the floor". The
    held replay says the same first, at the same moment. (At 1.43x this happened until the COM
    height was braked into the straight-leg height; that plan is now followed and stands.)"""
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings
    from solvers.sim.playback import simulate

    desc = load_robot("cb")
    result = retarget_clip(ROOT / "assets" / "clips" / "sts_elderly_skin.c3d", robot=desc,
                           alignment_settings=AlignmentSettings(chair_height_m=0.16),
                           time_scale=0.65, lead_in=True).result
    assert result.statically_feasible and result.floor is not None and result.floor.min_m > 0
    assert result.falls_held and not result.feasible
    assert result.held is not None and "hand touched the floor" in result.held.what
    assert result.verdict().startswith("infeasible: the joint PD cannot follow the planned motion")
    summary = result.summary()
    assert summary["held_feet_fall"] == result.held.what and not summary["feasible"]

    sim = simulate(desc, result.trajectory, SimSettings())
    assert sim.fell and sim.fall_reason == result.held.what
    t0 = float(result.trajectory.time_s[0])
    assert abs((t0 + sim.fall_s) - result.held.fall_s) < 0.1


def test_a_plan_the_pd_cannot_follow_is_planned_slower() -> None:
    """The held replay refusing a plan re-plans it slower, as tipping does; not when the time
    scale is fixed, nor when the plan fails a check a slower clock does not change."""
    from solvers.pipeline import retarget_clip

    out = retarget_clip(ROOT / "assets" / "clips" / "sts_natural.c3d", "cb")
    rt, result = out.retargeter, out.result
    assert result.feasible and result.held is not None and not result.held.falls
    fell = dataclasses.replace(result, held=HeldFeetReplay(1.2, "r_hand touched the floor"))
    assert fell.statically_feasible and not fell.feasible
    assert "the joint PD cannot follow" in fell.verdict() and "r_hand touched the floor at 1.20 s" in fell.verdict()
    slower = [s for s in rt.plan_settings.time_scales if s > fell.time_scale + 1e-9]
    assert slower and slower_plan_may_help(rt, fell)
    assert not slower_plan_may_help(rt, dataclasses.replace(fell, plan_feasible=False))
    assert not slower_plan_may_help(rt, result)
    rt.fixed_time_scale = fell.time_scale
    assert not slower_plan_may_help(rt, fell)


def _faster(clip, k: float):
    """The same demonstration played ``1 / k`` times faster: every clock (markers, plates,
    events) runs at 1 / k."""
    return dataclasses.replace(clip, rate_hz=clip.rate_hz / k,
                               plates=[dataclasses.replace(p, rate_hz=p.rate_hz / k) for p in clip.plates],
                               events={e: v * k for e, v in clip.events.items()})


@pytest.mark.slow
def test_a_faster_demonstration_the_pd_cannot_follow_is_planned_slower_and_then_stands(caplog) -> None:
    """The elderly skin-marker rise 1.54x faster, on a 0.16 m chair: at its own speed the held
    replay sees the right hand swung onto the floor, and MuJoCo agrees (that plan falls). The
    retargeter says so, plans slower, and that plan stands."""
    from solvers.human.loading import load_clip
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings
    from solvers.sim.playback import simulate

    desc = load_robot("cb")
    # The case sits near a threshold: 1.25x faster stood at its own speed once the body mass came
    # from the force data (74.0 kg), and 1.33x once the ZMP was bounded by the toes on the seat
    # too; 1.43x until the COM height was braked into the straight-leg height; 1.54x is where the
    # PD lags the swing again.
    clip = _faster(load_clip(ROOT / "assets" / "clips" / "sts_elderly_skin.c3d"), 0.65)
    low = AlignmentSettings(chair_height_m=0.16)
    own_speed = retarget_clip(clip, robot=desc, alignment_settings=low, time_scale=1.0).result
    assert own_speed.falls_held and not own_speed.feasible
    assert not simulate(desc, own_speed.trajectory, SimSettings()).stood_up

    with caplog.at_level("INFO", logger="solvers.retarget.retargeter"):
        chosen = retarget_clip(clip, robot=desc, alignment_settings=low).result
    passes = [r.getMessage() for r in caplog.records if "solve clip: pass" in r.getMessage()]
    assert passes and passes[0].startswith("solve clip: pass 2: at the demonstration's speed, the joint "
                                           "PD lags the motion and the ")
    assert chosen.feasible and chosen.time_scale > 1.0 and chosen.held_fell_at[0][0] == 1.0
    assert "the joint PD lags the motion: with the feet held" in chosen.verdict()
    assert chosen.summary()["held_fell_at_time_scales"][0] == 1.0
    assert simulate(desc, chosen.trajectory, SimSettings()).stood_up


@pytest.mark.slow
def test_the_verdict_is_for_the_simulation_settings_it_is_given() -> None:
    """CB, elderly clip 1.33x faster, 0.2 m chair: with the default PD the held replay follows
    the plan and MuJoCo stands it up; with the gains at 0.75 the same swing overshoots onto the
    floor, the verdict says so with the settings named, and MuJoCo falls that way. (At 1.43x
    faster, with the body mass measured from the force data, the default PD already drops the
    hand, and the verdict says so: that rise no longer shows the difference. On a 0.16 m chair the
    plans with the braked COM height no longer stand at the default gains.)"""
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings
    from solvers.sim.playback import simulate

    desc = load_robot("cb")
    args = dict(robot=desc, alignment_settings=AlignmentSettings(chair_height_m=0.2), time_scale=0.75)
    default = retarget_clip(ROOT / "assets" / "clips" / "sts_elderly.c3d", **args).result
    assert default.feasible and default.held is not None and default.held.settings == ""
    assert simulate(desc, default.trajectory, SimSettings()).stood_up

    soft = SimSettings(gain_scale=0.75)
    weak = retarget_clip(ROOT / "assets" / "clips" / "sts_elderly.c3d", sim_settings=soft, **args).result
    assert weak.falls_held and not weak.feasible
    assert "(gain scale 0.75)" in weak.verdict() and "hand touched the floor" in weak.verdict()
    sim = simulate(desc, weak.trajectory, soft)
    assert sim.fell and sim.fall_reason == weak.held.what


def test_simulation_settings_are_named_where_they_differ_from_the_defaults() -> None:
    assert SimSettings().in_words() == ""
    assert SimSettings(gain_scale=0.75, delay_ms=5.0).in_words() == "gain scale 0.75, 5 ms delay"
    assert SimSettings(chair_fixed=False, noise=1.0).in_words() == "sensor noise 1, free chair"



def test_a_floor_touch_in_the_rise_is_planned_slower_and_one_while_seated_is_not() -> None:
    """A slower clock moves the COM path through the rise, so the poses after seat-off; the seated
    poses are the seated pass's, which it does not move."""
    from solvers.pipeline import retarget_clip
    from solvers.retarget.floor_clearance import FloorClearance

    out = retarget_clip(ROOT / "assets" / "clips" / "sts_natural.c3d", "cb")
    rt, result = out.retargeter, out.result
    t = result.trajectory.time_s
    seat_off_s = float(t[result.seat_off_frame])
    in_rise = dataclasses.replace(result, floor=FloorClearance(-0.005, "r_hand", seat_off_s + 0.3, 0.01))
    seated = dataclasses.replace(result, floor=FloorClearance(-0.005, "r_hand", seat_off_s - 0.3, 0.01))
    assert in_rise.into_floor and in_rise.into_floor_after_seat_off and not in_rise.feasible
    assert seated.into_floor and not seated.into_floor_after_seat_off
    assert slower_plan_may_help(rt, in_rise)
    assert not slower_plan_may_help(rt, seated)
    # The verdict of a slower plan kept after it says what the faster one did.
    kept = dataclasses.replace(result, floor_at=((1.3, "r_hand"),))
    assert "at 1.3x the r_hand goes into the floor in the rise" in kept.verdict()
    assert kept.summary()["floor_at_time_scales"] == [1.3]


@pytest.mark.slow
def test_the_held_replay_rehearses_on_the_planners_arms_not_the_true_robots() -> None:
    """The elderly skin-marker rise 1.61x faster, on a 0.16 m chair. The held replay plays on the
    planner's own model (the identified URDF), whose arms are the CAD ones: the identification
    lumps the arms into its torso link, and the true robot's upper arms and forearms carry 0.4 and
    0.3 kg more each. On the true robot's heavier arms the PD overshoots the swing and the right
    hand reaches the floor, as in MuJoCo; on the planner's it follows. So the verdict calls feasible
    a plan the simulation drops: what a planner that cannot consult the hardware does not know.
    (At 1.43x faster, before the ZMP was bounded by the toes on the seat too, the same happened;
    with that bound the 1.43x plan is followed on both robots, and 1.67x showed the case until the
    COM height was braked into the straight-leg height; 1.61x shows it now.) Under
    the plain PD: with the ankles limited by the soles the true robot's swing no longer drops the
    hand, and the case is gone."""
    from solvers.human.loading import load_clip
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings
    from solvers.sim.playback import simulate

    desc = load_robot("cb")
    clip = _faster(load_clip(ROOT / "assets" / "clips" / "sts_elderly_skin.c3d"), 0.62)
    plain = SimSettings(sole_limited_ankles=False)
    out = retarget_clip(clip, robot=desc, alignment_settings=AlignmentSettings(chair_height_m=0.16),
                        sim_settings=plain)
    result, seated = out.result, out.retargeter.desc
    assert result.feasible and result.held is not None and not result.held.falls, result.verdict()
    on_true = held_feet_replay(seated, result.trajectory, plain, "true")
    assert on_true.falls and on_true.what == "r_hand touched the floor"
    sim = simulate(desc, result.trajectory, plain)
    assert sim.fell and sim.fall_reason == on_true.what
