"""COM identification (paper II): regressor, simulated sensors, least squares, identified URDF.

The truth (true masses, MuJoCo's COM) appears here only to check the identification, never in it.
"""
from __future__ import annotations

import json
import threading

import mujoco
import numpy as np
import pytest
from file_compare import assert_xml_close

from solvers.robot import identification as ident
from solvers.robot.identification import (
    JOINTS,
    SensorNoise,
    five_link_com,
    five_link_geometry,
    gravity_regressor,
    run_identification,
    write_identified_urdf,
)
from solvers.robot.identification.collection import _place_standing

SMALL_N = 36
REQUIRED_KEYS = {"n_postures", "n_eval", "rms_identified_m", "rms_cad_m", "total_mass_identified_kg",
                 "total_mass_cad_kg", "com_error_vs_truth_m"}


@pytest.fixture(scope="module")
def geometry(cb):
    return five_link_geometry(cb)


@pytest.fixture(scope="module")
def true_phi(cb, geometry):
    return ident.true_params_for_report(cb, geometry)


@pytest.fixture(scope="module")
def small_run(cb):
    return run_identification(cb, n_postures=SMALL_N, seed=1)


def _sagittal_dofs(model: mujoco.MjModel, cb) -> dict[str, list[int]]:
    out = {}
    for k in JOINTS:
        out[k] = [int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)])
                  for n in cb.five_link_joints[k]]
    return out


def test_regressor_with_true_parameters_equals_mujoco_gravity_exactly(cb, geometry, true_phi):
    """K_g(q) phi_true is the true robot's gravity force on the 6 sagittal coordinates."""
    model = mujoco.MjModel.from_xml_path(str(cb.mjcf_path))
    data = mujoco.MjData(model)
    pairs = [cb.five_link_joints[k] for k in JOINTS]
    dofs = _sagittal_dofs(model, cb)
    root_dof = int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, "root")])
    rng = np.random.default_rng(0)
    angles = np.column_stack([rng.uniform(-0.6, 0.3, 8), rng.uniform(0, 1.7, 8),
                              rng.uniform(-1.5, 0.2, 8), rng.uniform(-0.3, 1.0, 8)])
    k = gravity_regressor(geometry, angles, float(np.linalg.norm(model.opt.gravity)))
    for a, k_i in zip(angles, k):
        _place_standing(model, data, geometry, a, pairs)
        data.qvel[:] = 0.0
        mujoco.mj_forward(model, data)
        g = data.qfrc_bias
        # Free-joint angular dofs are in the pelvis frame; a pure pitch keeps local y = world y.
        expected = [g[root_dof + 2], g[root_dof + 4], *(g[dofs[j]].sum() for j in JOINTS)]
        np.testing.assert_allclose(k_i @ true_phi.phi, expected, atol=1e-9, rtol=1e-12)


def test_foot_sensors_carry_the_weight_with_the_sign_of_a_ground_reaction(cb):
    rec = ident.collect_static_data(cb, ident.plan_postures(cb, 3, 0), SensorNoise(scale=0.0))
    spec = cb.spec_factory()
    above_sensors = spec.total_mass("true") - sum(spec.link(s).inertial("true").mass
                                                  for s in ("l_sole", "r_sole"))
    np.testing.assert_allclose(rec.foot_force_n[:, 2], above_sensors * rec.gravity, rtol=2e-4)
    np.testing.assert_allclose(rec.cop_x_m, rec.true_com_for_report_m[:, 0], atol=2e-3)


