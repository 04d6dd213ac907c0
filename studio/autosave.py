"""Unsaved work outlives the studio. While the open document has unsaved changes, it is written to
``sessions/.autosave/unsaved-<pid>.json`` (and its .npz), atomically as Save writes a session, a few
seconds after it last changed; once nothing is unsaved (a Save, a Load, a fresh clip) the file goes.
A studio that starts while such a file of a studio no longer running is there says so, and the
Session tab lists it among the saved sessions; it opens as an unsaved document (Save asks for a
name), and the file is removed once its work is back on screen.

``STS_STUDIO_AUTOSAVE=0`` turns it off (the test suite does, so its studios leave nothing behind).
"""
from __future__ import annotations

import logging
import threading
from pathlib import Path

from studio.autosave_files import AUTOSAVE_AFTER_S, folder_is_inside, own_path, remove
from studio.core import StudioCore

log = logging.getLogger(__name__)


class Autosaver:
    """Writes ``core``'s document to ``path`` while it has unsaved changes (see the module)."""

    def __init__(self, core: StudioCore, path: Path | None = None, every_s: float = AUTOSAVE_AFTER_S) -> None:
        self.core = core
        self.path = own_path() if path is None else Path(path)
        self.every_s = every_s
        self._written: tuple | None = None  # the document's revision the file holds
        self._refused = False  # the folder leads out of the sessions: said once, never written
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def poll(self) -> str:
        """One look: "written", "removed" or "" (nothing to do, or a Save or Load is running)."""
        from solvers.session.files import save_session
        from studio.session_io import revision as document_revision
        from studio.session_io import to_session

        with self.core.lock:
            unsaved = self.core.document.dirty and self.core.document.clip_path is not None
            revision = document_revision(self.core) if unsaved else None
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
            if not folder_is_inside(self.path.parent, self.path.parent.parent):
                if not self._refused:
                    log.warning("%s is a link that leads out of %s: unsaved work is not written there",
                                self.path.parent, self.path.parent.parent)
                self._refused = True
                return ""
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


__all__ = ["Autosaver"]
