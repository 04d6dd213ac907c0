"""Sit-to-stand events on the built-in clips and on synthetic ones made from them: sit-downs (the
built-in rises played backwards), multi-cycle splitting, the seated lead and the seat height."""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from solvers.retarget.alignment import align, chair_height_for_robot, chair_mismatch_m, human_seat_estimate
from solvers.human.clip import Clip
from solvers.human.loading import load_clip
from solvers.human.demonstrator import ELDERLY_CLIP, NATURAL_CLIP, SEAT_HEIGHT_M
from solvers.errors import InputError
from solvers.human.events import (SEATED_LEAD_S, assign_plate_roles, detect_events, find_rises, require_rise,
                            seated_phase, select_rise, split_rises)
from solvers.human.segment_model import estimate_human

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", params=[NATURAL_CLIP, ELDERLY_CLIP], ids=["natural", "elderly"])
def builtin(request) -> Clip:
    return load_clip(ROOT / request.param)


def reversed_clip(clip: Clip) -> Clip:
    """The clip played backwards, plate roles and events found afresh as a reader would."""
    plates = [dataclasses.replace(p, force_n=p.force_n[::-1].copy(), moment_nm=p.moment_nm[::-1].copy(),
                                  cop_m=p.cop_m[::-1].copy(), role="unknown") for p in clip.plates]
    out = dataclasses.replace(clip, markers=clip.markers[::-1].copy(), valid=clip.valid[::-1].copy(),
                              plates=plates, events={}, source=clip.source.replace(".c3d", "_sitdown.c3d"))
    assign_plate_roles(out)
    out.events = detect_events(out)
    return out


def markers_only(*clips: Clip) -> Clip:
    """The clips' markers one after another, without plates (a fast multi-cycle recording)."""
    return dataclasses.replace(clips[0], markers=np.concatenate([c.markers for c in clips]),
                               valid=np.concatenate([c.valid for c in clips]), plates=[], events={})


def test_builtin_clips_are_rises_with_their_whole_seated_phase(builtin):
    require_rise(builtin)
    [(start, stop)] = split_rises(builtin)
    assert start == 0 and stop >= (builtin.events["end_of_rise"] + 0.5) * builtin.rate_hz
    phase = seated_phase(builtin)
    assert phase.starts_still and phase.seated_from_s == 0.0
    assert phase.seated_lead_s == pytest.approx(builtin.events["seat_off"], abs=0.02)
    assert 0.4 < phase.quiet_seated_s <= phase.seated_lead_s
    assert phase.lead_in_needed_s() == pytest.approx(max(0.0, SEATED_LEAD_S - phase.seated_lead_s))


def test_a_sit_down_is_refused_naming_what_was_found(builtin):
    sitdown = reversed_clip(builtin)
    assert [p.role for p in sitdown.plates] == ["chair", "feet"]
    assert find_rises(sitdown) == []
    with pytest.raises(InputError) as err:
        require_rise(sitdown)
    msg = str(err.value)
    assert "_sitdown.c3d" in msg and "sit-down (stand-to-sit)" in msg and "expected a rise" in msg
    assert "pelvis falls 0.37 m from 0.99 to 0.62 m" in msg
    start, end = (float(x) for x in msg.split("feet load falls from ")[1].split(" % of body")[0].split(" % to "))
    assert 95 <= start <= 105 and 10 <= end <= 40


def test_a_clip_without_a_rise_is_refused(builtin):
    seated = dataclasses.replace(builtin, markers=builtin.markers[:40].copy(), valid=builtin.valid[:40].copy(),
                                 plates=[], events={})
    with pytest.raises(InputError, match="no sit-to-stand found: the pelvis height stays within"):
        require_rise(seated)


