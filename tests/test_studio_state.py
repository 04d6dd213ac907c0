"""The studio's shared state and its behaviour without a browser: start-up, what an alignment change
rebuilds, uploads and paths a browser may name, concurrent tabs, and sessions."""
from __future__ import annotations

import hashlib
import json
import math
import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from solvers.errors import InputError, StudioError
from studio.state import ASSETS_DIR, CLIPS_DIR, DEFAULT_CLIP, MAX_UPLOAD_BYTES, SESSIONS_DIR, StudioState

CLIP_ELDERLY = CLIPS_DIR / "sts_elderly.c3d"

from test_session import fake_trajectory  # tests/ is on sys.path under pytest

ROOT = Path(__file__).resolve().parents[1]
SESSION_NAME = "tmp_state_test"
# A wait for work to end, not a speed limit: on a loaded 2-core machine a clip load takes minutes.
LOADED_MACHINE_S = 600.0

# The built-in clip ships with the project: without it the studio cannot start, which is a failure.
assert DEFAULT_CLIP.exists(), f"{DEFAULT_CLIP} is missing; run 'sts-studio demo'"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def open_studio(**kwargs):
    """A Studio on a free port; another program may take the port between the probe and the bind
    (other servers run beside the suite), so a taken port is tried again on another."""
    from studio.app import Studio

    for attempt in range(5):
        try:
            return Studio(port=free_port(), **kwargs)
        except InputError as exc:
            if "already in use" not in str(exc) or attempt == 4:
                raise
    raise AssertionError("unreachable")


@pytest.fixture(scope="module")
def loaded() -> StudioState:
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    return state


@pytest.fixture()
def app():

    studio = open_studio()
    studio.notes = []  # type: ignore[attr-defined]
    original = studio.notify

    def record(client, title, body, kind="info"):
        studio.notes.append((title, body, kind))
        original(client, title, body, kind)

    studio.notify = record  # type: ignore[method-assign]
    assert studio.ready.wait(LOADED_MACHINE_S), "the default clip never finished loading"
    studio.jobs.wait(LOADED_MACHINE_S)
    yield studio
    studio.stop()
    for suffix in (".json", ".npz", ".bak"):
        (SESSIONS_DIR / f"{SESSION_NAME}{suffix}").unlink(missing_ok=True)


def wait_idle(studio, timeout_s: float = LOADED_MACHINE_S) -> None:
    t0 = time.monotonic()
    while studio.jobs.busy:
        assert time.monotonic() - t0 < timeout_s, "job did not finish"
        time.sleep(0.02)


# ----------------------------------------------------------------------------------------------


def test_server_is_up_and_loads_the_natural_clip_in_the_background(app):
    # How fast is benchmarks/startup.py's figure, not a test's: a loaded machine is slower.
    assert app.startup_s > 0
    assert app.state.clip is not None and Path(app.state.clip.source).name == "sts_natural.c3d"
    assert app.server.get_host() == "127.0.0.1"
    assert "ready" in app.status.content


def test_changing_the_alignment_rebuilds_only_what_depends_on_it(loaded):
    clip, human, full = loaded.clip, loaded.human, loaded.full_clip
    retargeter = loaded.retargeter
    loaded.set_scale(0.9)
    assert loaded.clip is clip and loaded.human is human and loaded.full_clip is full
    assert loaded.alignment.scale == pytest.approx(0.9)
    assert loaded.retargeter is not retargeter
    loaded.set_scale(None)


def test_a_weight_change_re_solves_the_current_frame(loaded):
    assert loaded.retargeter is not None, f"the IK could not be built: {loaded.ik_error}"
    loaded.set_frame(30)
    report = loaded.set_weight("arms", 3.0)
    assert report.frame == 30
    assert loaded.ik_settings.group_weights["arms"] == 3.0
    view = loaded.frame_view()
    assert view.joints_rad and view.virtual_markers is not None


def keep_solved(state: StudioState, summary: dict | None = None, trajectory=None, *, stale: bool = False):
    """A solved clip kept in ``state``'s pipeline as Solve clip keeps one: under the key of the
    current inputs, or (``stale``) of other IK settings on the same placement."""
    from solvers.kept_results import SolvedClip, StepKey

    pipe = state.pipeline
    key = pipe.solve_key()
    if stale:
        key = StepKey(key.placement, ("other IK settings",) + key.settings[1:])
    trajectory = fake_trajectory(state.n_frames) if trajectory is None else trajectory
    solved = SolvedClip(trajectory, summary=dict(summary or {"verdict": "feasible", "feasible": True}))
    return pipe.keep_solve(key, solved)


def test_other_simulation_settings_make_a_solved_verdict_stale(loaded):
    """The verdict's held-feet replay plays the session's simulation settings: after they change,
    the solved verdict says it is stale until the next Solve clip, which judges the new ones."""
    from dataclasses import replace

    from solvers.settings import SimSettings
    from studio.words import plan_verdict

    before = loaded.sim_settings
    keep_solved(loaded, {"verdict": "feasible at the demonstration's speed", "feasible": True})
    loaded.sim_settings = SimSettings.from_json(loaded.sim_settings.to_json())  # the same: not stale
    assert not loaded.solve_stale
    try:
        loaded.sim_settings = replace(before, gain_scale=0.75)
        assert loaded.solve_stale and loaded.trajectory is not None, "stale, and still on screen"
        assert any("settings changed since this solve" in line
                   for line in plan_verdict(loaded.retarget_summary, loaded.solve_stale)[1])
        loaded.sim_settings = before  # back to what it was solved for: current again
        assert not loaded.solve_stale
    finally:
        loaded.sim_settings, loaded.pipeline.kept_solve = before, None


def test_the_sim_tab_sets_the_controller_and_refuses_nonsense(loaded):
    before = loaded.sim_settings
    try:
        keep_solved(loaded)
        loaded.set_sim_controller(gain_scale=0.75, delay_ms=5.0)
        assert (loaded.sim_settings.gain_scale, loaded.sim_settings.delay_ms) == (0.75, 5.0)
        assert loaded.solve_stale and loaded.dirty
        loaded.set_sim_controller(hold_s=2.5)
        assert loaded.sim_settings.hold_s == 2.5 and loaded.sim_settings.gain_scale == 0.75
        for bad in ({"gain_scale": 0.0}, {"gain_scale": float("nan")}, {"delay_ms": -1.0}, {"delay_ms": 80.0},
                    {"hold_s": -0.5}, {"hold_s": 1e6}, {"hold_s": float("inf")}):
            with pytest.raises(InputError):
                loaded.set_sim_controller(**bad)
        s = loaded.sim_settings
        assert (s.gain_scale, s.delay_ms, s.hold_s) == (0.75, 5.0, 2.5)
    finally:
        loaded.sim_settings, loaded.pipeline.kept_solve = before, None


