"""Simulation: Send to MuJoCo (PD playback in the background), the outcome, and the paper's
figures: COM and COP x against time (fig. 6) and the sagittal COM path for the identified and CAD
estimates (fig. 7)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import viser
from viser import uplot

if TYPE_CHECKING:
    from studio.app import Studio

NO_DATA = (np.zeros(2),) * 6


class SimulationPanel:
    def __init__(self, app: Studio) -> None:
        self.app = app
        gui = app.server.gui
        self.send = gui.add_button("Send to MuJoCo", icon=viser.Icon.SEND, color="blue",
                                   hint="joint PD playback of the solved trajectory on the true robot")
        self.outcome = gui.add_markdown("_not simulated yet_")
        self.com_plot = gui.add_uplot(
            data=NO_DATA,
            series=(uplot.Series(label="t (s)"),
                    uplot.Series(label="human COM", stroke="#dc2626", width=2),
                    uplot.Series(label="planned COM", stroke="#16a34a", width=2),
                    uplot.Series(label="simulated COM", stroke="#2563eb", width=2),
                    uplot.Series(label="COP", stroke="#64748b", width=1),
                    uplot.Series(label="seat-off", stroke="#0f172a", width=0,
                                 points=uplot.Series_Points(show=True, size=10.0, fill="#0f172a"))),
            title="COM and COP x (m) against time",
            scales={"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=True)},
            legend=uplot.Legend(show=True), aspect=1.4)
        self.path_plot = gui.add_uplot(
            data=(np.zeros(2), np.zeros(2), np.zeros(2)),
            series=(uplot.Series(label="COM x (m)"),
                    uplot.Series(label="identified", stroke="#2563eb", width=2, spanGaps=True),
                    uplot.Series(label="CAD", stroke="#f97316", width=2, spanGaps=True)),
            title="Sagittal COM path, z against x (m)",
            scales={"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=True)},
            legend=uplot.Legend(show=True), aspect=1.4)
        self.send.on_click(lambda e: self._send(e.client))

    def _send(self, client: viser.ClientHandle | None) -> None:
        state = self.app.state
        if state.trajectory is None:
            if state.results_refused:
                # A loaded session whose saved trajectory was refused (e.g. NaN joints, which would
                # crash MuJoCo): say so, rather than a bare "nothing to simulate".
                msg = f"{state.results_refused}; press Solve clip in the IK tab to recompute it"
                self.app.notify(client, "Cannot send to MuJoCo", msg, "error")
                self.app.set_status(f"cannot send to MuJoCo: {msg}")
            else:
                self.app.notify(client, "Nothing to simulate", "solve the clip first", "warn")
            return

        def done(result: Any, error: BaseException | None) -> None:
            if result is None or error is not None:
                return
            s = state.sim_summary or {}
            if s.get("fell"):
                reason = s.get("fall_reason") or "lost balance"
                self.app.notify(None, "The robot fell", str(reason), "error")
            elif s.get("stood_up"):
                self.app.notify(None, "The robot stood up", _seat_off_text(s), "ok")
            else:
                why = s.get("not_standing_reason") or "not standing and balanced at the end"
                self.app.notify(None, "The robot did not stand up", str(why), "warn")
            self.app.set_status(f"simulated: {_verdict(s)}")

        self.app.run_job("Simulating", state.simulate, client, done)

    def refresh(self) -> None:
        state = self.app.state
        tr, s = state.sim_traces, state.sim_summary
        if not tr or "time_s" not in tr:
            self.outcome.content = "_not simulated yet_"
            return
        self.outcome.content = (f"### {_verdict(s or {})}\n{_seat_off_text(s or {})}"
                                f"{_margin_text(s or {})}  \nIK mass model: {state.ik_settings.mass_model}")
        t = np.asarray(tr["time_s"], float)

        def x_of(key: str) -> np.ndarray:
            v = tr.get(key)
            return np.asarray(v, float)[:, 0] if v is not None and len(v) == len(t) else np.full_like(t, np.nan)

        planned = human = np.full_like(t, np.nan)
        traj = state.trajectory
        if traj is not None:
            planned = np.interp(t, traj.time_s, traj.com_planned_m[:, 0], left=np.nan, right=np.nan)
            if state.human is not None and state.alignment is not None:
                hc = np.asarray(state.alignment.human_to_robot(state.human.com_m), float)
                ht = np.arange(len(hc)) / state.rate_hz
                human = np.interp(t, ht, hc[:, 0], left=np.nan, right=np.nan)
        sim = x_of("com_true_m")
        seat = np.full_like(t, np.nan)
        seat_off = (s or {}).get("seat_off_s")
        if isinstance(seat_off, (int, float)) and np.isfinite(seat_off) and len(t):
            i = int(np.clip(np.searchsorted(t, seat_off), 0, len(t) - 1))
            seat[i] = sim[i]
        data = (t, human, planned, sim, x_of("cop_m"), seat)
        self.com_plot.scales = y_range(data[1:])
        self.com_plot.data = data
        paths = _sagittal_paths(tr.get("com_fk_identified_m"), tr.get("com_fk_cad_m"))
        self.path_plot.scales = {**y_range(paths[1:]), "x": x_range(paths[0])}
        self.path_plot.data = paths


def x_range(x: np.ndarray) -> uplot.Scale:
    finite = np.asarray(x, float)[np.isfinite(x)]
    lo, hi = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    pad = max(0.03 * (hi - lo), 0.005)
    return uplot.Scale(time=False, auto=False, range=(lo - pad, hi + pad))


def y_range(series: tuple[np.ndarray, ...]) -> dict[str, uplot.Scale]:
    """Explicit axis ranges: uPlot's auto-range breaks on the NaN gaps these traces have."""
    finite = [np.asarray(s, float)[np.isfinite(s)] for s in series]
    values = np.concatenate([f for f in finite if f.size] or [np.zeros(1)])
    lo, hi = float(values.min()), float(values.max())
    pad = max(0.05 * (hi - lo), 0.01)
    return {"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=False, range=(lo - pad, hi + pad))}


def _sagittal_paths(ident: Any, cad: Any) -> tuple[np.ndarray, ...]:
    """Both COM paths (x, z) on one shared x array: the identified path, a break, then the CAD one.

    The x values are left in time order, not sorted, so each curve is drawn as the path it is;
    the plot's x range is therefore given explicitly (see ``x_range``).
    """
    if ident is None or cad is None:
        return (np.zeros(2), np.zeros(2), np.zeros(2))
    a, b = np.asarray(ident, float)[:, [0, 2]], np.asarray(cad, float)[:, [0, 2]]
    # A few hundred points per path are plenty for a plot and keep the message small.
    a, b = a[:: max(1, len(a) // 400)], b[:: max(1, len(b) // 400)]
    gap = np.array([np.nan])
    x = np.concatenate([a[:, 0], a[-1:, 0], b[:, 0]])
    za = np.concatenate([a[:, 1], gap, np.full(len(b), np.nan)])
    zb = np.concatenate([np.full(len(a), np.nan), gap, b[:, 1]])
    return (x, za, zb)


def _verdict(s: dict) -> str:
    if s.get("stood_up"):
        return "stood_up"
    if s.get("fell"):
        return f"fell ({s.get('fall_reason') or 'lost balance'})"
    return "did not stand up"


def _seat_off_text(s: dict) -> str:
    v = s.get("seat_off_s")
    return f"seat-off at {v:.2f} s" if isinstance(v, (int, float)) else "no seat-off"


def _margin_text(s: dict) -> str:
    v = s.get("min_margin_m")
    return f" · minimum margin {100 * v:.1f} cm" if isinstance(v, (int, float)) else ""
