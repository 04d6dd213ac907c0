"""Robot model: which robot the session is on (the picker rebuilds the alignment, IK and scene on
it), which mass model the IK plans with (CAD or identified; the true one is MuJoCo's and
shown for comparison), the identification figures, and re-running the identification."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import viser

if TYPE_CHECKING:
    from studio.panels.host import PanelHost


class RobotModelPanel:
    def __init__(self, app: PanelHost) -> None:
        self.app = app
        self._syncing = False
        gui = app.server.gui
        from solvers.robot.registry import robot_ids

        self.robot = gui.add_dropdown("Robot", robot_ids(), initial_value=app.state.desc.robot_id,
                                      hint="switching rebuilds the chair, alignment and IK on that robot; "
                                      "the clip stays open, solved results are cleared")
        self.robot_text = gui.add_markdown(self._robot_line())
        self.robot.on_update(lambda e: self._set_robot(e.client))
        self.mass_model = gui.add_dropdown("IK mass model", ("identified", "cad"),
                                           initial_value=app.state.ik_settings.mass_model,
                                           hint="the IK's COM model; MuJoCo always simulates the true robot")
        self.masses = gui.add_markdown(self._mass_table(app.state.identification_summary()))
        self.figures = gui.add_markdown("_identification figures appear after a run_")
        self.rerun = gui.add_button("Re-run identification", icon=viser.Icon.REFRESH)
        self.mass_model.on_update(lambda e: self._set_model(e.client))
        self.rerun.on_click(lambda e: self._identify(e.client))

    def _mass_table(self, ident: dict | None = None) -> str:
        spec = self.app.state.desc.spec_factory() if self.app.state.desc.spec_factory else None
        cad = f"{spec.total_mass('cad'):.1f}" if spec else "?"
        true = f"{spec.total_mass('true'):.1f}" if spec else "?"
        identified = ident.get("total_mass_identified_kg") if ident else None
        idm = f"{identified:.1f}" if isinstance(identified, (int, float)) else "run the identification"
        return ("| model | mass (kg) | used by |\n|---|---|---|\n"
                f"| CAD | {cad} | IK (ablation) |\n| identified | {idm} | IK (default) |\n"
                f"| true | {true} | MuJoCo |")

    def _robot_line(self) -> str:
        st = self.app.state
        return f"**Robot:** {st.robot_summary()}, {len(st.desc.landmark_to_link)} marker links"

    def _set_robot(self, client: viser.ClientHandle | None) -> None:
        if self._syncing or self.robot.value == self.app.state.desc.robot_id:
            return
        if self.app.switch_robot(str(self.robot.value), client) is None:
            self.refresh()  # busy: the picker goes back to the robot the session is on

    def _set_model(self, client: viser.ClientHandle | None) -> None:
        if self._syncing:
            return

        def run() -> None:
            self.app.state.set_mass_model(self.mass_model.value)
            self.app.set_status(f"IK mass model: {self.mass_model.value}; solve the clip again")
            self.app.refresh_all()

        self.app.guarded("Mass model", run, client)

    def _identify(self, client: viser.ClientHandle | None) -> None:
        def done(result: Any, error: BaseException | None) -> None:
            if result is None or error is not None:
                return
            s = self.app.state.identification_summary() or {}
            rms = s.get("rms_identified_m")
            body = f"COP RMS {100 * rms:.2f} cm (identified)" if isinstance(rms, (int, float)) else "done"
            # The shipped model is tracked; a studio run lives in the user area (see StudioState.identify).
            body += f"; the IK now plans with sessions/user/robots/{self.app.state.desc.robot_id}/ " \
                    "(shipped model unchanged; `sts-studio identify` updates it)"
            self.app.notify(None, "Identification finished", body, "ok")
            self.app.set_status("identification finished")

        self.app.run_job("Identifying", self.app.state.identify, client, done)

    def refresh(self) -> None:
        self._syncing = True
        try:
            self.robot.value = self.app.state.desc.robot_id
            self.robot_text.content = self._robot_line()
            self.mass_model.value = self.app.state.ik_settings.mass_model
        finally:
            self._syncing = False
        s = self.app.state.identification_summary()
        self.masses.content = self._mass_table(s)
        self.figures.content = _figures_table(s) if s else "_identification figures appear after a run_"


FIGURES = (
    ("rms_identified_m", "COP RMS, identified (held-out)", "cm"),
    ("rms_cad_m", "COP RMS, CAD (held-out)", "cm"),
    ("com_error_vs_truth_m", "COM error vs truth", "cm"),
    ("n_postures", "static postures", ""),
    ("n_eval", "held out for validation", ""),
    ("regressor_rank", "regressor rank", ""),
)


def _figures_table(s: dict) -> str:
    rows = []
    for key, name, unit in FIGURES:
        v = s.get(key)
        if isinstance(v, (int, float)):
            rows.append(f"| {name} | {100 * v:.2f} cm |" if unit == "cm" else f"| {name} | {v} |")
    return "**Identification (paper sec. II)**\n\n| figure | value |\n|---|---|\n" + "\n".join(rows)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