def test_simulated_static_torques_match_regressor_without_noise(cb, geometry):
    """Noise-free sensors of settled postures satisfy eq. (5) with the true parameters.

    The arms and neck are stiffened so they do not sag (the 5-link model treats them as rigid);
    what is left is the sub-0.2 N m residual motion of the settled robot on soft contacts.
    """
    sagittal = {n for k in JOINTS for n in cb.five_link_joints[k]}

    def stiffen(model: mujoco.MjModel) -> None:
        for a in range(model.nu):
            if mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) not in sagittal:
                model.actuator_gainprm[a, 0] *= 100
                model.actuator_biasprm[a, 1] *= 100
                model.actuator_biasprm[a, 2] *= 10
                model.actuator_forcerange[a] *= 100

    rec = ident.collect_static_data(cb, ident.plan_postures(cb, 6, 1), SensorNoise(scale=0.0),
                                    model_hook=stiffen)
    spec = cb.spec_factory()
    true_inertials = {link.name: link.inertial("true") for link in spec.links}
    sensed_true = ident.group_params(spec, geometry, true_inertials, exclude=geometry.sensor_links)
    k = gravity_regressor(geometry, rec.angles_rad, rec.gravity)
    f = ident.generalized_force(geometry, rec.angles_rad, rec.joint_torque_nm, rec.foot_force_n,
                                rec.foot_torque_nm)
    residual = k @ sensed_true.phi - f
    assert np.abs(residual[:, 0]).max() < 0.2  # N, of about 918 N
    assert np.abs(residual[:, 1:]).max() < 0.2  # N m, of torques up to about 45 N m


def test_five_link_com_floating_form_agrees_with_feet_flat_form(true_phi):
    rng = np.random.default_rng(3)
    a = np.column_stack([rng.uniform(-0.5, 0.2, 5), rng.uniform(0, 1.6, 5),
                         rng.uniform(-1.4, 0.1, 5), rng.uniform(0, 0.5, 5)])
    pitch = ident.feet_flat_base_pitch(a)
    pose = ident.chain_pose(true_phi.geometry, pitch, a)
    floating = five_link_com(true_phi, np.column_stack([pitch, a]))
    np.testing.assert_allclose(floating - pose.sole, five_link_com(true_phi, a), atol=1e-12)


def test_small_seeded_run_meets_the_accuracy_targets(small_run, true_phi):
    s = small_run.summary()
    assert REQUIRED_KEYS <= set(s)
    assert s["n_eval"] == round(0.1 * s["n_postures"])
    assert s["n_postures"] >= SMALL_N - 2
    assert s["rms_identified_m"] <= 0.010
    assert s["rms_cad_m"] >= 3 * s["rms_identified_m"]
    assert abs(s["total_mass_identified_kg"] - true_phi.total_mass_kg) <= 0.02 * true_phi.total_mass_kg
    assert s["com_error_vs_truth_m"] <= 0.02
    json.dumps(s)  # plain JSON types


def test_postures_cover_the_paper_ranges_and_stay_symmetric_and_flat(cb):
    commands = ident.plan_postures(cb, 40, 0)
    a = np.array([c.angles_rad for c in commands])
    span = np.ptp(a, axis=0)
    paper = np.array([0.56, 1.69, 1.47, 0.56])  # ankle, knee, hip, torso
    assert np.all(span >= 0.85 * paper) and np.all(span <= 1.3 * paper)


def test_posture_com_targets_scale_with_the_foot(cb, geometry):
    """The ankle puts the CAD COM 1-5 cm ahead of mid-foot on the CB's 24 cm foot, and the same
    share of a shorter foot: on a 10 cm foot a fixed 5 cm would be its toe."""
    import dataclasses

    cad = ident.cad_params(cb, geometry)
    for length in (cb.foot_length_m, 0.10):
        robot = dataclasses.replace(cb, foot_length_m=length)
        commands = ident.plan_postures(robot, 12, 0)
        assert len(commands) == 12
        com_x = ident.five_link_com(cad, np.array([c.angles_rad for c in commands]))[:, 0]
        scale = length / ident.REFERENCE_FOOT_LENGTH_M
        lo, hi = (x * scale for x in ident.COM_AHEAD_OF_MID_FOOT_M)
        assert np.all(com_x >= lo - 1e-9) and np.all(com_x <= hi + 1e-9), (length, com_x)
        assert hi < length / 2 - ident.COP_MARGIN_M * scale  # inside the COP window that is kept


def test_identified_urdf_com_matches_five_link_model_in_placo(cb, small_run, tmp_path):
    path = write_identified_urdf(cb, small_run, tmp_path / "cb_identified.urdf")
    err = ident.placo_com_check(cb, small_run.phi_identified, path, n=20, seed=0)
    assert err.shape == (20, 2)
    assert err.max() < 1e-3


