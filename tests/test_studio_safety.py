"""What a client may not do to the studio's document: store a value a session cannot hold, replace a
session file that is not the open document's, interleave a Save with a Load, lose older saves, or
write through an upload's name or a planted link. StudioState directly, no browser."""
from __future__ import annotations

import errno
import hashlib
import json
import math
import os
import shutil
import threading
from pathlib import Path

import pytest

from solvers.errors import InputError, SessionError
from solvers.session.files import BACKUP_GENERATIONS, generation_paths, load_session
from solvers.session.validation import session_from_json
from studio.state import CLIPS_DIR, DEFAULT_CLIP, SESSIONS_DIR, StudioState, saved_sessions

CLIP_ELDERLY = CLIPS_DIR / "sts_elderly.c3d"
PREFIX = "tmp_safety"  # sessions/tmp* is git-ignored


def _session(name: str) -> Path:
    return SESSIONS_DIR / f"{PREFIX}_{name}.json"


def _remove_session_files() -> None:
    for p in SESSIONS_DIR.glob(f"{PREFIX}_*"):
        p.unlink(missing_ok=True)
    backup = SESSIONS_DIR / ".backup"
    for p in backup.glob(f"{PREFIX}_*"):
        p.unlink(missing_ok=True)
    if backup.is_dir() and not any(backup.iterdir()):
        backup.rmdir()


@pytest.fixture(scope="module")
def state():
    s = StudioState()
    s.load_clip(DEFAULT_CLIP)
    yield s
    s.close()
    _remove_session_files()


@pytest.fixture(scope="module")
def two_sessions():
    """A studio whose document is session A (the natural clip), and session B (the elderly clip)
    saved beside it."""
    s = StudioState()
    s.load_clip(CLIP_ELDERLY)
    b = s.save(_session("b"))
    s.load_clip(DEFAULT_CLIP)
    a = s.save(_session("a"))
    yield s, a, b
    s.close()
    _remove_session_files()


def _settings(s: StudioState) -> tuple:
    return (s.alignment_settings.to_json(), s.ik_settings.to_json(), s.sim_settings.to_json(),
            s.body_mass_kg)


NAN, INF = float("nan"), float("inf")
BAD_VALUES = [
    ("set_weight", ("arms", 1e6), "ik_settings.group_weights.arms"),
    ("set_weight", ("arms", NAN), "ik_settings.group_weights.arms"),
    ("set_weight", ("arms", -1.0), "ik_settings.group_weights.arms"),
    ("set_weight", ("arms", "3"), "ik_settings.group_weights.arms"),
    ("set_weight", ("LASI", INF), "ik_settings.marker_weights.LASI"),
    ("set_weight", ("x" * 300, 1.0), "ik_settings.marker_weights key"),
    ("set_com_mode", ("bogus",), "ik_settings.com_mode"),
    ("set_com_mode", (3,), "ik_settings.com_mode"),
    ("set_iterations", (60,), r"ik_settings.iterations: must be an integer in 1..50, got 60"),
    ("set_iterations", (0,), "ik_settings.iterations"),
    ("set_iterations", (2.5,), "ik_settings.iterations"),
    ("set_iterations", (NAN,), "ik_settings.iterations"),
    ("set_iterations", ("3",), "ik_settings.iterations"),
    ("set_mass_model", ("true",), "ik_settings.mass_model"),
    ("set_mass_model", (None,), "ik_settings.mass_model"),
    ("set_scale", (0.05,), r"alignment_settings.scale: must be a finite number in \[0.2, 5\], got 0.05"),
    ("set_scale", (NAN,), "alignment_settings.scale"),
    ("set_scale", ("1",), "alignment_settings.scale"),
    ("set_heading", (math.radians(100000),), "alignment_settings.heading_rad"),
    ("set_heading", (NAN,), "alignment_settings.heading_rad"),
    ("set_chair_height", (2.0,), "alignment_settings.chair_height_m"),
    ("set_chair_height", (NAN,), "alignment_settings.chair_height_m"),
    ("set_sitting_frame", (-5,), "alignment_settings.sitting_frame"),
    ("set_sitting_frame", (NAN,), "alignment_settings.sitting_frame"),
    ("set_sitting_frame", ("x",), "alignment_settings.sitting_frame"),
    ("set_marker_link", ("LASI", "no_such_link"), "no_such_link"),
    ("set_marker_link", ("LASI", 5), "alignment_settings.marker_links.LASI"),
    ("set_body_mass", (NAN,), "body mass"),
    ("set_body_mass", (1e6,), "body mass"),
    ("set_body_mass", ("70",), "body mass"),
]
BAD_SIM = [
    ({"gain_scale": 0.0}, "sim_settings.gain_scale"),
    ({"gain_scale": NAN}, "sim_settings.gain_scale"),
    ({"gain_scale": 1e3}, "sim_settings.gain_scale"),
    ({"delay_ms": 1e8}, r"sim_settings.delay_ms: must be a finite number in \[0, 50\], got 100000000.0"),
    ({"delay_ms": -1.0}, "sim_settings.delay_ms"),
    ({"hold_s": 1e6}, "sim_settings.hold_s"),
    ({"hold_s": INF}, "sim_settings.hold_s"),
    ({"hold_s": "2"}, "sim_settings.hold_s"),
    ({"sole_limited_ankles": 0}, "sim_settings.sole_limited_ankles: must be true or false, got 0"),
    ({"perfect_state": "yes"}, "sim_settings.perfect_state: must be true or false"),
]


