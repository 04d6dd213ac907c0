"""Session: save, save-as and load under sessions/, with a dirty marker. Saving runs on its own
thread, so the page never waits on the disk. The shipped examples open read-only: Save then writes
a copy under the name in the Name box (it becomes Save as), never the tracked example file.
Neither button replaces a session file that is not the open document's own (after another clip
or session was opened): the Name box is cleared for a new name instead."""
from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING

import viser

from solvers.errors import InputError
from studio.state import SESSIONS_DIR, saved_sessions

if TYPE_CHECKING:
    from studio.panels.host import PanelHost

NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]{0,80}$")


class SessionPanel:
    def __init__(self, app: PanelHost) -> None:
        self.app = app
        self._named_for: Path | None = None  # the read-only example the Name box was proposed for
        gui = app.server.gui
        self.marker = gui.add_markdown("_no session file_")
        self.name = gui.add_text("Name", "my_session", hint="letters, digits, '_', '-' and '.'")
        self.save = gui.add_button("Save", icon=viser.Icon.DEVICE_FLOPPY, color="blue")
        self.save_as = gui.add_button("Save as", icon=viser.Icon.FILE_PLUS)
        self.pick = gui.add_dropdown("Saved sessions", self._sessions())
        self.load = gui.add_button("Load session", icon=viser.Icon.FOLDER_OPEN)

        self.save.on_click(lambda e: app.guarded("Save", lambda: self._save(e.client, as_new=False), e.client))
        self.save_as.on_click(lambda e: app.guarded("Save as", lambda: self._save(e.client, as_new=True), e.client))
        self.load.on_click(lambda e: app.guarded("Load", lambda: self._load(e.client), e.client))

    def _sessions(self) -> tuple[str, ...]:
        return tuple(self._choices()) or ("(none saved)",)

    @staticmethod
    def _choices() -> dict[str, Path]:
        """The saved sessions, then the unsaved work of studios that stopped (``studio.autosave``)."""
        from studio.autosave_files import left_behind

        return {**saved_sessions(), **left_behind()}

    def _target(self) -> Path:
        name = self.name.value.strip()
        if name.endswith(".json"):
            name = name[:-5]
        if not NAME_RE.match(name):
            raise InputError(f"session name {name!r}: use letters, digits, '_', '-' and '.'")
        return SESSIONS_DIR / f"{name}.json"

    def _save(self, client: viser.ClientHandle | None, as_new: bool) -> None:
        state = self.app.state
        current = state.session_path
        path = self._target() if (as_new or current is None or state.read_only) else current
        if state.is_example(path):
            raise InputError(f"{path.name} ships with the project and opens read-only; "
                             "type a new name and press Save as")
        try:
            # Refused here in the tab that pressed Save; the save itself checks again, after any
            # Load running now has finished.
            state.check_save_target(path)
        except InputError:
            self.name.value = ""  # the name belonged to another session: the user types one
            raise
        if state.read_only and not as_new and current is not None:
            self.app.notify(client, "Saving a copy", f"{current.name} is a read-only example; "
                            f"Save writes sessions/{path.name} instead (Save as)", "info")
        self.app.save_in_background(path, client)

    def _load(self, client: viser.ClientHandle | None) -> None:
        choice = self.pick.value
        sessions = self._choices()
        if choice not in sessions:
            raise InputError("pick a saved session first")
        self.app.open_session(self.app.state.check_path(sessions[choice]), client)

    def refresh(self) -> None:
        state = self.app.state
        self.pick.options = self._sessions()
        where = f"`sessions/{state.session_path.name}`" if state.session_path else "not saved yet"
        if state.read_only and state.session_path is not None:
            self.marker.content = (f"🔒 {where} is a **read-only example** · Save writes a copy under "
                                   "the name below")
            if self._named_for != state.session_path:  # once per load: later typing is the user's
                self.name.value = f"my_{state.session_path.stem}"
                self._named_for = state.session_path
        else:
            self.marker.content = ("● **unsaved changes** · " if state.dirty else "✓ saved · ") + where
        if state.session_path is not None and not state.read_only:
            self.name.value = state.session_path.stem
            if state.session_path.name in self.pick.options:
                self.pick.value = state.session_path.name
