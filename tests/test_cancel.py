"""Cancel restores the session from before the job, for every job kind (issue 25): a progress
callback sets the cancel event at its k-th call, and the state must then equal a snapshot taken
before the job. Also: a cancel that comes after a job applied its result is refused, a short partial
solve has centroidal derivatives, and a long clip's load says what it reads before the reader ends."""
from __future__ import annotations

import threading
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from solvers.kept_results import ArmResult, Simulation
from studio.jobs import CancelEvent, JobCancelled, JobRunner
from studio.results import robot_model_key
from studio.state import CLIPS_DIR, DEFAULT_CLIP, StudioState

from test_studio_state import keep_solved  # tests/ is on sys.path under pytest

CLIP_ELDERLY = CLIPS_DIR / "sts_elderly.c3d"


class CancelAt:
    """A job's progress callback that cancels the job at its ``k``-th call, and counts the calls."""

    def __init__(self, k: int) -> None:
        self.k, self.calls, self.cancel = k, 0, CancelEvent()

    def __call__(self, done: float, total: float) -> None:
        self.calls += 1
        if self.calls == self.k:
            self.cancel.set()


def worked_session() -> StudioState:
    """A session with something in every field a job may change: a solved trajectory (solved
    before the last weight change, so on screen and stale: a job must solve again), its
    simulation, a compare arm, batch rows, identification, messages and unsaved changes."""
    from solvers.kept_results import Kept, StepKey

    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    with state.lock:
        state.set_frame(42)
        pipe = state.pipeline
        solve = keep_solved(state, {"feasible": True, "time_scale": 1.0})
        pipe.keep_simulation(pipe.simulation_key(solve.key),
                             Simulation({"replay_time_s": np.zeros(3)}, {"stood_up": True}))
        # Compared for other simulation settings: shown stale, and a Compare runs again.
        pipe.keep_compare(StepKey(pipe.compare_key().placement, ("other settings",)),
                          {"cad": ArmResult("cad", error="x")})
        state.batch_rows = [{"clip": "earlier", "rise": None}]
        state.results.identification = Kept(robot_model_key(pipe), object())
        state.solve_notes = ["an earlier solve's note"]
        state.clip_notes = list(state.clip_notes) + ["a note on the clip"]
        state.warnings, state.errors = ["an undrained warning"], []
        state.pipeline.ik_settings = state.ik_settings.with_changes(
            group_weights={**state.ik_settings.group_weights, "head": 2.5})
        state.dirty = True
    return state


def what_matters(state: StudioState) -> dict[str, Any]:
    """The session as the user sees and saves it, and what the pipeline keeps; objects compare by
    identity."""
    with state.lock:
        pipe = state.pipeline
        return {
            "robot": state.desc, "plan_robot": state.plan_desc, "recording": state.pipeline.recording,
            "clip": state.clip, "human": state.human, "rise_index": state.rise_index,
            "clip_path": state.clip_path, "mot_path": state.mot_path,
            "alignment": state.alignment, "alignment_settings": state.alignment_settings.to_json(),
            "ik_settings": state.ik_settings.to_json(), "sim_settings": state.sim_settings.to_json(),
            "retargeter": state.retargeter, "trajectory": state.trajectory,
            "diagnostics": dict(state.diagnostics), "retarget_summary": state.retarget_summary,
            "support_polygon": state.support_polygon, "sim_result": state.sim_result,
            "sim_summary": state.sim_summary, "sim_traces": dict(state.sim_traces),
            "identification": state.identification, "compare_arms": dict(state.compare_arms),
            "solve_stale": state.solve_stale, "compare_stale": state.compare_stale,
            "kept": [pipe.kept_solve, pipe.kept_simulation, pipe.kept_compare],
            "batch_rows": list(state.batch_rows), "dirty": state.dirty, "frame": state.frame,
            "session_path": state.session_path, "read_only": state.read_only,
            "last_report": state.last_report, "results_refused": state.results_refused,
            "clip_notes": list(state.clip_notes), "solve_notes": list(state.solve_notes),
            "warnings": list(state.warnings), "errors": list(state.errors), "ik_error": state.ik_error,
            "retargeter_busy": state.retargeter_busy,
        }


