"""What the page does when the user opens a clip, loads a session, picks another robot or saves:
each open is a job (``studio.jobs``) whose end the page reports; a save runs on a thread of its own,
so it never blocks a callback and never waits for a job.

The actions reach the application only through ``Page``, the few things they use of it.
"""
from __future__ import annotations

import logging
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Protocol

from solvers.errors import StudioError
from studio.server import process_age_s
from studio.readouts import robot_label
from studio.words import plain_error

if TYPE_CHECKING:
    import viser

    from studio.jobs import Job
    from studio.state import StudioState

log = logging.getLogger(__name__)


class Page(Protocol):
    """What the actions use of the application (``studio.app.Studio``)."""

    state: StudioState
    ready: threading.Event
    robot_panel: Any
    session_panel: Any

    def run_job(self, name: str, fn: Callable[..., Any], client: viser.ClientHandle | None = None,
                on_done: Callable[[Any, BaseException | None], None] | None = None) -> Job | None: ...

    def notify(self, client: viser.ClientHandle | None, title: str, body: str, kind: str = "info") -> None: ...

    def set_status(self, text: str) -> None: ...

    def set_ready(self) -> None: ...

    def after_pipeline_change(self, status: str) -> None: ...


class DocumentActions:
    """Open a clip, a session or another robot as a job; save off the callback threads."""

    def __init__(self, page: Page, started_s: float) -> None:
        self.page = page
        self._started_s = started_s  # time.monotonic() when the studio started, for the ready log
        self._saver = ThreadPoolExecutor(1, thread_name_prefix="save")

    def open_clip(self, path: Path, client: viser.ClientHandle | None, mot_path: Path | None = None,
                  rise_index: int | None = None) -> None:
        page, name = self.page, path.name

        def work(progress, cancel) -> None:
            page.state.load_clip(path, mot_path, rise_index, progress=progress, cancel=cancel)

        def done(_: Any, error: BaseException | None) -> None:
            if error is None:
                page.after_pipeline_change(f"ready · {name} · the robot sits until you Solve clip")
                for note in page.state.clip_notes:
                    page.notify(None, f"Note on {name}", note, "warn")
                if not page.ready.is_set():
                    log.info("ready: %s loaded, aligned and IK built %.2f s after start "
                             "(process age %.2f s)", name, time.monotonic() - self._started_s,
                             process_age_s() or float("nan"))
                page.set_ready()
            elif not page.ready.is_set() and page.state.clip is None:
                page.set_status(f"no clip loaded ({error}); pick one in the Clip tab")
                page.set_ready()

        page.set_status(f"loading {name}…")
        page.run_job(f"Loading {name}", work, client, done)

    def open_session(self, path: Path, client: viser.ClientHandle | None) -> None:
        page = self.page

        def work(progress, cancel) -> list[str]:
            return page.state.load(path, progress=progress, cancel=cancel)

        def done(warnings: Any, error: BaseException | None) -> None:
            page.set_ready()
            if error is not None:
                return
            for w in warnings or []:
                page.notify(client, "Session loaded with a warning", w, "warn")
            page.after_pipeline_change(f"loaded session {path.name}")
            page.notify(client, "Session loaded", path.name, "ok")

        page.set_status(f"loading session {path.name}…")
        page.run_job(f"Loading session {path.name}", work, client, done)

    def switch_robot(self, robot_id: str, client: viser.ClientHandle | None) -> Job | None:
        """Rebuild the session and the scene on another robot (a job); the clip stays open."""
        page = self.page
        old = robot_label(page.state.desc.robot_id)
        new = robot_label(robot_id)

        def work(progress, cancel) -> bool:
            return page.state.set_robot(robot_id, progress=progress, cancel=cancel)

        def done(changed: Any, error: BaseException | None) -> None:
            if error is not None:
                # The state stayed on the old robot; the picker must say so too.
                page.robot_panel.refresh()
                page.set_status(f"switching to {new} failed, still on {old}: {error}")
                return
            if not changed:
                return
            clip = page.state.clip_summary()
            kept = f" · {clip.name} kept, the robot sits until you Solve clip" if clip else ""
            page.after_pipeline_change(f"robot: {page.state.robot_summary()}{kept}")
            page.notify(None, f"Robot: {new}", f"switched from {old}; the alignment and IK were "
                        "rebuilt, solve the clip again", "ok")

        return page.run_job(f"Switching to {new}", work, client, done)

    def save_in_background(self, path: Path, client: viser.ClientHandle | None) -> None:
        page = self.page

        def work() -> None:
            try:
                out = page.state.save(path)
            except StudioError as exc:
                page.notify(client, "Save failed", str(exc), "error")
                page.set_status(f"save failed: {exc}")
                return
            except Exception as exc:  # noqa: BLE001
                log.exception("save failed")
                page.notify(client, "Save failed", plain_error(exc), "error")
                return
            page.set_status(f"saved {short_path(out)}")
            page.notify(None, "Session saved", short_path(out), "ok")
            page.session_panel.refresh()

        page.set_status(f"saving {short_path(path)}…")
        self._saver.submit(work)

    def shutdown(self) -> None:
        """Let a save in progress finish; no new one starts."""
        self._saver.shutdown(wait=True)


def short_path(path: Path) -> str:
    """``path`` relative to the project, as the page names files."""
    from solvers.robot.description import PROJECT_ROOT

    try:
        return Path(path).resolve().relative_to(PROJECT_ROOT.resolve()).as_posix()
    except ValueError:
        return str(path)
