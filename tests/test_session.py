"""Session files: exact round trip, validation messages, fuzzed loader, atomic saves, sidecar checks."""
from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from solvers.errors import SessionError
from solvers.session.rerun import recompute
from solvers.robot.description import PROJECT_ROOT
from solvers.settings import AlignmentSettings, IKSettings, SimSettings
from solvers.trajectory import RobotTrajectory
from solvers.session import files, model, paths, results, validation

NATURAL = PROJECT_ROOT / "assets" / "clips" / "sts_natural.c3d"
# A real recording of one rise, used for the round trip when the built-in clip is not generated.
REAL_RISE = PROJECT_ROOT.parent / "shared" / "data" / "real" / "vaila_sts_rise.c3d"


def round_trip_clip() -> Path | None:
    return next((p for p in (NATURAL, REAL_RISE) if p.exists()), None)


# ---------------------------------------------------------------------------------------------
# Fixtures: a synthetic session that needs no retarget, so these tests run on their own.


def fake_trajectory(n: int = 50, joints: tuple[str, ...] = ("l_knee", "r_knee", "waist_pitch")) -> RobotTrajectory:
    rng = np.random.default_rng(0)
    q = rng.normal(size=(n, 4))
    return RobotTrajectory(
        time_s=np.arange(n) / 100.0,
        joint_names=list(joints),
        joints_rad=rng.normal(size=(n, len(joints))),
        base_pos_m=rng.normal(size=(n, 3)),
        base_quat_wxyz=q / np.linalg.norm(q, axis=1, keepdims=True),
        com_planned_m=rng.normal(size=(n, 3)),
        com_ik_m=rng.normal(size=(n, 3)),
        seat_off_s=0.2 + 1.0 / 3.0,
        flagged=np.zeros(n, bool),
        zmp_m=rng.normal(size=(n, 3)),
    )


@pytest.fixture()
def clip_file(tmp_path: Path) -> Path:
    # Any bytes do: loading a session checks the clip's existence and hash, not its contents.
    p = tmp_path / "clip.c3d"
    p.write_bytes(b"not really a c3d, but hashable" * 10)
    return p


def make_session(clip: Path, with_arrays: bool = True) -> model.Session:
    s = model.Session(
        clip_path=str(clip),
        clip_sha256=paths.sha256_file(clip),
        rise_index=0,
        robot_id="cb",
        alignment_settings=AlignmentSettings(sitting_frame=12, scale=0.93, heading_rad=0.1,
                                             marker_links={"LKNE": "l_shank"}),
        alignment={"sitting_frame": 12, "scale": 0.93, "heading_rad": 0.1,
                   "human_origin_m": [0.0, 0.1, 0.0], "robot_origin_m": [0.01, 0.0, 0.0],
                   "marker_links": {"LKNE": "l_shank"}, "marker_offsets": {"LKNE": [0.01, 0.05, -0.2]}},
        ik_settings=IKSettings(com_mode="sagittal", mass_model="cad", iterations=5, regularization=2e-3,
                               marker_weights={"LKNE": 3.5}),
        sim_settings=SimSettings(kp_scale={"l_knee": 1.2}, gain_scale=1.1, playback_time_scale=2.0),
        name="synthetic",
    )
    if with_arrays:
        s.trajectory = fake_trajectory()
        s.diagnostics = {"com_error_m": np.linspace(0, 1e-4, 50), "marker_rms_m": np.full(50, 0.02)}
        s.sim_traces = {"com_true_m": np.ones((80, 3)) * 0.5}
        s.retarget_summary = {"frames": 50, "fps": 1234.5, "worst": float("nan")}
        s.sim_summary = {"stood": True}
    return s


def assert_same_trajectory(a: RobotTrajectory, b: RobotTrajectory, tol: float = 0.0) -> float:
    assert a.joint_names == b.joint_names
    worst = 0.0
    for key in ("time_s", "joints_rad", "base_pos_m", "base_quat_wxyz", "com_planned_m", "com_ik_m"):
        x, y = getattr(a, key), getattr(b, key)
        assert x.shape == y.shape, key
        worst = max(worst, float(np.max(np.abs(x - y))) if x.size else 0.0)
    assert abs(a.seat_off_s - b.seat_off_s) <= tol
    assert worst <= tol, worst
    return worst


# ---------------------------------------------------------------------------------------------
# Round trips


