"""solvers.pipeline: each step is computed once and kept until a setting upstream of it changes
(the solve and the simulation under the key of their inputs); the ablation arms share one rise and
one placement; the studio's marker weights have one source."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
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


# -- the solve and the simulation, kept under the key of their inputs (issue 27) ------------------


class FakeRetargetResult:
    """What the pipeline keeps of a retarget's result, without solving anything."""

    cancelled = False
    time_scale = 1.0
    support_polygon = None

    def __init__(self) -> None:
        from test_session import fake_trajectory  # tests/ is on sys.path under pytest

        self.trajectory = fake_trajectory()

    def diagnostics(self) -> dict:
        return {"com_error_m": [0.0]}

    def summary(self) -> dict:
        return {"verdict": "feasible", "feasible": True}


@dataclass
class FakeSimResult:
    time_s: np.ndarray
    cancelled: bool = False

    def summary(self) -> dict:
        return {"stood_up": True}


@pytest.fixture()
def solved(monkeypatch: pytest.MonkeyPatch, counted: dict[str, int]) -> dict[str, int]:
    """The retarget and the simulation replaced by counted fakes (and the costly steps counted)."""
    counted.update(retarget=0, simulate=0)

    def retarget(rise, placement, ik_settings=None, time_scale=None, progress=None, cancel=None,
                 sim_settings=None):
        counted["retarget"] += 1
        return P.RetargetOutput(rise.clip, rise.human, placement.alignment, FakeRetargetResult(), None)

    def simulate(desc, result, settings, progress=None, cancel=None):
        counted["simulate"] += 1
        return FakeSimResult(np.arange(3) / 100.0)

    monkeypatch.setattr(P, "retarget", retarget)
    monkeypatch.setattr(P, "simulate", simulate)
    return counted


def test_solving_and_simulating_twice_on_the_same_inputs_computes_once(solved: dict[str, int]) -> None:
    pipe = P.Pipeline(load_robot("cb"))
    pipe.open(P.load_recording(NATURAL))
    first = pipe.retarget()
    assert pipe.retarget() is first and pipe.cached_solve().output is first
    run = pipe.simulate()
    assert pipe.simulate() is run and pipe.cached_simulation() is run
    assert solved == {"prepare_rise": 1, "place_robot": 1, "retarget": 1, "simulate": 1}
    assert run.summary["controller"] == pipe.sim_settings.in_words()  # what the run played


def test_a_weight_change_invalidates_the_solve_and_the_simulation_but_not_the_earlier_steps(
        solved: dict[str, int]) -> None:
    pipe = P.Pipeline(load_robot("cb"))
    pipe.open(P.load_recording(NATURAL))
    pipe.simulate()
    rise, placement = pipe.cached_rise, pipe.cached_placement
    weights = pipe.ik_settings.group_weights
    pipe.ik_settings = pipe.ik_settings.with_changes(group_weights={**weights, "head": 3.0})
    assert pipe.cached_solve() is None and pipe.cached_simulation() is None
    assert pipe.cached_rise is rise and pipe.cached_placement is placement
    # Kept, not dropped: the last solve is of this placement, for other settings (shown stale).
    assert pipe.kept_solve.is_placed_on(pipe.placement_key())
    assert not pipe.kept_solve.is_current(pipe.solve_key())
    pipe.simulate()
    assert solved == {"prepare_rise": 1, "place_robot": 1, "retarget": 2, "simulate": 2}
    # A simulation setting: the verdict judged the plan for the simulation, so both go again.
    pipe.sim_settings = SimSettings(gain_scale=0.8)
    assert pipe.cached_solve() is None and pipe.cached_simulation() is None
    pipe.ik_settings = pipe.ik_settings.with_changes(group_weights=weights)
    pipe.sim_settings = SimSettings()
    assert pipe.cached_solve() is None, "only the last solve is kept"


def test_a_new_placement_leaves_no_kept_result_of_it(solved: dict[str, int]) -> None:
    pipe = P.Pipeline(load_robot("cb"))
    pipe.open(P.load_recording(NATURAL))
    pipe.simulate()
    pipe.set_alignment_settings(AlignmentSettings(scale=1.1))
    pipe.placement()
    assert not pipe.kept_solve.is_placed_on(pipe.placement_key())
    assert pipe.cached_solve() is None and pipe.cached_simulation() is None
