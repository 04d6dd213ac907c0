"""Clip: pick a built-in clip or a saved session, upload a C3D/TRC (+ .mot), see what was read,
choose one rise of a multi-rise recording and, where the force plates do not weigh the person,
give the body mass."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import viser

from solvers.errors import InputError
from studio.debounce import Debouncer
from studio.state import MAX_UPLOAD_BYTES, builtin_clips, saved_sessions

if TYPE_CHECKING:
    from studio.panels.host import PanelHost

SESSION_PREFIX = "sessions/"
UPLOAD_PREFIX = "upload: "


class ClipPanel:
    def __init__(self, app: PanelHost) -> None:
        self.app = app
        self.pending_mot: Path | None = None
        gui = app.server.gui
        self.source = gui.add_dropdown("Open", self._sources(), hint="built-in clips and saved sessions")
        self.open = gui.add_button("Open", icon=viser.Icon.FOLDER_OPEN)
        self.upload = gui.add_upload_button(
            "Upload C3D / TRC / .mot", icon=viser.Icon.UPLOAD,
            hint=f"a .c3d, or a .trc with its OpenSim GRF .mot (upload the .mot first); "
                 f"at most {MAX_UPLOAD_BYTES // 2**20} MB")
        self.info = gui.add_markdown("_no clip loaded_")
        self.rise = gui.add_dropdown("Rise", ("rise 0",), visible=False,
                                     hint="this recording holds several rises; numbered from 0 like "
                                          "the CLI's --rise")
        self.body_mass = gui.add_number(
            "Body mass (kg)", 0.0, min=0.0, step=0.1,
            hint="the person's mass, like the CLI's --mass-kg; 0: measured from the force plates "
                 "wherever the seat carries nothing")
        self._syncing = False
        self._typing = Debouncer(0.6)

        self.open.on_click(lambda e: self.app.guarded("Open", lambda: self._open(e.client), e.client))
        self.upload.on_upload(lambda e: self.app.guarded("Upload", lambda: self._uploaded(e.client), e.client))
        self.rise.on_update(lambda e: self.app.guarded("Select rise", lambda: self._select_rise(e.client),
                                                       e.client))
        self.body_mass.on_update(lambda e: self._syncing or self._typing.call(
            lambda: self.app.guarded("Set body mass", lambda: self._set_body_mass(e.client), e.client)))

    def _sources(self) -> tuple[str, ...]:
        clips = list(builtin_clips())
        uploads = [UPLOAD_PREFIX + p.name for p in self._uploads()]
        sessions = [SESSION_PREFIX + n for n in saved_sessions()]
        return tuple(clips + uploads + sessions) or ("(no clips found)",)

    def _uploads(self) -> list[Path]:
        return sorted((p for p in self.app.state.uploaded if p.suffix.lower() in (".c3d", ".trc")),
                      key=lambda p: p.name)

    def _open(self, client: viser.ClientHandle | None) -> None:
        choice = self.source.value
        if choice.startswith(SESSION_PREFIX):
            path = self.app.state.check_path(Path("sessions") / choice[len(SESSION_PREFIX):])
            self.app.open_session(path, client)
            return
        if choice.startswith(UPLOAD_PREFIX):
            name = choice[len(UPLOAD_PREFIX):]
            path = next((p for p in self._uploads() if p.name == name), None)
            if path is None:
                raise InputError(f"{name}: no such upload in this session")
            mot = self.pending_mot if path.suffix.lower() == ".trc" else None
            self.app.open_clip(path, client, mot_path=mot)
            return
        clips = builtin_clips()
        if choice not in clips:
            raise InputError(f"{choice!r} is not a built-in clip")
        self.app.open_clip(self.app.state.check_path(clips[choice]), client)

    def _uploaded(self, client: viser.ClientHandle | None) -> None:
        f = self.upload.value
        path = self.app.state.accept_upload(f.name, f.content)
        if path.suffix.lower() == ".mot":
            self.pending_mot = path
            current = self.app.state.clip_path
            if current is not None and current.suffix.lower() == ".trc":
                self.app.open_clip(current, client, mot_path=path)
            else:
                self.app.notify(client, "Ground reactions stored", f"{path.name} will be used with the next TRC")
            return
        mot = self.pending_mot if path.suffix.lower() == ".trc" else None
        self.app.open_clip(path, client, mot_path=mot)

    def _select_rise(self, client: viser.ClientHandle | None) -> None:
        state = self.app.state
        index = int(self.rise.value.removeprefix("rise "))
        if state.n_rises <= 1 or index == state.rise_index:
            return

        def work(progress, cancel) -> None:
            state.select_rise(index)

        self.app.run_job(f"Selecting rise {index}", work, client,
                         lambda _, err: err is None and self.app.after_pipeline_change(
                             f"ready · rise {index} (--rise {index}) · the robot sits until you Solve clip"))

    def _set_body_mass(self, client: viser.ClientHandle | None) -> None:
        state = self.app.state
        mass = float(self.body_mass.value) or None
        if state.clip is None or mass == state.body_mass_kg:
            return

        def work(progress, cancel) -> None:
            state.set_body_mass(mass)

        how = "from the force data" if mass is None else f"{mass:g} kg"
        self.app.run_job("Setting the body mass", work, client,
                         lambda _, err: err is None and self.app.after_pipeline_change(
                             f"ready · body mass {how} · the human was estimated again"))

    def refresh(self) -> None:
        self.source.options = self._sources()
        current = self.app.state.clip_path
        if current is not None:
            for option in (current.name, UPLOAD_PREFIX + current.name):
                if option in self.source.options:
                    self.source.value = option
                    break
        s = self.app.state.clip_summary()
        if s is None:
            self.info.content = "_no clip loaded_"
            self.rise.visible = False
            return
        events = ", ".join(f"{k.replace('_', '-')} {v:.2f} s" for k, v in s.events.items()) or "none detected"
        lead = f"  \nSeated lead-in added: {s.lead_in_s:.2f} s (times include it)" if s.lead_in_s > 0 else ""
        rise = (f"  \nRise **{s.rise_index}** of 0-{s.n_rises - 1} (the CLI's `--rise {s.rise_index}`)"
                if s.n_rises > 1 else "")
        notes = [n for n in (self.app.state.body_mass_note(), self.app.state.human_note()) if n]
        self.info.content = (
            f"**{s.name}**  \n{s.rate_hz:.0f} Hz · {s.duration_s:.2f} s · {s.n_markers} markers · "
            f"{s.n_plates} plates  \nEvents: {events}{lead}{rise}"
            + "".join(f"  \n{n[:1].upper() + n[1:]}" for n in notes))
        self._syncing = True
        try:
            self.body_mass.value = self.app.state.body_mass_kg or 0.0
        finally:
            self._syncing = False
        if s.n_rises > 1:
            options = tuple(f"rise {i}" for i in range(s.n_rises))
            self.rise.options = options
            self.rise.value = f"rise {s.rise_index or 0}"
            self.rise.visible = True
        else:
            self.rise.visible = False
