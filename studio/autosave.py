"""Unsaved work outlives the studio. While the open document has unsaved changes, it is written to
``sessions/.autosave/unsaved-<pid>.json`` (and its .npz), atomically as Save writes a session, a few
seconds after it last changed; once nothing is unsaved (a Save, a Load, a fresh clip) the file goes.
A studio that starts while such a file of a studio no longer running is there says so, and the
Session tab lists it among the saved sessions; it opens as an unsaved document (Save asks for a
name), and the file is removed once its work is back on screen.

``STS_STUDIO_AUTOSAVE=0`` turns it off (the test suite does, so its studios leave nothing behind).
"""
from __future__ import annotations

import json
import logging
import os
import re
import threading
import time
from pathlib import Path

from solvers.paths import SESSIONS_DIR
from studio.core import StudioCore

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
    if not folder.is_dir():
        return {}
    found = []
    for p in folder.glob("unsaved-*.json"):
        m = _NAME.match(p.name)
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


class Autosaver:
    """Writes ``core``'s document to ``path`` while it has unsaved changes (see the module)."""

    def __init__(self, core: StudioCore, path: Path | None = None, every_s: float = AUTOSAVE_AFTER_S) -> None:
        self.core = core
        self.path = own_path() if path is None else Path(path)
        self.every_s = every_s
        self._written: tuple | None = None  # the document's revision the file holds
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _revision(self) -> tuple:
        """What a change moves: the settings' key, the solve and run kept, the clip (under lock)."""
        pipe, doc = self.core.pipeline, self.core.document
        return pipe.solve_key(), pipe.kept_solve, pipe.kept_simulation, doc.clip_identity()

    def poll(self) -> str:
        """One look: "written", "removed" or "" (nothing to do, or a Save or Load is running)."""
        from solvers.session.files import save_session
        from studio.session_io import to_session

        with self.core.lock:
            unsaved = self.core.document.dirty and self.core.document.clip_path is not None
            revision = self._revision() if unsaved else None
        if not unsaved:
            if self.path.exists() or self._written is not None:
                remove(self.path)
                self._written = None
                return "removed"
            return ""
        if revision == self._written:
            return ""
        if not self.core.document_lock.acquire(blocking=False):
            return ""  # the next look writes what the Save or Load leaves
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            save_session(to_session(self.core, name="unsaved"), self.path)
            self._written = revision
            return "written"
        finally:
            self.core.document_lock.release()

    def _run(self) -> None:
        while not self._stop.wait(self.every_s):
            try:
                self.poll()
            except Exception:  # noqa: BLE001 - an autosave that fails must not stop the studio
                log.exception("autosave to %s failed", self.path)

    def start(self) -> Autosaver:
        self._thread = threading.Thread(target=self._run, name="autosave", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop looking, after one last look: unsaved work stays in the file for the next studio
        to offer."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=10)
        try:
            self.poll()
        except Exception:  # noqa: BLE001
            log.exception("autosave to %s failed", self.path)


__all__ = ["AUTOSAVE_DIR", "AUTOSAVE_ENV", "Autosaver", "autosave_enabled", "describe", "is_autosave",
           "left_behind", "left_behind_note", "own_path", "remove"]