def assert_unchanged(state: StudioState, before: dict[str, Any]) -> None:
    after = what_matters(state)
    changed = [k for k in before if not _same(before[k], after[k])]
    assert not changed, {k: (before[k], after[k]) for k in changed}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if isinstance(a, (str, int, float, bool, type(None), Path)):
        return a == b
    return a is b


@pytest.fixture()
def session():
    state = worked_session()
    yield state
    state.close()


# ----------------------------------------------------------------------------------------------
# One test per job kind


@pytest.mark.parametrize("k", [1, 2, 3])  # after loading the robot, before the rebuild, the last call
def test_a_cancelled_robot_switch_leaves_the_session_on_its_robot(session, k):
    before = what_matters(session)
    at = CancelAt(k)
    assert session.set_robot("g1", progress=at, cancel=at.cancel) is False
    assert at.calls == k, "the switch goes on reporting after its cancel"
    assert_unchanged(session, before)
    assert session.desc.robot_id == "cb"
    session.frame_view()  # the restored session draws


@pytest.mark.parametrize("k", [1, 2, 3, 4, 5])  # 1-2 while reading, 5 after the IK is built
def test_a_cancelled_clip_load_keeps_the_open_clip(session, k):
    before = what_matters(session)
    at = CancelAt(k)
    with pytest.raises(JobCancelled):
        session.load_clip(CLIP_ELDERLY, progress=at, cancel=at.cancel)
    assert_unchanged(session, before)
    assert Path(session.clip.source).name == DEFAULT_CLIP.name


@pytest.mark.parametrize("k", [1, 2, "last"])
def test_a_cancelled_solve_keeps_the_previous_trajectory(session, k):
    calls = []
    session.solve_clip(lambda d, t: calls.append(d), threading.Event())  # counts the calls
    state = worked_session()
    try:
        before = what_matters(state)
        at = CancelAt(len(calls) if k == "last" else k)
        assert state.solve_clip(at, at.cancel) is None
        assert_unchanged(state, before)
    finally:
        state.close()


@pytest.mark.parametrize("n_solved", [7, 8, 10])
def test_a_solve_cancelled_after_a_few_frames_does_not_raise(session, n_solved):
    before = what_matters(session)
    r, cancel = session.retargeter, CancelEvent()
    solve_frame = r.solve_frame

    def counted(f: int):
        report = solve_frame(f)
        if f + 1 == n_solved:
            cancel.set()
        return report

    r.solve_frame = counted  # the instance's own: the retargeter's loop calls self.solve_frame
    try:
        assert session.solve_clip(lambda d, t: None, cancel) is None
    finally:
        del r.solve_frame
    assert int(np.sum(r.solved)) == n_solved
    assert_unchanged(session, before)


@pytest.mark.parametrize("k", [1, 3])  # before the first posture, during the collection
def test_a_cancelled_identification_keeps_the_model_and_writes_nothing(session, k):
    before = what_matters(session)
    folder = session.user_robot_dir()
    files = {p: p.stat().st_mtime_ns for p in folder.glob("*")} if folder.is_dir() else {}
    at = CancelAt(k)
    assert session.identify(at, at.cancel) is None
    assert_unchanged(session, before)
    assert ({p: p.stat().st_mtime_ns for p in folder.glob("*")} if folder.is_dir() else {}) == files


