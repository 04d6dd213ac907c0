"""Helpers the subcommands share: progress bars on stderr, input paths, sessions or clips.

Progress always goes to stderr so that ``--json`` keeps stdout to the one result line.
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from solvers.errors import InputError

# Redraw at most twice a second: a bar that redraws per IK frame costs more than the frame.
PROGRESS_MININTERVAL_S = 0.5


class Progress:
    """The one progress bar of the CLI: a tqdm bar on stderr, as a solver's ``progress(done, total)``
    callback (frames, or simulated seconds with ``unit="sim s"``).

    The bar is created on first use, so a solver that reports nothing prints nothing; with
    ``enabled=False`` it never draws. It draws also when stderr is not a terminal, so logs show how
    far a run got.
    """

    def __init__(self, desc: str, unit: str = "frame", enabled: bool = True) -> None:
        self.desc, self.unit, self.enabled = desc, unit, enabled
        self._bar: Any = None

    def _ensure(self, total: float | None) -> Any:
        if self._bar is None:
            from tqdm import tqdm

            # Whole frames count as integers; simulated time shows two decimals.
            fmt = None if self.unit == "frame" else \
                "{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:.2f} " + self.unit
            self._bar = tqdm(total=total, desc=self.desc, unit=self.unit, file=sys.stderr,
                             mininterval=PROGRESS_MININTERVAL_S, dynamic_ncols=True, leave=False,
                             bar_format=fmt)
        elif total is not None and self._bar.total != total:
            self._bar.total = total
        return self._bar

    def _count(self, value: float) -> float:
        return int(value) if self.unit == "frame" else round(float(value), 3)

    def __call__(self, done: int | float, total: int | float | None = None, *_: Any, **__: Any) -> None:
        if not self.enabled:
            return
        bar = self._ensure(None if total is None else self._count(total))
        bar.n = self._count(done)
        if bar.total is not None and bar.n >= bar.total:
            bar.refresh()  # always draw the final state, whatever mininterval says
        else:
            bar.update(0)

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def resolve_input_path(text: str | Path, what: str = "file") -> Path:
    """A user-named input file as an absolute path; a clear one-line InputError if it is missing."""
    raw = str(text)
    if not raw.strip() or "\x00" in raw:
        raise InputError(f"{what}: not a valid path: {raw!r}")
    p = Path(raw).expanduser()
    try:
        real = p.resolve()
        if real.is_dir():
            raise InputError(f"{what} {p} is a folder, expected a file")
        if not real.is_file():
            raise InputError(f"{what} not found: {p} (looked for {real})")
    except OSError as exc:
        raise InputError(f"{what} {p}: {exc.strerror or exc}") from None
    return real


def load_session_or_clip(text: str | Path) -> tuple[str, Any]:
    """``("session", Session)`` for a ``.json`` path, else ``("clip", Path)`` of a C3D/TRC clip.

    A session's warnings (changed clip, stale sidecar) are printed to stderr: the user may go on.
    """
    from solvers.session.files import load_session

    path = resolve_input_path(text, "session or clip")
    if path.suffix.lower() == ".json":
        session = load_session(path)
        for warning in session.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        return "session", session
    if path.suffix.lower() not in (".c3d", ".trc"):
        raise InputError(f"{path.name}: expected a session (.json) or a clip (.c3d, .trc)")
    return "clip", path


def load_computed_session(text: str | Path) -> tuple[Any, bool]:
    """Load a session and recompute its results if the sidecar is missing or stale.

    Returns ``(session, recomputed)``. The file is not rewritten: saving is the caller's choice.
    """
    from solvers.session.rerun import ensure_computed

    kind, value = load_session_or_clip(text)
    if kind != "session":
        raise InputError(f"{Path(str(text)).name}: expected a session file (.json)")
    recomputed = value.needs_recompute or value.trajectory is None
    if recomputed:
        print(f"recomputing the retarget of {value.name} (no up-to-date results saved)", file=sys.stderr)
        with Progress(f"retarget {value.name}") as progress:
            ensure_computed(value, progress=progress)
    return value, recomputed


def controller_warning(desc: Any, settings: Any, mass_model: str | None = None) -> str:
    """The joint PD's delay check for ``desc`` under ``settings`` (a ``SimSettings``): its warning,
    or "" when every loop is stable at the delay. It holds for every motion alike. Said before the
    run, it judges the planner's model (``mass_model``, default the IK's), never the simulated
    robot."""
    from solvers.settings import IKSettings
    from solvers.sim.pd_stability import pd_check

    if getattr(settings, "controller", "pd") != "pd":
        return ""  # the torque controller has no joint PD loops to check
    return pd_check(desc, settings, mass_model or IKSettings().mass_model).warning()
