"""Human COM against physics: Newton's residual, the double-integrated GRF, the trust verdict of the
mass scaling, and the independent skin-marker demonstrator the estimator's rules were not built on."""
from __future__ import annotations

import ast
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from solvers.human import demonstrator as demo
from solvers.human import demonstrator_skin as skin
from solvers.human import segment_model as hm
from solvers.human.loading import load_clip
from solvers.human.mass_scaling import MASS_SCALE_BOUNDS
from solvers.human.newton_check import GRF_INTEGRAL_WINDOW_S
from solvers.human.segment_dynamics import SegmentTerms

ROOT = Path(__file__).resolve().parents[1]
ESTIMATOR_RULES = {"KNEE_HALF_WIDTH_M", "ANKLE_HALF_WIDTH_M", "ELBOW_HALF_WIDTH_M", "SHOULDER_OFFSET_M",
                   "HEAD_MARKER_FRACTION", "LUMBAR_FRACTION", "harrington_hip_centres", "DE_LEVA",
                   "joint_centres", "segment_terms"}


@pytest.fixture(scope="module")
def natural():
    clip = load_clip(ROOT / demo.NATURAL_CLIP)
    return clip, hm.estimate_human(clip)


@pytest.fixture(scope="module")
def elderly():
    clip = load_clip(ROOT / demo.ELDERLY_CLIP)
    return clip, hm.estimate_human(clip)


@pytest.fixture(scope="module")
def skin_clips(tmp_path_factory):
    out = tmp_path_factory.mktemp("skin")
    paths = skin.write_skin_clips(out)
    result = {}
    for p in paths:
        with np.load(p.with_name(p.stem + "_truth.npz")) as t:
            truth = t["com_m"]
        clip = load_clip(p)
        result[p.stem] = (clip, hm.estimate_human(clip), truth)
    return result


# ------------------------------------------------------------------ Newton residual


def _point_mass_clip_terms(c: np.ndarray, rate: float) -> SegmentTerms:
    seg = (hm.Segment("m", "a", "b", 1.0, 0.5, 0.0, "m"),)
    return hm.segment_terms({"a": c - [0, 0, 5e-4], "b": c + [0, 0, 5e-4]}, rate, seg)


def test_newton_residual_vanishes_for_the_force_that_moves_the_mass():
    t = np.arange(300) / 100.0
    c = np.stack([0.1 * np.sin(2 * t), 0 * t, 0.9 + 0.05 * np.sin(3 * t)], axis=1)
    terms = _point_mass_clip_terms(c, 100.0)
    m = 60.0
    a = np.stack([-0.4 * np.sin(2 * t), 0 * t, -0.45 * np.sin(3 * t) + hm.GRAVITY], axis=1)
    r = hm.newton_residual_n(terms, np.array([m]), m * a)
    inner = np.zeros(300, dtype=bool)
    inner[20:-20] = True
    assert hm.residual_force_rms_pct_bw(r, inner, m) < 0.05
    # 2 % of body weight too little force shows as 2 %.
    r2 = hm.newton_residual_n(terms, np.array([m]), m * a * 0.98)
    assert hm.residual_force_rms_pct_bw(r2, inner, m) == pytest.approx(2.0, abs=0.1)


def test_grf_integral_follows_the_com_and_sees_a_wrong_mass():
    t = np.arange(200) / 100.0
    c = np.stack([0.3 * t ** 2, 0 * t, 0.9 + 0 * t], axis=1)
    f = np.tile([60.0 * 0.6, 0.0, 60.0 * hm.GRAVITY], (200, 1))
    window = (t > 0.3) & (t < 1.1)
    assert hm.com_vs_grf_integral_rms_m(c, f, 60.0, 100.0, window) < 1e-4
    # Assume 20 % too much mass: the GRF integral lags the COM by 0.2/1.2 of its excursion.
    assert hm.com_vs_grf_integral_rms_m(c, f, 72.0, 100.0, window) > 0.01


@pytest.mark.parametrize("which", ["natural", "elderly"])
def test_builtin_clips_obey_newton_after_scaling(which, natural, elderly):
    clip, est = natural if which == "natural" else elderly
    assert est.newton_mask.sum() > 0.9 * clip.n_frames  # chair + feet: seated frames count too
    assert est.residual_force_rms_pct_bw <= 5.0
    assert est.residual_force_rms_pct_bw <= est.residual_force_rms_before_scaling_pct_bw + 0.05
    assert est.com_vs_grf_integral_rms_m <= 0.01
    t0, t1 = est.grf_integral_window_s
    assert t0 >= clip.events["seat_off"] and 0.5 <= t1 - t0 <= GRF_INTEGRAL_WINDOW_S + 1e-9
    assert est.scaling_trusted is True and est.scaling_untrusted_reason is None