def test_each_sim_tab_switch_sets_its_field_and_a_saved_session_keeps_it():
    """A switch sets its SimSettings field as the gain and delay do: the verdict (whose rehearsal
    plays the controller) goes stale and the session is dirty; a save and a load bring it back; a
    value that is not true or false is refused (issue 27)."""
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    path = SESSIONS_DIR / f"{SESSION_NAME}_switches.json"
    try:
        from studio.panels.simulation import SWITCHES

        assert set(SWITCHES) == {"sole_limited_ankles", "perfect_state", "chair_fixed"}
        for name in SWITCHES:
            before = state.sim_settings.to_json()
            flipped = not before[name]
            keep_solved(state)
            assert not state.solve_stale
            state.set_sim_controller(**{name: flipped})
            assert state.sim_settings.to_json() == {**before, name: flipped}
            assert state.solve_stale and state.dirty
            with pytest.raises(InputError, match=f"sim_settings.{name}: must be true or false"):
                state.set_sim_controller(**{name: 1})
            state.save(path)
            state.set_sim_controller(**{name: not flipped})
            state.load(path)
            assert state.sim_settings.to_json() == {**before, name: flipped} and not state.dirty
    finally:
        state.close()
        for suffix in (".json", ".npz", ".bak"):
            path.with_suffix(suffix).unlink(missing_ok=True)


def test_a_solve_saved_stale_opens_stale_and_one_saved_current_opens_current():
    """A session saved while its solve was stale (a weight changed after Solve clip) keeps the
    settings it was solved with, so it opens stale, with a warning, never as the current solve."""
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    path = SESSIONS_DIR / f"{SESSION_NAME}_stale.json"
    label = state.clip.labels[0]
    try:
        keep_solved(state)
        state.save(path)
        assert not any("stale" in w for w in state.load(path))
        assert state.trajectory is not None and not state.solve_stale
        state.set_weight(label, 3.0)
        assert state.solve_stale
        state.save(path)
        assert json.loads(path.read_text())["results"]["solved_with"]["ik_settings"]["marker_weights"] == {}
        state.clear_marker_weight(label)  # back to the settings it was solved with: current
        assert not state.solve_stale
        state.set_weight(label, 3.0)
        warnings = state.load(path)
        assert state.trajectory is not None and state.solve_stale
        assert state.ik_settings.marker_weights == {label: 3.0}
        assert any("stale when saved" in w for w in warnings), warnings
    finally:
        state.close()
        for suffix in (".json", ".npz", ".bak"):
            path.with_suffix(suffix).unlink(missing_ok=True)


def test_the_sim_tabs_noise_and_seed_reach_the_settings_and_nonsense_is_refused(loaded):
    """Sensor noise and its seed are typed on the Sim tab like the gain: each sets its field and
    makes the verdict (whose rehearsal plays them) stale; a negative noise or a fractional or
    negative seed is refused and leaves the settings as they were."""
    before = loaded.sim_settings
    try:
        keep_solved(loaded)
        loaded.set_sim_controller(noise=1.0, seed=7)
        assert (loaded.sim_settings.noise, loaded.sim_settings.seed) == (1.0, 7) and loaded.solve_stale
        assert "sensor noise 1" in loaded.sim_settings.in_words()
        for bad in ({"noise": -0.5}, {"noise": float("nan")}, {"seed": 1.5}, {"seed": -1}):
            with pytest.raises(InputError):
                loaded.set_sim_controller(**bad)
        assert (loaded.sim_settings.noise, loaded.sim_settings.seed) == (1.0, 7)
    finally:
        loaded.sim_settings, loaded.pipeline.kept_solve = before, None


def test_the_sim_tabs_checkboxes_set_the_switches_and_grey_out_under_the_other_controller(app):
    """The Sim tab's checkboxes are the switches: ticking one sets its field, each is greyed out
    under the controller it does not act on, and a loaded session ticks them as it saved them."""
    from studio.panels.simulation import CONTROLLER_LABELS

    panel, state = app.sim_panel, app.state
    ankles, perfect = panel.switches["sole_limited_ankles"], panel.switches["perfect_state"]
    assert (ankles.value, perfect.value) == (True, False)  # the fields' defaults
    assert "(default: on)" in ankles.hint and "(default: off)" in perfect.hint
    chair = panel.switches["chair_fixed"]
    assert not ankles.disabled and perfect.disabled and not chair.disabled  # the joint PD
    ankles.value = False  # as a click does
    assert state.sim_settings.sole_limited_ankles is False
    panel.controller.value = CONTROLLER_LABELS["id"]
    assert state.sim_settings.controller == "id" and ankles.disabled and not perfect.disabled
    assert not chair.disabled  # the chair is the scene's, under either controller
    perfect.value = True
    assert state.sim_settings.perfect_state is True
    path = SESSIONS_DIR / f"{SESSION_NAME}.json"
    state.save(path)
    state.set_sim_controller(controller="pd", perfect_state=False, sole_limited_ankles=True)
    app.open_session(path, None)
    wait_idle(app)
    assert (state.sim_settings.perfect_state, state.sim_settings.sole_limited_ankles) == (True, False)
    assert (ankles.value, perfect.value, panel.controller.value) == (False, True, CONTROLLER_LABELS["id"])


def test_clearing_a_marker_weight_marks_the_verdict_stale_like_setting_one(loaded):
    """Both change the weights the solved clip was solved with: the verdict says it is stale until
    the next Solve clip, whichever way the weight changed (issue 27)."""
    label = loaded.clip.labels[0]
    try:
        keep_solved(loaded)
        loaded.set_weight(label, 3.0)
        assert loaded.solve_stale and loaded.trajectory is not None
        keep_solved(loaded)
        loaded.dirty = False
        loaded.clear_marker_weight(label)
        assert loaded.solve_stale and loaded.dirty
        assert label not in loaded.ik_settings.marker_weights
    finally:
        loaded.clear_marker_weight(label)
        loaded.pipeline.kept_solve = None


def test_what_each_input_change_leaves_on_screen():
    """One rule, the keys: a change of the placement (the alignment, the rise, the robot or the
    mass model) leaves nothing of the old solve, simulation or compare on screen; a weight or a
    simulation setting leaves the solved clip on screen marked stale; a new solve of other inputs
    takes the old simulation off; a batch table depends on none of them."""
    from solvers.kept_results import ArmResult, Simulation

    state = StudioState()
    try:
        state.load_clip(DEFAULT_CLIP)

        def worked():
            solve = keep_solved(state)
            pipe = state.pipeline
            pipe.keep_simulation(pipe.simulation_key(solve.key), Simulation({"replay_time_s": np.zeros(3)},
                                                                           {"stood_up": True}))
            pipe.keep_compare(pipe.compare_key(), {"cad": ArmResult("cad", error="x")})
            state.batch_rows = [{"clip": "a"}]
            assert state.trajectory is not None and state.sim_summary and state.compare_arms
            assert not (state.solve_stale or state.simulation_stale or state.compare_stale)

        def nothing_on_screen(change: str) -> None:
            assert (state.trajectory, state.retarget_summary, state.sim_summary) == (None,) * 3, change
            assert state.diagnostics == {} and state.sim_traces == {} and state.compare_arms == {}, change
            assert state.batch_rows == [{"clip": "a"}], "a results table is no result of the session's inputs"

        worked()
        state.set_scale(0.9)
        nothing_on_screen("alignment")
        assert state.retargeter is not None, "the IK is built on the new placement"
        worked()
        state.set_mass_model("cad")
        nothing_on_screen("mass model")
        worked()
        state.set_weight("arms", 4.0)
        assert state.trajectory is not None and state.solve_stale
        assert state.sim_summary is not None and state.compare_arms, "a weight leaves the run and the arms"
        worked()
        state.set_sim_controller(gain_scale=0.75)
        assert state.solve_stale and state.simulation_stale and state.compare_stale
        keep_solved(state)  # a new solve: the old clip's simulation is not this one's
        assert not state.solve_stale and state.sim_summary is None and state.compare_arms
    finally:
        state.close()


