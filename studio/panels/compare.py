"""Compare: the paper's ablation on this rise. Identified COM, CAD COM and markers-only are each
planned and simulated (in the background, with progress and Cancel) and drawn as three robots side
by side over the same timeline, each labelled with what happened to it."""
from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import viser

from solvers.sim.outcome import sim_outcome
from studio.words import ARM_LABELS, capitalised

if TYPE_CHECKING:
    from studio.panels.host import PanelHost

SHORT = {"identified": "identified", "cad": "CAD", "markers": "markers only"}
ARM_COLOUR_NAME = {"identified": "blue", "cad": "orange", "markers": "purple"}


class ComparePanel:
    def __init__(self, app: PanelHost) -> None:
        self.app = app
        self.elapsed_s: float | None = None
        gui = app.server.gui
        self.intro = gui.add_markdown(
            "Plans and simulates this rise three ways, as `sts-studio batch` does: with the "
            "**identified** mass model, with the **CAD** one, and with **markers only** (COM task off). "
            "The identified plan's time scale is used for all three, and the Sim tab's controller "
            "(gain, delay, hold) plays them.")
        self.run = gui.add_button("Compare identified / CAD / markers-only", icon=viser.Icon.LAYOUT_COLUMNS,
                                  color="blue")
        self.show = gui.add_checkbox("Show the three robots", True,
                                     hint="beside the planned robot, one per arm, labelled with its outcome")
        self.table = gui.add_markdown("_not compared yet_")
        self.run.on_click(lambda e: self._compare(e.client))
        self.show.on_update(lambda e: self._show())

    def _show(self) -> None:
        show = bool(self.show.value)
        self.app.scene.set_show_compare(show)
        self.app.redraw()
        state = self.app.state
        if show and state.compare_arms:
            self._frame_all()
        else:
            self._frame_default()

    def _frame_default(self) -> None:
        from studio.server import CAMERA_LOOK_AT, CAMERA_POSITION

        self._set_cameras(CAMERA_LOOK_AT, CAMERA_POSITION)

    def _set_cameras(self, look_at: tuple[float, float, float], position: tuple[float, float, float]) -> None:
        for client in list(self.app.server.get_clients().values()):
            try:
                with client.atomic():
                    client.camera.look_at = look_at
                    client.camera.position = position
            except Exception:  # noqa: BLE001 - a tab that just closed
                continue

    def _compare(self, client: viser.ClientHandle | None) -> None:
        t0 = time.monotonic()

        def done(result: Any, error: BaseException | None) -> None:
            if result is None or error is not None:
                return
            self.elapsed_s = time.monotonic() - t0
            self.app.timeline.reset_range(keep_frame=True)
            self._frame_all()
            outcomes = "; ".join(f"{ARM_LABELS[a.name]}: {self._headline(a).lower()}" for a in result.values())
            self.app.set_status(f"compared in {self.elapsed_s:.1f} s · {outcomes}")
            self.app.notify(None, "Compare finished", outcomes, "ok")

        self.app.run_job("Comparing", self.app.state.compare, client, done)

    def _frame_all(self) -> None:
        """Pull every tab's camera back so the human, the plan and the three arms are all in view."""
        centre_y = -self.app.scene.gap_m  # from the human at +gap to the last arm at -3 gap
        self._set_cameras((-0.1, centre_y, 0.65), (4.3, centre_y - 1.6, 1.9))

    @staticmethod
    def _headline(arm: Any) -> str:
        if arm.error:
            return f"not run: {arm.error}"
        return sim_outcome(arm.sim_summary, arm.sim_traces).headline

    def refresh(self) -> None:
        state = self.app.state
        arms = state.compare_arms
        self.app.scene.set_compare({n: f"{SHORT[n]}: {self._headline(a)}" for n, a in arms.items()})
        if not arms:
            self.table.content = "_not compared yet (or the clip or alignment changed since)_"
            return
        rows = ["| arm (robot colour) | plan | outcome |", "|---|---|---|"]
        for name, a in arms.items():
            verdict = capitalised(str(a.retarget_summary.get("verdict") or "–"))
            ts = a.retarget_summary.get("time_scale")
            plan = f"{verdict}" + (f" (time scale {ts:.2f}x)" if isinstance(ts, (int, float)) else "")
            o = sim_outcome(a.sim_summary, a.sim_traces) if not a.error else None
            outcome = f"**{o.headline}**" + (f": {o.details[0]}" if o and o.details else "") if o else \
                f"not run: {a.error}"
            rows.append(f"| {ARM_LABELS[name]} ({ARM_COLOUR_NAME.get(name, '')}) | {plan} | {outcome} |")
        played = next((a.sim_summary.get("controller") for a in arms.values() if a.sim_summary), None)
        settings = ""
        if played is not None:
            settings = f"\n\n_Played with the Sim tab's controller: {played or 'the default settings'}_"
            if state.compare_stale:
                settings += "  \n**the Sim tab's settings changed since: compare again**"
        took = f"\n\n_Computed in {self.elapsed_s:.1f} s. Scrub or Play the timeline to watch all three._" \
            if self.elapsed_s is not None else ""
        self.table.content = "\n".join(rows) + settings + took
