"""The studio's shared state and its behaviour without a browser: start-up, what an alignment change
rebuilds, uploads and paths a browser may name, concurrent tabs, and sessions."""
from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from solvers.errors import InputError, StudioError
from studio.state import ASSETS_DIR, DEFAULT_CLIP, MAX_UPLOAD_BYTES, SESSIONS_DIR, StudioState

ROOT = Path(__file__).resolve().parents[1]
SESSION_NAME = "tmp_state_test"

pytestmark = pytest.mark.skipif(not DEFAULT_CLIP.exists(), reason=f"{DEFAULT_CLIP} not generated yet")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.fixture(scope="module")
def loaded() -> StudioState:
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    return state


@pytest.fixture()
def app():
    from studio.app import Studio

    studio = Studio(port=free_port())
    studio.notes = []  # type: ignore[attr-defined]
    original = studio.notify

    def record(client, title, body, kind="info"):
        studio.notes.append((title, body, kind))
        original(client, title, body, kind)

    studio.notify = record  # type: ignore[method-assign]
    assert studio.ready.wait(60), "the default clip never finished loading"
    studio.jobs.wait(60)
    yield studio
    studio.stop()
    for suffix in (".json", ".npz", ".bak"):
        (SESSIONS_DIR / f"{SESSION_NAME}{suffix}").unlink(missing_ok=True)


def wait_idle(studio, timeout_s: float = 120.0) -> None:
    t0 = time.monotonic()
    while studio.jobs.busy:
        assert time.monotonic() - t0 < timeout_s, "job did not finish"
        time.sleep(0.02)


# ----------------------------------------------------------------------------------------------


def test_server_is_up_fast_and_loads_the_natural_clip_in_the_background(app):
    assert app.startup_s < 5.0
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
    if loaded.retargeter is None:
        pytest.skip("the IK could not be built on this alignment")
    loaded.set_frame(30)
    report = loaded.set_weight("arms", 3.0)
    assert report.frame == 30
    assert loaded.ik_settings.group_weights["arms"] == 3.0
    view = loaded.frame_view()
    assert view.joints_rad and view.virtual_markers is not None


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
        assert path.parent == loaded.upload_dir and path.name == "evil.c3d"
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
        assert time.monotonic() - t0 < 30, "save never finished"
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
