"""The built-in demonstrator: physics of its plates, its motion styles, and its C3D files."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from solvers.human import demonstrator as demo
from solvers.human.readers.c3d import read_c3d
from solvers.human.loading import load_clip

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def natural() -> demo.DemoClip:
    return demo.generate(demo.NATURAL)


@pytest.fixture(scope="module")
def elderly() -> demo.DemoClip:
    return demo.generate(demo.ELDERLY)


def test_generation_is_deterministic(natural):
    again = demo.generate(demo.NATURAL)
    np.testing.assert_array_equal(again.markers["LASI"], natural.markers["LASI"])
    np.testing.assert_array_equal(again.feet_force_n, natural.feet_force_n)


def test_mass_distribution_differs_from_de_leva():
    from solvers.human.segments import DE_LEVA

    true = demo.true_masses()
    assert sum(true.values()) == pytest.approx(demo.BODY_MASS_KG)
    ratios = [true[s.name] / (demo.BODY_MASS_KG * s.mass_fraction) for s in DE_LEVA]
    assert max(abs(r - 1) for r in ratios) > 0.1


def test_combined_cop_is_the_zmp(natural):
    tp = natural.plate_time_s
    jc, _ = demo.body_points(tp, demo.NATURAL)
    _, force, moment = demo.whole_body_dynamics(jc, demo.PLATE_RATE_HZ)
    f = natural.chair_force_n + natural.feet_force_n
    m = natural.chair_moment_nm + natural.feet_moment_nm
    zmp = -moment[:, 1] / force[:, 2]
    cop = -m[:, 1] / f[:, 2]
    assert np.sqrt(np.mean((cop - zmp) ** 2)) < 0.002  # only plate noise separates them


def test_chair_unloads_smoothly_by_seat_off(natural):
    t = natural.plate_time_s
    fz = natural.chair_force_n[:, 2]
    assert np.all(np.abs(fz[t >= natural.seat_off_s]) < 6.0)  # noise only
    before = t < natural.seat_off_s - 0.4
    assert fz[before].min() > 400  # carries the thighs and trunk while seated
    clean = demo.split_wrench(t, *demo.whole_body_dynamics(demo.body_points(t, demo.NATURAL)[0], 1000.0)[1:],
                              natural.seat_off_s)
    chair = demo.whole_body_dynamics(demo.body_points(t, demo.NATURAL)[0], 1000.0)[1][:, 2] - clean[0][:, 2]
    assert np.max(np.abs(np.diff(chair))) < 5.0  # N per ms; a step would be hundreds
    assert natural.feet_force_n[:, 2].min() > 50


def test_feet_cop_stays_under_the_feet_after_seat_off(natural, elderly):
    for d in (natural, elderly):
        after = d.plate_time_s > d.seat_off_s
        cop = -d.feet_moment_nm[after, 1] / d.feet_force_n[after, 2]
        assert cop.min() > -0.1 and cop.max() < 0.2


def test_styles_timing_and_com_dip(natural, elderly):
    assert natural.time_s[-1] == pytest.approx(2.99)
    assert elderly.time_s[-1] == pytest.approx(4.49)
    assert natural.seat_off_s == pytest.approx(1.0)
    assert elderly.seat_off_s > natural.seat_off_s
    z0 = elderly.com_m[0, 2]
    k_min = int(np.argmin(elderly.com_m[:, 2]))
    assert z0 - elderly.com_m[k_min, 2] > 0.05  # the elderly COM first goes down
    assert elderly.com_m[-1, 2] - z0 > 0.25
    # quiet standing at the end
    assert np.ptp(natural.com_m[-60:, 2]) < 1e-3


def test_trajectories_are_smooth_to_second_derivative():
    t = np.arange(0, 3.0, 1e-3)
    for spec in (demo.NATURAL.thorax, demo.NATURAL.thigh, demo.NATURAL.shank):
        a = demo.angle_track(t, spec)
        acc = np.gradient(np.gradient(a, 1e-3), 1e-3)
        # A jump in acceleration would change it by its own size within one sample.
        assert np.max(np.abs(np.diff(acc))) < 0.03 * np.max(np.abs(acc))


def test_write_demo_clips(tmp_path):
    paths = demo.write_demo_clips(tmp_path)
    assert [p.name for p in paths] == ["sts_natural.c3d", "sts_elderly.c3d"]
    for p in paths:
        raw = read_c3d(p)
        assert len(raw.labels) == 39 and len(raw.plates) == 2
        with np.load(p.with_name(p.stem + "_truth.npz")) as tr:
            assert {"time_s", "com_m", "mass_kg", "seat_off_s"} <= set(tr.files)
            assert tr["com_m"].shape == (raw.markers_m.shape[0], 3)
    assert (tmp_path / "sts_natural.c3d").read_bytes() == (ROOT / demo.NATURAL_CLIP).read_bytes()


def test_truth_com_is_in_the_reader_world_frame():
    clip = load_clip(ROOT / demo.NATURAL_CLIP)
    with np.load(ROOT / demo.NATURAL_CLIP.replace(".c3d", "_truth.npz")) as tr:
        com = tr["com_m"]
    mid = 0.5 * (clip.marker("asis_l") + clip.marker("asis_r"))
    # The COM sits a little above and behind the mid-ASIS point when standing.
    d = com[-1] - mid[-1]
    assert abs(d[1]) < 0.005 and abs(d[0]) < 0.1 and abs(d[2]) < 0.15
