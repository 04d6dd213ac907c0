"""Batch: every rise of the built-in or uploaded recordings through the three arms (as
`sts-studio batch`), in the background, written to a results table in sessions/batches/ as each
rise finishes; or a results table that `sts-studio batch --out` wrote, opened from sessions/ or
assets/. The rows show sorted and filtered by outcome, and each rise has a button that opens it."""
from __future__ import annotations

import datetime as _dt
from pathlib import Path
from typing import TYPE_CHECKING, Any

import viser

from solvers.errors import InputError
from studio.state import CLIPS_DIR, SESSIONS_DIR
from studio.words import capitalised

if TYPE_CHECKING:
    from studio.panels.host import PanelHost

SOURCES = ("built-in clips", "uploaded recordings")
BATCHES_DIR = SESSIONS_DIR / "batches"
SHOW = ("all rows", "stood up", "did not stand up", "errors")
SORT = ("table order", "clip", "outcome", "planned margin", "time scale")
# A table of thousands of rows is for the file, not the page: the page shows the first ones.
MAX_SHOWN_ROWS = 200
MAX_OPEN_BUTTONS = 40


def shown_rows(rows: list[dict], show: str, sort: str) -> list[dict]:
    """The rows the table shows: filtered by ``show`` (one of SHOW), ordered by ``sort`` (SORT)."""
    keep = {
        SHOW[0]: lambda r: True,
        SHOW[1]: lambda r: r.get("error") is None and r.get("stood_up") is True,
        SHOW[2]: lambda r: r.get("error") is None and r.get("stood_up") is not True,
        SHOW[3]: lambda r: r.get("error") is not None,
    }[show]
    out = [r for r in rows if keep(r)]
    key = {
        SORT[1]: lambda r: (Path(str(r.get("clip"))).name, r.get("rise") or 0, str(r.get("mass_model"))),
        SORT[2]: lambda r: (str(r.get("outcome") or "~" + str(r.get("error") or "")),),
        # Smallest margin first: the rises closest to failing are the ones to look at.
        SORT[3]: lambda r: (r.get("planned_margin_min_m") is None, r.get("planned_margin_min_m") or 0.0),
        SORT[4]: lambda r: (r.get("time_scale") is None, -(r.get("time_scale") or 0.0)),
    }.get(sort)
    return sorted(out, key=key) if key is not None else out


def markdown_table(rows: list[dict]) -> str:
    lines = ["| rise | arm | setting | plan | margin | time scale | outcome |", "|---|---|---|---|---|---|---|"]
    for r in rows[:MAX_SHOWN_ROWS]:
        name = Path(str(r["clip"])).name + ("" if r.get("rise") is None else f" · rise {r['rise']}")
        setting = r.get("setting") or "defaults"
        if r.get("error"):
            lines.append(f"| {name} | {r.get('mass_model') or '–'} | {setting} | error | – | – | {r['error']} |")
            continue
        plan = "feasible" if r.get("feasible") else ("no plan" if r.get("mass_model") == "markers"
                                                     else "infeasible")
        ts, margin = r.get("time_scale"), r.get("planned_margin_min_m")
        outcome = r.get("outcome") or "–"  # the simulation's headline, set on every row that ran
        lines.append(f"| {name} | {r['mass_model']} | {setting} | {capitalised(plan)} | "
                     f"{'–' if margin is None else f'{100 * margin:+.1f} cm'} | "
                     f"{'–' if ts is None else f'{ts:.2f}x'} | {outcome} |")
    if len(rows) > MAX_SHOWN_ROWS:
        lines.append(f"\n_{len(rows) - MAX_SHOWN_ROWS} more rows in the file_")
    return "\n".join(lines)


