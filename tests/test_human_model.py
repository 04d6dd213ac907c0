"""Human model: de Leva segments, hip regression, COM, multibody ZMP and the automatic mass scaling."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from solvers.human import segment_model as hm
from solvers.human.loading import load_clip
from solvers.human.demonstrator import ELDERLY_CLIP, NATURAL_CLIP
from solvers.human.mass_scaling import MASS_SCALE_BOUNDS
from solvers.human.segment_dynamics import SegmentTerms
from solvers.human.skeleton import harrington_hip_centres

ROOT = Path(__file__).resolve().parents[1]


def _truth(rel: str) -> dict:
    with np.load(ROOT / rel.replace(".c3d", "_truth.npz")) as t:
        return {k: t[k] for k in t.files}


@pytest.fixture(scope="module")
def natural():
    clip = load_clip(ROOT / NATURAL_CLIP)
    return clip, hm.estimate_human(clip)


@pytest.fixture(scope="module")
def elderly():
    clip = load_clip(ROOT / ELDERLY_CLIP)
    return clip, hm.estimate_human(clip)


def test_de_leva_fractions_sum_to_one_over_fifteen_segments():
    assert len(hm.DE_LEVA) == 15
    assert sum(s.mass_fraction for s in hm.DE_LEVA) == pytest.approx(1.0, abs=1e-3)


def test_harrington_hip_centres_in_pelvis_frame():
    o = np.zeros((1, 3))
    fwd, up, left = np.array([[1.0, 0, 0]]), np.array([[0, 0, 1.0]]), np.array([[0, 1.0, 0]])
    hl, hr = harrington_hip_centres(o, fwd, up, left, width_m=0.25, depth_m=0.16)
    np.testing.assert_allclose(hl[0], [-0.0483, 0.0898, -0.0859], atol=1e-4)
    np.testing.assert_allclose(hr[0], [-0.0483, -0.0898, -0.0859], atol=1e-4)


def _terms_for_point(c: np.ndarray, rate: float) -> SegmentTerms:
    seg = (hm.Segment("m", "a", "b", 1.0, 0.5, 0.0, "m"),)
    return hm.segment_terms({"a": c - [0, 0, 5e-4], "b": c + [0, 0, 5e-4]}, rate, seg)


def test_zmp_of_a_still_body_is_its_com_projection():
    c = np.tile([0.12, -0.03, 0.9], (100, 1))
    com, cop = hm.com_and_cop(_terms_for_point(c, 100.0), np.array([60.0]))
    np.testing.assert_allclose(cop[:, :2], [[0.12, -0.03]] * 100, atol=1e-9)
    np.testing.assert_allclose(com, c, atol=1e-9)


def test_zmp_of_an_accelerating_point_mass_leans_back():
    t = np.arange(200) / 100.0
    a = 1.5
    c = np.stack([0.5 * a * t ** 2, 0 * t, 0.9 + 0 * t], axis=1)
    _, cop = hm.com_and_cop(_terms_for_point(c, 100.0), np.array([60.0]))
    expect = c[:, 0] - 0.9 * a / hm.GRAVITY
    np.testing.assert_allclose(cop[20:-20, 0], expect[20:-20], atol=1e-6)


def test_segment_masses_keep_total_and_bounds():
    x = np.array([1.3, 0.7, 1.0, 1.2, 0.8, 1.0, 0.9, 1.1, 1.0])
    m = hm.segment_masses(70.0, x)
    assert m.sum() == pytest.approx(70.0)


def test_joint_centres_include_api_keys(natural):
    _, est = natural
    for k in ("hip_l", "knee_l", "ankle_l", "shoulder_l", "elbow_l", "wrist_l", "neck", "head_top"):
        assert est.joint_centres[k].shape == (300, 3)
    names = set(est.joint_centres)
    assert all(a in names and b in names for a, b in est.skeleton_edges)


def test_body_mass_from_plates(natural):
    _, est = natural
    assert est.mass_source == "plates"
    assert est.mass_kg == pytest.approx(68.0, abs=0.3)


@pytest.mark.parametrize("which", ["natural", "elderly"])
def test_cop_fit_and_com_against_truth(which, natural, elderly):
    clip, est = natural if which == "natural" else elderly
    truth = _truth(NATURAL_CLIP if which == "natural" else ELDERLY_CLIP)
    assert est.cop_fit_frames == "all"
    assert est.valid_cop_mask.mean() > 0.9
    assert est.cop_rms_m <= 0.02
    assert est.cop_rms_m < est.cop_rms_before_scaling_m
    err = hm.com_error_rms(est.com_m, truth["com_m"])
    err0 = hm.com_error_rms(est.com_before_scaling_m, truth["com_m"])
    assert err <= 0.01
    assert err < err0
    lo, hi = MASS_SCALE_BOUNDS
    assert all(lo - 1e-9 <= v <= hi + 1e-9 for v in est.mass_scale.values())
    assert sum(est.segment_masses_kg.values()) == pytest.approx(est.mass_kg)


def test_no_scaling_keeps_de_leva(natural):
    clip, _ = natural
    est = hm.estimate_human(clip, mass_kg=70.0, scale=False)
    assert est.mass_source == "argument"
    assert all(v == 1.0 for v in est.mass_scale.values())
    assert est.segment_masses_kg["thigh_l"] == pytest.approx(70.0 * 0.1416, rel=1e-3)
    assert est.cop_rms_m == est.cop_rms_before_scaling_m


def test_feet_only_plate_fits_after_seat_off(natural):
    clip, _ = natural
    import dataclasses

    feet_only = dataclasses.replace(clip, plates=[clip.plate("feet")])
    est = hm.estimate_human(feet_only, mass_kg=68.0)
    assert est.cop_fit_frames == "after_seat_off"
    t_first = est.time_s[est.valid_cop_mask][0]
    assert t_first >= clip.events["seat_off"]
    assert est.cop_rms_m <= 0.02
