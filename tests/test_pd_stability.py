"""The joint PD's delay check (solvers.sim.pd_stability): each joint's loop, as MuJoCo steps it,
judged for the actuation delay before the simulation plays it."""
from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from solvers.robot.registry import load_robot
from solvers.settings import SimSettings
from solvers.sim import delayed_pd, scene
from solvers.sim.pd_stability import (JointLoop, delay_check, delay_margin_s, joint_loops, loop_mode,
                                      pd_check, stable_gain_factor)

# One hinge, a light link on a heavy armature, the G1 ankle-roll's numbers (kp 1000, kv 6.4).
PENDULUM = """
<mujoco>
  <option timestep="0.002" integrator="implicitfast" gravity="0 0 0"/>
  <worldbody>
    <body name="link">
      <joint name="hinge" type="hinge" axis="1 0 0" armature="0.01"/>
      <geom type="box" size="0.05 0.02 0.01" mass="0.5" pos="0 0 -0.02" contype="0" conaffinity="0"/>
    </body>
  </worldbody>
  <actuator>
    <position name="hinge" joint="hinge" kp="1000" kv="6.4"/>
  </actuator>
</mujoco>
"""


def _pendulum() -> tuple[mujoco.MjModel, JointLoop]:
    model = mujoco.MjModel.from_xml_string(PENDULUM)
    (loop,) = joint_loops(model, ())
    return model, loop


def _mujoco_growth_per_step(model: mujoco.MjModel, delay_ms: float, steps: int = 180) -> float:
    """Played with the simulation's own delayed PD (delayed_pd.FeedbackPD) from a 1e-12 rad offset
    (small enough that a growing loop stays finite): the amplitude's growth per step over the
    second half of the run, once the slower modes have died out."""
    data = mujoco.MjData(model)
    model = copy_without_ctrl_limits(model)
    ctrl = np.zeros((steps, 1))
    fb = delayed_pd.feedback_pd(model, data, SimSettings(delay_ms=delay_ms), ctrl)
    assert fb is not None
    data.qpos[0] = 1e-12
    spec = mujoco.mjtState.mjSTATE_PHYSICS
    states = np.zeros((steps, mujoco.mj_stateSize(model, spec)))
    sens = np.zeros((steps, max(model.nsensordata, 1)))
    delayed_pd.step_feedback(model, data, fb, 0, steps, states, sens[:, :model.nsensordata], spec)
    q = states[:, 1]  # physics state: time, qpos, qvel
    half = steps // 2
    a0, a1 = np.abs(q[half - 30:half]).max(), np.abs(q[-30:]).max()
    return (a1 / a0) ** (1.0 / (steps - half))


def copy_without_ctrl_limits(model: mujoco.MjModel) -> mujoco.MjModel:
    model.actuator_ctrllimited[:] = 0
    return model


def test_without_a_delay_every_loop_is_stable() -> None:
    _, loop = _pendulum()
    assert not loop_mode(loop, 0.0).unstable
    for robot in ("cb", "g1"):
        check = pd_check(load_robot(robot), SimSettings())
        assert check.unstable == () and check.warning() == ""


@pytest.mark.parametrize("delay_ms", [2.0, 3.0, 4.0, 5.0])
def test_the_loop_grows_or_decays_as_mujoco_plays_it(delay_ms: float) -> None:
    """The linear step map's largest eigenvalue is the simulation's own rate, step for step, on
    both sides of the margin: it would not be without the implicit damping's kv*dt."""
    model, loop = _pendulum()
    predicted = loop_mode(loop, delay_ms * 1e-3).radius
    measured = _mujoco_growth_per_step(model, delay_ms)
    assert measured == pytest.approx(predicted, abs=2e-3)
    assert (measured > 1.0) == (predicted > 1.0)


def test_the_margin_is_where_the_loop_turns_unstable_and_lower_gains_widen_it() -> None:
    _, loop = _pendulum()
    margin = delay_margin_s(loop)
    assert 1e-3 < margin < 5e-3
    assert not loop_mode(loop, margin - 1e-5).unstable and loop_mode(loop, margin + 1e-5).unstable
    softer = dataclasses.replace(loop, kp=loop.kp * 0.5, kv=loop.kv * 0.5)
    assert delay_margin_s(softer) > margin
    factor = stable_gain_factor([loop], 5e-3)
    assert 0.0 < factor < 1.0
    at = dataclasses.replace(loop, kp=loop.kp * factor, kv=loop.kv * factor)
    above = dataclasses.replace(loop, kp=loop.kp * (factor + 0.02), kv=loop.kv * (factor + 0.02))
    assert not loop_mode(at, 5e-3).unstable and loop_mode(above, 5e-3).unstable


