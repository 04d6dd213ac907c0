"""The trackers' venv set-up (tests/tracker_venv.py): built under a temporary name and renamed when
complete, reused after, never reused half-built, and a failed build says why. The builds here are
stand-ins that link the venv's python to this interpreter; the real build is the tracker tests'."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

import tracker_venv
from tracker_venv import TrackerVenvError, build_step, tracker_python, venv_name


def stand_in_build(calls: list[Path]):
    def build(venv: Path, log) -> None:
        calls.append(venv)
        (venv / "bin").mkdir(parents=True)
        (venv / "bin" / "python").symlink_to(sys.executable)
        tracker_venv.write_stamp(venv, build_s=0.0)
    return build


def test_a_complete_build_is_renamed_into_place_and_reused(tmp_path: Path) -> None:
    calls: list[Path] = []
    python = tracker_python(tmp_path, log=lambda _: None, build=stand_in_build(calls))
    assert python == tmp_path / venv_name() / "bin" / "python" and python.is_file()
    assert calls[0] != tmp_path / venv_name() and calls[0].name.endswith(".partial")
    assert tracker_python(tmp_path, log=lambda _: None, build=stand_in_build(calls)) == python
    assert len(calls) == 1 and not list(tmp_path.glob(".*.partial"))


def test_a_venv_whose_interpreter_is_gone_is_built_again(tmp_path: Path) -> None:
    calls: list[Path] = []
    python = tracker_python(tmp_path, log=lambda _: None, build=stand_in_build(calls))
    python.unlink()
    python.symlink_to(tmp_path / "no-such-python")
    assert tracker_python(tmp_path, log=lambda _: None, build=stand_in_build(calls)) == python
    assert len(calls) == 2 and python.is_file() and not list(tmp_path.glob(".*.partial"))


def test_a_failed_build_says_which_step_and_what_pip_printed_and_leaves_no_venv(tmp_path: Path) -> None:
    def offline_build(venv: Path, log) -> None:
        build_step(log, "clients", [sys.executable, "-c", "import sys; sys.stderr.write("
                                    "'ERROR: Could not find a version that satisfies mjlab==1.6.0 "
                                    "(Connection refused)'); sys.exit(1)"])

    with pytest.raises(TrackerVenvError) as failure:
        tracker_python(tmp_path, log=lambda _: None, build=offline_build)
    message = str(failure.value)
    assert "failed at 'clients' (exit 1)" in message and "Connection refused" in message
    assert "STS_SKIP_TRACKER_VENVS=1" in message
    assert not (tmp_path / venv_name()).exists() and not list(tmp_path.glob(".*.partial"))


def test_a_build_killed_halfway_is_not_reused_and_the_next_run_builds_again(tmp_path: Path) -> None:
    tests = Path(__file__).parent
    killed = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time, pathlib; sys.path.insert(0, sys.argv[1]); import tracker_venv\n"
         "def build(venv, log):\n"
         "    (venv / 'bin').mkdir(); (venv / 'bin' / 'python').symlink_to(sys.executable)\n"
         "    print('half-built', flush=True); time.sleep(120)\n"
         "tracker_venv.tracker_python(pathlib.Path(sys.argv[2]), log=lambda _: None, build=build)\n",
         str(tests), str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert killed.stdout.readline().strip() == "half-built"
        assert len(list(tmp_path.glob(".*.partial"))) == 1
    finally:
        os.kill(killed.pid, signal.SIGKILL)
        killed.wait()
    assert not (tmp_path / venv_name()).exists()
    calls: list[Path] = []
    python = tracker_python(tmp_path, log=lambda _: None, build=stand_in_build(calls))
    assert len(calls) == 1 and python.is_file()  # the killed run's lock went with it
    assert not list(tmp_path.glob(".*.partial"))


def test_the_venv_name_carries_the_pins_and_changes_with_any_pinned_package(tmp_path: Path,
                                                                           monkeypatch) -> None:
    name = venv_name()
    assert name.startswith("mjlab-1.6.0_holosoma-retargeting-0.1.0_py3.")
    other = tmp_path / "constraints.txt"
    other.write_text(tracker_venv.CONSTRAINTS.read_text().replace("wandb==", "wandb==0.0.0\n# was "))
    monkeypatch.setattr(tracker_venv, "CONSTRAINTS", other)
    assert venv_name() != name


def test_a_run_that_finds_another_building_waits_and_reuses_its_venv(tmp_path: Path) -> None:
    tests = Path(__file__).parent
    builder = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time, pathlib; sys.path.insert(0, sys.argv[1]); import tracker_venv\n"
         "def build(venv, log):\n"
         "    print('building', flush=True); time.sleep(1.5)\n"
         "    (venv / 'bin').mkdir(); (venv / 'bin' / 'python').symlink_to(sys.executable)\n"
         "    tracker_venv.write_stamp(venv, build_s=1.5)\n"
         "tracker_venv.tracker_python(pathlib.Path(sys.argv[2]), log=lambda _: None, build=build)\n",
         str(tests), str(tmp_path)], stdout=subprocess.PIPE, text=True)
    try:
        assert builder.stdout.readline().strip() == "building"
        calls: list[Path] = []
        python = tracker_python(tmp_path, log=lambda _: None, build=stand_in_build(calls))
    finally:
        builder.wait(timeout=60)
    assert builder.returncode == 0 and calls == [] and python.is_file()