def test_save_load_round_trip_is_bit_exact(tmp_path: Path, clip_file: Path) -> None:
    s = make_session(clip_file)
    path = files.save_session(s, tmp_path / "a.json")
    loaded = files.load_session(path)
    assert loaded.warnings == []
    assert not loaded.needs_recompute
    assert_same_trajectory(s.trajectory, loaded.trajectory, tol=0.0)
    np.testing.assert_array_equal(loaded.diagnostics["com_error_m"], s.diagnostics["com_error_m"])
    np.testing.assert_array_equal(loaded.sim_traces["com_true_m"], s.sim_traces["com_true_m"])
    assert loaded.ik_settings == s.ik_settings
    assert loaded.alignment_settings == s.alignment_settings
    assert loaded.sim_settings == s.sim_settings
    assert loaded.alignment == s.alignment
    assert loaded.retarget_summary == {"frames": 50, "fps": 1234.5, "worst": None}
    assert (loaded.clip_path, loaded.rise_index, loaded.mass_model) == (s.clip_path, 0, "cad")


def test_session_json_is_human_readable(tmp_path: Path, clip_file: Path) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    text = path.read_text()
    assert text.count("\n") > 20  # indented, one field a line
    doc = json.loads(text)
    assert doc["schema_version"] == model.SCHEMA_VERSION
    assert doc["ik_settings"]["iterations"] == 5
    assert doc["results"]["sidecar_sha256"] == paths.sha256_file(tmp_path / "a.npz")


def test_clip_inside_project_is_stored_relative() -> None:
    assert paths.clip_ref(PROJECT_ROOT / "assets" / "clips" / "x.c3d") == "assets/clips/x.c3d"
    assert paths.clip_ref("/tmp/x.c3d").startswith("/")


def _require_retarget() -> None:
    """The retargeter ships with the project: an import error or a missing clip fails, never skips."""
    import solvers.pipeline  # noqa: F401
    import solvers.retarget.retargeter  # noqa: F401

    assert round_trip_clip() is not None, f"neither {NATURAL} nor {REAL_RISE} exists"


@pytest.mark.slow
def test_retarget_save_load_rerun_matches_within_1e9(tmp_path: Path) -> None:
    _require_retarget()
    from solvers.pipeline import retarget_clip

    # The round trip is about the file, not the mass model. CAD, because 'sts-studio identify' may
    # rewrite the identified URDF while this runs (the session would then rightly ask to recompute).
    align, ik = AlignmentSettings(), IKSettings(mass_model="cad")
    clip = round_trip_clip()
    out = retarget_clip(clip, robot_id="cb", alignment_settings=align, ik_settings=ik)
    session = results.session_from_retarget(out, clip, "cb", align, ik, SimSettings(), name="rt")
    path = files.save_session(session, tmp_path / "rt.json")
    loaded = files.load_session(path)
    assert not loaded.needs_recompute, loaded.warnings
    assert_same_trajectory(session.trajectory, loaded.trajectory, tol=0.0)
    rerun = recompute(files.load_session(path))  # headless, from the JSON (saved alignment reused)
    worst = assert_same_trajectory(session.trajectory, rerun.trajectory, tol=1e-9)
    fresh = files.load_session(path)
    fresh.alignment = None  # and from the settings alone, the alignment recomputed too
    worst = max(worst, assert_same_trajectory(session.trajectory, recompute(fresh).trajectory, tol=1e-9))
    print(f"round-trip max |difference| = {worst:.3g}")


# ---------------------------------------------------------------------------------------------
# Validation messages name the field


def _doc(clip: Path) -> dict:
    return make_session(clip, with_arrays=False).to_json()


@pytest.mark.parametrize(
    "mutate, field",
    [
        (lambda d: d["ik_settings"].__setitem__("iterations", "x"), "ik_settings.iterations"),
        (lambda d: d["ik_settings"].__setitem__("iterations", 0), "ik_settings.iterations"),
        (lambda d: d["ik_settings"].__setitem__("iterations", True), "ik_settings.iterations"),
        (lambda d: d["ik_settings"].__setitem__("regularization", 10.0), "ik_settings.regularization"),
        (lambda d: d["ik_settings"].__setitem__("com_mode", "4d"), "ik_settings.com_mode"),
        (lambda d: d["ik_settings"].__setitem__("mass_model", "true"), "ik_settings.mass_model"),
        (lambda d: d["ik_settings"]["group_weights"].__setitem__("legs", 1e5), "ik_settings.group_weights.legs"),
        (lambda d: d["ik_settings"]["group_weights"].__setitem__("tail", 1.0), "ik_settings.group_weights.tail"),
        (lambda d: d["ik_settings"]["marker_weights"].__setitem__("LKNE", -1), "ik_settings.marker_weights.LKNE"),
        (lambda d: d["sim_settings"].__setitem__("playback_time_scale", 20), "sim_settings.playback_time_scale"),
        (lambda d: d["sim_settings"].__setitem__("gain_scale", 0), "sim_settings.gain_scale"),
        (lambda d: d["sim_settings"]["kp_scale"].__setitem__("l_knee", float("inf")), "sim_settings.kp_scale.l_knee"),
        (lambda d: d["alignment_settings"].__setitem__("scale", 9.0), "alignment_settings.scale"),
        (lambda d: d["alignment_settings"].__setitem__("sitting_frame", -1), "alignment_settings.sitting_frame"),
        (lambda d: d["alignment"]["marker_offsets"].__setitem__("LKNE", [0, 1]), "alignment.marker_offsets.LKNE"),
        (lambda d: d["robot"].__setitem__("id", "atlas"), "robot.id"),
        (lambda d: d.__setitem__("colour", "red"), "colour"),
        (lambda d: d["clip"].pop("path"), "clip.path"),
        (lambda d: d["clip"].__setitem__("sha256", "abc"), "clip.sha256"),
        (lambda d: d.__setitem__("schema_version", "1"), "schema_version"),
    ],
)
def test_bad_field_is_named_in_the_error(clip_file: Path, mutate, field: str) -> None:
    doc = _doc(clip_file)
    mutate(doc)
    with pytest.raises(SessionError) as err:
        validation.session_from_json(doc)
    assert str(err.value).startswith(field + ":"), str(err.value)


