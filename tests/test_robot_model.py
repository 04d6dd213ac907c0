"""The default robot: files load everywhere, both formats agree, the mass models differ as designed."""
from __future__ import annotations

import filecmp

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from solvers.robot.build import build_robot, hold_sitting
from solvers.robot.kinematics import pin_model_from_urdf_string
from solvers.robot.joint_map import JointMap
from solvers.robot.writers import mjcf_string, urdf_string
from file_compare import assert_json_close, assert_xml_close


def test_urdf_loads_in_pinocchio_placo_and_yourdfpy(cb):
    import placo
    import yourdfpy

    model = pin.buildModelFromUrdf(str(cb.urdf_path), pin.JointModelFreeFlyer())
    assert model.nq == 7 + 31 and model.nv == 6 + 31
    robot = placo.RobotWrapper(str(cb.urdf_path), placo.Flags.ignore_collisions)
    assert len(robot.joint_names()) == 31
    urdf = yourdfpy.URDF.load(str(cb.urdf_path))
    assert len(urdf.actuated_joint_names) == 31
    assert len(urdf.scene.geometry) > 20  # the trimesh visual meshes resolved


def test_mjcf_compiles_with_sole_sensors(cb):
    model = mujoco.MjModel.from_xml_path(str(cb.mjcf_path))
    assert model.nu == 31
    names = {model.sensor(i).name for i in range(model.nsensor)}
    assert {"l_sole_ft_force", "l_sole_ft_torque", "r_sole_ft_force", "r_sole_ft_torque"} <= names


def _pin_com(model, q):
    return pin.centerOfMass(model, model.createData(), q)


@pytest.mark.parametrize("mass_model", ["cad", "true"])
def test_pinocchio_and_mujoco_com_agree_on_the_same_mass_model(cb, mass_model):
    spec = cb.spec_factory()
    pin_model = pin_model_from_urdf_string(urdf_string(spec, mass_model))
    mj_model = mujoco.MjModel.from_xml_string(mjcf_string(spec, mass_model))
    mj_data = mujoco.MjData(mj_model)
    jmap = JointMap.build(pin_model, mj_model)
    rng = np.random.default_rng(0)
    for _ in range(50):
        q = pin.randomConfiguration(pin_model, -np.ones(pin_model.nq), np.ones(pin_model.nq))
        q[:3] = rng.uniform(-1, 1, 3)
        mj_data.qpos[:] = jmap.pin_to_mj_qpos(q, nq_mj=mj_model.nq)
        mujoco.mj_kinematics(mj_model, mj_data)
        mujoco.mj_comPos(mj_model, mj_data)
        mj_com = mj_data.subtree_com[1]
        np.testing.assert_allclose(mj_com, _pin_com(pin_model, q), atol=1e-9, rtol=0)
        assert abs(mj_model.body_subtreemass[1] - pin.computeTotalMass(pin_model)) < 1e-9


def test_true_mass_is_half_again_cad_and_its_com_lower_and_behind(cb):
    spec = cb.spec_factory()
    cad, true = spec.total_mass("cad"), spec.total_mass("true")
    assert 1.4 <= true / cad <= 1.6
    models = {m: pin_model_from_urdf_string(urdf_string(spec, m)) for m in ("cad", "true")}
    q0 = pin.neutral(models["cad"])
    com_cad, com_true = _pin_com(models["cad"], q0), _pin_com(models["true"], q0)
    assert com_true[2] < com_cad[2] - 0.02
    assert com_true[0] < com_cad[0] - 0.01


def test_urdf_carries_cad_and_mjcf_carries_true_mass(cb):
    spec = cb.spec_factory()
    pin_model = pin.buildModelFromUrdf(str(cb.urdf_path), pin.JointModelFreeFlyer())
    assert pin.computeTotalMass(pin_model) == pytest.approx(spec.total_mass("cad"), abs=1e-9)
    mj_model = mujoco.MjModel.from_xml_path(str(cb.mjcf_path))
    assert mj_model.body_subtreemass[1] == pytest.approx(spec.total_mass("true"), abs=1e-9)


def test_committed_files_equal_a_fresh_generation(cb, tmp_path):
    build_robot(cb, tmp_path)
    for name in (cb.urdf_file, cb.mjcf_file):
        assert_xml_close((tmp_path / name).read_text(), (cb.directory / name).read_text())
    assert_json_close((tmp_path / cb.sitting_file).read_text(), (cb.directory / cb.sitting_file).read_text())
    fresh = sorted(p.name for p in (tmp_path / "meshes").iterdir())
    committed = sorted(p.name for p in (cb.directory / "meshes").iterdir())
    assert fresh == committed
    match, mismatch, errors = filecmp.cmpfiles(tmp_path / "meshes", cb.directory / "meshes", fresh, shallow=False)
    assert not mismatch and not errors


def test_sitting_posture_is_statically_stable_on_the_chair(cb):
    drift = hold_sitting(cb, seconds=2.0)
    assert drift.base_translation_m < 0.005
    assert drift.base_tilt_rad < 0.02
    assert drift.max_joint_speed_rad_s < 0.05
    assert drift.chair_force_n > 0.5 * 9.81 * 40  # the seat carries the body