@pytest.mark.parametrize("setter, args, message", BAD_VALUES,
                         ids=[f"{s}{a!r}"[:60] for s, a, _ in BAD_VALUES])
def test_a_setter_refuses_a_value_a_session_cannot_hold_and_keeps_the_stored_one(state, setter, args,
                                                                                 message):
    before = _settings(state)
    with pytest.raises(InputError, match=message):
        getattr(state, setter)(*args)
    assert _settings(state) == before


@pytest.mark.parametrize("changes, message", BAD_SIM, ids=[repr(c) for c, _ in BAD_SIM])
def test_the_sim_tab_refuses_what_the_loader_refuses(state, changes, message):
    before = _settings(state)
    with pytest.raises(InputError, match=message):
        state.set_sim_controller(**changes)
    assert _settings(state) == before


def test_after_refused_values_save_writes_a_session_the_loader_accepts(state):
    for setter, args, _ in BAD_VALUES:
        with pytest.raises(InputError):
            getattr(state, setter)(*args)
    for changes, _ in BAD_SIM:
        with pytest.raises(InputError):
            state.set_sim_controller(**changes)
    state.set_iterations(7.0)  # a whole number from a number widget is that integer
    state.set_sim_controller(delay_ms=5.0)
    saved = state.save(_session("after_refusals"))
    loaded = load_session(saved)
    assert loaded.ik_settings.iterations == 7 and loaded.sim_settings.delay_ms == 5.0


def test_a_speed_no_option_offers_plays_at_the_default_speed():
    from studio.panels.timeline import TimelinePanel

    panel = TimelinePanel.__new__(TimelinePanel)
    panel.speed_choice = type("Dropdown", (), {"value": "fastx"})()
    assert panel.speed == 0.5
    panel.speed_choice.value = "2x"
    assert panel.speed == 2.0


HAND_EDITS = [
    (("ik_settings", "iterations"), 60, "ik_settings.iterations"),
    (("ik_settings", "group_weights"), {"arms": 1e6}, "ik_settings.group_weights.arms"),
    (("ik_settings", "com_mode"), "bogus", "ik_settings.com_mode"),
    (("alignment_settings", "heading_rad"), math.radians(100000), "alignment_settings.heading_rad"),
    (("alignment_settings", "scale"), 0.05, "alignment_settings.scale"),
    (("sim_settings", "delay_ms"), 1e8, "sim_settings.delay_ms"),
    (("sim_settings", "noise"), -3, "sim_settings.noise"),
    (("sim_settings", "seed"), -1, "sim_settings.seed"),
    (("sim_settings", "gain_scale"), 0, "sim_settings.gain_scale"),
]


@pytest.mark.parametrize("where, value, message", HAND_EDITS, ids=[".".join(w) for w, _, _ in HAND_EDITS])
def test_the_loader_refuses_the_same_values_in_a_hand_edited_file(state, tmp_path, where, value, message):
    saved = state.save(_session("hand_edit"))
    doc = json.loads(saved.read_text())
    doc[where[0]][where[1]] = value
    with pytest.raises(SessionError, match=message):
        session_from_json(doc, check_clip=False)
    edited = tmp_path / "edited.json"
    edited.write_text(json.dumps(doc))
    with pytest.raises(SessionError, match=message):
        load_session(edited)


# ----------------------------------------------------------------------------------------------
# No silent overwrite


def test_save_after_opening_another_clip_asks_for_a_name_and_leaves_the_first_file(two_sessions):
    s, a, b = two_sessions
    s.load(a)
    s.set_iterations(4)  # a settings edit keeps the document's identity
    s.save(a)
    assert load_session(a).ik_settings.iterations == 4
    before = a.read_bytes()
    s.load_clip(CLIP_ELDERLY)
    for target in (a, b):  # the old name in the box, or any other session's
        with pytest.raises(InputError, match="holds another session.*type a new name"):
            s.save(target)
    assert a.read_bytes() == before
    s.load(a)  # opening it again makes it the document's own file again
    assert s.save(a) == a


