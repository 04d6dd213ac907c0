"""Readers and the human model on real recordings in ../shared/data/real (read in place)."""
from __future__ import annotations

import ezc3d
import numpy as np
import pytest

from solvers.c3d_io import read_c3d, read_plates_file_frame
from solvers.clip import load_clip
from solvers.errors import InputError
from solvers.events import split_rises
from solvers.human_model import estimate_human


@pytest.mark.parametrize("name", ["qualisys_walk_2plates.c3d", "c3dorg_sample01_walk_2plates.c3d"])
def test_plates_agree_with_ezc3d(real_data, name):
    path = real_data / name
    ref = ezc3d.c3d(str(path), extract_forceplat_data=True)["data"]["platform"]
    mine = read_plates_file_frame(ezc3d.c3d(str(path)))
    assert len(mine) == len(ref) == 2
    for p, r in zip(mine, ref):
        assert r["unit_position"] == "mm"
        stance = np.abs(r["force"][2]) > 50.0
        assert stance.sum() > 100
        assert np.max(np.abs(p.force[stance] - r["force"].T[stance])) < 1.0  # N
        assert np.max(np.abs(p.cop[stance] - r["center_of_pressure"].T[stance])) < 1.0  # mm
    # SI plates: same COP in metres, force as the upward ground reaction.
    si = read_c3d(path).plates
    for p, r in zip(si, ref):
        stance = np.abs(r["force"][2]) > 50.0
        sign = np.sign(np.median(r["force"][2][stance]))
        np.testing.assert_allclose(p.force_n[stance], sign * r["force"].T[stance], atol=1.0)
        np.testing.assert_allclose(p.cop_m[stance], r["center_of_pressure"].T[stance] / 1000.0, atol=1e-3)
        assert np.median(p.force_n[stance, 2]) > 500


def test_walk_file_has_no_known_marker_set(real_data):
    with pytest.raises(InputError, match="missing landmarks"):
        load_clip(real_data / "qualisys_walk_2plates.c3d")


@pytest.fixture(scope="module")
def vaila(real_data):
    return load_clip(real_data / "vaila_sts_rise.c3d")


def test_vaila_reads_metres_z_up_without_model_outputs(vaila, real_data):
    raw = read_c3d(real_data / "vaila_sts_rise.c3d")
    assert "LHipAngles" in raw.dropped_labels and "CentreOfMass" in raw.dropped_labels
    assert "PELO" in raw.dropped_labels
    assert not any(lab.endswith(("Angles", "Power", "Force", "Moment")) for lab in vaila.labels)
    assert vaila.marker_set == "plug_in_gait_lower_trunk_head"
    head = vaila.marker("head_front_l")[:, 2]
    assert 0.8 < np.nanmax(head) < 1.5  # metres, Z up (a child)
    assert np.nanmin(vaila.marker("heel_l")[:, 2]) > -0.02
    assert [p.role for p in vaila.plates] == ["feet"]


def test_vaila_seat_off_mass_and_cop(vaila):
    assert "seat_off" in vaila.events
    est = estimate_human(vaila)
    assert est.mass_source == "plates"
    assert 15.0 <= est.mass_kg <= 20.0
    assert est.cop_fit_frames == "after_seat_off"
    assert est.valid_cop_mask.sum() > 30
    assert np.isfinite(est.cop_rms_m) and est.cop_rms_m < 0.05
    assert est.cop_rms_m <= est.cop_rms_before_scaling_m


@pytest.fixture(scope="module")
def labval(real_data):
    return load_clip(real_data / "labval_sts_5cycles.trc")


def test_labval_y_up_becomes_z_up(labval):
    assert labval.marker_set == "opencap_labval"
    c7 = labval.marker("c7")
    ankle = labval.marker("ankle_lat_l")
    assert np.nanmin(c7[:, 2] - ankle[:, 2]) > 0.5
    assert abs(np.nanmean(ankle[:, 2]) - 0.06) < 0.05
    assert np.nanmean(labval.marker("asis_l")[:, 1]) > np.nanmean(labval.marker("asis_r")[:, 1])


def test_labval_splits_into_five_rises_each_raising_the_com(labval):
    rises = split_rises(labval)
    assert len(rises) == 5
    est = estimate_human(labval, mass_kg=70.0)
    assert est.mass_source == "argument" and est.cop_fit_frames == "none"
    for f0, f1 in rises:
        z = est.com_m[f0:f1, 2]
        assert 0.25 <= z.max() - z.min() <= 0.45
    piece = labval.select_rise(2)
    assert piece.time_offset_s > 0 and {"seat_off", "end_of_rise"} <= set(piece.events)