class BatchPanel:
    def __init__(self, app: PanelHost) -> None:
        self.app = app
        gui = app.server.gui
        self.source = gui.add_dropdown("Recordings", SOURCES, initial_value=SOURCES[0],
                                       hint="what to run; upload real recordings in the Clip tab first")
        self.run = gui.add_button("Run batch", icon=viser.Icon.TABLE, color="blue",
                                  hint="each rise planned and simulated with identified, CAD and markers-only, "
                                       "under the Sim tab's controller; the rows go to a results table in "
                                       "sessions/batches/ as each finishes")
        self.results_path = gui.add_text("Results table", initial_value="sessions/batches/",
                                         hint="a .parquet or .jsonl written by sts-studio batch --out, "
                                              "under sessions/ or assets/")
        self.open_results = gui.add_button("Open results", icon=viser.Icon.FOLDER_OPEN)
        self.show = gui.add_dropdown("Show", SHOW, initial_value=SHOW[0])
        self.sort = gui.add_dropdown("Sort by", SORT, initial_value=SORT[0])
        self.source_note = gui.add_markdown("")
        self.table = gui.add_markdown("_no batch run yet_")
        self.open_folder = gui.add_folder("Open a rise")
        self.open_buttons: list[viser.GuiButtonHandle] = []
        self._shown: tuple | None = None
        self.run.on_click(lambda e: self.app.guarded("Run batch", lambda: self._run(e.client), e.client))
        self.open_results.on_click(lambda e: self.app.guarded(
            "Open results", lambda: self._open_results(e.client), e.client))
        self.show.on_update(lambda _: self.refresh())
        self.sort.on_update(lambda _: self.refresh())

    def _paths(self) -> list[Path]:
        if self.source.value == SOURCES[0]:
            return [CLIPS_DIR]
        ups = sorted(p for p in self.app.state.uploaded if p.suffix.lower() in (".c3d", ".trc"))
        if not ups:
            raise InputError("no uploaded .c3d/.trc recordings yet: upload one in the Clip tab")
        return ups

    def _open_results(self, client: viser.ClientHandle | None) -> None:
        rows = self.app.state.open_results(self.results_path.value.strip())
        self.refresh()
        where = self.app.state.batch_table
        name = where.name if where is not None else "results"
        self.app.set_status(f"opened {name}: {len(rows)} rows")
        self.app.notify(client, "Results opened", f"{len(rows)} rows from {name}", "ok")

    def _run(self, client: viser.ClientHandle | None) -> None:
        paths = self._paths()
        stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
        out = BATCHES_DIR / f"batch-{stamp}.jsonl"

        def work(progress, cancel) -> list[dict]:
            BATCHES_DIR.mkdir(parents=True, exist_ok=True)
            return self.app.state.run_batch(paths, progress, cancel, out=out, on_rows=self._show_live)

        def done(rows: Any, error: BaseException | None) -> None:
            if rows is None or error is not None:
                return
            n = len({(r["clip"], r["rise"]) for r in rows})
            self.results_path.value = str(out.relative_to(SESSIONS_DIR.parent))
            self.app.set_status(f"batch finished: {n} rises, in {out.name}")
            self.app.notify(None, "Batch finished", f"{n} rises, {len(rows)} runs, in {out.name}", "ok")

        self.app.run_job("Running batch", work, client, done)

    def _show_live(self, rows: list[dict]) -> None:
        """Rows as they arrive, while the batch runs (the state takes them when it is done)."""
        self.source_note.content = f"_running: {len(rows)} rows so far_"
        self.table.content = markdown_table(shown_rows(rows, self.show.value, self.sort.value))

    def _open(self, clip: str, rise: int | None, mot: str | None, client: viser.ClientHandle | None) -> None:
        path = Path(clip)
        state = self.app.state
        if mot is None and path.suffix.lower() == ".trc" and path.with_suffix(".mot").is_file():
            mot = str(path.with_suffix(".mot"))
        self.app.open_clip(state.check_path(path), client, mot_path=state.check_path(mot) if mot else None,
                           rise_index=rise)

    def refresh(self) -> None:
        state = self.app.state
        rows = state.batch_rows
        where = getattr(state, "batch_table", None)
        self.source_note.content = "" if where is None else f"_from {Path(where).name}: {len(rows)} rows_"
        if not rows:
            self.table.content = "_no batch run yet_"
            return
        key = (id(rows), self.show.value, self.sort.value)
        if self._shown == key:
            return
        self._shown = key
        shown = shown_rows(rows, self.show.value, self.sort.value)
        self.table.content = markdown_table(shown)
        for b in self.open_buttons:
            b.remove()
        self.open_buttons = []
        seen: list[tuple[str, int | None]] = []
        for r in shown:
            key2 = (r["clip"], r["rise"])
            if key2 in seen or r.get("error") or len(seen) >= MAX_OPEN_BUTTONS:
                continue
            seen.append(key2)
            label = f"Open {Path(key2[0]).name}" + ("" if key2[1] is None else f" rise {key2[1]}")
            with self.open_folder:
                b = self.app.server.gui.add_button(label, icon=viser.Icon.FOLDER_OPEN)
            b.on_click(lambda e, k=key2, m=r.get("mot"): self.app.guarded(
                "Open rise", lambda: self._open(k[0], k[1], m, e.client), e.client))
            self.open_buttons.append(b)
