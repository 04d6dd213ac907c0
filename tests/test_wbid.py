"""The whole-body inverse-dynamics controller (``SimSettings.controller = "id"``)."""
from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np
import pytest

from solvers.errors import InputError
from solvers.settings import SimSettings


@pytest.fixture(scope="module")
def natural_id_result(natural_session_plan):
    from solvers.sim.playback import simulate

    traj, desc = natural_session_plan
    return simulate(desc, traj, SimSettings(controller="id"))


def test_id_controller_stands_the_natural_session(natural_id_result):
    r = natural_id_result
    assert r.stood_up, r.summary()
    assert r.extra["controller"] == "id" and r.extra["base_state"] == "estimated"
    assert r.extra["qp_failures"] == 0
    # The estimator's base is within a centimetre of the truth on a clean run.
    assert r.extra["base_position_error_rms_m"] < 0.01


def test_id_reports_torque_against_limit_for_every_actuator(natural_id_result):
    torques = natural_id_result.extra["torques"]
    assert torques, "no torque report"
    for name, t in torques.items():
        assert 0.0 <= t["saturated_fraction"] <= 1.0, name
        assert t["peak_torque_nm"] <= t["limit_nm"] + 1e-6, name


def test_pd_path_reports_torques_too(natural_session_plan):
    from solvers.sim.playback import simulate

    traj, desc = natural_session_plan
    r = simulate(desc, traj, SimSettings(hold_s=0.2))
    assert r.extra["controller"] == "pd" and r.extra["torques"]


def _controller_on(desc, traj, perturb_true_masses: float):
    """The id loop built on a true scene whose masses and inertias are scaled by ``perturb_true_masses``."""
    from solvers.sim.id_playback import IdLoop, use_torque_motors
    from solvers.sim.controller import joint_targets, seated_qpos, settle
    from solvers.sim.scene import apply_gains, build_sim_scene, chair_for

    settings = SimSettings(controller="id")
    scene = build_sim_scene(desc, chair_for(desc, traj, settings))
    model = scene.model
    model.body_mass[:] *= perturb_true_masses
    model.body_inertia[:] *= perturb_true_masses
    apply_gains(model, settings)
    data = mujoco.MjData(model)
    q0 = seated_qpos(model, scene, traj)
    tg = joint_targets(model, traj, q0, 1.0, 0.0)
    settle(model, data, scene, q0, tg.qref[0])
    use_torque_motors(model)
    return IdLoop(desc, model, data, scene, traj, settings, 10), model, data


def test_id_controller_model_is_the_plans_mass_model_and_no_true_inertia_reaches_it(natural_session_plan):
    import pinocchio as pin

    traj, desc = natural_session_plan
    loop, _, _ = _controller_on(desc, traj, 1.0)
    loop_heavy, true_model, _ = _controller_on(desc, traj, 1.7)
    ctl, heavy = loop.ctl, loop_heavy.ctl
    assert ctl.mass_model == "identified"
    # Its masses are the identified URDF's, to the gram ...
    planned = desc.pin_model("identified")
    assert ctl.total_mass_kg() == pytest.approx(pin.computeTotalMass(planned), abs=1e-9)
    # ... and not the true robot's (which 1.7x makes unmistakable), whatever the true scene holds.
    root = true_model.body(desc.root_link).id
    true_mass = float(true_model.body_mass[true_model.body_rootid == root].sum())
    assert abs(true_mass - ctl.total_mass_kg()) > 10.0
    q = np.array(ctl.robot.state.q)
    for c in (ctl, heavy):
        c.robot.state.q = q
        c.robot.update_kinematics()
    assert heavy.total_mass_kg() == ctl.total_mass_kg()
    np.testing.assert_array_equal(heavy.robot.mass_matrix(), ctl.robot.mass_matrix())
    # The mass matrix is pinocchio's of the identified URDF plus the drives' armature.
    pin_data = planned.createData()
    m_pin = pin.crba(planned, pin_data, q)
    m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T
    arm = np.zeros(planned.nv)
    for j, v in zip(ctl.joint_names, ctl.v_idx):
        arm[v] = ctl.drives.armature.get(j, 0.0)
    np.testing.assert_allclose(ctl.robot.mass_matrix(), m_pin + np.diag(arm), atol=1e-9)


