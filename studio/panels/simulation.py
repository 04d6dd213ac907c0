"""Simulation: Send to MuJoCo (PD playback in the background), the outcome, and the paper's
figures: COM and COP x against time (fig. 6) and the sagittal COM path for the identified and CAD
estimates (fig. 7)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import viser
from viser import uplot

from solvers.settings import SimSettings
from solvers.sim.outcome import SATURATED_FRACTION, sim_outcome
from studio.debounce import Debouncer
from studio.panels import ranges
from studio.words import capitalised

if TYPE_CHECKING:
    from studio.panels.host import PanelHost

NO_DATA = (np.zeros(2),) * 8
SIM_PLACE_LABELS = {"beside": "beside the plan", "overlaid": "on the plan", "hidden": "hidden"}
CONTROLLER_LABELS = {"pd": "joint PD", "id": "whole-body inverse dynamics"}
# The simulation's switches: a SimSettings field -> the controller it acts on (None: both), its
# label and hint. Under the other controller a switch changes nothing, so it is greyed out there.
SWITCHES: dict[str, tuple[str | None, str, str]] = {
    "sole_limited_ankles": (
        "pd", "Sole-limited ankles",
        "joint PD: the ankle pitch and roll drives saturate at the torque the loaded sole under them "
        "can carry with its COP inside the edge, as the foot force sensors read it; off plays the "
        "paper's plain PD"),
    "perfect_state": (
        "id", "Perfect base state",
        "inverse dynamics: read the base pose and velocity from the simulator instead of estimating "
        "them from leg kinematics and the IMU"),
    "chair_fixed": (
        None, "Chair fixed to the floor",
        "the chair is part of the floor; off makes it a free body standing on the floor, which the "
        "robot can push back or tip as it leans on the seat"),
}


def _switch_off(controller: str | None, settings: SimSettings) -> bool:
    """A switch is greyed out under the controller it does not act on."""
    return controller is not None and settings.controller != controller


class SimulationPanel:
    def __init__(self, app: PanelHost) -> None:
        self.app = app
        gui = app.server.gui
        self.send = gui.add_button("Send to MuJoCo", icon=viser.Icon.SEND, color="blue",
                                   hint="joint PD playback of the solved trajectory on the true robot")
        self.outcome = gui.add_markdown("_not simulated yet_")
        settings = app.state.sim_settings
        self._syncing = False
        with gui.add_folder("Robot controller", expand_by_default=False):
            self.controller = gui.add_dropdown(
                "Controller", tuple(CONTROLLER_LABELS.values()),
                initial_value=CONTROLLER_LABELS[settings.controller],
                hint="joint PD on the plan's joints, or whole-body inverse dynamics (a QP on the "
                     "planner's mass model, base state estimated from leg kinematics and an IMU)")
            self.switches = {name: gui.add_checkbox(label, bool(getattr(settings, name)),
                                                    disabled=_switch_off(controller, settings),
                                                    **ranges.checkbox(SimSettings, name, hint))
                             for name, (controller, label, hint) in SWITCHES.items()}
            self.gain = gui.add_number(
                "Gain scale", float(settings.gain_scale), **ranges.number_box(SimSettings, "gain_scale", 0.05),
                hint="multiplies every joint's kp and kv; the verdict's PD replay plays it too")
            self.delay = gui.add_number(
                "Actuation delay (ms)", float(settings.delay_ms), **ranges.number_box(SimSettings, "delay_ms", 0.5),
                hint="the PD torque applied now was computed this long ago (a real robot's bus)")
            self.noise = gui.add_number(
                "Sensor noise", float(settings.noise), **ranges.number_box(SimSettings, "noise", 0.1),
                hint="scales white noise on the joint angles and velocities the controller reads: 1 is "
                     "an encoder std of 1e-3 rad and a velocity std of 2e-2 rad/s; 0 reads them exactly")
            self.seed = gui.add_number(
                "Noise seed", int(settings.seed), **ranges.number_box(SimSettings, "seed", 1),
                hint="the noise's random generator: the same seed plays the same noise again")
            self.hold = gui.add_number(
                "Standing hold (s)", float(settings.hold_s), **ranges.number_box(SimSettings, "hold_s", 0.5),
                hint="how long the simulation runs on after the clip's last frame, holding that pose: "
                     "long enough to see whether the robot stays up")
            # Each joint's PD loop judged for the delay (solvers.sim.pd_stability), as typed.
            self.pd_line = gui.add_markdown("")
        self.sim_place = gui.add_dropdown(
            "Simulated robot", tuple(SIM_PLACE_LABELS.values()), initial_value=SIM_PLACE_LABELS["beside"],
            hint="the MuJoCo replay (solid orange) beside the planned robot on its own chair, on top "
                 "of it, or hidden; the timeline runs on past the clip to the simulation's end")
        self.com_plot = _line_plot(
            gui, NO_DATA, "COM and COP x (m) against simulated time (s)", 0.9,
            (uplot.Series(label="t (s)"),
             uplot.Series(label="human COM", stroke="#dc2626", width=2),
             uplot.Series(label="planned COM", stroke="#16a34a", width=2),
             uplot.Series(label="simulated COM", stroke="#2563eb", width=2),
             uplot.Series(label="foot COP", stroke="#64748b", width=1),
             uplot.Series(label="heel", stroke="#1e40af", dash=(6.0, 4.0), width=1),
             uplot.Series(label="toe", stroke="#1e40af", dash=(2.0, 3.0), width=1),
             uplot.Series(label="seat-off", stroke="#0f172a", width=0,
                          points=uplot.Series_Points(show=True, size=10.0, fill="#0f172a"))))
        self.com_caption = gui.add_markdown(
            "_Fig. 6: x is forward. The foot COP runs along the heel or toe line (dashed) when the "
            "feet are about to roll: it cannot leave the feet, so it rides their edge._")
        self.path_plot = _line_plot(
            gui, (np.zeros(2), np.zeros(2), np.zeros(2)), "Sagittal COM path, z against x (m)", 1.0,
            (uplot.Series(label="COM x (m)"),
             uplot.Series(label="identified", stroke="#2563eb", width=2, spanGaps=True),
             uplot.Series(label="CAD", stroke="#f97316", width=2, spanGaps=True)))
        self.path_caption = gui.add_markdown(
            "_Fig. 7: the simulated robot's COM as the identified (blue) and the CAD (orange) mass "
            "models compute it from the same joint angles._")
        self.torque_plot = _line_plot(
            gui, (np.zeros(2),) * (TORQUE_SERIES + 2), "Drive torque over its limit against time (s)", 1.4,
            _torque_series([""] * TORQUE_SERIES))
        self.torque_caption = gui.add_markdown("")
        self.send.on_click(lambda e: self._send(e.client))
        self.sim_place.on_update(lambda e: self._set_place())
        # Typed numbers apply once the typing stops: "0.75" passes through "0" on its way.
        self._typing = Debouncer(0.6)
        self.gain.on_update(lambda e: self._syncing or self._typing.call(lambda: self._set_controller(
            e.client, "Gain scale", gain_scale=float(self.gain.value))))
        self.delay.on_update(lambda e: self._syncing or self._typing.call(lambda: self._set_controller(
            e.client, "Actuation delay", delay_ms=float(self.delay.value))))
        self.controller.on_update(lambda e: self._syncing or self._set_controller(
            e.client, "Controller", controller=next(k for k, v in CONTROLLER_LABELS.items()
                                                    if v == self.controller.value)))
        self.hold.on_update(lambda e: self._syncing or self._typing.call(lambda: self._set_controller(
            e.client, "Standing hold", hold_s=float(self.hold.value))))
        self.noise.on_update(lambda e: self._syncing or self._typing.call(lambda: self._set_controller(
            e.client, "Sensor noise", noise=float(self.noise.value))))
        self.seed.on_update(lambda e: self._syncing or self._typing.call(lambda: self._set_controller(
            e.client, "Noise seed", seed=_whole(self.seed.value))))
        for name, box in self.switches.items():
            box.on_update(lambda e, name=name, box=box: self._syncing or self._set_controller(
                e.client, SWITCHES[name][1], **{name: bool(box.value)}))

    def _set_controller(self, client: viser.ClientHandle | None, what: str, **changes: float | str | bool
                        ) -> None:
        if self.app.guarded(what, lambda: self.app.state.set_sim_controller(**changes), client) is not None:
            self.app.refresh_all()  # the IK verdict says it is stale
        else:
            self._sync_controller()  # refused: show the settings as they are

    def _set_place(self) -> None:
        place = next(k for k, v in SIM_PLACE_LABELS.items() if v == self.sim_place.value)
        self.app.scene.set_sim_place(place)
        self.app.redraw()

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
            o = sim_outcome(state.sim_summary, state.sim_traces)
            kind = {"stood": "ok", "fell": "error"}.get(o.kind, "warn")
            self.app.notify(None, f"Simulation: {o.headline}", "; ".join(o.details), kind)
            self.app.timeline.reset_range(keep_frame=True)
            self.app.set_status(f"simulated: {o.headline.lower()} · press Play to watch it to the end "
                                f"({state.sim_end_s() or 0:.2f} s simulated)")

        self.app.run_job("Simulating", state.simulate, client, done)

    def _sync_controller(self) -> None:
        settings = self.app.state.sim_settings
        self._syncing = True
        try:
            self.controller.value = CONTROLLER_LABELS[settings.controller]
            self.gain.value = float(settings.gain_scale)
            self.delay.value = float(settings.delay_ms)
            self.hold.value = float(settings.hold_s)
            self.noise.value = float(settings.noise)
            self.seed.value = int(settings.seed)
            for name, box in self.switches.items():
                box.value = bool(getattr(settings, name))
                box.disabled = _switch_off(SWITCHES[name][0], settings)
        finally:
            self._syncing = False

    def _refresh_pd_line(self) -> None:
        check = self.app.state.pd_check()
        warning = check.warning()
        self.pd_line.content = (f"⚠ {capitalised(warning)}" if warning else
                                f"_{capitalised(check.margin_words())}._")

    def refresh(self) -> None:
        self._sync_controller()
        self._refresh_pd_line()
        state = self.app.state
        tr, s = state.sim_traces, state.sim_summary
        if not tr or "time_s" not in tr:
            self.outcome.content = "_not simulated yet: solve the clip in the IK tab, then Send to MuJoCo_"
            self.app.scene.set_sim_label("MuJoCo")
            return
        o = sim_outcome(s, tr)
        controller = (s or {}).get("controller")
        played = "" if controller is None else f" · joint PD: {controller or 'the default'}"
        # A run of another gain or delay than the Sim tab's now: its outcome is not this controller's.
        stale = state.simulation_stale
        self.outcome.content = (f"### {o.headline}\n" + "".join(f"- {d}\n" for d in o.details) +
                                f"\nIK mass model: {state.ik_settings.mass_model} · simulated "
                                f"{float((s or {}).get('duration_s') or 0):.2f} s on the true robot"
                                f"{played}" + ("\n\n**the robot controller changed since this run: "
                                               "press Send to MuJoCo again**" if stale else ""))
        self.app.scene.set_sim_label(f"MuJoCo: {o.headline}")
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
        poly = state.support_polygon
        heel = np.full_like(t, np.nan if poly is None else float(np.min(poly[:, 0])))
        toe = np.full_like(t, np.nan if poly is None else float(np.max(poly[:, 0])))
        data = (t, human, planned, sim, x_of("cop_m"), heel, toe, seat)
        # An explicit x range: after the expand button uPlot kept an auto range of older data.
        self.com_plot.scales = {**y_range(data[1:]), "x": x_range(t)}
        self.com_plot.data = data
        paths = _sagittal_paths(tr.get("com_fk_identified_m"), tr.get("com_fk_cad_m"))
        self.path_plot.scales = {**y_range(paths[1:]), "x": x_range(paths[0])}
        self.path_plot.data = paths
        self._refresh_torques(tr)

    def _refresh_torques(self, tr: dict) -> None:
        """The drives nearest their limits, |torque| / limit against time, the limit at 1."""
        t = np.asarray(tr.get("torque_time_s", np.zeros(0)), float)
        ratio = np.asarray(tr.get("torque_over_limit", np.zeros((0, 0))), float)
        names = [str(n) for n in tr.get("actuator_names", [])]
        if t.size < 2 or ratio.ndim != 2 or ratio.shape != (t.size, len(names)):
            self.torque_plot.data = (np.zeros(2),) * (TORQUE_SERIES + 2)
            self.torque_caption.content = "_no drive torques recorded in this run_"
            return
        top = [int(i) for i in np.argsort(-ratio.max(axis=0))[:TORQUE_SERIES]]
        labels = [names[i] for i in top] + [""] * (TORQUE_SERIES - len(top))
        columns = [ratio[:, i] for i in top] + [np.full_like(t, np.nan)] * (TORQUE_SERIES - len(top))
        self.torque_plot.series = _torque_series(labels)
        self.torque_plot.scales = {"x": x_range(t), "y": uplot.Scale(auto=False, range=(0.0, 1.1))}
        self.torque_plot.data = (t, *columns, np.ones_like(t))
        # The share of the run's windows in which a drive reached its limit.
        at_limit = {names[i]: float(np.mean(ratio[:, i] >= SATURATED_FRACTION)) for i in top}
        saturated = [f"{name} {100 * share:.0f} %" for name, share in at_limit.items() if share > 0]
        self.torque_caption.content = (
            f"_The {len(top)} drives that come nearest their limit; at 1 (dashed) a drive saturates. "
            + (f"At the limit for part of the run: {', '.join(saturated)}._" if saturated
               else "None reaches its limit._"))


# How many drives the torque plot shows (the ones nearest their limits).
TORQUE_SERIES = 6
TORQUE_COLOURS = ("#dc2626", "#2563eb", "#16a34a", "#f97316", "#9333ea", "#0891b2")


def _torque_series(labels: list[str]) -> tuple:
    return (uplot.Series(label="t (s)"),
            *(uplot.Series(label=label or " ", stroke=colour, width=2)
              for label, colour in zip(labels, TORQUE_COLOURS)),
            uplot.Series(label="limit", stroke="#0f172a", dash=(6.0, 4.0), width=1))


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


def _line_plot(gui, data: tuple, title: str, aspect: float, series: tuple) -> Any:
    """A uPlot with numeric (not time) axes that scale to the data, and its legend shown."""
    return gui.add_uplot(data=data, series=series, title=title,
                         scales={"x": uplot.Scale(time=False, auto=True), "y": uplot.Scale(auto=True)},
                         legend=uplot.Legend(show=True), aspect=aspect)


def _whole(value: float) -> int | float:
    """A typed seed as an int when it is a whole number; anything else goes to the settings' rule
    as typed, which refuses it with its bounds."""
    v = float(value)
    return int(v) if v.is_integer() else v
