"""The ``sts-studio`` command line: help texts, --json stdout discipline, exit codes, export."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import uuid
from pathlib import Path

import numpy as np
import pytest

from solvers.session import files, results
from solvers.settings import AlignmentSettings, IKSettings, SimSettings
from solvers.robot.description import PROJECT_ROOT
from studio.cli import COMMANDS, main

from test_session import fake_trajectory, make_session, round_trip_clip  # tests/ is on sys.path under pytest

SUBCOMMANDS = [c.replace("_", "-") for c in COMMANDS]


def run_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """The CLI in a fresh interpreter, as a user runs it (so C-level prints would show up too)."""
    return subprocess.run([sys.executable, "-m", "studio", *args], cwd=PROJECT_ROOT, capture_output=True,
                          text=True, timeout=timeout)


def only_json_line(stdout: str) -> dict:
    lines = stdout.splitlines()
    assert len(lines) == 1, f"stdout must be exactly one JSON line, got {len(lines)}: {stdout[:500]!r}"
    return json.loads(lines[0])


@pytest.mark.parametrize("command", SUBCOMMANDS)
def test_every_subcommand_help_exits_0_and_shows_an_example(command: str, capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit) as exit_:
        main([command, "--help"])
    assert exit_.value.code == 0
    out = capsys.readouterr().out
    assert "example" in out.lower(), f"'sts-studio {command} --help' shows no example"
    assert "--json" in out


def test_top_level_help_lists_every_subcommand(capsys: pytest.CaptureFixture) -> None:
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    for command in SUBCOMMANDS:
        assert command in out


def test_build_robot_json_keeps_stdout_to_one_line(tmp_path: Path) -> None:
    proc = run_cli("build-robot", "--out", str(tmp_path / "cb"), "--json")
    assert proc.returncode == 0, proc.stderr
    result = only_json_line(proc.stdout)
    assert Path(result["urdf"]).exists()


@pytest.fixture()
def saved_session(tmp_path: Path) -> Path:
    clip = tmp_path / "clip.c3d"
    clip.write_bytes(b"a clip" * 100)
    return files.save_session(make_session(clip), tmp_path / "s.json")


def test_export_csv_has_named_columns_at_clip_rate(saved_session: Path, tmp_path: Path) -> None:
    out = tmp_path / "traj.csv"
    proc = run_cli("export", str(saved_session), "--format", "csv", "--out", str(out), "--json")
    assert proc.returncode == 0, proc.stderr
    result = only_json_line(proc.stdout)
    traj = fake_trajectory()
    assert result["frames"] == traj.n_frames and result["rate_hz"] == pytest.approx(100.0)
    with out.open() as f:
        rows = list(csv.reader(f))
    assert rows[0] == ["time_s", "base_x_m", "base_y_m", "base_z_m", "base_qw", "base_qx", "base_qy", "base_qz",
                       *(f"{j}_rad" for j in traj.joint_names)]
    table = np.array(rows[1:], float)
    assert table.shape == (traj.n_frames, 8 + len(traj.joint_names))
    # %.17g: the export is exact, not rounded.
    np.testing.assert_array_equal(table[:, 0], traj.time_s)
    np.testing.assert_array_equal(table[:, 4:8], traj.base_quat_wxyz)
    np.testing.assert_array_equal(table[:, 8:], traj.joints_rad)


def test_export_npz_has_named_columns(saved_session: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    out = tmp_path / "traj.npz"
    assert main(["export", str(saved_session), "--out", str(out), "--json"]) == 0  # format from the suffix
    assert only_json_line(capsys.readouterr().out)["format"] == "npz"
    traj = fake_trajectory()
    with np.load(out) as npz:
        np.testing.assert_array_equal(npz["base_qw"], traj.base_quat_wxyz[:, 0])
        np.testing.assert_array_equal(npz["l_knee_rad"], traj.joint("l_knee"))
        assert list(npz["columns"])[:2] == ["time_s", "base_x_m"]


def test_bad_input_exits_2_with_an_error_line() -> None:
    proc = run_cli("human", "/nonexistent.c3d")
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert proc.stdout == ""
    assert "Traceback" not in proc.stderr
    last = proc.stderr.strip().splitlines()[-1]
    assert "error" in last.lower()


def test_export_bad_input_is_exactly_one_line(tmp_path: Path) -> None:
    proc = run_cli("export", str(tmp_path / "missing.json"), "--out", str(tmp_path / "x.csv"), "--json")
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "missing.json" in proc.stderr


def test_invalid_session_exits_2_naming_the_field(saved_session: Path, tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    doc = json.loads(saved_session.read_text())
    doc["ik_settings"]["iterations"] = 500
    saved_session.write_text(json.dumps(doc))
    assert main(["export", str(saved_session), "--out", str(tmp_path / "x.csv"), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "ik_settings.iterations" in captured.err
    assert len(captured.err.strip().splitlines()) == 1, captured.err


@pytest.mark.parametrize("field, value, says", [
    ("delay_ms", 1e8, r"sim_settings.delay_ms: must be a finite number in [0, 50], got 100000000.0"),
    ("noise", -3, r"sim_settings.noise: must be a finite number in [0, 100], got -3"),
])
@pytest.mark.parametrize("command", [("sessions", "--check"), ("simulate",)], ids=["sessions --check", "simulate"])
def test_a_session_out_of_a_fields_bounds_is_refused_with_the_bounds(saved_session: Path, capsys, field: str,
                                                                     value: float, says: str, command) -> None:
    """A hand-edited session whose delay would size playback's buffer from 1e8 ms, or whose noise is
    negative, is refused in one line that names the field and its bounds, before any playback."""
    doc = json.loads(saved_session.read_text())
    doc["sim_settings"][field] = value
    saved_session.write_text(json.dumps(doc))
    assert main([*command, str(saved_session), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.strip().splitlines() == [f"sts-studio {command[0]}: error: {says}"]


@pytest.mark.parametrize("argv, says", [
    (["simulate", "x.npz", "--delay-ms", "1e8"], "--delay-ms: must be a finite number in [0, 50], got 100000000.0"),
    (["simulate", "x.npz", "--noise", "-3"], "--noise: must be a finite number in [0, 100], got -3.0"),
    (["simulate", "x.npz", "--time-scale", "0"], "--playback-time-scale: must be a finite number in [0.1, 10], got 0.0"),
    (["batch", "x", "--gain-scale", "1,0"], "--gain-scale: must be a finite number in (0, 100], got 0.0"),
    (["retarget", "x.c3d", "--iterations", "500"], "--iterations: must be an integer in 1..50, got 500"),
    (["retarget", "x.c3d", "--chair-height", "2"], "--chair-height: must be a finite number in [0.15, 1.2], got 2.0"),
])
def test_a_flag_out_of_its_fields_bounds_is_refused_naming_the_flag_before_any_file_is_read(argv, says, capsys):
    assert main(argv) == 2
    assert capsys.readouterr().err.strip().splitlines() == [f"sts-studio {argv[0]}: error: {says}"]


def test_every_settings_flag_says_its_fields_default_and_bounds_and_takes_its_choices() -> None:
    """The flags are made from the fields: what the help says is what the rule allows."""
    import argparse

    from solvers import field_rules as fr
    from studio.cli import build_parser
    from studio.commands import settings_flags

    parser = build_parser()
    subparsers = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    seen = set()
    for command, sub in subparsers.choices.items():
        for action in sub._actions:
            setting = getattr(action, "setting", None)
            if setting is None:
                # A flag of a settings field made by hand would repeat its default and bounds.
                # (identify's --seed seeds its postures, not the simulation's noise.)
                hand_made = [cls for cls in (AlignmentSettings, IKSettings, SimSettings)
                             if action.option_strings[:1] == [settings_flags.flag_of(cls, action.dest)]]
                assert not hand_made or (command, action.dest) == ("identify", "seed"), (command, action.dest)
                continue
            owner, name = setting
            rule = owner.rule(name)
            assert action.dest == name and action.default is None, (command, name)  # None: not given
            if isinstance(rule, fr.Number):
                assert rule.allowed() in action.help, (command, name, action.help)
            if isinstance(rule, fr.Choice):
                assert tuple(action.choices) == rule.choices and "default: " in action.help
            seen.add(name)
    assert {"delay_ms", "noise", "seed", "gain_scale", "hold_s", "chair_fixed", "controller", "perfect_state",
            "playback_time_scale", "mass_model", "com_mode", "iterations", "sitting_frame", "scale"} <= seen


def test_export_refuses_unknown_format(saved_session: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["export", str(saved_session), "--out", str(tmp_path / "x.xlsx")]) == 2
    assert "--format" in capsys.readouterr().err


def test_export_in_process_returns_dict(saved_session: Path, tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["export", str(saved_session), "--out", str(tmp_path / "x.csv"), "--json"]) == 0
    out = capsys.readouterr().out
    assert only_json_line(out)["columns"] == 8 + 3


# ---------------------------------------------------------------------------------------------
# The end-to-end check: retarget to a session, then simulate it, both with --json.


def _require_pipeline() -> None:
    """The pipeline ships with the project: an import error or a missing clip is a failure, not a skip."""
    import solvers.retarget.retargeter  # noqa: F401
    import solvers.sim.playback  # noqa: F401

    assert (PROJECT_ROOT / "assets" / "clips" / "sts_natural.c3d").exists(), "assets/clips/sts_natural.c3d is missing"


@pytest.mark.slow
def test_retarget_then_simulate_session_json() -> None:
    _require_pipeline()
    name = f"sessions/tmp_test_{uuid.uuid4().hex[:8]}.json"
    try:
        proc = run_cli("retarget", "assets/clips/sts_natural.c3d", "--session", name, "--json", timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        only_json_line(proc.stdout)
        loaded = files.load_session(PROJECT_ROOT / name)
        assert loaded.trajectory is not None and not loaded.needs_recompute, loaded.warnings
        proc = run_cli("simulate", name, "--json", timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert only_json_line(proc.stdout)["pd_warning"] is None
        # The session was solved for the default PD; played with an 8 ms delay, the delay check
        # says what the PD cannot take, whatever the stored verdict.
        proc = run_cli("simulate", name, "--json", "--delay-ms", "8", "--no-progress", timeout=600)
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert only_json_line(proc.stdout)["pd_warning"].startswith("the joint PD is unstable with a 8 ms delay")
        out = Path(PROJECT_ROOT / name).with_suffix(".csv")
        proc = run_cli("export", name, "--format", "csv", "--out", str(out), "--json")
        assert proc.returncode == 0, proc.stderr[-3000:]
        assert only_json_line(proc.stdout)["frames"] == loaded.trajectory.n_frames
    finally:
        for suffix in (".json", ".npz", ".bak", ".csv"):
            (PROJECT_ROOT / name).with_suffix(suffix).unlink(missing_ok=True)
        # Every export writes the chair it starts on beside its output.
        stem = (PROJECT_ROOT / name).with_suffix("")
        stem.with_name(stem.name + "_chair.xml").unlink(missing_ok=True)


@pytest.mark.slow
def test_export_recomputes_when_the_sidecar_is_missing(tmp_path: Path) -> None:
    _require_pipeline()
    clip = round_trip_clip()
    assert clip is not None, "no clip to retarget"
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings, IKSettings, SimSettings

    # CAD: 'sts-studio identify' may rewrite the identified URDF between the two retargets.
    align, ik = AlignmentSettings(), IKSettings(mass_model="cad")
    out = retarget_clip(clip, alignment_settings=align, ik_settings=ik)
    session = results.session_from_retarget(out, clip, "cb", align, ik, SimSettings())
    path = files.save_session(session, tmp_path / "r.json")
    path.with_suffix(".npz").unlink()
    csv_out = tmp_path / "r.csv"
    proc = run_cli("export", str(path), "--format", "csv", "--out", str(csv_out), "--json")
    assert proc.returncode == 0, proc.stderr[-3000:]
    result = only_json_line(proc.stdout)
    assert result["recomputed"] is True
    table = np.loadtxt(csv_out, delimiter=",", skiprows=1)
    np.testing.assert_allclose(table[:, 8:], out.result.trajectory.joints_rad, atol=1e-9, rtol=0)


# ---------------------------------------------------------------------------------------------
# Bad arrays never leave the program silently, and a session that needs recomputing simulates


def test_export_refuses_nan_rows_with_exit_2(saved_session: Path, tmp_path: Path, capsys: pytest.CaptureFixture,
                                             monkeypatch: pytest.MonkeyPatch) -> None:
    from studio.commands import _common

    session = files.load_session(saved_session)
    session.trajectory.joints_rad[7, 1] = np.nan  # as an IK that lost a frame would leave it
    monkeypatch.setattr(_common, "load_computed_session", lambda text: (session, False))
    out = tmp_path / "x.csv"
    assert main(["export", str(saved_session), "--out", str(out), "--json"]) == 2
    err = capsys.readouterr().err
    assert "joints_rad" in err and "frame 7" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_simulate_npz_with_a_zero_quaternion_exits_2_not_a_segfault(tmp_path: Path) -> None:
    arrays = fake_trajectory(joints=("l_knee", "r_knee")).arrays()
    arrays["traj_base_quat_wxyz"][5] = 0.0
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    proc = run_cli("simulate", str(path), "--json", "--no-progress")
    assert proc.returncode == 2, (proc.returncode, proc.stderr[-2000:])
    assert proc.stdout == "" and "Traceback" not in proc.stderr
    assert "base_quat_wxyz at frame 5" in proc.stderr.strip().splitlines()[-1]


def _example_copy(folder: Path) -> Path:
    """sessions/example_natural.json and its sidecar in a scratch folder (the clip path stays valid)."""
    src = PROJECT_ROOT / "sessions" / "example_natural.json"
    dst = folder / "example_copy.json"
    dst.write_bytes(src.read_bytes())
    dst.with_suffix(".npz").write_bytes(src.with_suffix(".npz").read_bytes())
    return dst


def _needs_recompute(path: Path, how: str) -> None:
    side = path.with_suffix(".npz")
    if how == "sidecar missing":
        side.unlink()
    elif how == "sidecar corrupt":
        side.write_bytes(b"PK\x03\x04 not a zip at all" * 10)
    elif how == "sidecar truncated":
        side.write_bytes(side.read_bytes()[: side.stat().st_size // 2])
    elif how == "results missing":
        doc = json.loads(path.read_text())
        del doc["results"]
        path.write_text(json.dumps(doc))


@pytest.mark.slow
@pytest.mark.parametrize("how", ["sidecar missing", "sidecar corrupt", "sidecar truncated", "results missing"])
def test_simulating_a_session_that_needs_recomputing_recomputes_it(tmp_path: Path, how: str) -> None:
    """Each used to fail with TypeError: 'bool' object is not callable (the progress flag as a callback)."""
    from studio.commands.simulate import load_trajectory

    path = _example_copy(tmp_path)
    _needs_recompute(path, how)
    assert files.load_session(path).needs_recompute
    traj, robot_id, sim_settings, summary = load_trajectory(path, None, None, progress=True)
    assert robot_id == "cb" and traj.n_frames > 100 and sim_settings is not None
    traj.validate()
    assert summary  # the recompute's retarget summary


@pytest.mark.slow
def test_simulate_cli_on_a_session_without_its_sidecar_exits_0(tmp_path: Path) -> None:
    path = _example_copy(tmp_path)
    _needs_recompute(path, "sidecar missing")
    proc = run_cli("simulate", str(path), "--json", timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "stood_up" in only_json_line(proc.stdout)


def test_mujoco_warnings_go_to_stderr_not_a_log_file_in_the_working_directory(tmp_path: Path) -> None:
    """MuJoCo appends warnings to ./MUJOCO_LOG.TXT unless a handler is installed; every project
    module that loads MuJoCo installs one (the simulation, the scene, the joint map, the builder)."""
    script = (
        "import mujoco\n"
        "assert mujoco.get_mju_user_warning() is None\n"
        "import logging, sys\n"
        "logging.basicConfig(stream=sys.stderr)\n"
        "import solvers.sim.playback\n"
        "m = mujoco.MjModel.from_xml_string('<mujoco><worldbody><body><freejoint/><geom size=\"0.1\"/>'\n"
        "                                   '</body></worldbody></mujoco>')\n"
        "d = mujoco.MjData(m)\n"
        "d.qvel[:] = 1e20\n"
        "mujoco.mj_step(m, d)\n"
    )
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    proc = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "Nan, Inf or huge value in QVEL" in proc.stderr
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_a_broken_pipeline_import_fails_instead_of_skipping(monkeypatch: pytest.MonkeyPatch) -> None:
    import test_session

    monkeypatch.setitem(sys.modules, "solvers.retarget.retargeter", None)  # `import solvers.retarget.retargeter` now raises
    for require in (_require_pipeline, test_session._require_retarget):
        with pytest.raises(ImportError):
            require()


def test_ablation_removes_the_heavier_robots_scratch_files(monkeypatch: pytest.MonkeyPatch) -> None:
    """The rebuilt, re-identified heavier robot went to a mkdtemp folder that was never deleted."""
    import solvers.robot.variants
    from studio.commands import ablation

    seen: dict[str, Path] = {}

    def fake_variant(desc, kg, out_dir):
        seen["dir"] = Path(out_dir)
        (Path(out_dir) / "cb_identified.urdf").write_text("<robot/>")
        return desc

    def fake_run(clip, desc, variants, args):
        assert seen["dir"].is_dir()  # still there while the variants run
        return []

    monkeypatch.setattr(solvers.robot.variants, "with_heavier_backpack", fake_variant)
    monkeypatch.setattr(ablation, "_run_settings", fake_run)
    assert main(["ablation", "--json"]) == 0
    assert "dir" in seen and not seen["dir"].exists()


def test_ablation_runs_every_rise_under_its_paths_as_the_batch_splits_them(
        monkeypatch: pytest.MonkeyPatch, real_data: Path, capsys) -> None:
    """A folder or a multi-rise recording: one run per rise (the batch's job planning), the .mot
    beside a .trc paired, and a recording that holds no rise listed as refused, not run."""
    from studio.commands import ablation

    seen: list[tuple[str, int | None, str | None]] = []

    def fake_run(job, desc, variants, args):
        seen.append((Path(job.clip).name, job.rise, None if job.mot is None else Path(job.mot).name))
        return []

    monkeypatch.setattr(ablation, "_run_settings", fake_run)
    assert main(["ablation", str(real_data / "labval_sts_5cycles.trc"), str(real_data / "s4_STS1.trc"),
                 str(real_data / "labval_static.trc"), "--no-harder", "--json"]) == 0
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert seen == [("labval_sts_5cycles.trc", k, None) for k in range(5)] + \
        [("s4_STS1.trc", k, "s4_STS1.mot") for k in range(5)]
    assert [r["clip"] for r in out["refused"]] == ["labval_static.trc"]


@pytest.mark.parametrize("args, says", [
    (["serve", "--host", "0.0.0.0", "--no-token"], "--no-token with --host 0.0.0.0"),
    (["serve", "--token", "short"], "--token: expected 16-256 characters"),
    (["serve", "--no-token", "--token", "a" * 20], "--no-token and --token: pick one"),
])
def test_serve_refuses_an_unsafe_or_bad_token_choice_in_one_line(args, says, capsys) -> None:
    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and says in err[0], err


def test_serve_refuses_a_session_outside_sessions_before_the_server_starts(tmp_path: Path, capsys) -> None:
    outside = tmp_path / "elsewhere.json"
    outside.write_text("{}")
    # A port that is taken would fail differently: the refusal comes before any server opens.
    assert main(["serve", str(outside), "--port", "1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"sts-studio serve: error: session {outside}: outside sessions/ and assets/; "
                   "copy it into sessions/"], err
