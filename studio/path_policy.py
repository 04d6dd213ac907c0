"""Which files the browser may name, and where the studio writes.

The browser reads and writes only inside the project's sessions/ and assets/ folders and its own
uploads (``studio.uploads.Uploads.check_path``). On top of that: the sessions that ship with the
project open read-only, Save replaces only the session file the open document came from, an
identification run writes to the user area (never the tracked ``assets/robots/<id>/``), and a file
system's refusal of a Save reads as one line.
"""
from __future__ import annotations

import errno
from pathlib import Path
from typing import Callable

from solvers.errors import InputError
from solvers.paths import CLIPS_DIR, SESSIONS_DIR, USER_DIR
from solvers.session.outputs import EXAMPLE_SESSION_RE  # one rule for the studio and the CLI

DEFAULT_CLIP = CLIPS_DIR / "sts_natural.c3d"

_SAVE_HINTS = {errno.EROFS: "the folder is read-only", errno.ENOSPC: "the disk is full",
               errno.EACCES: "no permission to write there", errno.ENAMETOOLONG: "the name is too long"}


def is_example(path: Path) -> bool:
    """A session that ships with the project (``sessions/example_*.json``)."""
    try:
        real = Path(path).resolve()
    except OSError:
        return False
    return real.parent == SESSIONS_DIR.resolve() and bool(EXAMPLE_SESSION_RE.match(real.name))


def check_save_target(path: Path, is_own_file: Callable[[Path], bool], clip_name: str) -> Path:
    """``path`` (already inside the allowed folders) if Save may write it; InputError asking for a
    name if it is an example, or a session file that ``is_own_file`` says is not the open
    document's (``clip_name`` names the document's clip)."""
    if is_example(path):
        raise InputError(f"{path.name} is an example that ships with the project and opens read-only; "
                         "type a new name and press Save as")
    if path.exists() and not is_own_file(path):
        raise InputError(f"sessions/{path.name} holds another session, not the one open now ({clip_name}); "
                         "type a new name for it and press Save as")
    return path


def same_file(*paths: Path) -> bool:
    """All of ``paths`` name one file (False if one cannot be resolved)."""
    try:
        real = {p.resolve() for p in paths}
    except OSError:
        return False
    return len(real) == 1


def save_failure(path: Path, exc: OSError) -> str:
    """A file system's refusal of a Save in one line: the file and the reason."""
    reason = exc.strerror or str(exc)
    name = Path(exc.filename).name if exc.filename else path.name
    where = path.name if name == path.name else f"{path.name} ({name})"
    extra = f"; {_SAVE_HINTS[exc.errno]}" if exc.errno in _SAVE_HINTS else ""
    return f"cannot save {where}: {reason}{extra}; the session file was not replaced"


def user_robot_dir(robot_id: str) -> Path:
    """Where a studio identification run writes a robot's model: the user area, not assets/."""
    return USER_DIR / "robots" / robot_id


def builtin_clips() -> dict[str, Path]:
    """The clips that ship under assets/clips, by display name."""
    if not CLIPS_DIR.is_dir():
        return {}
    return {p.name: p for p in sorted(CLIPS_DIR.iterdir()) if p.suffix.lower() in (".c3d", ".trc")}


def saved_sessions() -> dict[str, Path]:
    """The sessions in sessions/, by file name; the backups in sessions/.backup/ are not listed."""
    if not SESSIONS_DIR.is_dir():
        return {}
    return {p.name: p for p in sorted(SESSIONS_DIR.glob("*.json"))}


def size_mb(path: Path) -> str:
    """A file's size for a progress note."""
    try:
        return f"{Path(path).stat().st_size / 2**20:.1f} MB"
    except OSError:
        return "size unknown"
