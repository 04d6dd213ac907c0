"""Where unsaved work is kept and what is kept there (``studio.autosave`` writes it): the files of
``sessions/.autosave/``, one per studio process, and the ones that studios no longer running left.
"""
from __future__ import annotations

import json
import logging
import os
import re
import time
from pathlib import Path

from solvers.paths import SESSIONS_DIR

log = logging.getLogger(__name__)

AUTOSAVE_DIR = SESSIONS_DIR / ".autosave"
AUTOSAVE_AFTER_S = 5.0  # the document is written this long after it last changed, at most
AUTOSAVE_ENV = "STS_STUDIO_AUTOSAVE"
_NAME = re.compile(r"^unsaved-(\d+)\.json$")


def autosave_enabled() -> bool:
    return os.environ.get(AUTOSAVE_ENV, "1").strip() != "0"


def own_path(folder: Path = AUTOSAVE_DIR) -> Path:
    """This studio's autosave file: one per process, so two studios never write one file."""
    return folder / f"unsaved-{os.getpid()}.json"


def folder_is_inside(folder: Path = AUTOSAVE_DIR, root: Path = SESSIONS_DIR) -> bool:
    """The autosave folder lies inside the sessions folder once links are followed: a link that
    leads elsewhere would have the studio write (or offer) files outside the project's sessions."""
    real, inside = os.path.realpath(folder), os.path.realpath(root)
    return os.path.commonpath([real, inside]) == inside and not os.path.islink(folder)


def is_autosave(path: Path, folder: Path = AUTOSAVE_DIR) -> bool:
    return Path(path).resolve().parent == folder.resolve() and bool(_NAME.match(Path(path).name))


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # someone else's process
    return True


def left_behind(folder: Path = AUTOSAVE_DIR) -> dict[str, Path]:
    """The autosave files of studios that are no longer running, newest first, by what they
    hold in words ("unsaved work of 2026-12-24 09:12, sts_natural.c3d")."""
    if not folder.is_dir() or not folder_is_inside(folder):
        return {}
    found = []
    for p in folder.glob("unsaved-*.json"):
        m = _NAME.match(p.name)
        if p.is_symlink():
            continue  # a file planted as a link is no studio's autosave
        if m and int(m.group(1)) != os.getpid() and not _running(int(m.group(1))):
            try:
                found.append((p.stat().st_mtime, p))
            except OSError:
                continue
    return {describe(p): p for _, p in sorted(found, reverse=True)}


def left_behind_note(folder: Path = AUTOSAVE_DIR) -> str:
    """What a starting studio says of the work stopped studios left ("" if none)."""
    kept = left_behind(folder)
    if not kept:
        return ""
    more = f" (and {len(kept) - 1} more)" if len(kept) > 1 else ""
    return (f"a studio stopped with unsaved work: {next(iter(kept))}{more}. To get it back, pick it "
            f"in the Session tab's Saved sessions and press Load session")


def describe(path: Path) -> str:
    """An autosave file in words: when it was written and the clip it holds."""
    try:
        when = time.strftime("%Y-%m-%d %H:%M", time.localtime(path.stat().st_mtime))
    except OSError:
        when = "an unknown time"
    try:
        clip = Path(str(json.loads(path.read_text())["clip"]["path"])).name
    except (OSError, ValueError, KeyError, TypeError):
        clip = "an unreadable file"
    return f"unsaved work of {when}, {clip} ({path.stem})"


def remove(path: Path) -> None:
    """An autosave file and its sidecar, if they are there."""
    for p in (path, path.with_suffix(".npz")):
        try:
            p.unlink()
        except FileNotFoundError:
            pass
        except OSError as exc:
            log.warning("cannot remove %s: %s", p, exc)


__all__ = ["AUTOSAVE_AFTER_S", "AUTOSAVE_DIR", "AUTOSAVE_ENV", "autosave_enabled", "describe", "folder_is_inside",
           "is_autosave",
           "left_behind", "left_behind_note", "own_path", "remove"]
