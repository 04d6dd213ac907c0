"""Compiled MuJoCo models are kept per robot and chair, and the IK's URDF drops the meshes:
neither may change what a caller computes."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import pinocchio as pin

from solvers.robot.registry import load_robot
from solvers.robot.urdf_spec import kinematic_urdf
from solvers.settings import SimSettings
from solvers.sim.scene import apply_gains, build_sim_scene, chair_from_posture, robot_model


def test_each_caller_gets_a_model_of_its_own() -> None:
    desc = load_robot("cb")
    chair = chair_from_posture(desc.sitting_posture())
    first = build_sim_scene(desc, chair)
    kp = first.model.actuator_gainprm[:, 0].copy()
    apply_gains(first.model, SimSettings(gain_scale=3.0))
    second = build_sim_scene(desc, chair)
    assert second.model is not first.model
    np.testing.assert_array_equal(second.model.actuator_gainprm[:, 0], kp)
    assert robot_model(desc) is not robot_model(desc)
    # Another chair is another scene.
    low = build_sim_scene(desc, dataclasses.replace(chair, seat_height_m=chair.seat_height_m - 0.05))
    assert not np.allclose(low.model.geom_pos, second.model.geom_pos)


def test_the_ik_urdf_keeps_the_tree_and_the_masses_without_the_shapes() -> None:
    for robot in ("cb", "g1"):
        text = load_robot(robot).urdf_for("identified").read_text()
        bare = kinematic_urdf(text)
        assert "<visual" in text and "<visual" not in bare and "<collision" not in bare
        full, kin = (pin.buildModelFromXML(t, pin.JointModelFreeFlyer()) for t in (text, bare))
        assert kin.nq == full.nq and list(kin.names) == list(full.names)
        q = pin.neutral(full)
        q[7:] = np.random.default_rng(0).uniform(-0.3, 0.3, full.nq - 7)
        d_full, d_kin = full.createData(), kin.createData()
        np.testing.assert_allclose(pin.centerOfMass(kin, d_kin, q), pin.centerOfMass(full, d_full, q), atol=1e-12)
        assert pin.computeTotalMass(kin) == pin.computeTotalMass(full)


def test_a_fixed_chair_moved_after_compiling_plays_as_one_compiled_there() -> None:
    """Every fixed chair is one compiled scene, moved to the seat height and front edge asked for:
    the seated robot drops onto it and settles exactly as on a chair compiled at that height."""
    import mujoco

    from solvers.robot.build import sitting_scene
    from solvers.sim.scene import _compile_sim_scene

    desc = load_robot("cb")
    _, seated, _ = sitting_scene(desc)  # the robot in its stored posture on its own chair
    own = chair_from_posture(desc.sitting_posture())
    chair = dataclasses.replace(own, seat_height_m=own.seat_height_m - 0.02, front_x_m=own.front_x_m + 0.01)
    moved = build_sim_scene(desc, chair).model
    compiled = _compile_sim_scene(desc, chair).model
    qpos = []
    for model in (moved, compiled):
        data = mujoco.MjData(model)
        data.qpos[:] = seated.qpos
        data.ctrl[:] = seated.ctrl
        for _ in range(300):
            mujoco.mj_step(model, data)
        assert any(model.geom_bodyid[c.geom[k]] == model.body("chair").id
                   for c in data.contact[:data.ncon] for k in (0, 1))  # it sits on the seat
        qpos.append(data.qpos.copy())
    np.testing.assert_allclose(qpos[0], qpos[1], atol=1e-9)
    assert abs(qpos[0][2] - seated.qpos[2]) > 0.01  # it dropped onto the lower seat
    data = mujoco.MjData(moved)
    mujoco.mj_forward(moved, data)
    seat = moved.geom("seat").id
    assert data.geom_xpos[seat][2] + moved.geom_size[seat][2] == pytest.approx(chair.seat_height_m)


def test_the_robot_alone_and_the_held_feet_scene_are_the_plain_robots_dynamics() -> None:
    """``robot_model`` is the scene with its chair out of reach, and every scene carries the sole
    welds, off: neither the far chair nor the inactive welds may change the robot's mass matrix,
    its bias forces or a step of its fall."""
    import mujoco

    for robot in ("cb", "g1"):
        desc = load_robot(robot)
        plain = desc.mj_spec().compile()
        alone = robot_model(desc)
        assert alone.nq == plain.nq and alone.nv == plain.nv and alone.nu == plain.nu
        assert not alone.eq_active0.any()  # the sole welds are there, and off
        rng = np.random.default_rng(1)
        qpos = plain.qpos0.copy()
        qpos[2] += 0.5  # in the air: no contact in either
        qpos[7:] += rng.uniform(-0.2, 0.2, plain.nq - 7)
        out = []
        for model in (plain, alone):
            data = mujoco.MjData(model)
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            qm = np.zeros((model.nv, model.nv))
            mujoco.mj_fullM(model, data, qm)
            for _ in range(20):
                mujoco.mj_step(model, data)
            out.append((qm, data.qfrc_bias.copy(), data.qpos.copy()))
        for a, b in zip(*out):
            np.testing.assert_allclose(a, b, atol=1e-12)
        chair = chair_from_posture(desc.sitting_posture())
        held, free = build_sim_scene(desc, chair, hold_feet=True), build_sim_scene(desc, chair)
        assert len(held.held_soles) == len(desc.sole_sites) and free.held_soles == ()
        np.testing.assert_array_equal(held.model.eq_data, free.model.eq_data)
