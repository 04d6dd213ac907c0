"""Alignment: the sitting frame, scale, heading, the chair the robot sits on, the layout of human
and robot, and which robot link each marker rides on. Every change rebuilds the alignment and the solver, nothing upstream."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import viser

from solvers.settings import AlignmentSettings
from studio.debounce import Debouncer
from studio.panels import ranges

if TYPE_CHECKING:
    from studio.panels.host import PanelHost

NO_MARKER = "—"


class AlignmentPanel:
    def __init__(self, app: PanelHost) -> None:
        self.app = app
        self._syncing = False
        gui = app.server.gui
        self.use_frame = gui.add_button("Use current frame as sitting frame", icon=viser.Icon.ARMCHAIR)
        self.auto_frame = gui.add_button("Automatic sitting frame", color="gray")
        self.confirm_frame = gui.add_button("Sitting frame looks right", icon=viser.Icon.CHECK, color="green",
                                            hint="keep this sitting frame: the robot's seated pose matches the human's")
        self.info = gui.add_markdown("_not aligned yet_")
        self.auto_scale = gui.add_checkbox("Auto scale", True, hint="robot-to-human leg length ratio")
        self.scale = gui.add_number("Scale", 1.0, **ranges.number_box(AlignmentSettings, "scale", 0.01),
                                    disabled=True)
        self.heading = gui.add_slider("Heading (deg)", initial_value=0.0,
                                      **ranges.slider(AlignmentSettings, "heading_rad", 1.0, 180 / math.pi))
        self.human_chair = gui.add_checkbox("Human's chair", True,
                                            hint="on: the robot sits on the human's seat, scaled to it; "
                                            "off: on the seat height below")
        self.chair_height = gui.add_number("Seat height (m)", 0.4, disabled=True,
                                           **ranges.number_box(AlignmentSettings, "chair_height_m", 0.005))
        self.overlay = gui.add_checkbox("Overlay robot on human", False,
                                        hint="off: side by side (the default); on: for checking the alignment")
        self.gap = gui.add_slider("Side-by-side gap (m)", min=0.3, max=2.0, step=0.05, initial_value=app.scene.gap_m)
        # One marker picker and one link picker, not a dropdown per marker: forty dropdowns cost the
        # page seconds to build and are hard to read.
        self.links_folder = gui.add_folder("Marker → link", expand_by_default=False)
        with self.links_folder:
            self.link_marker = gui.add_dropdown("Marker to link", (NO_MARKER,), hint="the marker whose robot link to set")
            self.link_choice = gui.add_dropdown("Robot link", (NO_MARKER,), hint="the robot link this marker rides on")
            self.link_note = gui.add_markdown("_every marker on its default link_")

        self.use_frame.on_click(lambda e: self._apply(e.client, "Set sitting frame",
                                                      lambda: app.state.set_sitting_frame(app.state.frame)))
        self.auto_frame.on_click(lambda e: self._apply(e.client, "Automatic sitting frame",
                                                       lambda: app.state.set_sitting_frame(None)))
        self.confirm_frame.on_click(lambda e: self._confirm(e.client))
        self.auto_scale.on_update(lambda e: self._on_scale(e.client))
        # Typed numbers apply once the typing stops: "0.45" passes through "0" on its way.
        self._typing = Debouncer(0.6)
        self.scale.on_update(lambda e: self._syncing or self._typing.call(lambda: self._on_scale(e.client)))
        self.human_chair.on_update(lambda e: self._on_chair(e.client))
        self.chair_height.on_update(lambda e: self._syncing or self._typing.call(lambda: self._on_chair(e.client)))
        self._heading_debounce = Debouncer()
        self.heading.on_update(lambda e: self._syncing or self._heading_debounce.call(
            lambda: self._apply(e.client, "Set heading",
                                lambda: app.state.set_heading(math.radians(self.heading.value)))))
        self.link_marker.on_update(lambda e: self._syncing or self._show_link())
        self.link_choice.on_update(lambda e: self._on_link(e.client))
        self.overlay.on_update(lambda e: self._layout())
        self.gap.on_update(lambda e: self._layout())

    def _confirm(self, client: viser.ClientHandle | None) -> None:
        def run() -> None:
            self.app.state.confirm_sitting_frame()
            self.app.set_status("sitting frame kept · next: Solve clip in the IK tab")
            self.app.refresh_guide()

        self.app.guarded("Sitting frame", run, client)

    def _layout(self) -> None:
        self.app.scene.set_layout("overlay" if self.overlay.value else "side", self.gap.value)
        self.gap.disabled = bool(self.overlay.value)

    def _on_scale(self, client: viser.ClientHandle | None) -> None:
        self._on_automatic_or_number(client, self.auto_scale, self.scale, "Set scale", self.app.state.set_scale)

    def _on_chair(self, client: viser.ClientHandle | None) -> None:
        self._on_automatic_or_number(client, self.human_chair, self.chair_height, "Set chair",
                                     self.app.state.set_chair_height)

    def _on_automatic_or_number(self, client: viser.ClientHandle | None, automatic: viser.GuiCheckboxHandle,
                                number: viser.GuiNumberHandle, action: str, setter) -> None:
        """A setting that is either derived (the checkbox) or the number typed beside it."""
        if self._syncing:
            return
        number.disabled = bool(automatic.value)
        value = None if automatic.value else float(number.value)
        self._apply(client, action, lambda: setter(value))

    def _apply(self, client: viser.ClientHandle | None, action: str, change) -> None:
        def run() -> None:
            change()
            self.app.set_status(f"{action.lower()}: alignment rebuilt")
            self.app.refresh_all()

        self.app.guarded(action, run, client)

    def _on_link(self, client: viser.ClientHandle | None) -> None:
        label, link = self.link_marker.value, self.link_choice.value
        if self._syncing or label == NO_MARKER or self.app.state.marker_links().get(label) == link:
            return
        self._apply(client, f"Link {label}", lambda: self.app.state.set_marker_link(label, link))

    def _show_link(self) -> None:
        """The link picker shows the picked marker's link."""
        link = self.app.state.marker_links().get(self.link_marker.value)
        if link is not None and link in self.link_choice.options:
            was, self._syncing = self._syncing, True
            try:
                self.link_choice.value = link
            finally:
                self._syncing = was

    def _sync_links(self) -> None:
        state = self.app.state
        links = state.marker_links()
        markers = tuple(sorted(links)) or (NO_MARKER,)
        if tuple(self.link_marker.options) != markers:
            self.link_marker.options = markers
            self.link_marker.value = markers[0]
        options = tuple(state.robot_links()) or (NO_MARKER,)
        if tuple(self.link_choice.options) != options:
            self.link_choice.options = options
        self._show_link()
        moved = state.alignment_settings.marker_links
        self.link_note.content = ("_every marker on its default link_" if not moved else
                                  "Moved: " + ", ".join(f"**{m}** → {l}" for m, l in sorted(moved.items())))

    def refresh(self) -> None:
        state = self.app.state
        self._syncing = True
        try:
            a, s = state.alignment, state.alignment_settings
            if a is None:
                self.info.content = "_not aligned yet_"
            else:
                frame = getattr(a, "sitting_frame", s.sitting_frame)
                how = "automatic" if s.sitting_frame is None else "chosen"
                scale = float(getattr(a, "scale", s.scale or 1.0))
                seat = "the human's, scaled" if s.chair_height_m is None else "set here"
                self.info.content = (f"Sitting frame **{frame}** ({how}) · scale **{scale:.3f}** · "
                                     f"heading **{math.degrees(getattr(a, 'heading_rad', s.heading_rad)):.0f}°** · "
                                     f"seat **{state.posture.seat_height_m:.3f} m** ({seat})")
                if s.scale is None:
                    self.scale.value = round(scale, 3)
            self.auto_scale.value = s.scale is None
            self.scale.disabled = s.scale is None
            self.human_chair.value = s.chair_height_m is None
            self.chair_height.disabled = s.chair_height_m is None
            self.chair_height.value = round(float(state.posture.seat_height_m), 3)
            self.heading.value = round(math.degrees(s.heading_rad))
            self._sync_links()
        finally:
            self._syncing = False
