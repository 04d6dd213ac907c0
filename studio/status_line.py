"""The top of the page: the status line (with the unsaved-changes mark), the first-run guide and
the notes on the open recording. Each reads the session; none changes it."""
from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import viser

    from studio.state import StudioState


class StatusLine:
    """The status, the guide and the clip's notes, as three markdown blocks."""

    def __init__(self, gui: viser.GuiApi, state: StudioState) -> None:
        self.state = state
        self.status = gui.add_markdown("**Status:** starting…")
        self.guide = gui.add_markdown("")
        self.clip_notes = gui.add_markdown("", visible=False)
        self._text = "ready"

    def set(self, text: str) -> None:
        dirty = " · ● unsaved changes" if self.state.dirty else ""
        self.status.content = f"**Status:** {text}{dirty}"
        self._text = text

    def refresh(self) -> None:
        """The last status again (the unsaved mark may have changed), the guide and the notes."""
        self.set(self._text)
        self.refresh_guide()

    def refresh_guide(self) -> None:
        self.guide.content = next_steps(self.state)

    def refresh_clip_notes(self) -> None:
        notes = list(self.state.clip_notes)
        if notes:
            self.clip_notes.content = ("**⚠ Notes on this recording**\n" +
                                       "".join(f"- {n}\n" for n in notes))
        self.clip_notes.visible = bool(notes)


def next_steps(st: StudioState) -> str:
    """The first-run guide: the three steps of the main path, ticked off as they are done."""
    if st.clip is None:
        return "_Open a clip in the Clip tab to start._"
    steps = [
        (st.sitting_frame_checked, "check the sitting frame (Align tab: scrub to a seated frame, "
                                   "then *Use current frame* or *Sitting frame looks right*)"),
        (st.trajectory is not None, "**Solve clip** (IK tab): plans the COM and solves every frame"),
        (bool(st.sim_summary), "**Send to MuJoCo** (Sim tab): plays the plan on the true robot"),
    ]
    nxt = next((i for i, (done, _) in enumerate(steps) if not done), None)
    lines = []
    for i, (done, text) in enumerate(steps):
        mark = "✓ done:" if done else ("→ **next:**" if i == nxt else "·")
        lines.append(f"{mark} {i + 1}. {text}")
    tail = ("  \n_All done: press Play to watch, or try the Compare tab._" if nxt is None else
            "  \n_Before Solve clip the robot stays seated and only the human moves._"
            if st.trajectory is None else "")
    return "**Next steps**  \n" + "  \n".join(lines) + tail