def test_cad_controller_mass_model_builds_on_the_cad_urdf(natural_session_plan):
    import pinocchio as pin

    from solvers.sim.wbid import WholeBodyController

    _, desc = natural_session_plan
    ctl = WholeBodyController(desc, "cad", 0.002, planned_seat_off_s=1.0)
    assert ctl.total_mass_kg() == pytest.approx(pin.computeTotalMass(desc.pin_model("cad")), abs=1e-9)


def test_reference_is_smoothed_below_the_raw_ik_accelerations(natural_session_plan):
    from solvers.sim.id_reference import IdReference

    traj, _ = natural_session_plan
    raw = np.gradient(np.gradient(traj.joints_rad, traj.time_s, axis=0), traj.time_s, axis=0)
    smooth = IdReference(traj).peak_joint_acceleration_radps2()
    assert smooth < float(np.max(np.abs(raw)))


@pytest.mark.parametrize("field,value", [("controller", "mpc"), ("controller", 1),
                                         ("controller_mass_model", "true"), ("perfect_state", "yes")])
def test_controller_settings_are_validated(field, value):
    with pytest.raises(InputError):
        SimSettings().with_changes(**{field: value})


def test_controller_settings_round_trip_through_json():
    s = SimSettings().with_changes(controller="id", perfect_state=True, controller_mass_model="cad")
    assert SimSettings.from_json(s.to_json()) == s
    assert "id controller" in s.in_words()
    assert replace(s, controller="pd", perfect_state=False, controller_mass_model="identified") == SimSettings()


def test_cli_controller_flags_reach_the_sim_settings():
    from studio.cli import build_parser
    from studio.commands.simulate import sim_settings_from_args

    parser = build_parser()
    args = parser.parse_args(["simulate", "x.c3d", "--controller", "id", "--perfect-state", "--delay-ms", "5"])
    s = sim_settings_from_args(args, None)
    assert (s.controller, s.perfect_state, s.delay_ms) == ("id", True, 5.0)
    assert sim_settings_from_args(parser.parse_args(["simulate", "x.c3d"]), None) == SimSettings()
    b = parser.parse_args(["batch", "x", "--controller", "id", "--perfect-state"])
    assert (b.controller, b.perfect_state) == ("id", True)
    with pytest.raises(SystemExit):
        parser.parse_args(["simulate", "x.c3d", "--controller", "mpc"])


def test_ablation_table_counts_stood_runs_by_controller_and_setting():
    from studio.commands.ablation import controller_table

    rows = [{"controller": "pd", "setting": "cad", "mass_model": "cad", "stood_up": True,
             "com_track_rms_m": 0.05},
            {"controller": "id", "setting": "cad", "mass_model": "cad", "stood_up": False,
             "com_track_rms_m": 0.03},
            {"controller": "id", "setting": "cad", "mass_model": "cad", "stood_up": True,
             "com_track_rms_m": 0.01},
            {"setting": "identified", "mass_model": "identified", "stood_up": True},
            {"controller": "id", "setting": "cad", "error": "no rise"}]
    table = controller_table(rows)
    assert {k: (c["stood"], c["total"]) for k, c in table.items()} == {
        "pd/cad": (1, 1), "id/cad": (1, 2), "pd/identified": (1, 1)}
    assert table["id/cad"]["com_track_rms_median_m"] == pytest.approx(0.02)
    assert table["id/cad"]["com_track_rms_mean_m"] == pytest.approx(0.02)
    assert table["pd/identified"]["com_track_rms_median_m"] is None