def test_wrong_body_mass_shows_in_the_residual(natural):
    clip, _ = natural
    est = hm.estimate_human(clip, mass_kg=80.0)  # 68 kg on the plates; an argument is not refitted
    assert est.residual_force_rms_pct_bw > 10.0


def test_feet_plate_only_checks_newton_after_seat_off(natural):
    clip, _ = natural
    feet_only = dataclasses.replace(clip, plates=[clip.plate("feet")])
    est = hm.estimate_human(feet_only, mass_kg=68.0)
    t_first = est.time_s[est.newton_mask][0]
    assert t_first >= clip.events["seat_off"] + 0.05
    assert est.residual_force_rms_pct_bw <= 5.0


def test_residual_term_pulls_a_wrong_plate_mass_back():
    # The residual, not the COP, sees the total mass: a fit started 4 % off lands near the truth.
    clip = load_clip(ROOT / demo.NATURAL_CLIP)
    jc = hm.joint_centres(clip)
    terms = hm.segment_terms(jc, clip.rate_hz)
    force, moment, beyond = hm.plate_wrench_at_markers(clip)
    mask, _ = hm.whole_body_on_plates(clip, beyond)
    cop = hm.cop_from_wrench(force, moment, min_force_n=50.0)
    fit = hm.fit_mass_scale(terms, 68.0 / 1.04, cop, mask, force_meas_n=force, newton_mask=mask,
                            fit_total_mass=True)
    assert 68.0 / 1.04 * fit.total_mass_factor == pytest.approx(68.0, abs=0.5)


# ------------------------------------------------------------------ trust verdict


def test_verdict_names_clamped_factors_and_a_cop_that_did_not_improve():
    groups = ["head", "thigh"]
    ok = hm.ScaleFit(np.array([1.1, 0.9]), 1.0)
    assert hm.scaling_verdict(ok, groups, 0.010, 0.008) is None
    clamped = hm.ScaleFit(np.array([1.3, 0.9]), 1.0)
    assert "head" in hm.scaling_verdict(clamped, groups, 0.010, 0.008)
    assert "did not improve" in hm.scaling_verdict(ok, groups, 0.010, 0.0099)
    assert "total_mass" in hm.scaling_verdict(hm.ScaleFit(np.array([1.0, 1.0]), 1.05), groups, 0.01, 0.008)


def test_untrusted_scaling_keeps_the_table_masses(real_data):
    clip = load_clip(real_data / "vaila_sts_rise.c3d")
    est = hm.estimate_human(clip)
    assert est.scaling_trusted is False
    assert "bounds" in est.scaling_untrusted_reason
    lo, hi = MASS_SCALE_BOUNDS
    assert any(v <= lo + 1e-3 or v >= hi - 1e-3 for v in est.mass_scale_fitted.values())
    assert all(v == 1.0 for v in est.mass_scale.values())
    np.testing.assert_allclose(est.com_m, est.com_before_scaling_m)
    assert np.isfinite(est.residual_force_rms_pct_bw)


def test_no_plates_means_no_trust_and_no_residual(natural):
    clip, _ = natural
    est = hm.estimate_human(dataclasses.replace(clip, plates=[]), mass_kg=68.0)
    assert est.scaling_trusted is False and "too few" in est.scaling_untrusted_reason
    assert np.isnan(est.residual_force_rms_pct_bw) and np.isnan(est.com_vs_grf_integral_rms_m)


# ------------------------------------------------------------------ the independent demonstrator


def _imported_names(module_path: Path) -> set[str]:
    tree = ast.parse(module_path.read_text())
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            names.add(node.module or "")
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
    return names


def test_skin_demonstrator_imports_none_of_the_estimator_rules():
    names = _imported_names(Path(skin.__file__))
    assert not any("human_model" in n for n in names)
    assert not names & ESTIMATOR_RULES
    # Nor the clean demonstrator's body, which copies the estimator's rules.
    assert not names & {"body_points", "TRUE_SEGMENTS", "HIP_HALF_WIDTH_M", "whole_body_dynamics"}
    # And nothing reaches them at run time through another module.
    assert not any(hasattr(skin, n) for n in ESTIMATOR_RULES)