def test_an_identification_cancelled_at_its_last_report_writes_nothing(session, monkeypatch):
    import solvers.robot.identification as identification

    def finished(desc, progress=None, cancel=None, **_):
        progress(1, 1)  # the last report: the cancel comes after the run, before anything is kept
        return object()

    def refuse(*_a, **_k):
        raise AssertionError("a cancelled identification wrote its model")

    monkeypatch.setattr(identification, "run_identification", finished)
    monkeypatch.setattr(identification, "write_identified_urdf", refuse)
    monkeypatch.setattr(identification, "write_identification_json", refuse)
    before = what_matters(session)
    at = CancelAt(1)
    assert session.identify(at, at.cancel) is None
    assert_unchanged(session, before)


def test_a_cancelled_batch_keeps_the_previous_rows(session, monkeypatch):
    before = what_matters(session)
    at = CancelAt(1)  # before the first rise runs
    assert session.run_batch([DEFAULT_CLIP], at, at.cancel) == []
    assert_unchanged(session, before)

    import solvers.batch

    ran = []
    monkeypatch.setattr(solvers.batch, "run_job", lambda job: ran.append(job) or [{"clip": job.clip}])
    at = CancelAt(2)  # the last report, after the only rise ran
    assert session.run_batch([DEFAULT_CLIP], at, at.cancel) == []
    assert len(ran) == 1 and at.calls == 2
    assert_unchanged(session, before)


@pytest.mark.parametrize("k", [1, 2])  # as the first arm starts, and in its solve
def test_a_cancelled_compare_keeps_the_previous_arms(session, k):
    before = what_matters(session)
    at = CancelAt(k)
    assert session.compare(at, at.cancel) == {}
    assert_unchanged(session, before)


def test_a_compare_cancelled_at_its_last_report_keeps_the_previous_arms(session, monkeypatch):
    import solvers.pipeline
    from solvers.pipeline import ArmOutcome

    def one_arm(rise, placement, desc, sim_settings, arms, progress=None, cancel=None):
        progress(1, 1)
        return {"cad": ArmOutcome("cad", error="not run here")}

    monkeypatch.setattr(solvers.pipeline, "run_arms", one_arm)
    before = what_matters(session)
    at = CancelAt(1)
    assert session.compare(at, at.cancel) == {}
    assert_unchanged(session, before)


# ----------------------------------------------------------------------------------------------
# Through the job runner, as the page runs them


def run(fn) -> tuple[Any, BaseException | None, bool]:
    """Run ``fn(progress, cancel, runner)`` as a job; (result, error, reported cancelled)."""
    finished: list[tuple[Any, BaseException | None, bool]] = []
    runner = JobRunner(lambda job: None, lambda job, result, error: finished.append(
        (result, error, job.cancel.is_set())))
    runner.start("job", lambda progress, cancel: fn(progress, cancel, runner))
    runner.wait(120)
    assert len(finished) == 1 and not runner.busy
    return finished[0]


def test_a_cancelled_robot_switch_reports_cancelled_without_an_error(session):
    before = what_matters(session)

    def switch(progress, cancel, runner):
        def cancel_at_first(done, total):
            progress(done, total)
            runner.cancel()

        return session.set_robot("g1", progress=cancel_at_first, cancel=cancel)

    result, error, cancelled = run(switch)
    assert cancelled and error is None and result is False
    assert_unchanged(session, before)


def test_a_cancel_after_the_result_is_applied_is_refused_and_the_job_finishes(session):
    refused = []

    def switch(progress, cancel, runner):
        changed = session.set_robot("g1", progress=progress, cancel=cancel)
        refused.append(not runner.cancel())
        return changed

    result, error, cancelled = run(switch)
    assert result is True and error is None and not cancelled and refused == [True]
    assert session.desc.robot_id == "g1"


def test_an_identification_that_stops_by_raising_is_reported_cancelled(session):
    def identify(progress, cancel, runner):
        def cancel_at_first(done, total):
            progress(done, total)
            runner.cancel()

        return session.identify(cancel_at_first, cancel)

    result, error, cancelled = run(identify)
    assert cancelled and error is None and result is None


