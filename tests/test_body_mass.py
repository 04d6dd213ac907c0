"""Body mass from the force data: F_z = m (g + a_z) over the frames where the seat carries nothing."""
from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np
import pytest

from solvers.human import segment_model as hm
from solvers.human.body_mass import (BodyMass, given_mass, marker_com_m, measure_body_mass,
                                     recording_body_mass)
from solvers.human.clip import Clip
from solvers.human.events import select_rise
from solvers.human.loading import load_clip
from solvers.human.demonstrator import BODY_MASS_KG, ELDERLY_CLIP, NATURAL_CLIP

ROOT = Path(__file__).resolve().parents[1]
REAL = ROOT.parent / "shared" / "data" / "real"
S4_KG = 60.7  # subject 4's quiet stance in s4_squats1: 595 N


def _real(stem: str) -> Clip:
    path = REAL / f"{stem}.trc"
    if not path.exists():
        pytest.skip(f"{path} is not here")
    return load_clip(path, mot_path=REAL / f"{stem}.mot")


@pytest.fixture(scope="module")
def sts1() -> Clip:
    return _real("s4_STS1")


def _measured(clip: Clip) -> BodyMass:
    return measure_body_mass(clip, marker_com_m(hm.joint_centres(clip)))


def _with_feet_force(clip: Clip, change) -> Clip:
    """A copy whose non-chair plates' vertical force is ``change(fz, plate)``."""
    plates = [p if p.role == "chair" else dataclasses.replace(
        p, force_n=np.column_stack([p.force_n[:, :2], change(p.force_n[:, 2].copy(), p)])) for p in clip.plates]
    return dataclasses.replace(clip, plates=plates)


def test_sit_stand_sit_cycles_never_quiet_still_give_the_mass(sts1, caplog):
    with caplog.at_level(logging.WARNING, logger="solvers"):
        est = hm.estimate_human(sts1)
    assert est.mass_source == "plates"
    assert est.mass_measurement["source"] == "force_dynamic"
    assert est.mass_kg == pytest.approx(S4_KG, rel=0.05)
    assert "using 70 kg" not in caplog.text and not est.mass_notes


def test_squats_of_the_same_person_give_the_same_mass():
    bm = _measured(_real("s4_squats1"))
    assert bm.source == "force_dynamic"
    assert bm.mass_kg == pytest.approx(S4_KG, rel=0.05)
    # The static and the inertial mass agree within the tolerance on the rule-checking clip too.
    assert abs(bm.inertial_mass_kg / bm.static_mass_kg - 1.0) < 0.15


@pytest.mark.parametrize("rel", [NATURAL_CLIP, ELDERLY_CLIP])
def test_chair_and_feet_plates_give_the_demonstrators_mass(rel):
    bm = _measured(load_clip(ROOT / rel))
    assert bm.source == "force_dynamic"
    assert bm.mass_kg == pytest.approx(BODY_MASS_KG, rel=0.02)
    assert bm.to_json()["mass_kg"] == bm.mass_kg


def test_one_rise_of_a_recording_is_weighed_over_the_whole_recording(sts1):
    piece = select_rise(sts1, 2)
    alone = _measured(piece)
    assert alone.mass_kg is None and "frames" in alone.notes[0]  # under a second of standing
    est = hm.estimate_human(piece, mass_recording=sts1)
    assert est.mass_measurement["measured_on"] == "recording"
    assert est.mass_kg == pytest.approx(S4_KG, rel=0.05)


def test_a_force_offset_the_markers_do_not_see_is_refused(sts1, caplog):
    # A constant offset moves A (the weight) but not B (the inertial mass): detectable.
    offset = _with_feet_force(sts1, lambda fz, p: fz - 150.0)
    bm = _measured(offset)
    assert bm.mass_kg is None and bm.source == "default"
    assert bm.static_mass_kg == pytest.approx(S4_KG - 150.0 / 9.81, rel=0.05)
    note = bm.notes[0]
    assert f"{bm.static_mass_kg:.1f} kg" in note and f"{bm.inertial_mass_kg:.0f} kg" in note
    assert "--mass-kg" in note
    with caplog.at_level(logging.WARNING, logger="solvers"):
        est = hm.estimate_human(offset)
    assert est.mass_source == "default" and est.mass_kg == hm.DEFAULT_MASS_KG
    assert "none measurable" in caplog.text and "using 70 kg" in est.mass_notes[0]
    assert f"{bm.static_mass_kg:.1f} kg" in est.mass_notes[0]


def test_a_plate_gain_error_scales_both_masses_and_is_not_detectable(sts1):
    # F x 0.5 halves A and B alike: the markers cannot tell a plate's gain; the plates are believed.
    bm = _measured(_with_feet_force(sts1, lambda fz, p: 0.5 * fz))
    assert bm.source == "force_dynamic"
    assert bm.mass_kg == pytest.approx(0.5 * _measured(sts1).mass_kg, rel=0.01)


def _zero_after_seat_off(clip: Clip) -> Clip:
    seat_off = clip.events["seat_off"]

    def zeroed(fz: np.ndarray, plate) -> np.ndarray:
        fz[plate.time_s >= seat_off] = 0.0
        return fz

    return _with_feet_force(clip, zeroed)