def test_multi_cycle_split_keeps_each_seated_phase(builtin):
    sitdown = reversed_clip(builtin)
    cycles = markers_only(builtin, sitdown, builtin)
    rises = find_rises(cycles)
    assert len(rises) == 2
    n = builtin.n_frames
    second = rises[1]
    # The seated period between the sit-down and the second rise is still: the piece starts in it,
    # once the sit-down's trunk has come back, and keeps at most SEATED_LEAD_S before the trunk moves.
    settled = 2 * n - int(builtin.events["onset"] * builtin.rate_hz)
    assert second.seated_still and settled - 5 < second.start < 2 * n
    piece = select_rise(cycles, 1)
    phase = seated_phase(piece)
    assert phase.starts_still
    assert phase.seated_lead_s > builtin.events["seat_off"]
    assert piece.events["onset"] <= SEATED_LEAD_S + 0.02
    # The first piece ends standing still, before the sit-down moves.
    first = rises[0]
    assert first.standing_still and first.stop <= 2 * n - int(builtin.events["end_of_rise"] * builtin.rate_hz)
    h = cycles.markers[:, [cycles.landmarks[k] for k in ("asis_l", "asis_r", "psis_l", "psis_r")], 2].mean(1)
    assert h[first.stop - 1] > 0.95 and h[second.start] < 0.65


def test_seat_height_from_the_seated_hips(builtin, cb):
    human = estimate_human(builtin)
    est = human_seat_estimate(builtin, human)
    assert est.source == "seated_hips" and est.frames > 40
    assert est.height_m == pytest.approx(SEAT_HEIGHT_M, abs=0.015)
    alignment = align(builtin, human, cb)
    chair = chair_height_for_robot(builtin, human, cb, alignment)
    assert chair == pytest.approx(alignment.scale * est.height_m, abs=1e-9)
    assert chair_mismatch_m(builtin, human, cb, alignment) == pytest.approx(
        chair - cb.sitting_posture().seat_height_m)


def test_seat_height_when_the_clip_starts_at_seat_off(builtin):
    start = int(round(builtin.events["seat_off"] * builtin.rate_hz))
    late = builtin.trimmed(start, builtin.n_frames, detect=detect_events)
    phase = seated_phase(late)
    assert phase.seated_lead_s < 0.2 and phase.quiet_seated_s <= phase.seated_lead_s
    assert phase.lead_in_needed_s() > SEATED_LEAD_S - 0.2
    est = human_seat_estimate(late, estimate_human(late))
    assert est.frames <= 20 and est.source in ("seated_hips", "hips_at_seat_off")
    # The buttocks just leave the seat at seat-off: the estimate is a little high, never low.
    assert -0.005 < est.height_m - SEAT_HEIGHT_M < 0.04


def _markers_only_piece(clip: Clip, frames: np.ndarray, suffix: str) -> Clip:
    return dataclasses.replace(clip, markers=clip.markers[frames].copy(), valid=clip.valid[frames].copy(),
                               plates=[], events={}, source=clip.source.replace(".c3d", f"_{suffix}.c3d"))


def test_a_recording_that_ends_before_the_person_stands_is_refused_with_the_knee_angle():
    """Standing straightens the knees: a clip cut while the person is still half way up (the pelvis
    well past mid-height, the knees bent 45 degrees or more) is no rise to plan, and the refusal says
    so with the angle; the same clip cut once the knees are straight is a rise."""
    from solvers.human.rise_checks import KNEE_STANDING_MAX_DEG, knee_flexion_deg

    clip = load_clip(ROOT / NATURAL_CLIP)
    knee = knee_flexion_deg(clip)
    assert knee is not None and knee.max() > 90.0 and knee[-1] < 20.0  # seated, then standing
    half_way = int(np.flatnonzero(knee < 60.0)[0])  # on its way up: the pelvis is past mid-height
    cut = _markers_only_piece(clip, np.arange(half_way), "half_way")
    assert find_rises(cut) == [] and split_rises(cut) == []
    with pytest.raises(InputError, match=r"ends before the person stands up: .* bent at least \d+°") as err:
        require_rise(cut)
    assert f"under {KNEE_STANDING_MAX_DEG:.0f}°" in str(err.value)
    straight = int(np.flatnonzero(knee < 10.0)[0]) + 5
    assert len(find_rises(_markers_only_piece(clip, np.arange(straight), "straight"))) == 1