def test_the_g1_ankle_roll_sets_its_margin_and_a_5_ms_delay_is_named_before_the_simulation() -> None:
    """The G1 stood on 15 of 15 rises with 2 ms and on none with 5 ms: its ankle-roll loops are
    the first to turn unstable, between the two. The CB's legs hold to past 5 ms."""
    g1 = pd_check(load_robot("g1"), SimSettings())
    assert 2e-3 < g1.margin_s < 3e-3 and "ankle_roll" in g1.margin_joint
    at5 = pd_check(load_robot("g1"), SimSettings(delay_ms=5.0))
    legs = [u.joint for u in at5.unstable_legs]
    assert {"left_ankle_roll_joint", "right_ankle_roll_joint"} <= set(legs)
    warning = at5.warning()
    assert warning.startswith("the joint PD is unstable with a 5 ms delay: left_ankle_roll_joint") or \
        warning.startswith("the joint PD is unstable with a 5 ms delay: right_ankle_roll_joint")
    assert "unloaded foot" in warning and "Stable up to 2.6 ms" in warning
    assert not pd_check(load_robot("g1"), SimSettings(delay_ms=2.0)).unstable
    cb = pd_check(load_robot("cb"), SimSettings(delay_ms=5.0))
    assert cb.unstable_legs == () and cb.margin_s > 4.5e-3
    assert "expect it to shake" in cb.warning()


def test_the_gain_scale_is_played_as_the_simulation_scales_it() -> None:
    """Half the gains: the G1's margin widens, and the advice names an absolute gain scale."""
    g1 = load_robot("g1")
    full, half = pd_check(g1, SimSettings(delay_ms=5.0)), pd_check(g1, SimSettings(delay_ms=5.0, gain_scale=0.5))
    assert half.margin_s > full.margin_s
    assert half.stable_gain_scale == pytest.approx(full.stable_gain_scale, abs=0.02)
    assert "at gain scale 0.5" in half.warning()


def test_a_delay_warning_reaches_the_verdict_and_the_summary(natural_session_plan) -> None:
    """Feasible plans keep their verdict and gain a caveat: the check names the controller, not the
    plan, and no figure it has separates falls from stands on both robots."""
    from solvers.retarget.retargeter import RetargetResult

    traj, desc = natural_session_plan
    base = RetargetResult(trajectory=traj, reports=[], zmp_margin_m=np.array([0.05]),
                          support_polygon=np.zeros((0, 2)), seat_off_frame=0, fps=30.0,
                          plan_feasible=True, planned_margin_min_m=0.05, joint_speed_ratio_max=0.5)
    quiet = dataclasses.replace(base, pd=pd_check(desc, SimSettings()))
    loud = dataclasses.replace(base, pd=pd_check(desc, SimSettings(delay_ms=8.0)))
    assert quiet.feasible and loud.feasible
    assert " · but " not in quiet.verdict()
    assert loud.verdict().startswith("feasible") and " · but the joint PD is unstable with a 8 ms delay" in loud.verdict()
    summary = loud.summary()
    assert summary["pd_delay_margin_ms"] == pytest.approx(quiet.pd.margin_s * 1e3)
    assert "l_ankle_roll" in summary["pd_unstable_joints"] and summary["pd_warning"]
    assert quiet.summary()["pd_unstable_joints"] == [] and quiet.summary()["pd_warning"] is None
    assert math.isfinite(summary["pd_delay_margin_ms"])


def test_every_actuated_hinge_gets_a_loop_and_the_legs_are_the_ones_above_a_sole() -> None:
    for robot in ("cb", "g1"):
        desc = load_robot(robot)
        model = desc.mj_spec().compile()
        soles = tuple(model.body(int(model.site_bodyid[model.site(s).id])).name for s in desc.sole_sites)
        loops = joint_loops(model, soles)
        assert len(loops) == model.nu
        legs = {loop.joint for loop in loops if loop.carries_sole}
        assert all(("knee" in j or "hip" in j or "ankle" in j) for j in legs) and len(legs) == 12
        assert all(loop.inertia_kgm2 > 0 for loop in loops)


# ---- The per-joint model against MuJoCo's own linearization of the whole robot on its feet.

def _standing(desc) -> tuple[mujoco.MjModel, mujoco.MjData, np.ndarray]:
    """The robot's scene (the chair out of reach), standing at qpos0 with the soles on the floor,
    settled under its own position actuators; the ctrl limits off, as the delayed PD plays."""
    model = scene.robot_model(desc)
    model.actuator_ctrllimited[:] = 0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    soles = [model.site(s).id for s in desc.sole_sites]
    data.qpos[2] -= float(data.site_xpos[soles, 2].min()) - 0.001
    ctrl = data.qpos[model.jnt_qposadr[model.actuator_trnid[:, 0]]].copy()
    data.ctrl[:] = ctrl
    mujoco.mj_step(model, data, nstep=750)
    assert np.abs(data.qvel).max() < 1e-2 and data.ncon >= 2  # at rest, on its feet
    return model, data, ctrl