def test_newer_schema_version_says_so(clip_file: Path) -> None:
    doc = _doc(clip_file)
    doc["schema_version"] = model.SCHEMA_VERSION + 1
    with pytest.raises(SessionError, match="newer sts-studio"):
        validation.session_from_json(doc)


EXAMPLE_SESSIONS = sorted((PROJECT_ROOT / "sessions").glob("example_*.json"))


@pytest.mark.parametrize("example", EXAMPLE_SESSIONS, ids=[p.stem for p in EXAMPLE_SESSIONS])
def test_every_shipped_example_session_loads_at_the_current_schema_without_notes(example: Path) -> None:
    """The examples open read-only, so a note their loader makes ("missing controller; using the
    defaults") would greet every user and could not be saved away: 'sts-studio sessions
    --write-examples' writes them again after each schema or settings change (issue 27)."""
    assert json.loads(example.read_text())["schema_version"] == model.SCHEMA_VERSION
    session = files.load_session(example)
    assert session.warnings == [] and not session.needs_recompute, session.warnings
    assert session.trajectory is not None and session.sim_summary is not None


def test_the_project_ships_both_example_sessions() -> None:
    assert [p.stem for p in EXAMPLE_SESSIONS] == ["example_elderly", "example_natural"]


def test_a_schema_1_session_plays_its_time_scale_as_the_playback_time_scale(clip_file: Path) -> None:
    doc = _doc(clip_file)
    doc["schema_version"] = 1
    doc["sim_settings"]["time_scale"] = doc["sim_settings"].pop("playback_time_scale")
    session, _ = validation.session_from_json(doc)
    assert session.sim_settings.playback_time_scale == 2.0
    assert session.warnings == []
    assert session.to_json()["sim_settings"]["playback_time_scale"] == 2.0  # saved under the new name
    doc["sim_settings"]["playback_time_scale"] = 3.0  # both names: which one was meant?
    with pytest.raises(SessionError, match="sim_settings.time_scale: is the former name of playback_time_scale"):
        validation.session_from_json(doc)


def test_missing_clip_gives_the_path_looked_for(tmp_path: Path, clip_file: Path) -> None:
    doc = _doc(clip_file)
    doc["clip"]["path"] = str(tmp_path / "gone.c3d")
    with pytest.raises(SessionError, match="looked for .*gone.c3d"):
        validation.session_from_json(doc)


@pytest.mark.parametrize("ref", ["../../etc/passwd", "../../../../../../etc/shadow.c3d", "/etc/passwd",
                                 "assets/../../outside.c3d", "sessions/\x00.c3d", ""])
def test_clip_path_tricks_are_refused(clip_file: Path, ref: str) -> None:
    doc = _doc(clip_file)
    doc["clip"]["path"] = ref
    with pytest.raises(SessionError, match="clip.path"):
        validation.session_from_json(doc)


def test_is_allowed_path_resolves_dots_and_symlinks(tmp_path: Path) -> None:
    assert paths.is_allowed_path(PROJECT_ROOT / "sessions" / "x.json")
    assert paths.is_allowed_path("sessions/x.json")
    assert not paths.is_allowed_path("sessions/../../etc/passwd")
    assert not paths.is_allowed_path("/etc/passwd")
    link = tmp_path / "link"
    link.symlink_to("/etc")
    assert not paths.is_allowed_path(link / "passwd", roots=[tmp_path])
    assert paths.is_allowed_path(tmp_path / "a.json", roots=[tmp_path])


def test_load_refuses_session_outside_allowed_roots(tmp_path: Path, clip_file: Path) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    with pytest.raises(SessionError, match="outside the allowed folders"):
        files.load_session(path, allowed_roots=[PROJECT_ROOT / "sessions"])
    assert files.load_session(path, allowed_roots=[tmp_path]).trajectory is not None