@pytest.mark.parametrize("path", ["/etc/passwd", "sessions/../../etc/passwd", "../shared/DESIGN.md",
                                  "assets/../solvers/robot.py"])
def test_paths_outside_sessions_and_assets_are_refused(loaded, path):
    with pytest.raises(InputError, match="refused"):
        loaded.check_path(path)


def test_paths_inside_sessions_and_assets_are_accepted(loaded):
    assert loaded.check_path("assets/clips/sts_natural.c3d") == ASSETS_DIR / "clips" / "sts_natural.c3d"
    assert loaded.check_path("sessions/anything.json").parent == SESSIONS_DIR


@pytest.mark.parametrize("name, content, message", [
    ("huge.c3d", b"x" * (MAX_UPLOAD_BYTES + 1), "limit"),
    ("empty.c3d", b"", "empty"),
    ("notes.txt", b"hello", "expected a .c3d"),
    ("../../evil.c3d", b"x", None),
])
def test_uploads_are_checked(loaded, name, content, message):
    if message is None:
        # Folders in the name are dropped: the file lands in the upload folder, nowhere else.
        path = loaded.accept_upload(name, content)
        assert path.parent.parent == loaded.upload_dir and path.name == "evil.c3d"
        return
    with pytest.raises(InputError, match=message):
        loaded.accept_upload(name, content)


def test_a_corrupt_upload_becomes_a_notification_and_keeps_the_clip(app):
    before = app.state.clip
    path = app.state.accept_upload("broken.c3d", b"this is not a c3d file" * 10)
    app.open_clip(path, None)
    wait_idle(app)
    assert app.state.clip is before
    assert any(kind == "error" for _, _, kind in app.notes), app.notes
    # The server still answers: the next action works.
    app.timeline.goto(10)
    assert app.state.frame == 10