def test_a_save_during_another_clients_load_never_writes_the_loaded_clip_into_the_first_file(two_sessions):
    """Client 1's document is session A; client 2 loads session B, slowly. Client 1's Save waits
    for the Load, then is refused: A no longer is the document. The same outcome every time."""
    s, a, b = two_sessions
    for attempt in range(3):
        s.load(a)
        before = a.read_bytes()
        loading, release = threading.Event(), threading.Event()

        def slow(done: float, total: float) -> None:
            loading.set()
            release.wait(60)

        outcome: dict[str, object] = {}

        def client_2_loads() -> None:
            outcome["load"] = s.load(b, progress=slow)

        def client_1_saves() -> None:
            try:
                outcome["save"] = s.save(a)
            except InputError as exc:
                outcome["save"] = exc

        loader = threading.Thread(target=client_2_loads)
        loader.start()
        assert loading.wait(60), "the load never started"
        saver = threading.Thread(target=client_1_saves)
        saver.start()
        saver.join(0.2)
        assert saver.is_alive(), "the save did not wait for the load"
        release.set()
        loader.join(120)
        saver.join(120)
        assert isinstance(outcome.get("save"), InputError), (attempt, outcome)
        assert "holds another session" in str(outcome["save"])
        assert a.read_bytes() == before
        assert load_session(a).clip_path.endswith("sts_natural.c3d")
        assert s.session_path == b


def test_saving_over_a_session_keeps_at_most_three_older_generations_that_load(state):
    path = _session("generations")
    contents = []
    for n in range(1, BACKUP_GENERATIONS + 3):
        state.set_iterations(n)
        state.save(path)
        contents.append(path.read_bytes())
    for g in range(1, BACKUP_GENERATIONS + 1):
        json_g, _ = generation_paths(path, g)
        assert json_g.read_bytes() == contents[-1 - g]
        assert load_session(json_g).ik_settings.iterations == len(contents) - g
    assert not generation_paths(path, BACKUP_GENERATIONS + 1)[0].exists()
    assert len(list((SESSIONS_DIR / ".backup").glob(f"{path.stem}.*.json"))) == BACKUP_GENERATIONS
    listed = saved_sessions()
    assert [n for n in listed if n.startswith(path.stem)] == [path.name]  # the backups are not listed
    assert all(p.parent == SESSIONS_DIR for p in listed.values())


# ----------------------------------------------------------------------------------------------
# Uploads and the file system


def test_an_upload_name_too_long_to_save_is_refused_at_upload(state):
    from studio.uploads import SAVED_CLIPS_DIR, SAVED_NAME_EXTRA, name_max

    longest = name_max(SAVED_CLIPS_DIR) - SAVED_NAME_EXTRA
    content = DEFAULT_CLIP.read_bytes()
    with pytest.raises(InputError, match="rename the file") as refused:
        state.accept_upload("a" * (longest - 3) + ".c3d", content)
    assert "\n" not in str(refused.value)
    ok = state.accept_upload("a" * (longest - 4) + ".c3d", content)
    assert ok.is_file()


def test_saving_an_upload_does_not_follow_a_link_planted_in_the_clips_folder(tmp_path, monkeypatch):
    import studio.uploads as uploads

    clips = tmp_path / "sessions" / "clips"
    clips.mkdir(parents=True)
    monkeypatch.setattr(uploads, "SAVED_CLIPS_DIR", clips)
    store = uploads.Uploads(tmp_path / "uploads")
    content = DEFAULT_CLIP.read_bytes()
    upload = store.accept("take.c3d", content)
    digest = hashlib.sha256(content).hexdigest()[:16]
    outside = tmp_path / "outside"
    outside.mkdir()
    for victim_bytes in (b"not a clip", content):  # a stale target, and one that hashes the same
        victim = outside / "victim.c3d"
        victim.write_bytes(victim_bytes)
        planted = clips / f"take-{digest}.c3d"
        planted.unlink(missing_ok=True)
        planted.symlink_to(victim)
        kept = store.persistent(upload)
        assert kept == planted and not kept.is_symlink() and kept.read_bytes() == content
        assert os.path.dirname(os.path.realpath(kept)) == os.path.realpath(clips)
        assert victim.read_bytes() == victim_bytes
    shutil.rmtree(clips)
    clips.symlink_to(outside, target_is_directory=True)  # the folder itself leads out
    with pytest.raises(InputError, match="is a link"):
        store.persistent(upload)
    assert sorted(p.name for p in outside.iterdir()) == ["victim.c3d"]


@pytest.mark.parametrize("code", [errno.ENOSPC, errno.EROFS, errno.EACCES, errno.ENAMETOOLONG],
                         ids=errno.errorcode.get)
def test_a_full_or_read_only_disk_is_one_line_naming_the_file_and_keeps_the_old_one(state, monkeypatch,
                                                                                   code):
    import solvers.session.files as files

    path = _session("disk")
    state.save(path)
    before = path.read_bytes()

    def refuse(src, dst):
        raise OSError(code, os.strerror(code), str(dst))

    monkeypatch.setattr(files.os, "replace", refuse)
    with pytest.raises(InputError) as refused:
        state.save(path)
    message = str(refused.value)
    assert "\n" not in message and "internal error" not in message
    assert path.name in message and os.strerror(code) in message
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert not [p for p in SESSIONS_DIR.iterdir() if p.name.endswith(".tmp")]
    load_session(path)
