"""The venv the trackers' own code runs in (mjlab 1.6.0 and holosoma-retargeting 0.1.0), apart from
the project's: mjlab pins mujoco 3.11 and the project pins 4.1.

It is made once per pinned set, in ``$XDG_CACHE_HOME/sts-studio/venvs`` (``~/.cache`` without it),
under a name that carries the pins and a hash of everything installed. It is built under a temporary
name and renamed when complete, so a run killed halfway leaves no venv that looks usable; the next
run removes the leftover and builds again. Later runs reuse it.

    python tests/tracker_venv.py    # build it now (CI does, before the suite); prints its python

Only ``bin/python`` of the venv is used (``python -m pip``): the rename leaves the venv's other
scripts pointing at the temporary name.
"""
from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Iterator

# Alone and first, at the exact release: ==2.13.0 takes the CPU wheel where one lies on disk, while
# a bare `torch` or a range lets pip pick a newer multi-GB CUDA build.
TORCH = ("torch==2.13.0",)
# torchvision (rsl-rl-lib, one of mjlab's, needs one) at the release built against torch 2.13.0.
CLIENTS = ("torchvision==0.28.0", "mjlab==1.6.0", "holosoma-retargeting==0.1.0")
# Every other package at the release it was checked with (`pip freeze` of a venv built from the two
# lines above, torch's local +cpu label dropped so PyPI's build also satisfies it).
CONSTRAINTS = Path(__file__).with_name("tracker_venv_constraints.txt")
# What the client scripts import: a venv that cannot is not renamed into place.
PROBE = ("import mjlab.tasks.tracking.mdp.commands, mjlab.tasks.registry; "
         "import holosoma_retargeting.data_conversion.convert_data_format_mj, holosoma_retargeting.viser_player")
STAMP = "sts-tracker-venv.json"
STEP_TIMEOUT_S = 1800


class TrackerVenvError(RuntimeError):
    """The venv could not be built; the message names the step and ends with its output."""


def venv_root() -> Path:
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "sts-studio" / "venvs"


def venv_key() -> str:
    """Hash of what decides the venv's contents: the interpreter's version and machine, the pins."""
    spec = {"python": list(sys.version_info[:2]), "implementation": sys.implementation.name,
            "machine": platform.machine(), "torch": TORCH, "clients": CLIENTS,
            "constraints": CONSTRAINTS.read_text()}
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:12]


def venv_name() -> str:
    pins = "_".join(p.replace("==", "-") for p in CLIENTS if not p.startswith("torchvision"))
    return f"{pins}_py{sys.version_info[0]}.{sys.version_info[1]}_{venv_key()}"


def venv_python(venv: Path) -> Path:
    return venv / "bin" / "python"


def is_usable(venv: Path) -> bool:
    """Complete (its stamp is written last, before the rename) and its interpreter still runs (a
    venv links to the interpreter that made it)."""
    stamp = venv / STAMP
    if not stamp.is_file():
        return False
    try:
        if json.loads(stamp.read_text()).get("key") != venv_key():
            return False
        subprocess.run([str(venv_python(venv)), "-c", "pass"], check=True, capture_output=True, timeout=60)
    except (OSError, ValueError, subprocess.SubprocessError):
        return False
    return True


def tracker_python(root: Path | None = None, log=None, build=None) -> Path:
    """The interpreter of the trackers' venv under ``root`` (:func:`venv_root` by default), built
    first when missing (``build(venv_dir, log)``, :func:`build_venv` by default). Raises
    :class:`TrackerVenvError` when the build fails."""
    root = venv_root() if root is None else root
    venv = root / venv_name()
    if is_usable(venv):
        return venv_python(venv)
    root.mkdir(parents=True, exist_ok=True)
    with _exclusive(root / f".{venv.name}.lock"):
        if is_usable(venv):  # built by another run while this one waited
            return venv_python(venv)
        _remove_leftovers(root, venv)
        partial = Path(tempfile.mkdtemp(prefix=f".{venv.name}.", suffix=".partial", dir=root))
        try:
            (build or build_venv)(partial, log or _stderr)
            partial.chmod(0o755)  # mkdtemp's 0700 would hide the venv from other users
            os.rename(partial, venv)
        except BaseException:
            shutil.rmtree(partial, ignore_errors=True)
            raise
    return venv_python(venv)


@contextlib.contextmanager
def _exclusive(lock_path: Path) -> Iterator[None]:
    """One builder per venv name across processes; the kernel drops the lock of a killed one."""
    with open(lock_path, "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _remove_leftovers(root: Path, venv: Path) -> None:
    """Half-built venvs of killed runs, and a final one that no longer works (the lock is held, so
    no other run is building these)."""
    for partial in root.glob(f".{venv.name}.*.partial"):
        shutil.rmtree(partial, ignore_errors=True)
    if venv.exists():
        broken = Path(tempfile.mkdtemp(prefix=f".{venv.name}.", suffix=".partial", dir=root))
        os.rename(venv, broken / "venv")
        shutil.rmtree(broken, ignore_errors=True)


def build_venv(venv: Path, log) -> None:
    """Install the pins into a new venv at ``venv``, probe it, and stamp it complete."""
    t0 = time.monotonic()
    python = str(venv_python(venv))
    pip = [python, "-m", "pip", "install", "--disable-pip-version-check", "--no-input"]
    build_step(log, "venv", [sys.executable, "-m", "venv", str(venv)])
    build_step(log, "torch", [*pip, *TORCH])
    build_step(log, "clients", [*pip, "-c", str(CONSTRAINTS), *TORCH, *CLIENTS])
    build_step(log, "probe", [python, "-c", PROBE])
    write_stamp(venv, build_s=time.monotonic() - t0)


def write_stamp(venv: Path, build_s: float) -> None:
    """Mark ``venv`` complete: the last file a build writes."""
    stamp = {"key": venv_key(), "torch": TORCH, "clients": CLIENTS, "python": sys.version.split()[0],
             "build_s": round(build_s, 1)}
    (venv / STAMP).write_text(json.dumps(stamp, indent=1) + "\n")


def build_step(log, what: str, cmd: list[str]) -> None:
    """Run one step of a build; a failure raises :class:`TrackerVenvError` with its output."""
    t0 = time.monotonic()
    log(f"tracker venv: {what}: {' '.join(cmd)}")
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=STEP_TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        raise TrackerVenvError(f"building the trackers' venv: {what} took over {STEP_TIMEOUT_S} s: "
                               f"{' '.join(cmd)}") from exc
    if proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-25:])
        raise TrackerVenvError(
            f"building the trackers' venv failed at '{what}' (exit {proc.returncode}): {' '.join(cmd)}\n"
            f"{tail}\n(set STS_SKIP_TRACKER_VENVS=1 to skip the trackers' tests, or STS_MJLAB_PYTHON / "
            f"STS_HOLOSOMA_PYTHON to use a venv of your own)")
    log(f"tracker venv: {what}: done in {time.monotonic() - t0:.0f} s")


def _stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def main() -> int:
    try:
        python = tracker_python()
    except TrackerVenvError as exc:
        print(exc, file=sys.stderr)
        return 1
    print(python)
    return 0


if __name__ == "__main__":
    sys.exit(main())
