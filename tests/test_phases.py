"""Motion phases: seats are told from squats by what carries the body, and each rise is planned
from its own seated phase."""
from __future__ import annotations

import logging

import numpy as np
import pytest

from solvers.errors import InputError
from solvers.human.loading import load_clip
from solvers.human.events import find_rises, require_rise
from solvers.human.phases import SEAT_EVIDENCE_M, label_phases
from solvers.human.readers.trc import write_trc
from solvers.pipeline import prepare_rise


def _load(real_data, name):
    path = real_data / name
    mot = path.with_suffix(".mot")
    return load_clip(path, mot_path=mot if mot.is_file() else None)


@pytest.mark.parametrize("name", ["labval_sts_5cycles.trc", "labval_sts_asym_5cycles.trc", "s4_STS1.trc"])
def test_every_low_stretch_of_a_sit_stand_recording_is_a_seat(real_data, name):
    phases = label_phases(_load(real_data, name))
    assert len(phases.lows) == 6
    assert all(low.kind == "seat" for low in phases.lows)
    # The feet alone could not carry a seated person: the ZMP is well behind the heels.
    assert min(low.zmp_behind_heel_max_m for low in phases.lows) > 2 * SEAT_EVIDENCE_M
    kinds = [p.kind for p in phases.phases]
    assert kinds.count("rising") == 5 and kinds.count("sitting_down") == 5


def test_squats_are_refused_with_what_carried_the_body(real_data):
    clip = _load(real_data, "s4_squats1.trc")
    phases = label_phases(clip)
    assert [low.kind for low in phases.lows] == ["squat"] * 5
    assert max(low.zmp_behind_heel_max_m for low in phases.lows) < 0  # ZMP ahead of the heels
    assert "seated" not in phases.labels and "rising" not in phases.labels
    assert find_rises(clip) == []
    with pytest.raises(InputError, match="squats, not a sit-to-stand.*ahead of the heels"):
        require_rise(clip)


def test_a_crop_that_starts_at_seat_off_is_unseen_not_a_squat(real_data):
    clip = load_clip(real_data / "vaila_sts_rise.c3d")
    phases = label_phases(clip)
    assert [low.kind for low in phases.lows] == ["unseen"]
    require_rise(clip)


def test_builtin_clips_are_seated_then_rising_then_standing():
    for name in ("sts_natural", "sts_elderly"):
        kinds = [p.kind for p in label_phases(load_clip(f"assets/clips/{name}.c3d")).phases]
        assert kinds == ["seated", "rising", "standing"], name


def test_static_trial_is_standing(real_data):
    phases = label_phases(load_clip(real_data / "labval_static.trc"))
    assert set(phases.labels) == {"standing"}
    with pytest.raises(InputError, match="static trial"):
        require_rise(load_clip(real_data / "labval_static.trc"))


def _standing_first(real_data, tmp_path, f0=150, f1=470):
    """labval cut to: standing, sitting down, seated, rising, standing."""
    full = load_clip(real_data / "labval_sts_5cycles.trc")
    path = tmp_path / "labval_standing_first.trc"
    write_trc(path, full.labels, full.markers[f0:f1], full.rate_hz)
    return path


def test_standing_first_crop_is_planned_from_its_own_seated_phase(real_data, tmp_path):
    clip = load_clip(_standing_first(real_data, tmp_path))
    kinds = [p.kind for p in label_phases(clip).phases]
    assert kinds == ["standing", "sitting_down", "seated", "rising", "standing"]
    [span] = find_rises(clip)
    rise = prepare_rise(clip, None)
    assert any("planned from its own seated phase" in n and "sitting down" in n for n in rise.notes)
    # The planned clip holds no standing or sitting-down frame in front of the rise.
    t0 = rise.clip.time_offset_s + float(rise.clip.events.get("lead_in_s", 0.0))
    assert t0 >= span.start / clip.rate_hz - 1e-9
    kinds = [p.kind for p in label_phases(rise.clip).phases]
    assert kinds[0] == "seated" and "sitting_down" not in kinds


@pytest.mark.slow
def test_standing_first_crop_stands(real_data, tmp_path):
    from solvers.batch import plan_jobs, run_job
    from solvers.batch import find_recordings

    logging.disable(logging.WARNING)
    try:
        jobs, errors = plan_jobs(find_recordings([_standing_first(real_data, tmp_path)]),
                                 ("identified",), "cb", {})
        assert not errors and len(jobs) == 1
        [row] = run_job(jobs[0])
    finally:
        logging.disable(logging.NOTSET)
    assert row["error"] is None
    assert row["feasible"] and row["stood_up"], row["verdict"]
    assert row["time_scale"] == 1.0
    assert np.isfinite(row["planned_margin_min_m"]) and row["planned_margin_min_m"] > 0.02
