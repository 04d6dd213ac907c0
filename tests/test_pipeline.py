"""solvers.pipeline: each step is computed once and kept until a setting upstream of it changes;
the ablation arms share one rise and one placement; the studio's marker weights have one source."""
from __future__ import annotations

from pathlib import Path

import pytest

import solvers.pipeline as P
from solvers.errors import InputError
from solvers.paths import CLIPS_DIR
from solvers.robot.registry import load_robot
from solvers.settings import AlignmentSettings, SimSettings

NATURAL = CLIPS_DIR / "sts_natural.c3d"


@pytest.fixture()
def counted(monkeypatch: pytest.MonkeyPatch) -> dict[str, int]:
    """How often the two costly steps run."""
    calls = {"prepare_rise": 0, "place_robot": 0}
    for name in calls:
        real = getattr(P, name)

        def spy(*a, _real=real, _name=name, **kw):
            calls[_name] += 1
            return _real(*a, **kw)

        monkeypatch.setattr(P, name, spy)
    return calls


def test_steps_are_cached_until_an_upstream_setting_changes(counted: dict[str, int]) -> None:
    pipe = P.Pipeline(load_robot("cb"))
    pipe.open(P.load_recording(NATURAL))
    first = pipe.placement()
    assert pipe.placement() is first and pipe.rise() is pipe.cached_rise
    assert counted == {"prepare_rise": 1, "place_robot": 1}
    # Downstream of the placement: nothing recomputed.
    pipe.ik_settings = pipe.ik_settings.with_changes(group_weights={**pipe.ik_settings.group_weights, "head": 3.0})
    pipe.new_retargeter()
    assert counted == {"prepare_rise": 1, "place_robot": 1}
    pipe.set_alignment_settings(AlignmentSettings(scale=1.1))  # the rise stays, the placement goes
    assert pipe.cached_placement is None and pipe.cached_rise is not None
    assert pipe.placement().alignment.scale == pytest.approx(1.1)
    assert counted == {"prepare_rise": 1, "place_robot": 2}
    pipe.open(P.load_recording(NATURAL))  # a new recording: everything goes
    assert pipe.cached_rise is None and pipe.cached_placement is None


def test_a_rise_that_does_not_exist_is_refused_by_name(real_data: Path) -> None:
    rec = P.load_recording(real_data / "labval_sts_5cycles.trc")
    assert rec.n_rises == 5
    with pytest.raises(InputError, match=r"labval_sts_5cycles.trc: rise 7 does not exist \(rises 0-4\)"):
        P.Pipeline(load_robot("cb")).open(rec, 7)
    single = P.load_recording(NATURAL)
    assert single.check_rise(3) is None  # a single-rise recording has no rise to choose


@pytest.mark.slow
def test_the_arms_share_one_rise_and_one_placement(counted: dict[str, int]) -> None:
    from solvers.batch import RiseJob, run_job

    rows = run_job(RiseJob(str(NATURAL), None, None, ("identified", "cad", "markers")))
    assert [r["mass_model"] for r in rows] == ["identified", "cad", "markers"]
    assert all(r["error"] is None for r in rows), rows
    # The identified arm's clock is the others' clock.
    assert rows[1]["time_scale"] == rows[0]["time_scale"] == rows[2]["time_scale"]
    assert counted == {"prepare_rise": 1, "place_robot": 1}
    assert rows[0]["stood_up"] is True


def test_the_studio_keeps_one_copy_of_a_marker_weight() -> None:
    from studio.state import DEFAULT_CLIP, StudioState

    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    r = state.retargeter
    label = r.marker_labels[0]
    group = next(g for g, lb in zip(state.marker_groups(), state.clip.labels) if lb == label)
    state.set_weight(label, 7.5)
    assert state.ik_settings.marker_weights[label] == 7.5 and r.marker_weights[label] == 7.5
    state.set_weight(group, 2.0)
    assert r.marker_weights[label] == 7.5  # the marker's own weight wins over its group's
    state.clear_marker_weight(label)
    assert label not in state.ik_settings.marker_weights
    assert r.marker_weights[label] == 2.0  # back to the group's weight
    # The solver holds its own copy: changing it never reaches back into the studio's settings.
    assert r.settings is not state.ik_settings
    state.close()


def test_sim_settings_do_not_clear_the_placement() -> None:
    pipe = P.Pipeline(load_robot("cb"))
    pipe.open(P.load_recording(NATURAL))
    placement = pipe.placement()
    pipe.sim_settings = SimSettings(playback_time_scale=2.0)
    assert pipe.cached_placement is placement