def test_seated_robot_has_both_feet_on_the_floor_carrying_weight(cb):
    from solvers.robot.build import sitting_scene

    model, data, _ = sitting_scene(cb)
    for _ in range(500):
        mujoco.mj_step(model, data)
    for site in cb.sole_sites:
        assert abs(data.site(site).xpos[2]) < 0.002, site
    # Like a seated person, the robot rests part of its weight on its feet; with none, the first lean
    # of the trunk lifts them and they slide.
    from solvers.robot.build import feet_load_share

    assert 0.1 < feet_load_share(model, data, cb) < 0.5


def test_file_comparison_tolerates_last_digit_noise_but_not_real_changes():
    base = '<robot name="cb"><link name="a"><inertia ixx="0.123456789012" iyy="0.0"/></link></robot>'
    noisy = '<robot name="cb"><link name="a"><inertia ixx="0.123456789013" iyy="-0.0"/></link></robot>'
    assert_xml_close(noisy, base)
    for changed in ('<robot name="cb"><link name="b"><inertia ixx="0.123456789012" iyy="0.0"/></link></robot>',
                    '<robot name="cb"><link name="a"><inertia ixx="0.1234568" iyy="0.0"/></link></robot>',
                    '<robot name="cb"><link name="a"><inertia ixx="0.123456789012"/></link></robot>',
                    '<robot name="cb"><link name="a"><inertia ixx="0.123456789012" iyy="0.0"/></link>'
                    '<link name="c"/></robot>'):
        with pytest.raises(AssertionError):
            assert_xml_close(changed, base)
    assert_json_close('{"q": {"a": -0.0, "b": 1.0000000000001}, "s": "x"}', '{"q": {"a": 0.0, "b": 1.0}, "s": "x"}')
    for changed in ('{"q": {"a": 0.0, "b": 1.001}, "s": "x"}', '{"q": {"b": 1.0, "a": 0.0}, "s": "x"}',
                    '{"q": {"a": 0.0, "b": 1.0}, "s": "y"}', '{"q": {"a": 0.0, "b": true}, "s": "x"}'):
        with pytest.raises(AssertionError):
            assert_json_close(changed, '{"q": {"a": 0.0, "b": 1.0}, "s": "x"}')


def test_each_joint_armature_is_its_drives_reflected_inertia_and_contacts_span_four_steps(cb):
    from solvers.robot.writers import CONTACT_TIME_CONSTANT_STEPS

    spec = cb.spec_factory()
    model = mujoco.MjModel.from_xml_path(str(cb.mjcf_path))
    for j in spec.joints:
        a = j.actuator
        expected = a.drives * a.rotor_inertia_kgm2 * a.gear_ratio ** 2
        assert model.dof_armature[model.joint(j.name).dofadr[0]] == pytest.approx(expected, rel=1e-12), j.name
    arm = {j.name: j.armature for j in spec.joints}
    # Bigger joints carry bigger drives: every leg/waist-pitch drive outweighs every arm drive, and
    # the wrists and neck have the smallest.
    big = [arm[n] for n in ("l_knee", "l_hip_pitch", "l_ankle_pitch", "waist_pitch")]
    assert min(big) > max(arm[n] for n in ("l_shoulder_pitch", "l_elbow")) > arm["l_wrist_roll"]
    assert arm["l_wrist_roll"] == arm["neck_pitch"]
    assert CONTACT_TIME_CONSTANT_STEPS >= 2.0  # MuJoCo cannot resolve a stiffer contact
    expected_solref = CONTACT_TIME_CONSTANT_STEPS * model.opt.timestep
    np.testing.assert_allclose(model.geom_solref[:, 0], expected_solref, rtol=1e-12)


@pytest.fixture(scope="module")
def example_natural_trajectory():
    from solvers.robot.description import PROJECT_ROOT
    from solvers.trajectory import RobotTrajectory

    return RobotTrajectory.from_arrays(dict(np.load(PROJECT_ROOT / "sessions" / "example_natural.npz")))


def test_robot_standing_still_survives_a_5_ms_actuation_delay(cb, example_natural_trajectory):
    from dataclasses import replace

    from solvers.settings import SimSettings
    from solvers.sim.playback import simulate

    traj = example_natural_trajectory
    n = 300  # 3 s at 100 Hz, then the 1 s hold
    last = lambda a: np.repeat(a[-1:], n, axis=0)  # noqa: E731
    still = replace(traj, time_s=np.arange(n) / 100.0, joints_rad=last(traj.joints_rad),
                    base_pos_m=last(traj.base_pos_m), base_quat_wxyz=last(traj.base_quat_wxyz),
                    com_planned_m=last(traj.com_planned_m), com_ik_m=last(traj.com_ik_m),
                    flagged=np.zeros(n, bool), zmp_m=None, com_human_m=None, seat_off_s=0.0)
    res = simulate(cb, still, SimSettings(delay_ms=5.0, hold_s=1.0))
    assert not res.fell, res.fall_reason
    tail = res.joint_error_rad[res.joint_error_rad.shape[0] // 2:]
    # No growing oscillation: every joint stays within a few milliradians over the last 2 s.
    assert float(np.max(np.ptp(tail, axis=0))) < 0.01