def test_missing_settings_fields_take_defaults_with_a_warning(clip_file: Path) -> None:
    doc = _doc(clip_file)
    del doc["ik_settings"]["iterations"]
    s, _ = validation.session_from_json(doc)
    assert s.ik_settings.iterations == IKSettings().iterations
    assert any("ik_settings" in w and "iterations" in w for w in s.warnings)


# ---------------------------------------------------------------------------------------------
# Clip hash and sidecar problems are warnings with a recompute, not errors


def test_changed_clip_is_a_warning_not_an_error(tmp_path: Path, clip_file: Path) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    clip_file.write_bytes(b"edited")
    s = files.load_session(path)
    assert any("clip.sha256" in w for w in s.warnings)
    assert s.needs_recompute
    assert s.trajectory is not None  # still showable


def test_missing_sidecar_sets_needs_recompute(tmp_path: Path, clip_file: Path) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    (tmp_path / "a.npz").unlink()
    s = files.load_session(path)
    assert s.needs_recompute and s.trajectory is None
    assert any("missing" in w for w in s.warnings)
    assert s.sidecar_refused == "sidecar a.npz: missing"  # the reason as a field, for the studio


def test_a_session_without_a_sidecar_problem_refuses_nothing(tmp_path: Path, clip_file: Path) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    assert files.load_session(path).sidecar_refused is None
    path = files.save_session(make_session(clip_file, with_arrays=False), tmp_path / "b.json")
    loaded = files.load_session(path)
    assert loaded.needs_recompute and loaded.sidecar_refused is None  # nothing to refuse: not solved yet


@pytest.mark.parametrize("payload", [b"garbage", b""])
def test_foreign_or_corrupt_sidecar_sets_needs_recompute(tmp_path: Path, clip_file: Path, payload: bytes) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    (tmp_path / "a.npz").write_bytes(payload)
    s = files.load_session(path)
    assert s.needs_recompute and s.trajectory is None


def test_inconsistent_sidecar_with_matching_hash_sets_needs_recompute(tmp_path: Path, clip_file: Path) -> None:
    s = make_session(clip_file)
    s.trajectory.joints_rad = s.trajectory.joints_rad[:, :2]  # fewer columns than joint names
    path = files.save_session(s, tmp_path / "a.json")
    loaded = files.load_session(path)
    assert loaded.needs_recompute and loaded.trajectory is None
    assert any("inconsistent" in w for w in loaded.warnings)


def test_session_without_results_needs_recompute(tmp_path: Path, clip_file: Path) -> None:
    path = files.save_session(make_session(clip_file, with_arrays=False), tmp_path / "a.json")
    assert not (tmp_path / "a.npz").exists()
    assert files.load_session(path).needs_recompute


# ---------------------------------------------------------------------------------------------
# Atomic saves and the .bak


def test_second_save_keeps_previous_as_bak(tmp_path: Path, clip_file: Path) -> None:
    s = make_session(clip_file)
    path = files.save_session(s, tmp_path / "a.json")
    first = path.read_text()
    s.ik_settings = s.ik_settings.with_changes(iterations=7)
    files.save_session(s, path)
    assert (tmp_path / "a.bak").read_text() == first
    assert files.load_session(path).ik_settings.iterations == 7
    assert json.loads((tmp_path / "a.bak").read_text())["ik_settings"]["iterations"] == 5


@pytest.mark.parametrize("fail_on_call", [1, 2, 3])
def test_save_killed_halfway_leaves_previous_file_loadable(tmp_path: Path, clip_file: Path,
                                                           monkeypatch: pytest.MonkeyPatch, fail_on_call: int) -> None:
    s = make_session(clip_file)
    path = files.save_session(s, tmp_path / "a.json")
    before = path.read_bytes()
    s.ik_settings = s.ik_settings.with_changes(iterations=9)
    s.trajectory.joints_rad = s.trajectory.joints_rad + 1.0
    real_replace = os.replace
    calls = {"n": 0}

    def dying_replace(src, dst):
        calls["n"] += 1
        if calls["n"] == fail_on_call:  # 1: sidecar, 2: .bak, 3: the JSON itself
            raise OSError("simulated power cut")
        return real_replace(src, dst)

    monkeypatch.setattr(files.os, "replace", dying_replace)
    with pytest.raises(OSError, match="power cut"):
        files.save_session(s, path)
    monkeypatch.setattr(files.os, "replace", real_replace)
    assert path.read_bytes() == before
    loaded = files.load_session(path)
    assert loaded.ik_settings.iterations == 5
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")], "temporary files left behind"
    if loaded.trajectory is not None:  # when the old sidecar survived, it is the old one
        assert_same_trajectory(make_session(clip_file).trajectory, loaded.trajectory)