def _whole_body_radius(model: mujoco.MjModel, data: mujoco.MjData, delay_s: float,
                       delayed: np.ndarray | None = None) -> float:
    """The largest |eigenvalue| of one step of the whole robot, contacts included, under the
    delayed PD ``delayed_pd.step_feedback`` plays (the control carries the measured state, the
    torque is the offset buffered ``delay`` earlier, a fraction of a step blended). The step's
    derivatives are MuJoCo's (``mjd_transitionFD``); the floating base's neutral modes (where
    it stands on the floor, its heading: eigenvalue 1) are left out. ``delayed`` (nu,) bool: the
    actuators that get the delay (default all; the others act at once)."""
    nv, nu = model.nv, model.nu
    a, b = np.zeros((2 * nv, 2 * nv)), np.zeros((2 * nv, nu))
    mujoco.mjd_transitionFD(model, data, 1e-6, True, a, b, None, None)
    dof = model.jnt_dofadr[model.actuator_trnid[:, 0]]
    ratio = -model.actuator_biasprm[:, 2] / -model.actuator_biasprm[:, 1]
    measured = np.zeros((nu, 2 * nv))  # q + (kv/kp) q' of each actuated joint
    measured[np.arange(nu), dof] = 1.0
    measured[np.arange(nu), nv + dof] = ratio
    steps = delay_s / model.opt.timestep
    n = int(math.floor(steps + 1e-9))
    f = steps - n
    size = 2 * nv + (n + 1) * nu  # the state, then the offsets o[k-1] .. o[k-n-1]

    def offset(j: int) -> np.ndarray:  # o[k-j] over the augmented state
        rows = np.zeros((nu, size))
        if j == 0:
            rows[:, :2 * nv] = -measured
        else:
            rows[:, 2 * nv + (j - 1) * nu:2 * nv + j * nu] = np.eye(nu)
        return rows

    state = np.eye(2 * nv, size)
    late = np.ones(nu, bool) if delayed is None else np.asarray(delayed, bool)
    applied = np.where(late[:, None], (1.0 - f) * offset(n) + f * offset(n + 1), offset(0))
    ctrl = measured @ state + applied
    step = np.zeros((size, size))
    step[:2 * nv] = a @ state + b @ ctrl
    for j in range(n + 1):
        step[2 * nv + j * nu:2 * nv + (j + 1) * nu] = offset(j)
    eig = np.linalg.eigvals(step)
    return float(np.abs(eig[np.abs(eig - 1.0) > 1e-5]).max())


@pytest.mark.parametrize("robot, delay_ms", [("cb", 5.5), ("g1", 5.0)])
def test_free_links_match_the_whole_robot_and_a_flat_loaded_foot_is_steadier_than_a_free_one(
        robot: str, delay_ms: float) -> None:
    """What the module docstring rests on. Linearized whole, standing on both feet (joint dry
    friction off: it holds a small-signal loop still, see the next test):
    - the fastest-growing mode is the worst free-link loop of the per-joint model (an arm joint),
      growing as fast;
    - with the delay on the leg joints alone, the robot on its feet is stable where the per-joint
      model's free foot grows: a foot pressed flat on the floor is steadier than one in the air,
      so a fall needs a foot to lift."""
    desc = load_robot(robot)
    model, data, _ = _standing(desc)
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    loops = joint_loops(model, _sole_bodies(model, desc))
    delay_s = delay_ms * 1e-3
    free = max(loop_mode(loop, delay_s).radius for loop in loops if not loop.carries_sole)
    assert free > 1.0 and _whole_body_radius(model, data, delay_s) == pytest.approx(free, rel=2e-3)
    legs = {loop.actuator for loop in loops if loop.carries_sole}
    on_legs = np.array([model.actuator(a).name in legs for a in range(model.nu)])
    assert max(loop_mode(loop, delay_s).radius for loop in loops if loop.carries_sole) > 1.0
    assert _whole_body_radius(model, data, delay_s, delayed=on_legs) < 1.0


def test_the_g1s_joint_friction_holds_a_small_oscillation_still() -> None:
    """Every G1 joint has 0.3 N m of dry friction: linearized with it, the standing robot is
    stable even with 8 ms of delay, since a small enough oscillation never breaks it loose. So the
    small-signal picture says nothing of the G1's falls; the per-joint model leaves friction out
    and describes an oscillation large enough to break loose (the seat-off load transfer is one)."""
    desc = load_robot("g1")
    model, data, _ = _standing(desc)
    assert model.dof_frictionloss[6:].min() > 0
    assert _whole_body_radius(model, data, 8e-3) < 1.0
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_FRICTIONLOSS)
    assert _whole_body_radius(model, data, 8e-3) > 1.0


def _sole_bodies(model: mujoco.MjModel, desc) -> tuple[str, ...]:
    return tuple(model.body(int(model.site_bodyid[model.site(s).id])).name for s in desc.sole_sites)
