"""The studio: one viser server, one shared session, panels that edit it and a scene that shows it.

Threads:
- viser's event loop serves the page; GUI callbacks run on viser's thread pool, never on the loop.
- one job thread (``JobRunner``) runs long work: loading a clip, solving the clip, simulating,
  identifying. It reports progress to the page and can be cancelled.
- one save thread writes session files, so saving never blocks a callback.
- one playback thread advances the timeline while "Play" is on.

All tabs share the same GUI and scene (viser's server-level API broadcasts them), and the state
behind them serialises on one lock, so two tabs see one session and cannot corrupt it.
"""
from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Any, Callable

import viser

from solvers.errors import StudioError
from solvers.robot.registry import DEFAULT_ROBOT
from studio.autosave import Autosaver
from studio.autosave_files import autosave_enabled, left_behind_note
from studio.document_actions import DocumentActions
from studio.jobs import Job, JobRunner
from studio.scene import SceneView
from studio.server import open_server, process_age_s
from studio.state import DEFAULT_CLIP, StudioState
from studio.status_line import StatusLine
from studio.words import plain_error

log = logging.getLogger(__name__)

# The human stands at +gap, the plan at 0 and the simulated robot at -gap (y, m).
DEFAULT_GAP_M = 1.0

SCENE_LEGEND = """\
**Scene legend**
- **brown chair** under each robot; the grid is the floor (0.1 m cells)
- **grey robot**: the planned pose (IK) · **solid orange robot**: the MuJoCo simulation, beside it on its own chair
- **compare view**: blue = identified COM, orange = CAD COM, purple = markers only; each robot's label says what happened
- **human markers**, coloured by segment: pink head, orange trunk, yellow pelvis, green arms, blue legs, violet feet; dark grey lines: skeleton
- **red sphere**: human COM · **green sphere**: planned robot COM (green dot: its floor projection)
- **black dot** on the floor: a force plate's measured COP · **red bar**: its ground force (1 m per 1000 N)
- **orange dots** on the robot: its virtual markers · **light-blue diamonds**: the human markers they track · **red lines**: the distance left between them
- **blue outline** on the floor: the feet's support polygon · **small sphere**: planned ZMP (green inside, red outside) · **grey line**: the ZMP path
"""

