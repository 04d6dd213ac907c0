"""Batch: every rise of the built-in or uploaded recordings through the three arms (as
`sts-studio batch`), in the background, as a table of feasibility, time scale and outcome. Each
rise has a button that opens it in the studio."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import viser

from solvers.errors import InputError
from studio.state import CLIPS_DIR
from studio.words import capitalised

if TYPE_CHECKING:
    from studio.app import Studio

SOURCES = ("built-in clips", "uploaded recordings")


class BatchPanel:
    def __init__(self, app: Studio) -> None:
        self.app = app
        gui = app.server.gui
        self.source = gui.add_dropdown("Recordings", SOURCES, initial_value=SOURCES[0],
                                       hint="what to run; upload real recordings in the Clip tab first")
        self.run = gui.add_button("Run batch", icon=viser.Icon.TABLE, color="blue",
                                  hint="each rise planned and simulated with identified, CAD and markers-only")
        self.table = gui.add_markdown("_no batch run yet_")
        self.open_folder = gui.add_folder("Open a rise")
        self.open_buttons: list[viser.GuiButtonHandle] = []
        self._shown_rows: int | None = None
        self.run.on_click(lambda e: self.app.guarded("Run batch", lambda: self._run(e.client), e.client))

    def _paths(self) -> list[Path]:
        if self.source.value == SOURCES[0]:
            return [CLIPS_DIR]
        ups = sorted(p for p in self.app.state.uploaded if p.suffix.lower() in (".c3d", ".trc"))
        if not ups:
            raise InputError("no uploaded .c3d/.trc recordings yet: upload one in the Clip tab")
        return ups

    def _run(self, client: viser.ClientHandle | None) -> None:
        paths = self._paths()

        def work(progress, cancel) -> list[dict]:
            return self.app.state.run_batch(paths, progress, cancel)

        def done(rows: Any, error: BaseException | None) -> None:
            if rows is None or error is not None:
                return
            n = len({(r["clip"], r["rise"]) for r in rows})
            self.app.set_status(f"batch finished: {n} rises")
            self.app.notify(None, "Batch finished", f"{n} rises, {len(rows)} runs", "ok")

        self.app.run_job("Running batch", work, client, done)

    def _open(self, clip: str, rise: int | None, client: viser.ClientHandle | None) -> None:
        path = Path(clip)
        mot = path.with_suffix(".mot") if path.suffix.lower() == ".trc" and path.with_suffix(".mot").is_file() \
            else None
        state = self.app.state
        self.app.open_clip(state.check_path(path), client, mot_path=state.check_path(mot) if mot else None,
                           rise_index=rise)

    def refresh(self) -> None:
        rows = self.app.state.batch_rows
        if not rows:
            self.table.content = "_no batch run yet_"
            return
        if self._shown_rows == id(rows):
            return
        self._shown_rows = id(rows)
        lines = ["| rise | arm | plan | time scale | outcome |", "|---|---|---|---|---|"]
        for r in rows:
            name = Path(r["clip"]).name + ("" if r["rise"] is None else f" · rise {r['rise']}")
            if r.get("error"):
                lines.append(f"| {name} | {r.get('mass_model') or '–'} | error | – | {r['error']} |")
                continue
            plan = "feasible" if r.get("feasible") else ("no plan" if r.get("mass_model") == "markers"
                                                         else "infeasible")
            ts = r.get("time_scale")
            outcome = r.get("outcome") or "–"  # the simulation's headline, set on every row that ran
            lines.append(f"| {name} | {r['mass_model']} | {capitalised(plan)} | "
                         f"{'–' if ts is None else f'{ts:.2f}x'} | {outcome} |")
        self.table.content = "\n".join(lines)
        for b in self.open_buttons:
            b.remove()
        self.open_buttons = []
        seen: list[tuple[str, int | None]] = []
        for r in rows:
            key = (r["clip"], r["rise"])
            if key in seen or r.get("error"):
                continue
            seen.append(key)
            label = f"Open {Path(key[0]).name}" + ("" if key[1] is None else f" rise {key[1]}")
            with self.open_folder:
                b = self.app.server.gui.add_button(label, icon=viser.Icon.FOLDER_OPEN)
            b.on_click(lambda e, k=key: self.app.guarded("Open rise", lambda: self._open(k[0], k[1], e.client),
                                                           e.client))
            self.open_buttons.append(b)
