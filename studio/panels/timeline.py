"""Timeline: the frame slider, play/pause (and the playback it runs), speed, jump to seat-off, and
where the flagged frames are."""
from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np
import viser

if TYPE_CHECKING:
    from studio.panels.host import PanelHost

SPEEDS = ("0.1x", "0.25x", "0.5x", "1x", "2x")


def _words(kind: str) -> str:
    return kind.replace("_", " ")


class TimelinePanel:
    def __init__(self, app: PanelHost) -> None:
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
        # A client may send a value no option offers ('fastx'); it must not kill the playback loop.
        value = self.speed_choice.value
        return float((value if value in SPEEDS else "0.5x").rstrip("x"))

    def goto(self, frame: int) -> None:
        """Move the timeline (and so every tab's slider) to ``frame``."""
        self.frame.value = int(frame)

    def _on_frame(self, event: viser.GuiEvent) -> None:
        self.app.state.set_frame(int(self.frame.value))
        self.update_text()
        self.app.redraw()
        ik = getattr(self.app, "ik_panel", None)  # built once the first clip is in
        if ik is not None:
            ik.on_frame_changed()

    def update_text(self) -> None:
        """Where the timeline is, in the clip and in the simulation (the slider's marks do not
        update after creation in viser's client, so it is said in text)."""
        state = self.app.state
        f, n = state.frame, state.n_frames
        seat = state.seat_off_frame()
        seat_text = f" · seat-off at frame {seat}" if seat is not None else ""
        cf = min(f, n - 1)
        text = f"t = {cf / state.rate_hz:.2f} s · frame {cf} / {n - 1}{seat_text}"
        phases = state.phases()
        if phases is not None and phases.phases:
            now = next((p for p in phases.phases if p.start_s <= cf / state.rate_hz < p.end_s),
                       phases.phases[-1])
            text += f"  \nphase: **{_words(now.kind)}** · " + " · ".join(
                f"{_words(p.kind)} {p.start_s:.2f}–{p.end_s:.2f} s" for p in phases.phases)
        sim_t, end = state.sim_time_at(f), state.sim_end_s()
        if end is not None and sim_t is not None:
            text += f"  \nsimulated robot at {min(sim_t, end):.2f} s of {end:.2f} s"
            if f > n - 1:
                text += " · **after the clip's end**: the human and the plan hold their last frame"
        self.time.content = text

    def play_forever(self) -> None:
        """Advance the timeline while Play is on, at the chosen speed (the playback thread)."""
        fps = 30.0
        carry = 0.0
        while True:
            time.sleep(1.0 / fps)
            state = self.app.state
            if not self.playing or state.clip is None:
                carry = 0.0
                continue
            carry += self.speed * state.rate_hz / fps
            step = int(carry)
            if step == 0:
                continue
            carry -= step
            nxt = state.frame + step
            if nxt >= state.timeline_frames:
                nxt = 0  # loop: a rise is short, and watching it again is what people do
            self.goto(nxt)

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

    def reset_range(self, keep_frame: bool = False) -> None:
        """Fit the slider to the clip plus the simulation; a new clip starts at frame 0."""
        n = self.app.state.timeline_frames
        self.frame.max = max(1, n - 1)
        if not keep_frame and self.app.state.frame == 0 and self.frame.value != 0:
            self.frame.value = 0
        elif self.frame.value > n - 1:
            self.frame.value = n - 1
        self._set_marks()
        self.update_text()

    def _set_marks(self, flagged: np.ndarray | None = None) -> None:
        n = self.app.state.n_frames
        marks: list[tuple[int, str]] = [(0, "0"), (n - 1, "clip end")]
        total = self.app.state.timeline_frames
        if total > n:
            marks.append((total - 1, "sim end"))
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
        n = self.app.state.timeline_frames
        if self.frame.max != max(1, n - 1):
            self.frame.max = max(1, n - 1)
        self._set_marks(flagged)
        self.update_text()