def test_two_tabs_acting_at_once_do_not_corrupt_the_state(app):
    """Weight changes from two 'tabs' while the clip solves: each either applies or is refused."""
    errors: list[BaseException] = []

    def tab(weights):
        for w in weights:
            try:
                app.state.set_weight("legs", w)
            except InputError:
                pass  # refused while the clip is being solved: expected
            except BaseException as exc:  # noqa: BLE001
                errors.append(exc)
            app.timeline.goto(int(w * 10) % app.state.n_frames)

    app.run_job("Solving clip", app.state.solve_clip)
    threads = [threading.Thread(target=tab, args=(np.linspace(0.5, 3.0, 20),)) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    wait_idle(app)
    assert not errors, errors
    assert app.state.retargeter_busy is False
    assert app.state.ik_settings.group_weights["legs"] in set(np.linspace(0.5, 3.0, 20))


def test_user_errors_never_escape_a_callback(app):
    def boom():
        raise StudioError("bad input")

    def crash():
        raise ZeroDivisionError("bug")

    assert app.guarded("Test", boom) is None
    assert app.guarded("Test", crash) is None
    assert [n[2] for n in app.notes[-2:]] == ["error", "error"]


def test_only_one_long_job_runs_at_a_time(app):
    gate = threading.Event()
    first = app.run_job("Waiting", lambda progress, cancel: gate.wait(10))
    second = app.run_job("Another", lambda progress, cancel: None)
    gate.set()
    wait_idle(app)
    assert first is not None and second is None
    assert any(title == "Busy" for title, _, _ in app.notes)


def test_a_job_note_stands_beside_its_restarted_bar(app):
    """A second solving pass restarts the bar at 0 %; the label says why instead of a silent jump."""
    seen: list[str] = []
    gate = threading.Event()

    def two_passes(progress, cancel):
        progress(9, 10)
        progress.set_note("pass 2: at the demonstration's speed the robot tips over its heels")
        seen.append(app.job_label.content)
        gate.wait(10)

    app.run_job("Solving clip", two_passes)
    for _ in range(200):
        if seen:
            break
        time.sleep(0.01)
    gate.set()
    wait_idle(app)
    assert seen == ["**Solving clip…** pass 2: at the demonstration's speed the robot tips over its "
                    "heels · 0 %"]


def test_a_cancelled_job_reports_and_commits_nothing(app):
    def slow(progress, cancel):
        for i in range(100):
            if cancel.is_set():
                return None
            progress(i, 100)
            time.sleep(0.01)
        return "done"

    app.run_job("Slow", slow)
    time.sleep(0.1)
    assert app.jobs.cancel()
    wait_idle(app)
    assert any("cancelled" in title for title, _, _ in app.notes)


def test_save_runs_off_the_callback_and_loads_back(app):
    state = app.state
    state.set_sitting_frame(25)
    app.save_in_background(SESSIONS_DIR / f"{SESSION_NAME}.json", None)  # returns at once
    t0 = time.monotonic()
    while state.dirty or not (SESSIONS_DIR / f"{SESSION_NAME}.json").exists():
        assert time.monotonic() - t0 < LOADED_MACHINE_S, "save never finished"
        time.sleep(0.05)
    state.set_sitting_frame(None)
    warnings = state.load(SESSIONS_DIR / f"{SESSION_NAME}.json")
    assert state.alignment_settings.sitting_frame == 25
    assert state.dirty is False
    assert isinstance(warnings, list)


def test_a_bad_session_file_is_refused_with_a_message(app, tmp_path):
    bad = SESSIONS_DIR / f"{SESSION_NAME}.json"
    bad.write_text("{not json")
    app.open_session(bad, None)
    wait_idle(app)
    assert any(kind == "error" and "JSON" in body for _, body, kind in app.notes), app.notes
    assert app.state.clip is not None


@pytest.mark.parametrize("field, value, says", [
    ("delay_ms", 1e8, "sim_settings.delay_ms: must be a finite number in [0, 50], got 100000000.0"),
    ("noise", -3, "sim_settings.noise: must be a finite number in [0, 100], got -3"),
])
def test_a_session_out_of_a_fields_bounds_is_refused_on_the_page_with_the_bounds(app, field, value, says):
    """A hand-edited session whose delay would size playback's buffer from 1e8 ms, or whose noise
    is negative: Load session says which field, its bounds and the value, and the studio keeps
    the document it had."""
    path = SESSIONS_DIR / f"{SESSION_NAME}.json"
    app.state.save(path)
    doc = json.loads(path.read_text())
    doc["sim_settings"][field] = value
    path.write_text(json.dumps(doc))
    before = (app.state.sim_settings, app.state.ik_settings, app.state.clip)
    app.notes.clear()
    app.open_session(path, None)
    wait_idle(app)
    assert [(body, kind) for _, body, kind in app.notes if kind == "error"] == [(says, "error")], app.notes
    assert (app.state.sim_settings, app.state.ik_settings, app.state.clip) == before


def test_the_panels_inputs_span_what_the_settings_rules_allow(app):
    """The number boxes and sliders are made from the settings' fields, not bounds of their own."""
    from solvers.settings import AlignmentSettings, IKSettings, SimSettings

    sim, ik, align = app.sim_panel, app.ik_panel, app.alignment_panel
    for box, name in ((sim.delay, "delay_ms"), (sim.hold, "hold_s"), (sim.noise, "noise"), (sim.seed, "seed")):
        assert (box.min, box.max) == SimSettings.bounds(name)
    assert sim.gain.max == SimSettings.bounds("gain_scale")[1] and sim.gain.min > 0  # (0, 100]
    assert (align.chair_height.min, align.chair_height.max) == AlignmentSettings.bounds("chair_height_m")
    assert (align.scale.min, align.scale.max) == AlignmentSettings.bounds("scale")
    assert (ik.iterations.min, ik.iterations.max) == IKSettings.slider("iterations")
    assert all((s.min, s.max) == IKSettings.slider("group_weights") for s in ik.weights.values())
    lo, hi = AlignmentSettings.slider("heading_rad")
    assert (align.heading.min, align.heading.max) == pytest.approx((math.degrees(lo), math.degrees(hi)))


def test_non_loopback_host_warns(capsys):
    from studio.commands.serve import is_loopback

    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.1.4")


def test_an_uploaded_multi_rise_recording_offers_its_rises(real_data):
    trc = real_data / "labval_sts_5cycles.trc"
    if not trc.is_file():
        pytest.skip(f"{trc} missing")
    state = StudioState()
    state.load_clip(state.accept_upload(trc.name, trc.read_bytes()))
    assert state.n_rises == 5 and state.rise_index == 0
    full = state.full_clip
    state.select_rise(2)
    assert state.rise_index == 2 and state.full_clip is full
    assert state.clip.n_frames < full.n_frames
    assert state.check_path(state.clip_path) == state.clip_path  # an upload may be opened again


# ----------------------------------------------------------------------------------------------
# Reliability: errors are seen, tracked files stay untouched, nothing is left behind


def test_a_broken_ik_build_is_an_error_the_user_sees_and_the_studio_stays_usable(loaded, monkeypatch):
    import solvers.retarget.retargeter

    def broken(*args, **kwargs):
        raise RuntimeError("QPError: infeasible")

    monkeypatch.setattr(solvers.retarget.retargeter, "Retargeter", broken)
    loaded.errors.clear()
    loaded.set_scale(0.95)
    assert loaded.retargeter is None and loaded.alignment is not None
    # In words, without the solver's exception name (issue 15).
    assert any("IK could not be set up" in e and "no pose that meets every hard target" in e
               and "QPError" not in e for e in loaded.errors), loaded.errors
    with pytest.raises(InputError, match="no pose that meets every hard target"):
        loaded.step()
    loaded.set_frame(5)  # still usable: scrubbing, drawing
    assert loaded.frame_view().markers is not None
    monkeypatch.undo()
    loaded.set_scale(None)
    loaded.errors.clear()
    assert loaded.retargeter is not None


def test_the_app_shows_state_errors_as_error_notifications(app):
    app.state.errors.append("the IK could not be set up (boom)")
    app.drain_warnings()
    assert ("Error", "the IK could not be set up (boom)", "error") in app.notes


def test_the_studio_simulates_with_the_sessions_chair(loaded, monkeypatch):
    """It used a fixed chair whatever SimSettings.chair_fixed said, unlike `sts-studio simulate`."""
    import solvers.sim.playback

    seen = {}

    class Stop(Exception):
        pass

    def spy(desc, trajectory, settings, chair=None, **kw):
        seen["chair_fixed"], seen["settings_fixed"] = chair.fixed if chair else None, settings.chair_fixed
        raise Stop

    monkeypatch.setattr(solvers.sim.playback, "simulate", spy)
    monkeypatch.setattr(loaded.pipeline, "kept_solve", None)  # put back after the test
    keep_solved(loaded, trajectory=object())
    for fixed in (False, True):
        monkeypatch.setattr(loaded, "sim_settings", type(loaded.sim_settings)(chair_fixed=fixed))
        with pytest.raises(Stop):
            loaded.simulate(lambda d, t: None, threading.Event())
        # No chair override: simulate() takes the seat the trajectory was planned on, as the CLI does,
        # and the session's chair_fixed reaches it.
        assert seen == {"chair_fixed": None, "settings_fixed": fixed}


def test_the_sim_tabs_standing_hold_reaches_the_simulation(loaded, monkeypatch):
    import solvers.sim.playback

    seen = {}

    class Stop(Exception):
        pass

    def spy(desc, trajectory, settings, chair=None, **kw):
        seen["hold_s"] = settings.hold_s
        raise Stop

    before = loaded.sim_settings
    monkeypatch.setattr(solvers.sim.playback, "simulate", spy)
    keep_solved(loaded, trajectory=object())
    try:
        loaded.set_sim_controller(hold_s=4.0)
        with pytest.raises(Stop):
            loaded.simulate(lambda d, t: None, threading.Event())
        assert seen == {"hold_s": 4.0}
    finally:
        loaded.sim_settings, loaded.pipeline.kept_solve = before, None


def _tracked_status() -> str:
    import subprocess

    return subprocess.run(["git", "status", "--porcelain", "--", "assets", "sessions"], cwd=ROOT,
                          capture_output=True, text=True, check=True).stdout


@pytest.mark.slow
def test_re_running_the_identification_changes_no_tracked_file_and_the_ik_uses_the_new_model():
    from studio.state import USER_DIR

    before = _tracked_status()
    shipped = {p.name: p.read_bytes() for p in (ROOT / "assets" / "robots" / "cb").glob("*.*")}
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    try:
        result = state.identify(lambda d, t: None, threading.Event())
        assert result is not None
        assert _tracked_status() == before
        assert {p.name: p.read_bytes() for p in (ROOT / "assets" / "robots" / "cb").glob("*.*")} == shipped
        user_urdf = state.desc.identified_urdf_path
        assert user_urdf.is_file() and user_urdf.resolve().is_relative_to(USER_DIR.resolve())
        assert (user_urdf.parent / "identification.json").is_file()
        # The session now plans with the re-identified model.
        assert state.ik_settings.mass_model == "identified"
        assert state.retargeter is not None and state.retargeter.desc.identified_urdf_path == user_urdf
        assert state.identification_summary()["n_postures"] == result.summary()["n_postures"]
        assert "sessions/user/" in _git_ignored(user_urdf)
    finally:
        state.close()


def _git_ignored(path: Path) -> str:
    import subprocess

    return subprocess.run(["git", "check-ignore", "-v", str(path)], cwd=ROOT, capture_output=True,
                          text=True).stdout


def test_an_example_session_opens_read_only_and_save_writes_a_copy(app):
    example = SESSIONS_DIR / "example_natural.json"
    before = example.read_bytes(), example.with_suffix(".npz").read_bytes()
    copy = SESSIONS_DIR / "my_example_natural.json"
    try:
        app.open_session(example, None)
        wait_idle(app)
        assert app.state.read_only and app.state.session_path == example
        assert any("read-only" in body for _, body, _ in app.notes), app.notes
        with pytest.raises(InputError, match="read-only"):
            app.state.save(example)
        app.session_panel._save(None, as_new=False)  # the Save button
        t0 = time.monotonic()
        while not copy.exists() or app.state.read_only:
            assert time.monotonic() - t0 < LOADED_MACHINE_S, f"the copy was never saved: {app.notes[-3:]}"
            time.sleep(0.05)
        assert (example.read_bytes(), example.with_suffix(".npz").read_bytes()) == before
        app.session_panel.name.value = "example_natural"  # Save as onto the example: refused
        assert app.guarded("Save as", lambda: app.session_panel._save(None, as_new=True)) is None
        assert app.notes[-1][2] == "error" and "read-only" in app.notes[-1][1]
        assert example.read_bytes() == before[0]
    finally:
        for suffix in (".json", ".npz", ".bak"):
            copy.with_suffix(suffix).unlink(missing_ok=True)


def test_uploads_of_the_same_name_never_overwrite_each_other(tmp_path):
    from solvers.session.files import load_session
    from solvers.session.paths import resolve_clip_path

    state = StudioState(upload_dir=tmp_path / "uploads")
    clip = DEFAULT_CLIP.read_bytes()
    first = state.accept_upload("take.c3d", clip)
    state.load_clip(first)
    names = []
    try:
        s1 = state.save(SESSIONS_DIR / f"{SESSION_NAME}_a.json")
        names.append(s1)
        # A different recording with the same file name: the elderly clip.
        second = state.accept_upload("take.c3d", (DEFAULT_CLIP.parent / "sts_elderly.c3d").read_bytes())
        assert second != first and first.read_bytes() == clip
        state.load_clip(second)
        s2 = state.save(SESSIONS_DIR / f"{SESSION_NAME}_b.json")
        names.append(s2)
        a, b = (load_session(p) for p in (s1, s2))
        assert a.clip_path != b.clip_path and not a.warnings and not b.warnings, (a.warnings, b.warnings)
        assert resolve_clip_path(a.clip_path).read_bytes() == clip
    finally:
        for p in names:
            for suffix in (".json", ".npz", ".bak"):
                p.with_suffix(suffix).unlink(missing_ok=True)
        for data in (clip, (DEFAULT_CLIP.parent / "sts_elderly.c3d").read_bytes()):
            digest = hashlib.sha256(data).hexdigest()[:16]
            (SESSIONS_DIR / "clips" / f"take-{digest}.c3d").unlink(missing_ok=True)


def test_the_upload_folder_is_deleted_when_the_studio_stops():

    studio = open_studio()
    assert studio.ready.wait(LOADED_MACHINE_S)
    studio.jobs.wait(LOADED_MACHINE_S)
    upload = studio.state.accept_upload("x.trc", b"some bytes")
    folder = studio.state.upload_dir
    assert upload.is_file()
    studio.stop()
    assert not folder.exists()


def test_a_session_with_a_nan_sidecar_cannot_reach_mujoco_and_the_server_survives(app):
    import json

    from solvers.session.paths import sha256_file

    src = SESSIONS_DIR / "example_natural.json"
    path = SESSIONS_DIR / f"{SESSION_NAME}.json"
    arrays = dict(np.load(src.with_suffix(".npz")))
    arrays["traj_joints_rad"][10, 3] = np.nan
    arrays["traj_base_quat_wxyz"][20] = 0.0
    np.savez(path.with_suffix(".npz"), **arrays)
    doc = json.loads(src.read_text())
    doc["results"]["sidecar_sha256"] = sha256_file(path.with_suffix(".npz"))
    path.write_text(json.dumps(doc))
    app.open_session(path, None)
    wait_idle(app)
    assert app.state.trajectory is None  # the NaN arrays were not taken
    assert any("joints_rad" in body for _, body, _ in app.notes), app.notes
    app.sim_panel._send(None)
    wait_idle(app)
    title, body, kind = app.notes[-1]
    assert kind == "error" and "joints_rad at frame 10" in body, app.notes[-3:]
    assert "cannot send to MuJoCo" in app.status.content
    # Even a bad trajectory that got past loading stops at the simulation's gate, as a notification.
    bad = fake_trajectory(joints=("l_knee",))
    bad.base_quat_wxyz[3] = 0.0
    with app.state.lock:
        keep_solved(app.state, trajectory=bad)
    app.sim_panel._send(None)
    wait_idle(app)
    title, body, kind = app.notes[-1]
    assert kind == "error" and "base_quat_wxyz at frame 3" in body, app.notes[-3:]
    app.timeline.goto(12)  # the server still answers
    assert app.state.frame == 12


# ----------------------------------------------------------------------------------------------
# Issue 15: the studio for real work


def test_a_weight_change_far_into_the_rise_before_any_solve_is_not_flagged():
    """A cold IK start at frame 150 from the sitting pose was infeasible (shown as a QPError); the
    frames before it are now solved first, so the hard COM holds."""
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    state.set_frame(150)
    report = state.set_weight("head", 2.0)
    assert not report.flagged, report.message
    assert report.com_error_m < 1e-4


def test_the_timeline_runs_on_to_the_simulations_end(loaded, monkeypatch):
    traj = fake_trajectory(loaded.n_frames)
    end_s = float(traj.time_s[-1] - traj.time_s[0]) + 1.0  # one second of standing hold after the clip
    times = np.arange(0.0, end_s + 1e-9, 0.01)
    n_j = len(traj.joint_names)
    traces = {"time_s": times, "replay_time_s": times, "replay_joints_rad": np.zeros((len(times), n_j)),
              "replay_base_pos_m": np.tile([0.0, 0.0, 0.5], (len(times), 1)),
              "replay_base_quat_wxyz": np.tile([1.0, 0, 0, 0], (len(times), 1)),
              "replay_joint_names": np.asarray(traj.joint_names)}
    traces["replay_base_pos_m"][-1, 0] = 0.123  # the last simulated pose, to find it drawn
    from solvers.kept_results import Simulation

    pipe = loaded.pipeline
    monkeypatch.setattr(pipe, "kept_solve", None)  # both put back after the test
    monkeypatch.setattr(pipe, "kept_simulation", None)
    solve = keep_solved(loaded, trajectory=traj)
    pipe.keep_simulation(pipe.simulation_key(solve.key), Simulation(traces))
    dt = float(np.median(np.diff(traj.time_s)))
    assert loaded.timeline_frames == loaded.n_frames + int(np.ceil(1.0 / dt - 1e-9))
    last = loaded.set_frame(10 ** 6)
    assert last == loaded.timeline_frames - 1
    view = loaded.frame_view()
    assert view.past_clip_end and view.frame == loaded.n_frames - 1
    assert view.ghost is not None and view.ghost[0][0] == pytest.approx(0.123)
    assert loaded.ik_frame == loaded.n_frames - 1  # the IK acts on the clip's last frame
    loaded.set_frame(0)


def test_sim_outcomes_are_words_never_codes():
    from solvers.sim.outcome import sim_outcome

    stood = sim_outcome({"stood_up": True, "fell": False, "seat_off_s": 1.0, "min_margin_m": -0.0,
                         "cop_inside_1cm_fraction": 0.8})
    assert stood.headline == "Stood up"
    assert any("edge of the feet" in d for d in stood.details)  # not "minimum margin -0.0 cm"
    assert not any("chatter" in d for d in stood.details)  # no share given: no line
    chatter = sim_outcome({"stood_up": True, "fell": False, "seat_off_s": 1.0, "both_feet_down_share_end": 0.52})
    assert chatter.headline == "Stood up" and any("down 52 % of the time" in d for d in chatter.details)
    still = sim_outcome({"stood_up": True, "fell": False, "seat_off_s": 1.0, "both_feet_down_share_end": 1.0})
    assert not any("chatter" in d for d in still.details)
    t = np.linspace(0, 2, 201)
    tilt = np.clip((t - 1.3) * 3, 0, 1.4)  # pitching forward about y from 1.3 s
    quat = np.stack([np.cos(tilt / 2), 0 * t, np.sin(tilt / 2), 0 * t], 1)
    fell = sim_outcome({"stood_up": False, "fell": True, "fall_reason": "base tilted 69 deg",
                        "seat_off_s": 1.0, "duration_s": 2.0},
                       {"replay_time_s": t, "replay_base_quat_wxyz": quat,
                        "replay_base_pos_m": np.tile([0, 0, 0.8], (len(t), 1))})
    assert fell.headline.startswith("Fell forwards at 1.7") and "(base tilted 69 deg)" in fell.headline
    chair = sim_outcome({"stood_up": False, "fell": False, "seat_off_s": 1.2,
                         "not_standing_reason": "still on or leaning on the chair, COM too low"})
    assert chair.headline == "Still on or leaning on the chair"
    assert not any("1.20" in d for d in chair.details)  # no seat-off time for a run that did not stand
    # Outside the feet and moving out: going over; inside, or coming back in: no such line.
    base = {"stood_up": False, "fell": False, "seat_off_s": 1.0, "not_standing_reason": "COM still moving"}
    over = sim_outcome({**base, "end_com_margin_m": -0.031, "end_com_outward_speed_mps": 0.2,
                        "end_com_side": "in front of the toes"})
    assert over.headline == "Did not stand up: tipping over as the run ends"
    assert any("3.1 cm in front of the toes" in d and "20 cm/s" in d for d in over.details), over.details
    for margin, speed in ((0.02, 0.2), (-0.03, -0.1)):
        calm = sim_outcome({**base, "end_com_margin_m": margin, "end_com_outward_speed_mps": speed})
        assert calm.headline == "Did not stand up" and len(calm.details) == 1
    for o in (stood, fell, chair, over, chatter):
        text = o.headline + " ".join(o.details)
        assert "stood_up" not in text and "_" not in text


def test_solver_messages_reach_the_page_from_their_fields_without_exception_names():
    from solvers.errors import user_words
    from solvers.retarget.retargeter import FrameReport
    from studio.words import frame_problem, plain_error

    qp = RuntimeError("QPError: Problem: Infeasible QP (check your hard inequality constraints)")
    assert "QP" not in user_words(qp) and "hard target" in user_words(qp)
    assert plain_error(ValueError("ValueError: bad shape")) == "internal error (bad shape); see the server log"
    text = f"solver failed ({qp}); retried with the COM soft"
    retried = FrameReport(0, 0.01, 0.0, 0.0, flagged=True, retried=True, message=text)
    failed = FrameReport(0, 0.01, 0.0, 0.0, flagged=True, solver_failed=True, message=f"solver failed: {qp}")
    assert "soft target" in frame_problem(retried) and "QP" not in frame_problem(retried)
    assert "hard target" in frame_problem(failed) and "QP" not in frame_problem(failed)
    # The words come from the flags, not from the message: the same text unflagged says nothing.
    assert frame_problem(FrameReport(0, 0.0, 0.0, 0.0, message=text)) == ""


def test_a_real_recordings_warnings_are_kept_with_the_clip(real_data):
    state = StudioState()
    state.load_clip(real_data / "labval_sts_5cycles.trc")
    assert any("using 70 kg" in n for n in state.clip_notes), state.clip_notes
    assert state.rise_index == 0 and state.n_rises == 5
    assert "scaling" in state.human_note()


def test_opening_a_clip_starts_from_the_default_settings_at_frame_zero():
    from solvers.settings import IKSettings

    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    state.set_frame(200)
    state.set_weight("head", 3.0)
    state.load_clip(CLIP_ELDERLY)
    assert state.frame == 0 and state.last_report is None
    assert state.ik_settings.to_json() == IKSettings().to_json()
    assert any("default weights" in w for w in state.warnings)


def test_a_busy_port_is_an_error_not_a_silent_move():
    from studio.server import check_port_free

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        with pytest.raises(InputError, match=f"--port {port}: already in use"):
            check_port_free("127.0.0.1", port)


@pytest.mark.slow
def test_the_compare_view_runs_all_three_arms_for_the_natural_clip(loaded):
    t0 = time.monotonic()
    arms = loaded.compare(lambda d, t: None, threading.Event())
    elapsed = time.monotonic() - t0
    assert set(arms) == {"identified", "cad", "markers"}
    assert all(a.error is None and a.sim_summary for a in arms.values())
    scales = {a.retarget_summary["time_scale"] for a in arms.values()}
    assert len(scales) == 1  # all three at the identified arm's time scale
    view = loaded.frame_view()
    assert set(view.compare) == {"identified", "cad", "markers"}
    print(f"compare: {elapsed:.1f} s")


def test_clearing_a_marker_override_removes_it():
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    label = state.clip.labels[0]
    state.set_weight("head", 2.0)
    state.set_weight(label, 3.0)
    assert state.ik_settings.marker_weights == {label: 3.0}
    state.clear_marker_weight(label)
    assert label not in state.ik_settings.marker_weights
    assert label not in state.retargeter.settings.marker_weights


def test_a_crop_that_starts_at_seat_off_says_so_with_its_scale_and_chair(real_data):
    state = StudioState()
    state.load_clip(real_data / "vaila_sts_rise.c3d")
    notes = " | ".join(state.clip_notes)
    assert "seat-off detected at 0.00 s" in notes
    assert "scale is 1.91" in notes  # a child's recording: implausible for this robot
    # The scaled seat (0.58 m) is higher than the robot's own chair: the page says which it sits on.
    assert "the robot sits on a 0.58" in notes and "the human's chair scaled to it" in notes
    assert "not trusted" in state.human_note()


def test_a_com_mode_change_mid_rise_is_solved_warm_from_the_start():
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    state.set_com_mode("off")
    state.set_frame(180)
    state.solve_frame()
    report = state.set_com_mode("3d")
    assert not report.flagged, report.message


def test_switching_robots_rebuilds_the_ik_on_the_new_robots_joints_and_keeps_the_clip():
    from solvers.robot.registry import load_robot

    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    clip, human = state.clip, state.human
    cb_joints = list(state.retargeter.joint_names)
    keep_solved(state)
    g1_joints = set(load_robot("g1").spec().joint_names)

    assert state.set_robot("g1") is True
    assert state.desc.robot_id == "g1" and state.plan_desc.robot_id == "g1"
    assert state.clip is clip and state.human is human, "the clip and human fit must be kept"
    assert state.trajectory is None and state.sim_summary is None
    assert set(state.retargeter.joint_names) == g1_joints and len(g1_joints) == 29
    assert set(state.retargeter.joint_names) != set(cb_joints)
    assert set(state.posture.joints_rad) == g1_joints
    assert "G1: 29 joints" in state.robot_summary()
    # The IK on the G1 solves a frame.
    assert np.isfinite(state.solve_frame().marker_rms_m)

    assert state.set_robot("g1") is False, "choosing the robot it is on rebuilds nothing"
    with pytest.raises(InputError, match="known robots: cb, g1"):
        state.set_robot("nao")
    assert state.desc.robot_id == "g1" and state.retargeter is not None

    state.set_robot("cb")
    assert list(state.retargeter.joint_names) == cb_joints


def test_serve_refuses_an_unknown_robot_in_one_line(capsys):
    from studio.cli import main

    assert main(["--robot", "nao"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["sts-studio serve: error: --robot 'nao': unknown robot; known robots: cb, g1"], err


def test_the_robot_picker_swaps_the_drawn_robot_and_a_session_of_another_robot_switches_back(app):
    from solvers.robot.registry import load_robot

    app.switch_robot("g1", None)
    wait_idle(app)
    assert app.state.desc.robot_id == "g1"
    assert app.scene._urdf_path == load_robot("g1").urdf_path
    assert set(app.scene._joint_names) == set(load_robot("g1").spec().joint_names)
    assert "G1: 29 joints" in app.robot_panel.robot_text.content and app.robot_panel.robot.value == "g1"
    assert "robot: G1: 29 joints" in app.status.content
    assert any(t == "Robot: G1" for t, _, _ in app.notes)
    # The shipped example was made on the CB: loading it puts the studio back on the CB.
    app.open_session(SESSIONS_DIR / "example_natural.json", None)
    wait_idle(app)
    assert app.state.desc.robot_id == "cb" and app.robot_panel.robot.value == "cb"
    assert app.scene._urdf_path == load_robot("cb").urdf_path
    assert app.state.trajectory is not None, "the session's saved results are used"


def test_the_studio_opens_on_the_robot_the_command_line_names():
    from solvers.robot.registry import load_robot

    studio = open_studio(robot_id="g1")
    try:
        assert studio.ready.wait(LOADED_MACHINE_S)
        studio.jobs.wait(LOADED_MACHINE_S)
        assert studio.state.desc.robot_id == "g1" and studio.state.retargeter is not None
        assert studio.scene._urdf_path == load_robot("g1").urdf_path
        assert studio.robot_panel.robot.value == "g1"
    finally:
        studio.stop()


def test_the_chair_height_can_be_set_and_given_back_to_the_human():
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    human_seat = state.posture.seat_height_m
    clip, human = state.clip, state.human
    state.set_chair_height(0.45)
    assert state.posture.seat_height_m == pytest.approx(0.45, abs=2e-3)
    assert state.retargeter is not None and state.alignment_settings.chair_height_m == 0.45
    assert state.clip is clip and state.human is human  # upstream of the chair: kept
    notes = " | ".join(state.clip_notes)
    assert "sits on a 0.450 m seat, as set in the Align tab" in notes
    assert f"{human_seat:.3f} m seat" not in notes  # the earlier chair's note is gone
    with pytest.raises(InputError, match=r"chair_height_m: must be a finite number in \[0.15, 1.2\]"):
        state.set_chair_height(2.0)
    state.set_chair_height(None)
    assert state.posture.seat_height_m == pytest.approx(human_seat)
    state.close()


# -- the Sim tab's settings are what Compare and the Batch tab play (issue 27) --------------------


def _recorded_retarget(monkeypatch) -> list:
    """``solvers.pipeline.retarget`` replaced by a stub that records the simulation settings each
    arm is planned (and then played) for, and refuses: nothing is solved."""
    import solvers.pipeline

    seen: list = []

    def retarget(rise, placement, ik_settings=None, time_scale=None, progress=None, cancel=None,
                 sim_settings=None):
        seen.append(sim_settings)
        raise InputError("stub: not solved")

    monkeypatch.setattr(solvers.pipeline, "retarget", retarget)
    return seen


def test_compare_plays_the_sim_tabs_settings(monkeypatch):
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    state.set_sim_controller(gain_scale=0.8, delay_ms=5.0, hold_s=2.0, sole_limited_ankles=False,
                             perfect_state=True)
    seen = _recorded_retarget(monkeypatch)
    arms = state.compare(lambda *_: None, threading.Event())
    assert set(arms) == {"identified", "cad", "markers"} and all(a.error for a in arms.values())
    assert len(seen) == 3 and all(s == state.sim_settings for s in seen), seen
    assert seen[0].gain_scale == 0.8 and seen[0].delay_ms == 5.0 and seen[0].hold_s == 2.0
    assert seen[0].sole_limited_ankles is False and seen[0].perfect_state is True


def test_the_batch_tab_plays_the_sim_tabs_settings(monkeypatch, tmp_path):
    import json

    state = StudioState()
    try:
        state.set_sim_controller(gain_scale=0.8, delay_ms=5.0, hold_s=2.0, sole_limited_ankles=False,
                                 perfect_state=True)
        seen = _recorded_retarget(monkeypatch)
        rows = state.run_batch([CLIPS_DIR / "sts_natural.c3d"], lambda *_: None, threading.Event(),
                               out=tmp_path / "batch.jsonl")
    finally:
        state.close()
    assert len(seen) == 3 and all(s == state.sim_settings for s in seen), seen
    assert seen[0].sole_limited_ankles is False and seen[0].perfect_state is True
    # Each row says what it was played with, in words and in full.
    assert [r["setting"] for r in rows] == ["gain scale 0.8, 5 ms delay, ankles not limited by the soles"] * 3, rows
    assert all(json.loads(r["settings_json"])["sim"] == state.sim_settings.to_json() for r in rows)


def test_a_weight_change_before_seat_off_changes_that_frames_pose_as_solve_clip_will():
    """Seated frames show the plan's seat pass: a weight change there plans it again with the new
    weights (issue 27), and the pose it shows is the one Solve clip then gives that frame."""
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    frame = state.retargeter.seat_off_frame // 2
    state.set_frame(frame)
    first = state.solve_frame()
    assert first.seated and not first.replanned  # the plan the IK was built with is current
    before = state.frame_view().joints_rad
    report = state.set_weight("arms", 8.0)
    after = state.frame_view().joints_rad
    assert report.seated and report.replanned
    assert max(abs(after[j] - before[j]) for j in before) > 1e-2  # rad: the arms follow their markers harder
    again = state.solve_frame()
    assert again.seated and not again.replanned  # once per change, not per solve
    state.solve_clip(lambda *_: None, threading.Event())
    solved = dict(zip(state.trajectory.joint_names, state.trajectory.joints_rad[frame]))
    assert max(abs(after[j] - solved[j]) for j in after) < 1e-6


def test_a_refused_sidecar_is_named_from_the_sessions_field():
    """The Sim tab says why saved results were not used: the session's ``sidecar_refused``, not a
    warning picked out by its first word."""
    import shutil

    path = SESSIONS_DIR / f"{SESSION_NAME}_refused.json"
    shutil.copy(SESSIONS_DIR / "example_natural.json", path)
    shutil.copy(SESSIONS_DIR / "example_natural.npz", path.with_suffix(".npz"))
    state = StudioState()
    try:
        with open(path.with_suffix(".npz"), "ab") as f:
            f.write(b"\0")  # another file than the one the JSON recorded
        state.load(path)
        assert state.results_refused == (f"sidecar {path.with_suffix('.npz').name}: does not match the "
                                         "session file (sha256 differs)")
        assert state.trajectory is None
    finally:
        state.close()
        for p in (path, path.with_suffix(".npz"), path.with_suffix(".bak")):
            p.unlink(missing_ok=True)


def test_a_frame_past_64_bits_goes_to_the_end_and_a_non_number_is_refused() -> None:
    """The timeline takes any int (np.isfinite and np.clip cannot: a fuzzed 10**30 raised in the
    Frame handler), holds it inside the timeline, and refuses what is not a frame number."""
    from solvers.errors import InputError
    from studio.view_state import ViewState

    view = ViewState()
    assert view.go_to(10 ** 30, 120) == 119 and view.go_to(-(10 ** 30), 120) == 0
    assert view.go_to(7.6, 120) == 7
    for bad in (float("nan"), float("inf"), "3", None, True, [1]):
        with pytest.raises(InputError):
            view.go_to(bad, 120)


# -- the studio reads its results from the pipeline, under the key of their inputs (issue 27) -----


def _counted_solve(monkeypatch, during=None) -> list:
    """``planner.solve_clip`` replaced by a fake that counts its calls and runs ``during()`` while
    it "solves" (an edit made from another tab meanwhile)."""
    import solvers.retarget.planner
    from test_pipeline import FakeRetargetResult

    calls: list = []

    def solve_clip(retargeter, progress=None, cancel=None, on_replan=None):
        calls.append(retargeter)
        if during is not None:
            during()
        return FakeRetargetResult()

    monkeypatch.setattr(solvers.retarget.planner, "solve_clip", solve_clip)
    return calls


def test_solving_the_clip_twice_on_the_same_inputs_solves_once(monkeypatch):
    calls = _counted_solve(monkeypatch)
    state = StudioState()
    try:
        state.load_clip(DEFAULT_CLIP)
        first = state.solve_clip(lambda *_: None, threading.Event())
        assert state.solve_clip(lambda *_: None, threading.Event()) is first and len(calls) == 1
        assert state.retarget_summary is first.summary and not state.solve_stale
        state.set_weight("arms", 4.0)  # another input: the next Solve clip solves
        state.solve_clip(lambda *_: None, threading.Event())
        assert len(calls) == 2 and not state.solve_stale
    finally:
        state.close()


def test_a_solve_started_before_an_edit_does_not_become_the_current_result(monkeypatch):
    """The solve keeps its result under the key it started with: a weight set while it solved
    leaves that result on screen marked stale, and the next Solve clip solves again."""
    state = StudioState()
    try:
        state.load_clip(DEFAULT_CLIP)

        def another_tab_edits():
            with pytest.raises(InputError, match="applies when it finishes"):
                state.set_weight("arms", 4.0)  # stored, sent to the solver when it ends

        calls = _counted_solve(monkeypatch, another_tab_edits)
        solved = state.solve_clip(lambda *_: None, threading.Event())
        assert state.ik_settings.group_weights["arms"] == 4.0
        assert state.trajectory is solved.trajectory and state.solve_stale
        assert state.pipeline.cached_solve() is None
        assert state.solve_clip(lambda *_: None, threading.Event()) is not solved and len(calls) == 2
        assert not state.solve_stale
    finally:
        state.close()


def test_a_compare_started_before_an_alignment_change_is_not_shown_on_the_new_one(monkeypatch):
    import solvers.pipeline
    from solvers.pipeline import ArmOutcome

    state = StudioState()
    try:
        state.load_clip(DEFAULT_CLIP)

        def arms_while_the_scale_changes(rise, placement, desc, sim_settings, arms, progress=None, cancel=None):
            state.set_scale(0.9)
            return {"cad": ArmOutcome("cad", error="not run here")}

        monkeypatch.setattr(solvers.pipeline, "run_arms", arms_while_the_scale_changes)
        with pytest.raises(InputError, match="changed while comparing"):
            state.compare(lambda *_: None, threading.Event())
        assert state.compare_arms == {}
        state.set_scale(None)  # the scale it started on, on a placement made again: still none
        assert state.compare_arms == {}
    finally:
        state.close()


def test_a_simulation_started_before_a_controller_change_shows_stale(monkeypatch):
    import solvers.sim.playback
    from test_pipeline import FakeSimResult

    state = StudioState()
    try:
        state.load_clip(DEFAULT_CLIP)
        keep_solved(state)
        runs = []

        def play(desc, trajectory, settings, chair=None, **kw):
            runs.append(settings)
            if len(runs) == 1:
                state.set_sim_controller(gain_scale=0.75)
            return FakeSimResult(np.arange(3) / 100.0)

        monkeypatch.setattr(solvers.sim.playback, "simulate", play)
        first = state.simulate(lambda *_: None, threading.Event())
        assert state.sim_traces is first.traces and state.simulation_stale
        assert state.pipeline.cached_simulation() is None
        state.simulate(lambda *_: None, threading.Event())
        assert len(runs) == 2 and runs[1].gain_scale == 0.75 and not state.simulation_stale
        state.simulate(lambda *_: None, threading.Event())
        assert len(runs) == 2, "the same clip under the same settings: the kept run"
    finally:
        state.close()
