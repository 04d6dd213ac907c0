"""Unsaved work outlives the studio (studio.autosave): written while unsaved, gone once saved,
offered back by the next studio, and recovered as an unsaved document."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from solvers.session.files import load_session
from studio.autosave import Autosaver
from studio.autosave_files import AUTOSAVE_DIR, left_behind, remove
from studio.state import DEFAULT_CLIP, SESSIONS_DIR, StudioState

from test_studio_state import LOADED_MACHINE_S, open_studio


def dead_pid() -> int:
    """The pid of a process that has ended."""
    proc = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                          text=True, check=True)
    return int(proc.stdout)


@pytest.fixture()
def state():
    s = StudioState()
    s.load_clip(DEFAULT_CLIP)
    yield s
    s.close()


def test_unsaved_work_is_written_once_per_change_and_removed_by_a_save(state, tmp_path):
    saver = Autosaver(state, path=tmp_path / "unsaved-1.json")
    label = state.clip.labels[0]
    assert saver.poll() == "" and not saver.path.exists()  # nothing unsaved yet
    state.set_weight(label, 3.0)
    assert state.dirty and saver.poll() == "written"
    assert load_session(saver.path, allowed_roots=(tmp_path,)).ik_settings.marker_weights == {label: 3.0}
    written = saver.path.stat().st_mtime_ns
    assert saver.poll() == "" and saver.path.stat().st_mtime_ns == written  # no change, no write
    state.set_weight(label, 4.0)
    assert saver.poll() == "written"
    saved = SESSIONS_DIR / "tmp_autosave_saved.json"
    try:
        state.save(saved)
        assert not state.dirty and saver.poll() == "removed"
        assert not saver.path.exists() and not saver.path.with_suffix(".npz").exists()
    finally:
        for suffix in (".json", ".npz", ".bak"):
            saved.with_suffix(suffix).unlink(missing_ok=True)


def test_work_left_by_a_stopped_studio_is_offered_and_comes_back_unsaved(state):
    """The file of a studio that is no longer running is listed in words; loading it brings the
    work back as an unsaved document bound to no file, and the file goes."""
    label = state.clip.labels[0]
    state.set_weight(label, 2.5)
    path = AUTOSAVE_DIR / f"unsaved-{dead_pid()}.json"
    try:
        assert Autosaver(state, path=path).poll() == "written"
        offered = {name: p for name, p in left_behind().items() if p == path}
        [name] = offered
        assert name.startswith("unsaved work of ") and DEFAULT_CLIP.name in name
        fresh = StudioState()
        try:
            fresh.load_clip(DEFAULT_CLIP)
            warnings = fresh.load(path)
            assert fresh.ik_settings.marker_weights == {label: 2.5}
            assert fresh.dirty and fresh.session_path is None  # Save asks for a name
            assert any(w.startswith("recovered unsaved work of ") for w in warnings), warnings
            assert not path.exists() and path not in left_behind().values()
        finally:
            fresh.close()
    finally:
        remove(path)


def test_the_next_studio_says_so_and_lists_it_in_the_session_tab():
    state = StudioState()
    state.load_clip(DEFAULT_CLIP)
    path = AUTOSAVE_DIR / f"unsaved-{dead_pid()}.json"
    studio = None
    try:
        state.set_weight(state.clip.labels[0], 2.0)
        Autosaver(state, path=path).poll()
        studio = open_studio(autosave=True)
        assert studio.ready.wait(LOADED_MACHINE_S)
        studio.jobs.wait(LOADED_MACHINE_S)
        from studio.autosave_files import left_behind_note

        said = []
        studio.notify = lambda client, title, body, kind="info": said.append(body)  # type: ignore[method-assign]
        studio._on_client_connect(None)  # what a tab that connects is told
        assert any("stopped with unsaved work: unsaved work of " in b and "Session tab" in b for b in said), said
        assert left_behind_note() in said
        assert any(p == path for p in studio.session_panel._choices().values())
        assert studio.autosaver is not None and studio.autosaver.path.name == f"unsaved-{os.getpid()}.json"
    finally:
        if studio is not None:
            studio.stop()
            remove(studio.autosaver.path)
        state.close()
        remove(path)


def test_the_suite_keeps_no_autosave_and_a_studio_keeps_none_when_told_so():
    """conftest turns autosave off for the suite's studios (their sessions are not the user's)."""
    from studio.autosave_files import autosave_enabled

    assert not autosave_enabled() and AUTOSAVE_DIR.parent == SESSIONS_DIR
    studio = open_studio()
    try:
        assert studio.autosaver is None
    finally:
        studio.stop()


def test_an_autosave_folder_that_links_out_of_the_sessions_is_never_written(state, tmp_path):
    """A sessions/.autosave that is a link to another folder would have the studio write outside
    the project's sessions: the writer refuses it (once, in the log) and writes nothing."""
    elsewhere, sessions = tmp_path / "elsewhere", tmp_path / "sessions"
    elsewhere.mkdir()
    sessions.mkdir()
    (sessions / ".autosave").symlink_to(elsewhere, target_is_directory=True)
    saver = Autosaver(state, path=sessions / ".autosave" / "unsaved-1.json")
    state.set_weight(state.clip.labels[0], 3.0)
    assert saver.poll() == "" and saver.poll() == ""
    assert list(elsewhere.iterdir()) == []
