"""IK: COM mode, marker weights (per group, with per-marker overrides), iterations, Step / Solve
frame / Solve clip, and the stability preview (planned ZMP against the support polygon)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import viser
from viser import uplot

from solvers.human.landmarks import GROUPS
from solvers.sim.outcome import zmp_excursion
from solvers.settings import COM_MODES, IKSettings
from studio.panels import ranges
from studio.words import frame_problem, plan_verdict, verdict_kind

if TYPE_CHECKING:
    from studio.panels.host import PanelHost


def _cm(x: Any) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{100 * float(x):.2f} cm"


def _mm(x: Any) -> str:
    return "–" if x is None or not np.isfinite(x) else f"{1000 * float(x):.2f} mm"


class IKPanel:
    def __init__(self, app: PanelHost) -> None:
        self.app = app
        self._syncing = False
        gui = app.server.gui
        s = app.state.ik_settings
        self.com_mode = gui.add_dropdown("COM mode", COM_MODES, initial_value=s.com_mode,
                                         hint="3d: track the human COM; sagittal: x and z only; off: markers only")
        self.iterations = gui.add_slider("Iterations / frame", **ranges.slider(IKSettings, "iterations", 1),
                                         initial_value=s.iterations)
        with gui.add_folder("Marker weights"):
            self.weights = {g: gui.add_slider(g.capitalize(), **ranges.slider(IKSettings, "group_weights", 0.1),
                                              initial_value=float(s.group_weights.get(g, 1.0)))
                            for g in GROUPS}
        with gui.add_folder("Per-marker override", expand_by_default=False):
            self.override_marker = gui.add_dropdown("Marker", ("—",))
            self.override_weight = gui.add_slider("Weight", **ranges.slider(IKSettings, "marker_weights", 0.1),
                                                  initial_value=1.0)
            self.override_apply = gui.add_button("Set override")
            self.override_clear = gui.add_button("Clear override", color="gray")
            self.override_list = gui.add_markdown("_no overrides_")
        self.step = gui.add_button("Step", icon=viser.Icon.PLAYER_TRACK_NEXT,
                                   hint="one solver iteration at the current frame")
        self.solve_frame = gui.add_button("Solve frame", icon=viser.Icon.CHECK)
        self.solve_clip = gui.add_button("Solve clip", icon=viser.Icon.PLAYER_SKIP_FORWARD, color="blue")
        self.verdict = gui.add_markdown("_Solve clip to get the feasibility verdict and time scale_")
        self.report = gui.add_markdown("_IK not run yet_")
        with gui.add_folder("Stability preview"):
            self.stability = gui.add_markdown("_solve the clip to preview the planned ZMP_")
            self.zmp_plot = gui.add_uplot(
                data=(np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(2)),
                series=(uplot.Series(label="t (s)"),
                        uplot.Series(label="ZMP x", stroke="#dc2626", width=2),
                        uplot.Series(label="planned COM x", stroke="#16a34a", width=2),
                        uplot.Series(label="heel", stroke="#1e40af", dash=(6.0, 4.0), width=1),
                        uplot.Series(label="toe", stroke="#1e40af", dash=(2.0, 3.0), width=1)),
                title="Planned ZMP vs support polygon (x, m)",
                scales={"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=True)},
                legend=uplot.Legend(show=True), aspect=1.5)

        self.com_mode.on_update(lambda e: self._live(e.client, "COM mode",
                                                     lambda: app.state.set_com_mode(self.com_mode.value)))
        self.iterations.on_update(lambda e: self._syncing or app.guarded(
            "Iterations", lambda: app.state.set_iterations(int(self.iterations.value)), e.client))
        for group, slider in self.weights.items():
            slider.on_update(lambda e, g=group, sl=slider: self._live(
                e.client, f"{g} weight", lambda: app.state.set_weight(g, float(sl.value))))
        self.override_apply.on_click(lambda e: self._live(
            e.client, "Override", lambda: app.state.set_weight(self.override_marker.value,
                                                               float(self.override_weight.value))))
        self.override_clear.on_click(lambda e: self._live(
            e.client, "Clear override", lambda: app.state.clear_marker_weight(self.override_marker.value)))
        self.step.on_click(lambda e: self._live(e.client, "Step", app.state.step))
        self.solve_frame.on_click(lambda e: self._live(e.client, "Solve frame", app.state.solve_frame))
        self.solve_clip.on_click(lambda e: self._solve_clip(e.client))

    # ------------------------------------------------------------------------------------------

    def _live(self, client: viser.ClientHandle | None, action: str, solve) -> None:
        """Run one interactive solve and show its report; the robot redraws at once."""
        if self._syncing:
            return

        def run() -> None:
            report = solve()
            self.app.redraw()
            self._show_report(action, report)
            if getattr(report, "flagged", False):
                self.app.notify(client, f"Frame {report.frame} flagged",
                                frame_problem(report) or "the IK could not meet its hard tasks", "warn")

        self.app.guarded(action, run, client)
        self._refresh_overrides()
        self._refresh_verdict()  # a weight or COM-mode change makes the last Solve clip stale

    def _show_report(self, action: str, report: Any) -> None:
        if report is None:
            return
        lines = [f"**{action}** at frame {getattr(report, 'frame', self.app.state.frame)}"]
        before = getattr(report, "before", None)
        after = report.figures() if hasattr(report, "figures") else getattr(report, "after", None)
        if before is not None and after is not None:
            lines.append(f"COM error {_mm(_get(before, 'com_error_m'))} → **{_mm(_get(after, 'com_error_m'))}**  ")
            lines.append(f"marker RMS {_cm(_get(before, 'marker_rms_m'))} → **{_cm(_get(after, 'marker_rms_m'))}**")
        else:
            lines.append(f"COM error **{_mm(getattr(report, 'com_error_m', None))}** · marker RMS "
                         f"**{_cm(getattr(report, 'marker_rms_m', None))}** · max "
                         f"{_cm(getattr(report, 'marker_max_m', None))}")
        if getattr(report, "replanned", False):
            lines.append("  \non the seat: the COM plan and its seat pass were made again with these "
                         "settings, as Solve clip will")
        elif getattr(report, "seated", False):
            lines.append("  \non the seat: the pose of the COM plan's seat pass")
        if getattr(report, "flagged", False):
            why = frame_problem(report) or "not trustworthy"
            lines.append(f"  \n⚑ flagged: {why}")
        text = "\n".join(lines)
        self.report.content = text
        status = text.replace("**", "").replace("\n", " ").replace("  ", " ")
        self.app.set_status(status)

    def _solve_clip(self, client: viser.ClientHandle | None) -> None:
        state = self.app.state

        def done(result: Any, error: BaseException | None) -> None:
            if result is None or error is not None:
                return
            summary = state.retarget_summary or {}
            n = state.n_frames
            flagged = len(state.flagged_frames())
            rate = summary.get("fps", summary.get("frames_per_s"))
            speed = f" at {rate:.0f} frames/s" if isinstance(rate, (int, float)) else ""
            self.app.set_status(f"solved clip: {n} frames{speed}, {flagged} flagged · next: Send to "
                                "MuJoCo in the Sim tab")
            head, _ = plan_verdict(summary)
            kind = "warn" if flagged or not summary.get("feasible") else "ok"
            self.app.notify(None, "Clip solved", f"{n} frames, {flagged} flagged. {head}", kind)
            for note in state.solve_notes:
                self.app.notify(None, "Note on this solve", note, "warn")

        self.app.run_job("Solving clip", state.solve_clip, client, done)

    def on_frame_changed(self) -> None:
        # The ZMP marker turns red on frames where it is outside the support polygon.
        inside = self._zmp_inside()
        if inside is not None and inside != getattr(self, "_last_inside", None):
            self._last_inside = inside
            self.app.scene.set_zmp_inside(inside)

    # ------------------------------------------------------------------------------------------

    def _refresh_overrides(self) -> None:
        o = self.app.state.ik_settings.marker_weights
        self.override_list.content = (", ".join(f"{k} = {v:g}" for k, v in sorted(o.items()))
                                      if o else "_no overrides_")

    def refresh(self) -> None:
        state = self.app.state
        s = state.ik_settings
        self._syncing = True
        try:
            self.com_mode.value = s.com_mode
            self.iterations.value = int(s.iterations)
            for g, slider in self.weights.items():
                slider.value = float(s.group_weights.get(g, 1.0))
            labels = tuple(state.clip.labels) if state.clip is not None else ("—",)
            if tuple(self.override_marker.options) != labels:
                self.override_marker.options = labels
        finally:
            self._syncing = False
        self._refresh_overrides()
        self._refresh_verdict()
        self._refresh_stability()

    def _refresh_verdict(self) -> None:
        state = self.app.state
        head, lines = plan_verdict(state.retarget_summary, state.solve_stale)
        notes = "".join(f"\n- ⚠ {n}" for n in state.solve_notes)
        if head:
            self.verdict.content = f"### {head}\n" + "  \n".join(lines) + notes
        else:
            self.verdict.content = "_Solve clip to get the feasibility verdict and time scale_"
        if state.last_report is None:
            s = state.retarget_summary
            if s and state.trajectory is not None:
                flagged = len(s.get("flagged_frames") or [])
                self.report.content = (
                    f"**Solve clip**: {s.get('frames', state.n_frames)} frames, {flagged} flagged · "
                    f"hard COM error max {_mm(s.get('com_error_max_m'))} · marker RMS "
                    f"{_cm(s.get('marker_rms_m'))}")
            else:
                self.report.content = ("_No IK result yet. Before Solve clip the robot stays seated; "
                                       "Step / Solve frame try the current frame_")

    def _refresh_stability(self) -> None:
        state = self.app.state
        t = state.trajectory
        poly = state.support_polygon
        zmp = t.zmp_m if t is not None else None
        self.app.scene.draw_stability(poly, zmp, inside=self._zmp_inside())
        if t is None:
            self.app.scene.hide_ik() if state.retargeter is None else None
            self.stability.content = "_solve the clip to preview the planned ZMP_"
            return
        x = np.asarray(t.time_s, float)
        zx = zmp[:, 0] if zmp is not None else np.full_like(x, np.nan)
        heel = np.full_like(x, np.nan if poly is None else float(np.min(poly[:, 0])))
        toe = np.full_like(x, np.nan if poly is None else float(np.max(poly[:, 0])))
        from studio.panels.simulation import y_range

        data = (x, zx, np.asarray(t.com_planned_m[:, 0], float), heel, toe)
        from studio.panels.simulation import x_range

        # An explicit x range: after the expand button uPlot kept the auto range of older data.
        self.zmp_plot.scales = {**y_range(data[1:]), "x": x_range(x)}
        self.zmp_plot.data = data
        self.stability.content = self._stability_text()

    def _stability_text(self) -> str:
        """The planned ZMP from seat-off on, the seat-release window included, in words. With no
        COM plan (COM off) nothing is promised, whatever the margin after the release."""
        state = self.app.state
        t = state.trajectory
        seat = state.seat_off_frame() or 0
        ex = zmp_excursion(t.zmp_m if t is not None else None, state.support_polygon, seat)
        s = state.retarget_summary or {}
        head, _ = plan_verdict(s)
        legend = ("_Plot: planned ZMP x (red) and planned COM x (green) against the heel and toe of "
                  "the feet (dashed blue); outside the dashed lines the feet would roll._")
        if not np.isfinite(ex.worst_m):
            return f"**{head or 'No verdict yet'}**  \n{legend}"
        if ex.worst_m >= 0:
            where = f"the planned multibody ZMP stays at least {_cm(ex.worst_m)} inside the feet from seat-off on"
        else:
            # On the plan's own clock: a plan slowed down has more time per clip frame.
            times = np.asarray(t.time_s, float)
            k = min(int(ex.worst_frame or 0), len(times) - 1)
            tf = float(times[k])
            in_release = tf <= float(times[min(seat, len(times) - 1)]) + state.ik_settings.seat_release_s
            when = ("in the seat-release window, while the seat still carries weight" if in_release
                    else "after the seat release, with the whole weight on the feet")
            where = (f"the planned multibody ZMP leaves the feet by up to {_cm(-ex.worst_m)} after "
                     f"seat-off (worst at frame {ex.worst_frame}, {tf:.2f} s, {when}; "
                     f"{ex.frames_outside} frames outside)")
        angle, edge = s.get("tip_angle_max_rad"), s.get("tip_edge")
        if ex.worst_m < 0 and not s.get("tips_over") and isinstance(angle, float) and angle > 0 and edge:
            deg = np.degrees(angle)
            size = f"at most {deg:.1f}°" if deg >= 0.1 else "less than 0.1°"
            where += f"; there the feet pivot on their {edge} by {size} and land flat again (the tipping check)"
        if verdict_kind(s) == "no_plan":
            where += "; with the COM task off nothing plans the balance, so any stand is luck, not the plan"
        return f"**{head or 'Solved'}**  \n{where[:1].upper() + where[1:]}.  \n{legend}"

    def _zmp_inside(self) -> bool | None:
        m = self.app.state.diagnostics.get("zmp_margin_m")
        f = self.app.state.frame
        if m is None or f >= len(m) or not np.isfinite(m[f]):
            return None
        return bool(m[f] >= 0)


def _get(obj: Any, key: str) -> Any:
    return obj.get(key) if isinstance(obj, dict) else getattr(obj, key, None)
