"""The planner's own MuJoCo model (solvers.robot.planner_model): the true robot's MJCF structure with
the plan's mass model, on which every pre-run check rehearses; the true robot is the simulation's."""
from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from solvers.retarget.alignment import sitting_q
from solvers.robot.description import RobotDescription
from solvers.robot.registry import load_robot
from solvers.robot.joint_map import JointMap
from solvers.robot.planner_model import pin_joint_frames, pin_joint_of, zero_posture_body_frames

ROOT = Path(__file__).resolve().parents[1]
MASS_TOL_KG = 1e-6
COM_TOL_M = 1e-6

CASES = [("cb", "identified"), ("cb", "cad"), ("g1", "identified"), ("g1", "cad")]  # G1: 0.4-2.5 s each


def _postures(pin_model: pin.Model, desc: RobotDescription, n_random: int = 3) -> list[np.ndarray]:
    """The stored sitting posture and ``n_random`` random ones (joints and base in +-1)."""
    rng_bounds = np.ones(pin_model.nq)
    np.random.seed(7)  # pin.randomConfiguration draws from numpy's global generator
    out = [sitting_q(pin_model, desc.sitting_posture())]
    for _ in range(n_random):
        q = pin.randomConfiguration(pin_model, -rng_bounds, rng_bounds)
        q[3:7] /= np.linalg.norm(q[3:7])
        out.append(q)
    return out


def mass_and_com_errors(desc: RobotDescription, mass_model: str) -> tuple[float, float]:
    """(|total mass difference| kg, largest whole-body COM distance m) between the planner's MJCF
    and pinocchio on the same URDF, over the sitting posture and three random ones."""
    model = desc.mj_spec(mass_model).compile()
    data = mujoco.MjData(model)
    pin_model = desc.pin_model(mass_model)
    pin_data = pin_model.createData()
    jmap = JointMap.build(pin_model, model)
    root = model.body(desc.root_link).id
    mass_err = abs(float(model.body_subtreemass[root]) - pin.computeTotalMass(pin_model))
    com_err = 0.0
    for q in _postures(pin_model, desc):
        data.qpos[:] = jmap.pin_to_mj_qpos(q, nq_mj=model.nq)
        mujoco.mj_forward(model, data)
        com_err = max(com_err, float(np.linalg.norm(pin.centerOfMass(pin_model, pin_data, q)
                                                      - data.subtree_com[root])))
    return mass_err, com_err


@pytest.mark.parametrize(("robot", "mass_model"), CASES)
def test_the_planner_model_weighs_and_balances_as_its_urdf(robot: str, mass_model: str) -> None:
    mass_err, com_err = mass_and_com_errors(load_robot(robot), mass_model)
    assert mass_err < MASS_TOL_KG and com_err < COM_TOL_M


@pytest.mark.parametrize(("robot", "mass_model"), CASES)
def test_each_body_carries_its_pinocchio_joints_lumped_inertia(robot: str, mass_model: str) -> None:
    """Body frames are the pinocchio joint frames at the zero posture (so no transform is needed for
    these robots), and each body's mass, COM and full inertia are ``model.inertias[joint]``; a body
    without a joint (the sole) is massless, its URDF link's mass being in its parent's joint."""
    desc = load_robot(robot)
    spec = desc.mj_spec(mass_model)
    pin_model = desc.pin_model(mass_model)
    bodies, joints = zero_posture_body_frames(spec), pin_joint_frames(pin_model)
    model = spec.compile()
    jointless = []
    for body in spec.bodies[1:]:
        b = model.body(body.name)
        joint = pin_joint_of(body, pin_model)
        if joint is None:
            jointless.append(body.name)
            assert b.mass[0] == 0.0
            continue
        np.testing.assert_allclose(bodies[body.name][0], joints[joint][0], atol=1e-12)
        np.testing.assert_allclose(bodies[body.name][1], joints[joint][1], atol=1e-12)
        expected = pin_model.inertias[joint]
        rot = np.zeros(9)
        mujoco.mju_quat2Mat(rot, b.iquat)
        rot = rot.reshape(3, 3)
        inertia = rot @ np.diag(b.inertia) @ rot.T
        assert b.mass[0] == pytest.approx(expected.mass, abs=1e-12)
        np.testing.assert_allclose(b.ipos, expected.lever, atol=1e-12)
        np.testing.assert_allclose(inertia, expected.inertia, atol=1e-9)
    assert sorted(jointless) == sorted(desc.sole_frames)