def test_skin_and_estimator_use_different_mass_tables():
    true = skin.true_masses()
    assert sum(true.values()) == pytest.approx(skin.BODY_MASS_KG)
    assert sum(v[2] for v in skin.DEMPSTER.values()) == pytest.approx(1.0, abs=1e-3)
    de_leva = {s.name: s.mass_fraction for s in hm.DE_LEVA}
    assert set(true) != set(de_leva)  # four trunk pieces against three
    shared = set(true) & set(de_leva)
    # The big segments differ in mass (thighs 0.100 against 0.1416, ...), every one in COM position.
    assert sum(abs(skin.DEMPSTER[k][2] - de_leva[k]) for k in shared) > 0.1
    com_de_leva = {s.name: s.com_fraction for s in hm.DE_LEVA}
    assert all(abs(skin.DEMPSTER[k][3] - com_de_leva[k]) > 0.01 for k in shared)
    assert skin.DEMPSTER["thigh_l"][2] == pytest.approx(0.100)  # Dempster via Winter


def test_skin_markers_are_misplaced_and_slide_with_the_joints():
    t = np.arange(0, 3.0, 0.01)
    ang = skin.segment_angles(t, demo.NATURAL)
    pts = skin.skeleton(ang)
    mk = skin.skin_markers(t, demo.NATURAL, seed=5)
    spec = skin.nominal_markers()
    # Knee marker against where a perfectly placed one would be: 1-2 cm at the start.
    m, anchor, offset = spec["LKNE"]
    fwd, up = skin._frame(ang["thigh"])
    ideal = pts[anchor] + offset[0] * fwd + offset[1] * skin.EY + offset[2] * up
    err = np.linalg.norm(mk["LKNE"] - ideal, axis=1)
    assert 0.01 - 1e-9 <= err[0] <= 0.02 + 1e-9
    assert np.ptp(err) > 0.003  # the skin moves once the knee extends
    again = skin.skin_markers(t, demo.NATURAL, seed=5)
    np.testing.assert_array_equal(again["LKNE"], mk["LKNE"])
    other = skin.skin_markers(t, demo.NATURAL, seed=6)
    assert not np.allclose(other["LKNE"], mk["LKNE"])


def test_skin_plates_carry_the_dempster_body():
    d = skin.generate_skin(demo.NATURAL)
    fz = d.chair_force_n[:, 2] + d.feet_force_n[:, 2]
    still = d.plate_time_s > 2.6
    assert np.mean(fz[still]) == pytest.approx(skin.BODY_MASS_KG * skin.GRAVITY, rel=0.002)


@pytest.mark.parametrize("stem", ["sts_natural_skin", "sts_elderly_skin"])
def test_estimator_on_the_skin_person_meets_the_goal(stem, skin_clips):
    clip, est, truth = skin_clips[stem]
    assert clip.marker_set == "plug_in_gait_full"
    assert est.scaling_trusted is True
    assert est.cop_rms_m <= 0.02
    assert est.residual_force_rms_pct_bw <= 5.0
    err = hm.com_error_rms(est.com_m, truth)
    assert err <= 0.01
    assert err < hm.com_error_rms(est.com_before_scaling_m, truth)


def test_shipped_skin_clips_match_their_generator(tmp_path):
    path = skin.write_skin_clip(demo.NATURAL, tmp_path)
    shipped = ROOT / skin.NATURAL_SKIN_CLIP
    assert shipped.exists(), "run `sts-studio demo --variant skin`"
    a, b = load_clip(path), load_clip(shipped)
    np.testing.assert_allclose(a.markers, b.markers, atol=1e-6)


# ------------------------------------------------------------------ the CLI's JSON


def _human_json(path: Path) -> dict:
    import argparse

    from studio.commands import human

    args = argparse.Namespace(clip=str(path), mot=None, mass_kg=None, marker_set=None, rise=None,
                              no_scale=False, plot=None)
    return human.run(args)


def test_cli_reports_residual_and_trust(real_data):
    out = _human_json(ROOT / demo.NATURAL_CLIP)
    assert out["scaling_trusted"] is True and out["residual_force_rms_pct_bw"] <= 5.0
    assert isinstance(out["mass_scale"], dict) and "mass_scale_untrusted" not in out
    vaila = _human_json(real_data / "vaila_sts_rise.c3d")
    assert vaila["scaling_trusted"] is False and vaila["scaling_untrusted_reason"]
    assert vaila["mass_scale"] is None and isinstance(vaila["mass_scale_untrusted"], dict)
    assert vaila["residual_force_rms_pct_bw"] > 0