def test_studio_controller_choice_is_validated_by_the_settings_rules():
    from studio.panels.simulation import CONTROLLER_LABELS
    from studio.state import StudioState

    from solvers.settings import CONTROLLERS

    assert set(CONTROLLER_LABELS) == set(CONTROLLERS)
    state = StudioState()
    assert state.set_sim_controller(controller="id").controller == "id"
    with pytest.raises(InputError):
        state.set_sim_controller(controller="mpc")
    assert state.sim_settings.controller == "id"


def test_reference_table_matches_its_pointwise_samples(natural_session_plan):
    from solvers.sim.id_reference import IdReference

    traj, _ = natural_session_plan
    ref = IdReference(traj)
    times = np.array([-0.1, 0.0, 0.37, 1.0, ref.clip_s, ref.clip_s + 0.5])
    for t, row in zip(times, ref.table(times)):
        one = ref.at(t)
        for name in ("q", "qd", "qdd", "pelvis_rot", "pelvis_omega", "pelvis_domega", "com", "com_vel", "com_acc"):
            np.testing.assert_allclose(getattr(row, name), getattr(one, name), atol=1e-12, err_msg=f"{name} at {t}")


def test_the_controllers_torque_bound_is_its_drives_not_the_tighter_urdf_effort():
    """The G1's URDF says 35 N m on the waist roll and pitch and the ankles; its drives (the planner's
    MJCF, the range the joint PD's torques are clipped at) deliver 50. Held to 35, the controller
    saturated the waist pitch for half of every s4_STS1 rise and lost the pelvis by up to 0.8 rad."""
    from solvers.robot.registry import load_robot
    from solvers.sim.id_playback import actuator_torque_limits
    from solvers.sim.scene import build_sim_scene, chair_from_posture
    from solvers.sim.wbid import WholeBodyController

    desc = load_robot("g1")
    ctl = WholeBodyController(desc, "identified", 0.002, planned_seat_off_s=1.0)
    # The planner's own model of the robot: the true robot's drives are never read.
    model = build_sim_scene(desc, chair_from_posture(desc.sitting_posture()), mass_model="identified").model
    drive = actuator_torque_limits(model)
    for a in range(model.nu):
        joint = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, model.actuator_trnid[a, 0])
        assert ctl.drives.torque_limit_nm[joint] == pytest.approx(drive[a]), joint
    assert ctl.drives.torque_limit_nm["waist_pitch_joint"] == pytest.approx(50.0)
    assert ctl.drives.torque_limit_nm["left_ankle_pitch_joint"] == pytest.approx(50.0)


@pytest.mark.slow
def test_g1_s4_rise_1_under_id_stands_as_its_rehearsal_says(real_data):
    """The verdict miss of issue 29: the rehearsal on the identified model stood (1.3x slower) and the
    true robot did not, its pelvis still 0.35 rad off upright as the end-of-run check began. Both
    had lost the plan on a waist held to the URDF's 35 N m; with the drive's 50 the plan is followed
    at the demonstration's speed and the run stands as the rehearsal says."""
    from solvers.human.loading import load_clip
    from solvers.pipeline import place_robot, prepare_rise, run_arms
    from solvers.robot.registry import load_robot
    from solvers.settings import AlignmentSettings

    desc = load_robot("g1")
    rise = prepare_rise(load_clip(real_data / "s4_STS1.trc", mot_path=real_data / "s4_STS1.mot"), 1)
    placement = place_robot(rise, desc, AlignmentSettings())
    arm = run_arms(rise, placement, desc, SimSettings(controller="id"), ("identified",))["identified"]
    result, sim = arm.output.result, arm.sim
    assert result.feasible and result.rehearsal is not None and result.rehearsal.stood_up
    assert sim.stood_up, sim.summary()
    assert sim.com_track_rms_m < 0.02, sim.summary()  # 0.034 m with the waist held to 35 N m