def test_save_killed_during_write_leaves_previous_file_intact(tmp_path: Path, clip_file: Path,
                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    s = make_session(clip_file)
    path = files.save_session(s, tmp_path / "a.json")
    before = path.read_bytes()
    real_dumps = json.dumps

    def half_written(*a, **k):  # the JSON text fails while being produced
        raise RuntimeError("killed")

    monkeypatch.setattr(files.json, "dumps", half_written)
    with pytest.raises(RuntimeError):
        files.save_session(s, path)
    monkeypatch.setattr(files.json, "dumps", real_dumps)
    assert path.read_bytes() == before
    assert files.load_session(path).name == "synthetic"


def test_write_error_in_the_middle_of_the_file(tmp_path: Path, clip_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    s = make_session(clip_file)
    path = files.save_session(s, tmp_path / "a.json")
    before = path.read_bytes()
    real_fdopen = os.fdopen

    class HalfFile:
        def __init__(self, f):
            self.f = f

        def write(self, data):
            self.f.write(data[: len(data) // 2])
            raise OSError("disk full")

        def __getattr__(self, name):
            return getattr(self.f, name)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    monkeypatch.setattr(files.os, "fdopen", lambda fd, mode: HalfFile(real_fdopen(fd, mode)))
    s.name = "second"
    with pytest.raises(OSError, match="disk full"):
        files.save_session(s, path)
    monkeypatch.setattr(files.os, "fdopen", real_fdopen)
    assert path.read_bytes() == before
    assert files.load_session(path).trajectory is not None


# ---------------------------------------------------------------------------------------------
# Fuzzing the loader: only SessionError, always with a message

json_scalars = st.one_of(
    st.none(), st.booleans(), st.integers(), st.integers(min_value=-10**30, max_value=10**30),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([1e308, -1e308, 5e-324, 2**63, 10**40]),
    st.text(max_size=20),
    st.sampled_from(["../../etc/passwd", "/etc/passwd", "..", "~/.ssh/id_rsa.c3d", "\x00", "sessions/../../x.c3d",
                     "assets/clips/sts_natural.c3d", "C:\\Windows\\x.c3d", "a" * 5000 + ".c3d"]),
)
json_values = st.recursive(
    json_scalars,
    lambda children: st.one_of(st.lists(children, max_size=4),
                               st.dictionaries(st.text(max_size=12), children, max_size=4)),
    max_leaves=12,
)


def _paths(d, prefix=()):
    yield prefix
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _paths(v, prefix + (i,))


def _check_only_session_error(doc) -> None:
    try:
        s, _ = validation.session_from_json(doc)
    except SessionError as exc:
        assert str(exc).strip(), "SessionError without a message"
        assert "\n" not in str(exc)
    else:
        assert isinstance(s, model.Session)


FUZZ = settings(max_examples=int(os.environ.get("STS_FUZZ_EXAMPLES", "200")), deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                          HealthCheck.function_scoped_fixture])


@FUZZ
@given(doc=json_values)
def test_fuzz_random_json_raises_only_session_error(doc) -> None:
    _check_only_session_error(doc)


_BASE_DIR = Path(tempfile.mkdtemp(prefix="sts_session_fuzz_"))
_BASE_CLIP = _BASE_DIR / "clip.c3d"
_BASE_CLIP.write_bytes(b"fuzz clip")
_BASE_DOC = make_session(_BASE_CLIP, with_arrays=False).to_json()


@FUZZ
@given(data=st.data())
def test_fuzz_mutated_valid_session_raises_only_session_error(data) -> None:
    doc = json.loads(json.dumps(_BASE_DOC))
    for _ in range(data.draw(st.integers(1, 3))):
        field_paths = [p for p in _paths(doc) if p]
        if not field_paths:
            break
        where = data.draw(st.sampled_from(field_paths))
        parent = doc
        for k in where[:-1]:
            parent = parent[k]
        if data.draw(st.booleans()) and isinstance(parent, dict):
            del parent[where[-1]]  # a missing field
        else:
            parent[where[-1]] = data.draw(json_values)  # a wrong type, huge number or path trick
    _check_only_session_error(doc)


@FUZZ
@given(text=st.one_of(
    st.binary(max_size=200),
    st.text(max_size=200),
    st.sampled_from(['{"schema_version": 1e999}', '{"schema_version": NaN}', "[" * 100000,
                     '{"schema_version": ' + "9" * 5000 + "}", '{"schema_version": 1, "clip": {"path": Infinity}}',
                     "\ufeff{}", '{"schema_version": 1, "clip": {"path": "../../etc/passwd"}}']),
))
def test_fuzz_session_file_bytes_raise_only_session_error(text) -> None:
    path = _BASE_DIR / "fuzz.json"
    path.write_bytes(text if isinstance(text, bytes) else text.encode("utf-8", "surrogatepass"))
    try:
        files.load_session(path)
    except SessionError as exc:
        assert str(exc).strip()


@FUZZ
@given(ref=json_scalars)
def test_fuzz_clip_path_tricks(ref) -> None:
    doc = json.loads(json.dumps(_BASE_DOC))
    doc["clip"]["path"] = ref
    _check_only_session_error(doc)


def test_fuzz_loader_session_path_tricks() -> None:
    for bad in ["../../etc/passwd", "/etc/passwd", "", "\x00", "/nonexistent/x.json", 3, None]:
        with pytest.raises(SessionError):
            files.load_session(bad, allowed_roots=[PROJECT_ROOT / "sessions"])


def teardown_module() -> None:
    shutil.rmtree(_BASE_DIR, ignore_errors=True)
    shutil.rmtree(_SIDECAR_DIR, ignore_errors=True)


def test_saved_files_are_not_private(tmp_path: Path, clip_file: Path) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    assert path.stat().st_mode & 0o044 == 0o044 & ~files._umask()


finite_json = st.recursive(
    st.one_of(st.none(), st.booleans(), st.integers(), st.floats(allow_nan=False, allow_infinity=False),
              st.text(max_size=10)),
    lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(st.text(max_size=8), c, max_size=4)),
    max_leaves=15,
)


@settings(max_examples=200, deadline=None)
@given(doc=finite_json)
def test_readable_json_writer_round_trips_exactly(doc) -> None:
    assert json.loads(files.dumps_readable(doc)) == doc


def test_changed_robot_model_is_a_warning_with_recompute(tmp_path: Path, clip_file: Path) -> None:
    s = make_session(clip_file)  # mass model 'cad'
    s.robot_model_sha256 = paths.robot_model_sha256("cb", "cad")
    path = files.save_session(s, tmp_path / "a.json")
    assert files.load_session(path).warnings == []
    s.robot_model_sha256 = "0" * 64
    files.save_session(s, path)
    loaded = files.load_session(path)
    assert loaded.needs_recompute and any("robot.model_sha256" in w for w in loaded.warnings)


# ---------------------------------------------------------------------------------------------
# Sidecar arrays: nothing MuJoCo or placo cannot take gets through (NaN segfaulted MuJoCo)


def _session_with_sidecar(folder: Path, clip: Path, arrays: dict[str, np.ndarray], name: str = "a") -> Path:
    """A session whose JSON records the sha256 of exactly these sidecar arrays (a consistent pair)."""
    path = files.save_session(make_session(clip), folder / f"{name}.json")
    side = path.with_suffix(".npz")
    np.savez(side, **arrays)
    doc = json.loads(path.read_text())
    doc["results"]["sidecar_sha256"] = paths.sha256_file(side)
    path.write_text(json.dumps(doc))
    return path


def _valid_arrays(clip: Path) -> dict[str, np.ndarray]:
    return make_session(clip).sidecar_arrays()


def _corrupt(arrays: dict[str, np.ndarray], key: str, kind: str) -> dict[str, np.ndarray]:
    out = dict(arrays)
    a = np.array(out[key], dtype=float, copy=True)
    if kind == "nan":
        a.flat[a.size // 2] = np.nan
    elif kind == "inf":
        a.flat[0] = -np.inf
    elif kind == "huge":
        a.flat[0] = 1e308
    elif kind == "zero_quat":
        a[3] = 0.0
    elif kind == "long_quat":
        a[3] *= 2.0
    out[key] = a
    return out


@pytest.mark.parametrize("key, kind, named", [
    ("traj_joints_rad", "nan", "joints_rad"), ("traj_joints_rad", "huge", "joints_rad"),
    ("traj_base_pos_m", "inf", "base_pos_m"), ("traj_time_s", "nan", "time_s"),
    ("traj_base_quat_wxyz", "zero_quat", "base_quat_wxyz"), ("traj_base_quat_wxyz", "long_quat", "norm 2"),
    ("traj_com_ik_m", "nan", "com_ik_m"),
])
def test_sidecar_with_nan_or_bad_quaternion_is_not_trusted(tmp_path: Path, clip_file: Path, key: str,
                                                            kind: str, named: str) -> None:
    path = _session_with_sidecar(tmp_path, clip_file, _corrupt(_valid_arrays(clip_file), key, kind))
    s = files.load_session(path)
    assert s.needs_recompute and s.trajectory is None
    assert any(named in w and "frame" in w for w in s.warnings), s.warnings


@pytest.mark.parametrize("key, kind", [("traj_joints_rad", "nan"), ("traj_base_quat_wxyz", "zero_quat")])
def test_simulate_refuses_a_bad_trajectory_before_mujoco(key: str, kind: str) -> None:
    """The segfault of the issue (rc 139) becomes an InputError at the door of the simulation."""
    from solvers.errors import InputError
    from solvers.robot.registry import load_robot
    from solvers.sim.playback import simulate

    bad = fake_trajectory(joints=("l_knee", "r_knee"))
    setattr(bad, key[len("traj_"):], _corrupt(bad.arrays(), key, kind)[key])
    with pytest.raises(InputError, match=key[len("traj_"):]):
        simulate(load_robot("cb"), bad)


def test_sidecar_declaring_more_than_the_limit_is_refused_before_loading(
        tmp_path: Path, clip_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import zipfile

    from solvers import trajectory as T

    monkeypatch.setattr(T, "MAX_NPZ_BYTES", 1_000_000)
    arrays = _valid_arrays(clip_file)
    arrays["sim_padding"] = np.zeros(4_000_000 // 8)  # compresses to a few kB: a small zip bomb
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    side = path.with_suffix(".npz")
    np.savez_compressed(side, **arrays)
    assert side.stat().st_size < 100_000
    assert sum(i.file_size for i in zipfile.ZipFile(side).infolist()) > 4_000_000
    doc = json.loads(path.read_text())
    doc["results"]["sidecar_sha256"] = paths.sha256_file(side)
    path.write_text(json.dumps(doc))
    s = files.load_session(path)
    assert s.trajectory is None and any("limit" in w for w in s.warnings), s.warnings


def test_npz_member_whose_header_claims_more_than_it_stores_is_refused(tmp_path: Path) -> None:
    """A header may claim 80 GB in a few bytes; it is refused before numpy allocates it."""
    import io
    import zipfile

    from solvers.errors import InputError
    from solvers.trajectory import read_npz

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**10,)})
    side = tmp_path / "lie.npz"
    with zipfile.ZipFile(side, "w") as zf:
        zf.writestr("traj_time_s.npy", buf.getvalue() + b"\0" * 64)
    with pytest.raises(InputError, match="claims"):
        read_npz(side)


def test_pickled_object_arrays_in_a_sidecar_are_refused(tmp_path: Path) -> None:
    from solvers.errors import InputError
    from solvers.trajectory import read_npz

    side = tmp_path / "obj.npz"
    np.savez(side, traj_joint_names=np.array([{"a": 1}], dtype=object))
    with pytest.raises(InputError, match="objects"):
        read_npz(side)


def _bad_array(draw) -> np.ndarray:
    kind = draw(st.sampled_from(["nan", "inf", "shape", "dtype_str", "dtype_complex", "dtype_bool",
                                 "empty", "scalar", "zero_quat", "huge_values", "big"]))
    n = draw(st.integers(0, 60))
    if kind == "nan":
        return np.full((n, draw(st.integers(1, 5))), np.nan)
    if kind == "inf":
        return np.full((n, 3), draw(st.sampled_from([np.inf, -np.inf])))
    if kind == "shape":
        return np.zeros(tuple(draw(st.lists(st.integers(0, 7), min_size=0, max_size=4))))
    if kind == "dtype_str":
        return np.array(draw(st.lists(st.text(max_size=5), max_size=5)), dtype=str)
    if kind == "dtype_complex":
        return np.ones((n, 3)) * (1 + 2j)
    if kind == "dtype_bool":
        return np.ones((n, 4), dtype=bool)
    if kind == "empty":
        return np.zeros((0,))
    if kind == "scalar":
        return np.asarray(draw(st.floats(allow_nan=True, allow_infinity=True)))
    if kind == "zero_quat":
        return np.zeros((50, 4))
    if kind == "huge_values":
        return np.full((50, draw(st.integers(1, 4))), draw(st.sampled_from([1e308, -1e300, 1e20])))
    return np.zeros((draw(st.integers(1000, 20000)), 31))  # large, but not the right shape


_SIDECAR_DIR = Path(tempfile.mkdtemp(prefix="sts_sidecar_fuzz_"))
_SIDECAR_CLIP = _SIDECAR_DIR / "clip.c3d"
_SIDECAR_CLIP.write_bytes(b"fuzz clip")
_SIDECAR_ARRAYS = _valid_arrays(_SIDECAR_CLIP)


@FUZZ
@given(data=st.data())
def test_fuzz_sidecar_arrays_raise_only_session_error(data) -> None:
    """NaN, inf, wrong shapes and dtypes, zero quaternions, big arrays, missing keys in a sidecar
    whose hash the JSON records: loading either refuses with SessionError, or gives a trajectory
    that passes the simulation's gate, or asks for a recompute."""
    from solvers.trajectory import validate_trajectory

    arrays = dict(_SIDECAR_ARRAYS)
    for _ in range(data.draw(st.integers(1, 3))):
        key = data.draw(st.sampled_from(sorted(arrays)))
        if data.draw(st.integers(0, 5)) == 0:
            del arrays[key]
        else:
            arrays[key] = _bad_array(data.draw)
        if not arrays:
            break
    try:
        path = _session_with_sidecar(_SIDECAR_DIR, _SIDECAR_CLIP, arrays, "fuzz")
        s = files.load_session(path)
    except SessionError as exc:
        assert str(exc).strip() and "\n" not in str(exc)
        return
    if s.trajectory is not None:
        validate_trajectory(s.trajectory)
    else:
        assert s.needs_recompute



# ---------------------------------------------------------------------------------------------
# Values out of range and inputs that changed


@pytest.mark.parametrize("section", ["alignment_settings", "alignment"])
def test_marker_link_the_robot_does_not_have_is_refused_naming_it(tmp_path: Path, clip_file: Path,
                                                                  section: str) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    doc = json.loads(path.read_text())
    doc[section]["marker_links"]["LKNE"] = "l_tentacle"
    path.write_text(json.dumps(doc))
    with pytest.raises(SessionError, match=rf"{section}\.marker_links\.LKNE: 'l_tentacle' is not a link"):
        files.load_session(path)


def _example_copy(folder: Path, edit) -> Path:
    doc = json.loads((PROJECT_ROOT / "sessions" / "example_natural.json").read_text())
    edit(doc)
    path = folder / "ex.json"
    path.write_text(json.dumps(doc))
    return path


@pytest.mark.parametrize("section", ["alignment_settings", "alignment"])
def test_sitting_frame_beyond_the_clip_is_refused_before_retargeting(tmp_path: Path, section: str) -> None:
    def edit(doc):
        doc["alignment_settings"]["sitting_frame"] = doc["alignment"]["sitting_frame"]
        doc[section]["sitting_frame"] = 99999

    s = files.load_session(_example_copy(tmp_path, edit))
    assert s.needs_recompute  # no sidecar beside the copy
    # Frames count the rise as planned: the natural clip's 300 plus its 4-frame seated lead-in.
    with pytest.raises(SessionError, match=rf"{section}\.sitting_frame: frame 99999 is beyond the clip, which has 304"):
        recompute(s)


def test_clip_path_naming_another_recording_recomputes_the_alignment_with_a_warning(tmp_path: Path) -> None:
    """Chosen: a warning and a recompute (the user pointed the settings at another recording on
    purpose, or re-exported it); the old recording's sitting frame and offsets are not reused."""
    s = files.load_session(_example_copy(tmp_path, lambda d: d["clip"].update(path="assets/clips/sts_elderly.c3d")))
    assert s.needs_recompute and s.alignment is None
    assert any("clip.sha256" in w and "not the recording" in w for w in s.warnings), s.warnings
    assert files.saved_alignment(s) is None


def test_a_changed_mot_is_noticed_like_a_changed_clip(tmp_path: Path, clip_file: Path) -> None:
    mot = tmp_path / "forces.mot"
    mot.write_bytes(b"forces v1")
    s = make_session(clip_file)
    s.mot_path, s.mot_sha256 = str(mot), paths.sha256_file(mot)
    path = files.save_session(s, tmp_path / "a.json")
    assert json.loads(path.read_text())["clip"]["mot_sha256"] == paths.sha256_file(mot)
    assert not files.load_session(path).needs_recompute
    mot.write_bytes(b"forces v2")
    loaded = files.load_session(path)
    assert loaded.needs_recompute and any("clip.mot.sha256" in w for w in loaded.warnings), loaded.warnings


# ---------------------------------------------------------------------------------------------
# Leftovers of a killed save


def _orphan(folder: Path, target: str, age_s: float) -> Path:
    tmp = folder / f".{target}.k1ll3d{int(age_s)}.tmp"
    tmp.write_bytes(b"half a sidecar")
    old = tmp.stat().st_mtime - age_s
    os.utime(tmp, (old, old))
    return tmp


def test_next_save_removes_the_temp_files_a_killed_save_left(tmp_path: Path, clip_file: Path) -> None:
    stale_npz, stale_json = _orphan(tmp_path, "a.npz", 3600), _orphan(tmp_path, "a.json", 3600)
    live = _orphan(tmp_path, "a.npz", 0)  # a save in progress elsewhere: not ours to delete
    other = _orphan(tmp_path, "b.npz", 3600)  # another session's
    files.save_session(make_session(clip_file), tmp_path / "a.json")
    assert not stale_npz.exists() and not stale_json.exists()
    assert live.exists() and other.exists()


def test_loading_removes_stale_temp_files_of_the_session(tmp_path: Path, clip_file: Path) -> None:
    path = files.save_session(make_session(clip_file), tmp_path / "a.json")
    stale = _orphan(tmp_path, "a.npz", 3600)
    assert not files.load_session(path).needs_recompute
    assert not stale.exists()


def test_a_failing_write_leaves_no_temp_file(tmp_path: Path, clip_file: Path) -> None:
    def boom(f):
        f.write(b"partial")
        raise KeyboardInterrupt  # not only Exception: a Ctrl-C mid-save too

    folder = tmp_path / "out"
    folder.mkdir()
    with pytest.raises(KeyboardInterrupt):
        files.atomic_write(folder / "x.npz", boom)
    assert list(folder.iterdir()) == []