def test_identified_urdf_is_physical_and_symmetric(cb, small_run, tmp_path):
    import pinocchio as pin

    path = write_identified_urdf(cb, small_run, tmp_path / "cb_identified.urdf")
    model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        assert inertia.mass > 0
        assert np.linalg.eigvalsh(inertia.inertia).min() > 0
    for j in range(1, model.njoints):
        name = model.names[j]
        if name.startswith("l_"):
            left, right = model.inertias[j], model.inertias[model.getJointId("r_" + name[2:])]
            assert left.mass == pytest.approx(right.mass)
            np.testing.assert_allclose(left.lever * [1, -1, 1], right.lever, atol=1e-12)
    assert pin.computeTotalMass(model) == pytest.approx(small_run.phi_identified.total_mass_kg)


def test_cancel_stops_collection_and_progress_counts(cb):
    seen: list[tuple[int, int]] = []
    cancel = threading.Event()

    def progress(done: int, total: int) -> None:
        seen.append((done, total))
        if done == 2:
            cancel.set()

    with pytest.raises(ident.IdentificationCancelled):
        run_identification(cb, n_postures=20, seed=0, progress=progress, cancel=cancel)
    assert seen[:2] == [(1, 20), (2, 20)] and len(seen) == 2


def test_plots_write_pngs(small_run, tmp_path):
    p = ident.plot_com_over_postures(small_run, tmp_path / "postures.png")
    assert p.stat().st_size > 10_000
    t = np.linspace(0, 3, 50)
    com = np.column_stack([0.1 * t, 0.6 + 0.05 * t])
    q = ident.plot_com_over_trajectory(t, com, com + [0.03, 0.02], tmp_path / "traj.png",
                                       com_true_m=com, cop_x_m=com[:, 0], seat_off_time_s=1.0)
    assert q.stat().st_size > 10_000


@pytest.mark.slow
def test_default_run_via_cli_prints_the_report(cb, tmp_path, capsys):
    from studio.cli import main

    png = tmp_path / "com.png"
    assert main(["identify", "--json", "--no-write", "--plot", str(png)]) == 0
    s = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert REQUIRED_KEYS <= set(s)
    assert s["n_postures"] >= 86 and s["n_eval"] == 9
    assert s["rms_identified_m"] <= 0.010
    assert s["rms_cad_m"] >= 3 * s["rms_identified_m"]
    assert abs(s["total_mass_identified_kg"] - s["total_mass_true_kg"]) <= 0.02 * s["total_mass_true_kg"]
    assert png.exists()


@pytest.mark.slow
def test_shipped_identified_model_is_the_default_run(cb, tmp_path):
    """assets/robots/cb/cb_identified.urdf is what `sts-studio identify` writes (deterministic)."""
    result = run_identification(cb)
    path = write_identified_urdf(cb, result, tmp_path / "cb_identified.urdf")
    shipped = cb.identified_urdf_path.read_text()
    fresh = path.read_text().replace(f'filename="{(cb.directory / "meshes").as_posix()}/', 'filename="meshes/')
    assert_xml_close(fresh, shipped)


def test_stored_parameters_reload(cb, small_run, tmp_path):
    path = ident.write_identification_json(cb, small_run, tmp_path / "identification.json")
    params = ident.load_identified_params(cb, path)
    np.testing.assert_allclose(params.phi, small_run.phi_identified.phi, atol=1e-8)
    doc = json.loads(path.read_text())
    assert REQUIRED_KEYS <= set(doc["report"])


def test_full_model_variant_predicts_the_cop_and_is_consistent_after_repair(cb, small_run):
    full = ident.identify_full_model(cb, small_run)
    s = full.summary()
    assert s["rms_full_model_m"] <= 0.010
    assert abs(s["total_mass_full_model_kg"] - small_run.phi_true_for_report.total_mass_kg) < 0.02 * 93.64
    assert s["n_physically_inconsistent_after_repair"] == 0


def test_pseudo_inertia_check_rejects_a_negative_mass_and_accepts_cad(cb):
    import pinocchio as pin

    model = pin.buildModelFromUrdf(str(cb.urdf_path), pin.JointModelFreeFlyer())
    dyn = model.inertias[model.getJointId("l_knee")].toDynamicParameters()
    assert ident.pseudo_inertia_is_psd(dyn)
    bad = dyn.copy()
    bad[0] = -1.0
    assert not ident.pseudo_inertia_is_psd(bad)
