"""Readers and the human model on real recordings in ../shared/data/real (read in place)."""
from __future__ import annotations

import ezc3d
import numpy as np
import pytest

from solvers.human.readers.c3d import read_c3d
from solvers.human.readers.c3d_plates import read_plates_file_frame
from solvers.human.loading import load_clip
from solvers.errors import InputError
from solvers.retarget.alignment import align, chair_mismatch_m, human_seat_height_m
from solvers.human.events import find_rises, require_rise, seated_phase, select_rise, split_rises
from solvers.human.pelvis import pelvis_height
from solvers.human.segment_model import estimate_human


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
    piece = select_rise(labval, 2)
    assert piece.time_offset_s > 0 and {"seat_off", "end_of_rise"} <= set(piece.events)


@pytest.fixture(scope="module")
def labval_asym(real_data):
    return load_clip(real_data / "labval_sts_asym_5cycles.trc")


@pytest.mark.parametrize("which", ["labval", "labval_asym"])
def test_labval_rises_keep_their_seated_and_standing_phases(request, which):
    clip = request.getfixturevalue(which)
    spans = find_rises(clip)
    assert len(spans) == 5
    h = pelvis_height(clip)
    seated, standing = np.percentile(h, [5, 95])
    for i, span in enumerate(spans):
        # The piece starts with the pelvis still on the seat and ends with the person up, before
        # the next sit-down has lowered the pelvis.
        assert span.seated_still
        assert h[span.start] < seated + 0.03 and h[span.stop - 1] > standing - 0.03
        piece = select_rise(clip, i)
        ev = piece.events
        assert 0.0 < ev["onset"] < ev["seat_off"] < ev["end_of_rise"] < piece.duration_s
        phase = seated_phase(piece)
        # Fast cycles: the old split kept 0.05-0.13 s before seat-off; the seated phase is now kept
        # from the moment the pelvis is still after the sit-down.
        assert phase.seated_lead_s >= 0.25 and phase.quiet_seated_s >= 0.1
        assert phase.seated_from_s == 0.0


def test_vaila_starts_at_seat_off_and_says_so(vaila):
    require_rise(vaila)
    phase = seated_phase(vaila)
    assert phase.seated_lead_s < 0.05 and phase.quiet_seated_s == 0.0 and not phase.starts_still
    assert phase.lead_in_needed_s() > 0.9


def test_static_and_walking_recordings_are_refused(real_data):
    with pytest.raises(InputError, match="labval_static.trc: no sit-to-stand found: the pelvis height stays"):
        require_rise(load_clip(real_data / "labval_static.trc"))
    for name in ("qualisys_walk_2plates.c3d", "c3dorg_sample01_walk_2plates.c3d"):
        with pytest.raises(InputError):
            require_rise(load_clip(real_data / name))


def test_real_seat_heights_and_the_chair_they_give_the_robot(vaila, labval, cb):
    # A child on a low chair: the leg-length scale puts the chair far above the robot's.
    human = estimate_human(vaila)
    seat = human_seat_height_m(vaila, human)
    assert 0.25 < seat < 0.40
    alignment = align(vaila, human, cb)
    assert chair_mismatch_m(vaila, human, cb, alignment) > 0.1
    # The adult sits on the same chair in every cycle.
    seats = []
    for i in range(5):
        piece = select_rise(labval, i)
        seats.append(human_seat_height_m(piece, estimate_human(piece, mass_kg=70.0)))
    assert 0.30 < min(seats) and max(seats) < 0.45
    assert max(seats) - min(seats) < 0.02