def test_a_rise_that_sits_back_down_half_way_is_an_attempt_not_a_rise():
    """Up to half way and back down onto the seat (the clip's first part, then the same backwards):
    the pelvis crosses mid-height, the knees never straighten, so there is no rise to plan."""
    from solvers.human.events import rise_attempts
    from solvers.human.rise_checks import knee_flexion_deg

    clip = load_clip(ROOT / NATURAL_CLIP)
    half_way = int(np.flatnonzero(knee_flexion_deg(clip) < 60.0)[0])
    frames = np.concatenate([np.arange(half_way), np.arange(half_way)[::-1]])
    attempt = _markers_only_piece(clip, frames, "attempt")
    assert len(rise_attempts(attempt)) == 1 and find_rises(attempt) == []
    with pytest.raises(InputError, match="never stands up"):
        require_rise(attempt)


def _glide(clip: Clip, from_frame: int, metres: float, seconds: float) -> Clip:
    """Every marker carried forward by ``metres`` over ``seconds`` from ``from_frame`` on (feet
    included, as in walking away), then held: the built-in clip's markers, no plates."""
    n_glide = int(round(seconds * clip.rate_hz))
    base = clip.markers[:from_frame]
    rest = clip.markers[from_frame:]
    last = base[-1] if len(rest) == 0 else rest[-1]
    tail = np.concatenate([rest, np.repeat(last[None], n_glide + 30, axis=0)])
    s = np.clip(np.arange(len(tail)) / n_glide, 0.0, 1.0)
    shift = (metres * 0.5 * (1 - np.cos(np.pi * s)))[:, None, None] * np.array([1.0, 0.0, 0.0])
    markers = np.concatenate([base, tail + shift])
    return dataclasses.replace(clip, markers=markers, valid=np.isfinite(markers).all(axis=2), plates=[],
                               events={}, source=clip.source.replace(".c3d", "_walks.c3d"))


def test_walking_away_after_the_rise_is_left_out_of_it_with_a_note():
    """A timed up-and-go: the person stands, then walks off. The robot's plan keeps its feet where
    they are, so the rise ends where a foot leaves its place, and the note says what was cut."""
    from solvers.human.events import only_rise
    from solvers.human.rise_checks import FOOT_STEP_M

    clip = load_clip(ROOT / NATURAL_CLIP)
    walks = _glide(clip, clip.n_frames, 0.8, 1.5)
    [span] = find_rises(walks)
    assert span.stop < clip.n_frames + 0.25 * clip.rate_hz  # the walk is not part of the rise
    cut, note = only_rise(walks)
    assert cut.n_frames == span.stop - span.start < walks.n_frames
    assert "a step: the" in note and "moves 80 cm" in note
    feet = [walks.landmarks[n] for n in ("heel_l", "heel_r") if n in walks.landmarks]
    drift = np.linalg.norm(cut.markers[:, feet, :2] - cut.markers[:1, feet, :2], axis=2)
    assert np.nanmax(drift) < FOOT_STEP_M


def test_a_step_before_the_knees_straighten_is_refused_as_no_rise_in_place():
    from solvers.human.rise_checks import knee_flexion_deg

    clip = load_clip(ROOT / NATURAL_CLIP)
    leaving_the_seat = int(np.flatnonzero(knee_flexion_deg(clip) < 80.0)[0])
    walks = _glide(clip, leaving_the_seat, 0.8, 0.5)
    assert find_rises(walks) == []
    with pytest.raises(InputError, match=r"steps off before standing up: the \w+ \w+ marker leaves its place"):
        require_rise(walks)