# ----------------------------------------------------------------------------------------------
# The numerics a cancel reaches, and a long load's first seconds


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 10, 11, 40])
def test_centroidal_derivatives_of_a_motion_shorter_than_their_window(n):
    from test_tipping import RATE_HZ, one_body, standing_still

    from solvers.retarget.centroidal import centroidal_path

    path = centroidal_path(one_body(), standing_still(n), RATE_HZ)
    assert path.com_acc_m_s2.shape == (n, 3) and path.angular_momentum_rate.shape == (n, 3)
    assert np.allclose(path.com_acc_m_s2, 0.0, atol=1e-9)  # standing still: no acceleration


def test_a_long_clip_says_what_it_reads_before_the_reader_finishes(tmp_path, monkeypatch):
    import solvers.pipeline
    from solvers.human.loading import load_clip
    from solvers.human.readers.trc import write_trc

    natural = load_clip(DEFAULT_CLIP)
    long_trc = write_trc(tmp_path / "long.trc", natural.labels, np.tile(natural.markers, (6, 1, 1)),
                         natural.rate_hz)
    events: list[tuple[str, Any]] = []
    reader = solvers.pipeline.load_recording

    def read(path, mot_path=None):
        recording = reader(path, mot_path)
        events.append(("read", recording.clip.n_frames))
        return recording

    class Progress:
        cancel = CancelEvent()

        def __call__(self, done, total):
            events.append(("progress", done / total))
            if any(e[0] == "read" for e in events):
                self.cancel.set()  # the rest of the load is not what this test is about

        def set_note(self, text, fraction=0.0):
            events.append(("note", text))

    monkeypatch.setattr(solvers.pipeline, "load_recording", read)
    state = StudioState()
    try:
        progress = Progress()
        with pytest.raises(JobCancelled):
            state.load_clip(long_trc, progress=progress, cancel=progress.cancel)
        assert state.clip is None
    finally:
        state.close()
    first_read = next(i for i, e in enumerate(events) if e[0] == "read")
    notes = [e[1] for e in events[:first_read] if e[0] == "note"]
    size_mb = long_trc.stat().st_size / 2**20
    assert notes == [f"reading long.trc ({size_mb:.1f} MB)"], events
    assert events[first_read] == ("read", 6 * natural.n_frames)


@pytest.mark.parametrize("k", [1, 3, "last"])  # reading the clip, building the IK, the last report
def test_a_cancelled_session_load_keeps_the_open_session(session, k):
    from studio.state import SESSIONS_DIR

    example = SESSIONS_DIR / "example_elderly.json"
    calls: list[float] = []
    probe = worked_session()
    try:
        probe.load(example, progress=lambda d, t: calls.append(d))
    finally:
        probe.close()
    before = what_matters(session)
    at = CancelAt(len(calls) if k == "last" else k)
    try:
        session.load(example, progress=at, cancel=at.cancel)
    except JobCancelled:
        assert_unchanged(session, before)
    else:
        # Past the clip's commit a cancel is refused (the load finishes): it must say so.
        assert at.cancel.is_set() and not at.cancel.close()
        assert Path(session.clip.source).name == "sts_elderly.c3d"


def test_a_session_load_on_another_robot_that_is_cancelled_stays_on_this_robot(session):
    """The session names the G1: the robot switch happens before the clip load, and a cancel in
    that load puts the CB back with its results, not a rebuilt CB without them."""
    import json

    from studio.state import SESSIONS_DIR

    doc = json.loads((SESSIONS_DIR / "example_natural.json").read_text())
    doc["robot"]["id"] = "g1"
    doc["alignment"] = None  # the CB's marker links mean nothing on the G1
    path = SESSIONS_DIR / "tmp_cancel_g1.json"
    path.write_text(json.dumps(doc))
    try:
        before = what_matters(session)
        at = CancelAt(1)
        with pytest.raises(JobCancelled):
            session.load(path, progress=at, cancel=at.cancel)
        assert_unchanged(session, before)
        assert session.desc.robot_id == "cb"
    finally:
        path.unlink(missing_ok=True)
