"""Timeline: the frame slider, play/pause, speed, jump to seat-off, and where the flagged frames are."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import viser

if TYPE_CHECKING:
    from studio.app import Studio

SPEEDS = ("0.1x", "0.25x", "0.5x", "1x", "2x")


class TimelinePanel:
    def __init__(self, app: Studio) -> None:
        self.app = app
        self.playing = False
        gui = app.server.gui
        with gui.add_folder("Timeline"):
            self.frame = gui.add_slider("Frame", min=0, max=1, step=1, initial_value=0)
            self.time = gui.add_markdown("t = 0.00 s")
            self.play = gui.add_button("Play", icon=viser.Icon.PLAYER_PLAY)
            self.speed_choice = gui.add_dropdown("Speed", SPEEDS, initial_value="0.5x")
            self.seat_off = gui.add_button("Jump to seat-off", icon=viser.Icon.ARROW_BAR_TO_RIGHT)
            self.flagged = gui.add_markdown("", visible=False)

        self.frame.on_update(lambda e: self._on_frame(e))
        self.play.on_click(lambda e: self._toggle_play())
        self.seat_off.on_click(lambda e: self.app.guarded("Jump to seat-off", self._jump_seat_off, e.client))

    @property
    def speed(self) -> float:
        return float(self.speed_choice.value.rstrip("x"))

    def goto(self, frame: int) -> None:
        """Move the timeline (and so every tab's slider) to ``frame``."""
        self.frame.value = int(frame)

    def _on_frame(self, event: viser.GuiEvent) -> None:
        f = self.app.state.set_frame(int(self.frame.value))
        seat = self.app.state.seat_off_frame()
        # The slider's marks do not update after creation in viser's client, so say it in text.
        seat_text = f" · seat-off at {seat}" if seat is not None else ""
        self.time.content = f"t = {f / self.app.state.rate_hz:.2f} s · frame {f} / {self.app.state.n_frames - 1}{seat_text}"
        self.app.redraw()
        self.app.ik_panel.on_frame_changed()

    def _toggle_play(self) -> None:
        self.playing = not self.playing
        self.play.label = "Pause" if self.playing else "Play"
        self.play.icon = viser.Icon.PLAYER_PAUSE if self.playing else viser.Icon.PLAYER_PLAY

    def _jump_seat_off(self) -> None:
        f = self.app.state.seat_off_frame()
        if f is None:
            from solvers.errors import InputError

            raise InputError("this clip has no detected seat-off")
        self.goto(f)

    def reset_range(self) -> None:
        n = self.app.state.n_frames
        self.frame.max = max(1, n - 1)
        if self.frame.value > n - 1:
            self.frame.value = n - 1
        self._set_marks()

    def _set_marks(self, flagged: np.ndarray | None = None) -> None:
        n = self.app.state.n_frames
        marks: list[tuple[int, str]] = [(0, "0"), (n - 1, f"{n - 1}")]
        seat = self.app.state.seat_off_frame()
        if seat is not None:
            marks.append((seat, "seat-off"))
        if flagged is not None and len(flagged):
            runs = np.split(flagged, np.flatnonzero(np.diff(flagged) > 1) + 1)
            marks += [(int(r[0]), "⚑") for r in runs[:6]]
        self.frame.marks = tuple(sorted(marks))

    def refresh(self) -> None:
        flagged = self.app.state.flagged_frames()
        if len(flagged):
            # Contiguous runs read better than a list of 40 numbers.
            runs = np.split(flagged, np.flatnonzero(np.diff(flagged) > 1) + 1)
            text = ", ".join(f"{r[0]}" if len(r) == 1 else f"{r[0]}–{r[-1]}" for r in runs[:8])
            more = " …" if len(runs) > 8 else ""
            self.flagged.content = f"⚑ **{len(flagged)} flagged frames:** {text}{more}"
            self.flagged.visible = True
        else:
            self.flagged.visible = False
        self._set_marks(flagged)
