"""The ankle drives held to what the loaded sole carries (solvers.sim.sole_limit): the bounds follow
the sole's geometry and load, the COP then stays the plan's margin inside, and a G1 rise that rocked
heel to toe under the plain PD stands flat-footed."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pytest

from solvers.retarget.com_plan import ComPlanSettings
from solvers.robot.registry import load_robot
from solvers.settings import SimSettings
from solvers.sim.controller import seated_qpos, settle
from solvers.sim.scene import build_sim_scene, chair_for
from solvers.sim.sole_limit import SOLE_MARGIN_M, sole_limit
from solvers.sim.playback import simulate
from tests.test_simulation import OUT_OF_THE_WAY_CHAIR, sitting_hold, standing_lean

REAL = Path(__file__).resolve().parents[2] / "shared" / "data" / "real"


def test_the_margin_is_the_com_plans_own() -> None:
    # The drives limit only what the plan itself never asks for.
    assert SOLE_MARGIN_M == ComPlanSettings().zmp_margin_m


@pytest.mark.parametrize("robot", ["cb", "g1"])
def test_the_bounds_span_the_shrunk_sole_times_its_load(robot: str) -> None:
    desc = load_robot(robot)
    traj = sitting_hold(desc)
    scene = build_sim_scene(desc, chair_for(desc, traj, SimSettings()))
    model = scene.model
    data = mujoco.MjData(model)
    qpos = seated_qpos(model, scene, traj)
    settle(model, data, scene, qpos, np.zeros(model.nu))
    limit = sole_limit(desc, model, data, scene.sensor)
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, d.joint) for d in limit.drives]
    # Each sole limits its ankle pitch and roll drives, nothing above them.
    assert len(names) == 4 and sum("pitch" in n for n in names) == 2 and sum("roll" in n for n in names) == 2
    assert not any("knee" in n or "hip" in n for n in names)
    for d in limit.drives:
        # An unloaded drive may still hold the foot below it: a few N m, never the body's weight.
        assert 0.0 < d.free_nm < 5.0
    force = np.full(len(limit.drives), 300.0)
    lo, hi = limit.torque_bounds_nm(data, force)
    assert np.all(lo < 0) and np.all(hi > 0)
    free = np.array([d.free_nm for d in limit.drives])
    span = (hi - lo - 2 * free) / force
    for n, s in zip(names, span):
        # A pitch axis moves the COP along the sole, a roll axis across it (axes within a few deg).
        full = desc.foot_length_m if "pitch" in n else desc.foot_width_m
        assert s == pytest.approx(full - 2 * SOLE_MARGIN_M, rel=0.05), n
    # Twice the load, twice the torque the sole carries.
    lo2, hi2 = limit.torque_bounds_nm(data, 2 * force)
    np.testing.assert_allclose(hi2 - free, 2 * (hi - free))


def _matrix_bounds(limit, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """The bounds as the matrix expressions of sole_limit's docstring, in numpy."""
    lo, hi = [], []
    for d in limit.drives:
        rot = data.site_xmat[d.site].reshape(3, 3)
        f = abs(float(rot[2] @ data.sensordata[d.force_adr:d.force_adr + 3]))
        axis = rot.T @ data.xaxis[d.joint]
        anchor = rot.T @ (data.xanchor[d.joint] - data.site_xpos[d.site])
        ends = [axis[1] * (sx * limit.half_length_m - anchor[0]) - axis[0] * (sy * limit.half_width_m - anchor[1])
                for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
        lo.append(f * min(ends) - d.free_nm)
        hi.append(f * max(ends) + d.free_nm)
    return np.array(lo), np.array(hi)


@pytest.mark.parametrize("robot", ["cb", "g1"])
def test_the_per_step_clamp_is_the_matrix_expressions_to_the_bit(robot: str) -> None:
    # The clamp runs every step in scalar arithmetic: it must not change the simulation's bits.
    desc = load_robot(robot)
    traj = sitting_hold(desc)
    scene = build_sim_scene(desc, chair_for(desc, traj, SimSettings()))
    model = scene.model
    data = mujoco.MjData(model)
    settle(model, data, scene, seated_qpos(model, scene, traj), np.zeros(model.nu))
    limit = sole_limit(desc, model, data, scene.sensor)
    rng = np.random.default_rng(0)
    for _ in range(20):
        data.ctrl[:] = rng.normal(0.0, 0.3, model.nu)
        mujoco.mj_step(model, data, nstep=5)
        lo, hi = _matrix_bounds(limit, data)
        got_lo, got_hi = limit.torque_bounds_nm(data, limit.normal_forces_n(data))
        np.testing.assert_array_equal(got_lo, lo)
        np.testing.assert_array_equal(got_hi, hi)


def test_off_it_is_the_position_actuators_exactly() -> None:
    from solvers.sim.delayed_pd import feedback_pd

    desc = load_robot("cb")
    traj = sitting_hold(desc)
    scene = build_sim_scene(desc, chair_for(desc, traj, SimSettings()))
    data = mujoco.MjData(scene.model)
    assert feedback_pd(scene.model, data, SimSettings(), np.zeros((3, scene.model.nu))) is None


def test_a_lean_within_the_plans_margin_keeps_the_cop_off_the_toes() -> None:
    """The COM leans 5 cm ahead in 1 s. The plain PD's stiff ankles push the COP to within 1 cm of
    the toes while they brake the lean; limited, it stays at least 1 cm inside throughout."""
    desc = load_robot("cb")
    lean = standing_lean(desc, 0.05, 1.0, 1.5)
    plain = simulate(desc, lean, SimSettings(hold_s=0.5, sole_limited_ankles=False), chair=OUT_OF_THE_WAY_CHAIR)
    limited = simulate(desc, lean, SimSettings(hold_s=0.5), chair=OUT_OF_THE_WAY_CHAIR)
    assert plain.stood_up and limited.stood_up
    assert plain.cop_inside_1cm_fraction < 0.97
    assert limited.cop_inside_1cm_fraction == 1.0


@pytest.mark.skipif(not (REAL / "s4_STS1.trc").is_file(), reason="needs ../shared/data/real")
def test_a_fast_g1_rise_that_rocked_heel_to_toe_stands_flat_footed() -> None:
    """s4_STS1 rise 2 on the G1: under the plain PD the robot rode its toe, then its heel, then its
    toe again (COP 1 cm inside on 0.28 of the stance); limited, on more than 0.9 of it."""
    from solvers.human.loading import load_clip
    from solvers.pipeline import retarget_clip

    desc = load_robot("g1")
    clip = load_clip(REAL / "s4_STS1.trc", mot_path=REAL / "s4_STS1.mot")
    traj = retarget_clip(clip, "g1", rise_index=2, robot=desc, time_scale=1.0,
                         sim_settings=SimSettings(sole_limited_ankles=False)).result.trajectory
    plain = simulate(desc, traj, SimSettings(sole_limited_ankles=False))
    limited = simulate(desc, traj, SimSettings())
    assert plain.stood_up and limited.stood_up
    assert plain.cop_inside_1cm_fraction < 0.5
    assert limited.cop_inside_1cm_fraction >= 0.9


@pytest.mark.parametrize("command", ["simulate", "batch", "retarget"])
def test_plain_ankles_on_the_command_line_turns_the_limit_off(command: str) -> None:
    from studio.cli import build_parser
    from studio.commands.settings_flags import settings_from_args

    parser = build_parser()
    given = settings_from_args(parser.parse_args([command, "x.json", "--plain-ankles"]), SimSettings)
    default = settings_from_args(parser.parse_args([command, "x.json"]), SimSettings)
    assert given.sole_limited_ankles is False and default.sole_limited_ankles is True
    assert "ankles not limited by the soles" in given.in_words() and default.in_words() == ""
