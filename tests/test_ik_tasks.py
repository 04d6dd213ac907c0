"""The IK task classes: a marker weight has one source (the settings), and each task does its job."""
from __future__ import annotations

import numpy as np
import pytest

from solvers.errors import InputError
from solvers.retarget.clip_targets import marker_group
from solvers.retarget.tasks.com import ComTask, hard_axes
from solvers.retarget.tasks.ramps import quintic
from solvers.retarget.tasks.seat import SEAT_RELEASE_FLOOR, SEAT_SOFT_WEIGHT, release_weight
from solvers.settings import IKSettings

NATURAL = "assets/clips/sts_natural.c3d"


@pytest.fixture(scope="module")
def natural_retargeter(cb):
    from pathlib import Path

    from solvers.human.loading import load_clip
    from solvers.human.segment_model import estimate_human
    from solvers.retarget.alignment import align
    from solvers.retarget.retargeter import Retargeter

    clip = load_clip(Path(__file__).resolve().parents[1] / NATURAL)
    human = estimate_human(clip)
    caller_settings = IKSettings(marker_weights={})
    r = Retargeter(clip, human, cb, align(clip, human, cb), caller_settings)
    return r, caller_settings


def _arm_marker(r) -> str:
    return next(label for label in r.marker_labels if marker_group(r.clip, label) == "arms")


def test_a_marker_weight_lives_in_the_settings_and_on_placo_only(natural_retargeter):
    r, caller_settings = natural_retargeter
    before = caller_settings.to_json()
    label = _arm_marker(r)
    group_weight = r.settings.group_weights["arms"]

    r.set_weight(label, 7.5)
    assert r.settings.marker_weights[label] == 7.5
    assert r.marker_weights[label] == 7.5
    assert r.markers.configured_weight(label) == 7.5
    r.set_weight("arms", 3.0)  # the override still wins over its group
    assert r.markers.configured_weight(label) == 7.5
    assert caller_settings.to_json() == before  # the retargeter works on its own copy

    r.clear_marker_weight(label)
    assert label not in r.settings.marker_weights
    assert r.marker_weights[label] == 3.0
    assert r.markers.configured_weight(label) == 3.0
    r.set_weight("arms", group_weight)
    assert r.markers.configured_weight(label) == group_weight
    assert caller_settings.to_json() == before
    with pytest.raises(AttributeError):
        r.marker_weights = {}  # read-only: computed from the settings


def test_clearing_an_unknown_marker_is_refused(natural_retargeter):
    r, _ = natural_retargeter
    with pytest.raises(InputError, match="not a marker"):
        r.clear_marker_weight("NOT_A_MARKER")


def test_a_missing_marker_pulls_nowhere_until_it_is_seen_again(natural_retargeter):
    r, _ = natural_retargeter
    label = _arm_marker(r)
    k = r.marker_labels.index(label)
    valid = np.ones(len(r.marker_labels), bool)
    valid[k] = False
    r.markers.set_targets(r.marker_targets[0], valid, r.settings)
    assert r.markers.configured_weight(label) == 0.0
    r.markers.set_targets(r.marker_targets[0], np.ones_like(valid), r.settings)
    assert r.markers.configured_weight(label) == r.settings.weight_of(label, "arms")


def test_the_seat_release_ramp_falls_monotonically_from_hard_to_zero():
    seat_off, frames = 40, 15
    assert release_weight(seat_off - 1, seat_off, frames) is None  # HARD while seated
    ramp = [release_weight(f, seat_off, frames) for f in range(seat_off, seat_off + frames + 3)]
    assert ramp[0] == pytest.approx(SEAT_SOFT_WEIGHT)
    assert all(later < earlier for earlier, later in zip(ramp[:frames], ramp[1:frames]))
    assert ramp[frames - 1] >= SEAT_SOFT_WEIGHT * SEAT_RELEASE_FLOOR
    assert ramp[frames:] == [0.0, 0.0, 0.0]


def test_the_quintic_blend_is_clamped_and_flat_at_both_ends():
    assert quintic(-1.0) == 0.0 and quintic(2.0) == 1.0
    assert quintic(0.5) == pytest.approx(0.5)
    eps = 1e-4
    assert quintic(eps) < 1e-10 and 1.0 - quintic(1.0 - eps) < 1e-10


def test_com_modes_name_their_hard_axes_and_refuse_unknown_ones(natural_retargeter):
    r, _ = natural_retargeter
    assert hard_axes("3d") == [0, 1, 2] and hard_axes("sagittal") == [0, 2] and hard_axes("off") == []
    import placo

    com = ComTask(placo.KinematicsSolver(r.robot), r.robot.com_world().copy())
    for mode in ("3d", "sagittal", "off"):
        com.configure(mode)
        com.configure(mode, retry=True)
    assert [t.priority for t in com.axes.values()] == ["soft", "soft", "soft"]
    com.configure("sagittal")
    assert [t.priority for t in com.axes.values()] == ["hard", "soft", "hard"]
    with pytest.raises(InputError, match="unknown COM mode"):
        com.configure("2d")


def test_the_pelvis_target_blends_from_seat_off_back_to_the_sitting_tilt(natural_retargeter):
    r, _ = natural_retargeter
    pelvis = r.pelvis
    assert pelvis.R_seat_off is not None  # recorded by the seat-aware pass
    start, end = pelvis.seat_off_frame, pelvis.end_of_rise_frame
    np.testing.assert_array_equal(pelvis.target(start), pelvis.R_sit)
    np.testing.assert_allclose(pelvis.target(start + 1), pelvis.R_seat_off, atol=1e-3)
    np.testing.assert_allclose(pelvis.target(end), pelvis.R_sit, atol=1e-12)
    angles = [np.arccos(np.clip((np.trace(pelvis.R_sit.T @ pelvis.target(f)) - 1) / 2, -1, 1))
              for f in range(start + 1, end + 1)]
    assert all(later <= earlier + 1e-12 for earlier, later in zip(angles, angles[1:]))