def test_the_true_masses_never_reach_the_planner_and_the_actuators_are_the_robots(monkeypatch) -> None:
    """Every inertial comes from the URDF: the true MJCF's masses tripled change nothing. Armature,
    damping and the position actuators are the MJCF's (the robot's drives, not a mass parameter)."""
    desc = load_robot("cb")
    planner = desc.mj_spec("identified").compile()
    true = desc.mj_spec("true").compile()
    np.testing.assert_array_equal(planner.dof_armature, true.dof_armature)
    np.testing.assert_array_equal(planner.dof_damping, true.dof_damping)
    np.testing.assert_array_equal(planner.actuator_gainprm, true.actuator_gainprm)
    np.testing.assert_array_equal(planner.actuator_biasprm, true.actuator_biasprm)
    assert abs(true.body_subtreemass[1] - planner.body_subtreemass[1]) < 0.1  # the identification's work
    assert np.abs(true.body_mass - planner.body_mass).max() > 0.3  # distributed otherwise

    structure = RobotDescription.mjcf_structure_spec

    def heavier(self: RobotDescription) -> mujoco.MjSpec:
        spec = structure(self)
        for body in spec.bodies[1:]:
            body.mass *= 3.0
        return spec

    monkeypatch.setattr(RobotDescription, "mjcf_structure_spec", heavier)
    poisoned = desc.mj_spec("identified").compile()
    np.testing.assert_array_equal(poisoned.body_mass, planner.body_mass)
    np.testing.assert_array_equal(poisoned.body_inertia, planner.body_inertia)
    assert desc.mj_spec("true").compile().body_subtreemass[1] == pytest.approx(3 * true.body_subtreemass[1])


class TrueRobotConsulted(AssertionError):
    """Raised by the guard below when something asks for the simulated robot's MJCF."""


def _guard_the_true_robot(monkeypatch) -> list[str]:
    """Make a request for the true robot's MJCF raise, with every compiled-model cache emptied so
    a cached true scene cannot stand in for one; returns the mass models asked for."""
    from solvers.retarget import floor_clearance
    from solvers.sim import pd_stability, scene

    monkeypatch.setattr(scene, "_SCENES", {})
    monkeypatch.setattr(floor_clearance, "_SCENES", {})
    monkeypatch.setattr(pd_stability, "_LOOPS", {})
    monkeypatch.setattr(pd_stability, "_CHECKS", {})
    asked: list[str] = []
    real = RobotDescription.mj_spec

    def guarded(self: RobotDescription, mass_model: str = "true") -> mujoco.MjSpec:
        asked.append(mass_model)
        if mass_model == "true":
            raise TrueRobotConsulted(f"the true robot's MJCF was asked for ({self.robot_id})")
        return real(self, mass_model)

    monkeypatch.setattr(RobotDescription, "mj_spec", guarded)
    return asked


@pytest.mark.parametrize("mass_model", ["identified", "cad"])
def test_no_pre_run_check_loads_the_true_robot_and_the_simulation_does(monkeypatch, mass_model: str) -> None:
    """A retarget (COM plan, IK, then in ``planner.clip_result`` the tipping check, the floor check,
    the held-feet replay, the PD check and the free rehearsal) never asks for the true robot; the playback of its
    result does. The placement is made first, unguarded: on a chair other than its own the robot's
    seated posture is measured by settling it in MuJoCo (``solvers.robot.chair_fit``), as one would
    seat the hardware and read its joints."""
    from solvers.human.loading import load_clip
    from solvers.pipeline import place_robot, prepare_rise, retarget
    from solvers.settings import AlignmentSettings, IKSettings, SimSettings
    from solvers.sim.playback import simulate

    rise = prepare_rise(load_clip(ROOT / "assets" / "clips" / "sts_natural.c3d"))
    placement = place_robot(rise, load_robot("cb"), AlignmentSettings())
    asked = _guard_the_true_robot(monkeypatch)
    out = retarget(rise, placement, IKSettings(mass_model=mass_model))
    result = out.result
    assert result.tip is not None and result.floor is not None and result.held is not None
    assert result.pd is not None and result.statically_feasible
    assert result.rehearsal is not None and result.rehearsal.mass_model == mass_model
    assert asked and set(asked) == {mass_model}
    with pytest.raises(TrueRobotConsulted):
        simulate(out.retargeter.desc, result.trajectory, SimSettings())
    assert asked[-1] == "true"


def test_the_floor_check_sags_the_planners_arms_not_the_true_robots(natural_session_plan) -> None:
    """The gravity sag the floor check predicts is the planner's: the identification lumps the arms
    into its torso link and leaves them their CAD masses, so on the identified and the CAD model the
    arm joints sag alike (shoulder pitch about 14.8 mrad on the natural rise), and less than on the
    true robot, whose upper arms and forearms carry 0.4 and 0.3 kg more each (about 16.3 mrad)."""
    from solvers.retarget.floor_clearance import _FloorScene

    traj, desc = natural_session_plan
    sag = {mm: np.abs(_FloorScene(desc, mm).tracking_error(traj)).mean(axis=0)
           for mm in ("true", "identified", "cad")}
    for joint in ("l_shoulder_pitch", "r_shoulder_pitch", "l_elbow", "r_elbow"):
        k = traj.joint_names.index(joint)
        assert sag["identified"][k] == pytest.approx(sag["cad"][k], rel=1e-9)
        assert sag["true"][k] > 1.05 * sag["identified"][k]


def test_a_rehearsal_refuses_to_play_the_true_robot() -> None:
    from solvers.retarget.rehearsal import rehearse

    with pytest.raises(ValueError, match="planner's robot"):
        rehearse(load_robot("cb"), None, None, "true")  # type: ignore[arg-type]