def test_plates_loaded_only_while_seated_never_give_a_seated_mass(sts1):
    piece = _zero_after_seat_off(select_rise(sts1, 1))
    bm = _measured(piece)
    assert bm.mass_kg is None and bm.source == "default"
    assert "zero floor" in bm.notes[0]
    est = hm.estimate_human(piece)
    assert est.mass_source == "default" and est.mass_kg == hm.DEFAULT_MASS_KG


def test_with_a_chair_plate_feet_unloaded_after_seat_off_give_no_mass():
    clip = _zero_after_seat_off(load_clip(ROOT / NATURAL_CLIP))
    bm = _measured(clip)
    assert bm.mass_kg is None and "zero floor" in bm.notes[0]
    # Near-zero readings that are not exact zeros reach the plausibility bound instead.
    noisy = _with_feet_force(clip, lambda fz, p: fz + 3.0)
    bm = _measured(noisy)
    assert bm.mass_kg is None and "outside" in bm.notes[-1]


def test_a_static_trial_keeps_the_plates_mass_and_says_it_is_unchecked():
    natural = load_clip(ROOT / NATURAL_CLIP)
    standing = natural.trimmed(int(2.1 * natural.rate_hz), natural.n_frames)
    feet_only = dataclasses.replace(standing, plates=[p for p in standing.plates if p.role != "chair"])
    for clip in (standing, feet_only):
        bm = _measured(clip)
        assert bm.source == "force_static"
        assert bm.mass_kg == pytest.approx(BODY_MASS_KG, rel=0.02)
        assert bm.inertial_mass_kg is None and "static trial" in bm.notes[0]


def test_no_plates_and_a_given_mass():
    clip = load_clip(ROOT / NATURAL_CLIP)
    bare = dataclasses.replace(clip, plates=[])
    bm = _measured(bare)
    assert bm.mass_kg is None and bm.notes == ("the clip has no force plates",)
    assert recording_body_mass(bare).source == "default"
    assert given_mass(61.0).to_json()["source"] == "argument"
    est = hm.estimate_human(bare, mass_kg=61.0, scale=False)
    assert est.mass_source == "argument" and est.mass_kg == 61.0 and est.mass_notes == ()
    with pytest.raises(ValueError):
        BodyMass(60.0, "plates")


def test_the_human_command_reports_mass_source_and_notes(sts1, capsys):
    from studio.cli import main

    main(["human", str(REAL / "s4_STS1.trc"), "--mot", str(REAL / "s4_STS1.mot"), "--rise", "1",
          "--no-scale", "--json"])
    import json

    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["mass_source"] == "plates" and out["mass_notes"] == []
    assert out["mass_measurement"]["source"] == "force_dynamic"
    assert out["mass_measurement"]["measured_on"] == "recording"
    assert out["mass_kg"] == pytest.approx(S4_KG, rel=0.05)


def test_a_given_body_mass_reaches_the_pipeline_and_the_batch_job(sts1):
    from solvers.batch import RiseJob
    from solvers.pipeline import prepare_rise

    rise = prepare_rise(sts1, 3, mass_kg=58.0)
    assert rise.human.mass_source == "argument" and rise.human.mass_kg == 58.0
    assert RiseJob("x.trc", None, 3, ("identified",), mass_kg=58.0).mass_kg == 58.0
    from solvers.errors import InputError
    from solvers.human.body_mass import check_given_mass_kg

    with pytest.raises(InputError, match="--mass-kg must be between"):
        check_given_mass_kg(400.0)
    assert check_given_mass_kg(None) is None


def test_the_studio_takes_a_body_mass_and_goes_back_to_the_force_data():
    from solvers.errors import InputError
    from studio.state import StudioState

    path = REAL / "labval_sts_5cycles.trc"
    if not path.exists():
        pytest.skip(f"{path} is not here")
    state = StudioState()
    state.load_clip(path)  # no plates: the default, with the reason in the notes
    assert any("using 70 kg" in n and "no force plates" in n for n in state.clip_notes)
    assert "by default" in state.body_mass_note()
    assert state.set_body_mass(72.0) and not state.set_body_mass(72.0)
    assert state.human.mass_source == "argument" and state.human.mass_kg == 72.0
    assert not any("using 70 kg" in n for n in state.clip_notes)
    assert state.body_mass_note() == "body mass 72.0 kg, as given"
    state.select_rise(2)
    assert state.body_mass_kg == 72.0 and state.human.mass_kg == 72.0
    with pytest.raises(InputError, match="the body mass must be between"):
        state.set_body_mass(1000.0)
    assert state.set_body_mass(0.0) and state.body_mass_kg is None
    assert state.human.mass_source == "default"
    state.load_clip(REAL / "s4_STS1.trc", mot_path=REAL / "s4_STS1.mot")
    assert state.body_mass_kg is None
    assert state.human.mass_kg == pytest.approx(S4_KG, rel=0.05)
    assert state.body_mass_note() == (f"body mass {state.human.mass_kg:.1f} kg from the force plates "
                                      "(checked against the markers)")