class Studio:
    """The running application. ``Studio(...).serve_forever()`` or use it from a test."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8080, session_path: Path | None = None,
                 clip_path: Path | None = None, robot_id: str = DEFAULT_ROBOT,
                 server: viser.ViserServer | None = None, token: str | None = None,
                 autosave: bool | None = None) -> None:
        """``server``: one already listening (``studio.server.open_server``), or None to open
        one on ``host:port`` that asks for ``token`` (None: none, for loopback tests). The
        studio stops it when it stops, or when it fails to start. ``autosave`` keeps unsaved
        work in ``sessions/.autosave/`` (``studio.autosave``; None: unless STS_STUDIO_AUTOSAVE=0)."""
        t0 = self._t0 = time.monotonic()
        age = process_age_s()
        if age is not None:
            log.info("studio: imports done %.2f s after the process started", age)
        self.server = open_server(host, port, token) if server is None else server
        try:
            self._start(robot_id)
        except BaseException:
            self.server.stop()
            raise
        self.startup_s = time.monotonic() - t0
        log.info("studio up in %.2f s on http://%s:%d", self.startup_s, host, self.server.get_port())
        self.playback = threading.Thread(target=self.timeline.play_forever, name="playback", daemon=True)
        self.playback.start()
        self.autosaver = None
        if autosave_enabled() if autosave is None else autosave:
            self.autosaver = Autosaver(self.state).start()
        self._initial_load(session_path, clip_path)

    def _start(self, robot_id: str) -> None:
        self.state = StudioState(robot_id)
        self.jobs = JobRunner(self._on_job_progress, self._on_job_finish)
        self.actions = DocumentActions(self, self._t0)
        self._draw_lock = threading.Lock()
        self._finish_hooks: dict[str, Callable[[Any, BaseException | None], None]] = {}
        self.ready = threading.Event()

        self.scene = SceneView(self.server, self._robot_urdf(), self.state.posture, self.state.desc)
        self._build_gui()
        self.server.on_client_connect(self._on_client_connect)

    # ------------------------------------------------------------------------------------------
    # GUI

    def _build_gui(self) -> None:
        from studio.panels import alignment, batch, clip, compare, ik, robot_model, session, simulation, timeline

        gui = self.server.gui
        self.status_line = StatusLine(gui, self.state)
        self.status = self.status_line.status  # the status line's text, which tests read
        self.job_label = gui.add_markdown("", visible=False)
        self.job_progress = gui.add_progress_bar(0.0, visible=False, animated=True)
        self.cancel_button = gui.add_button("Cancel", color="red", icon=viser.Icon.PLAYER_STOP,
                                            visible=False)
        self.cancel_button.on_click(lambda e: self._cancel_job(e.client))
        self.timeline = timeline.TimelinePanel(self)
        with gui.add_folder("Legend", expand_by_default=False):
            self.legend = gui.add_markdown(SCENE_LEGEND)
        tabs = gui.add_tab_group()
        with tabs.add_tab("Clip", viser.Icon.FILE_IMPORT):
            self.clip_panel = clip.ClipPanel(self)
        # The other tabs are hidden on load. Their panels (plots, tables, many controls) are built
        # once the first clip is ready, so the page's first render is the status, the timeline,
        # the Clip tab and the scene; on a software renderer every hidden control delays it.
        self._deferred_tabs: list[tuple[Any, str, Callable[[Studio], Any]]] = [
            (tabs.add_tab("Align", viser.Icon.ARROWS_MOVE), "alignment_panel", alignment.AlignmentPanel),
            (tabs.add_tab("IK", viser.Icon.ADJUSTMENTS), "ik_panel", ik.IKPanel),
            (tabs.add_tab("Sim", viser.Icon.PLAYER_PLAY), "sim_panel", simulation.SimulationPanel),
            (tabs.add_tab("Compare", viser.Icon.LAYOUT_COLUMNS), "compare_panel", compare.ComparePanel),
            (tabs.add_tab("Batch", viser.Icon.TABLE), "batch_panel", batch.BatchPanel),
            (tabs.add_tab("Robot", viser.Icon.ROBOT), "robot_panel", robot_model.RobotModelPanel),
            (tabs.add_tab("Session", viser.Icon.DEVICE_FLOPPY), "session_panel", session.SessionPanel),
        ]
        self.panels = [self.timeline, self.clip_panel]

    def _build_deferred_panels(self) -> None:
        """Fill the tabs that were hidden on load, then show them the current session."""
        built = []
        pending, self._deferred_tabs = self._deferred_tabs, []
        for tab, attr, make in pending:
            with tab:
                panel = make(self)
            setattr(self, attr, panel)
            built.append(panel)
        self.panels = self.panels + built
        for p in built:
            try:
                p.refresh()
            except Exception:  # noqa: BLE001
                log.exception("refreshing %s failed", type(p).__name__)

    def set_ready(self) -> None:
        """The first clip or session is in (or failed): finish the GUI, then say so."""
        if self._deferred_tabs:
            self._build_deferred_panels()
        self.ready.set()

    def _on_client_connect(self, client: viser.ClientHandle) -> None:
        self.drain_warnings()
        # Said to each tab as it connects, while the work is still there to load (studio.autosave).
        note = left_behind_note() if self.autosaver is not None else ""
        if note:
            self.notify(client, "Unsaved work was kept", note, "warn")

    # ------------------------------------------------------------------------------------------
    # Feedback

    def set_status(self, text: str) -> None:
        self.status_line.set(text)

    def refresh_status(self) -> None:
        self.status_line.refresh()

    def refresh_guide(self) -> None:
        self.status_line.refresh_guide()

    def notify(self, client: viser.ClientHandle | None, title: str, body: str, kind: str = "info") -> None:
        """A notification in the tab that acted, or in every tab for background results."""
        color = {"info": "blue", "ok": "green", "warn": "yellow", "error": "red"}.get(kind, "blue")
        targets = [client] if client is not None else list(self.server.get_clients().values())
        for c in targets:
            try:
                c.add_notification(title, body, auto_close_seconds=8.0 if kind != "error" else 15.0,
                                   color=color)
            except Exception:  # noqa: BLE001 - a tab that just closed
                log.debug("notification to a closed client dropped")

    def guarded(self, action: str, fn: Callable[[], Any], client: viser.ClientHandle | None = None) -> Any:
        """Run a user action; turn any error into a notification instead of a dead callback."""
        try:
            return fn()
        except StudioError as exc:
            self.notify(client, f"{action} failed", str(exc), "error")
            self.set_status(f"{action} failed: {exc}")
        except Exception as exc:  # noqa: BLE001 - the server must survive any user input
            log.exception("%s failed", action)
            self.notify(client, f"{action} failed", plain_error(exc), "error")
            self.set_status(f"{action} failed (internal error, see the server log)")
        return None

    # ------------------------------------------------------------------------------------------
    # Jobs

    def run_job(self, name: str, fn: Callable[..., Any], client: viser.ClientHandle | None = None,
                on_done: Callable[[Any, BaseException | None], None] | None = None) -> Job | None:
        job = self.jobs.start(name, fn)
        if job is None:
            running = self.jobs.current.name if self.jobs.current else "another job"
            self.notify(client, "Busy", f"{running} is running; wait for it or cancel it", "warn")
            return None
        if on_done is not None:
            self._finish_hooks[name] = on_done
        return job

    def _on_job_progress(self, job: Job) -> None:
        note = f" {job.note} ·" if job.note else ""
        self.job_label.content = f"**{job.name}…**{note} {100 * job.fraction:.0f} %"
        self.job_progress.value = 100.0 * job.fraction
        for h in (self.job_label, self.job_progress, self.cancel_button):
            h.visible = True
        self.set_status(f"{job.name}…")

    def _on_job_finish(self, job: Job, result: Any, error: BaseException | None) -> None:
        for h in (self.job_label, self.job_progress, self.cancel_button):
            h.visible = False
        hook = self._finish_hooks.pop(job.name, None)
        # A solver may stop by raising on cancel (e.g. IdentificationCancelled); that is a cancel.
        if job.cancel.is_set():
            self.set_status(f"{job.name} cancelled")
            self.notify(None, f"{job.name} cancelled", f"after {job.elapsed_s:.1f} s", "warn")
        elif error is not None:
            msg = str(error) if isinstance(error, StudioError) else plain_error(error)
            self.set_status(f"{job.name} failed: {msg}")
            self.notify(None, f"{job.name} failed", msg, "error")
        if hook is not None:
            self.guarded(job.name, lambda: hook(None if job.cancel.is_set() else result, error))
        self.refresh_all()

    def _cancel_job(self, client: viser.ClientHandle | None) -> None:
        if not self.jobs.cancel():
            self.notify(client, "Nothing to cancel", "no job is running")

    # ------------------------------------------------------------------------------------------
    # Drawing

    def redraw(self) -> None:
        """Draw the current frame. Concurrent calls coalesce: drawing is idempotent."""
        if not self._draw_lock.acquire(timeout=1.0):
            return
        try:
            view = self.state.frame_view()
            self.scene.draw(view)
        except Exception:  # noqa: BLE001 - a drawing glitch must not kill a callback
            log.exception("redraw failed")
        finally:
            self._draw_lock.release()

    def refresh_all(self) -> None:
        """After a pipeline change: every panel re-reads the state, then the scene redraws."""
        for p in self.panels:
            try:
                p.refresh()
            except Exception:  # noqa: BLE001
                log.exception("refreshing %s failed", type(p).__name__)
        self.redraw()
        self.refresh_status()
        self.status_line.refresh_clip_notes()
        self.drain_warnings()

    def drain_warnings(self) -> None:
        with self.state.lock:
            warnings, self.state.warnings = self.state.warnings, []
            errors, self.state.errors = self.state.errors, []
        for e in dict.fromkeys(errors):
            self.notify(None, "Error", e, "error")
            self.set_status(f"error: {e}")
        for w in dict.fromkeys(warnings):
            self.notify(None, "Note", w, "warn")

    # ------------------------------------------------------------------------------------------
    # Start-up

    def _robot_urdf(self) -> Path:
        # The drawn robot is the CAD URDF: the visual meshes are identical across mass models.
        return self.state.desc.urdf_path

    def _initial_load(self, session_path: Path | None, clip_path: Path | None) -> None:
        """The heavy start-up (clip, human fit, alignment, solver) runs as a job after serving."""
        if session_path is not None:
            self.open_session(Path(session_path), None)
        else:
            self.open_clip(Path(clip_path) if clip_path else DEFAULT_CLIP, None)

    def open_clip(self, path: Path, client: viser.ClientHandle | None, mot_path: Path | None = None,
                  rise_index: int | None = None) -> None:
        self.actions.open_clip(path, client, mot_path, rise_index)

    def open_session(self, path: Path, client: viser.ClientHandle | None) -> None:
        self.actions.open_session(path, client)

    def switch_robot(self, robot_id: str, client: viser.ClientHandle | None) -> Job | None:
        return self.actions.switch_robot(robot_id, client)

    def save_in_background(self, path: Path, client: viser.ClientHandle | None) -> None:
        self.actions.save_in_background(path, client)

    def _sync_robot_drawing(self) -> None:
        """After a change of robot (the picker, or a session of another robot): draw the new one."""
        if self.scene.desc.robot_id != self.state.desc.robot_id:
            self.scene.set_robot(self._robot_urdf(), self.state.posture, self.state.desc)

    def after_pipeline_change(self, status: str) -> None:
        """Redraw everything after the clip, rise, session or robot changed."""
        self._sync_robot_drawing()
        self.timeline.reset_range()
        self.set_status(status)
        self.refresh_all()

    # ------------------------------------------------------------------------------------------

    def serve_forever(self) -> None:
        try:
            while True:
                time.sleep(3600)
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def stop(self) -> None:
        self.jobs.cancel()
        self.actions.shutdown()
        if self.autosaver is not None:
            self.autosaver.stop()
        self.server.stop()
        self.jobs.wait(10)
        self.state.close()


def serve(host: str = "127.0.0.1", port: int = 8080, session_path: Path | None = None,
          clip_path: Path | None = None, robot_id: str = DEFAULT_ROBOT) -> Studio:
    """Start the studio and return it (the server runs on its own threads)."""
    return Studio(host=host, port=port, session_path=session_path, clip_path=clip_path,
                  robot_id=robot_id)
