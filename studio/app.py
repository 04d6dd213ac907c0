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
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, Callable

import viser

from solvers.errors import StudioError
from studio.jobs import Job, JobRunner
from studio.words import plain_error
from studio.scene import SceneView
from studio.server import open_server, process_age_s
from solvers.robot.registry import DEFAULT_ROBOT
from studio.state import DEFAULT_CLIP, StudioState, robot_label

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
                 server: viser.ViserServer | None = None, token: str | None = None) -> None:
        """``server``: one already listening (``studio.server.open_server``), or None to open
        one on ``host:port`` that asks for ``token`` (None: none, for loopback tests). The
        studio stops it when it stops, or when it fails to start."""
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
        self.playback = threading.Thread(target=self._playback_loop, name="playback", daemon=True)
        self.playback.start()
        self._initial_load(session_path, clip_path)

    def _start(self, robot_id: str) -> None:
        self.state = StudioState(robot_id)
        self.jobs = JobRunner(self._on_job_progress, self._on_job_finish)
        self._saver = ThreadPoolExecutor(1, thread_name_prefix="save")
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
        self.status = gui.add_markdown("**Status:** starting…")
        self.guide = gui.add_markdown("")
        self.clip_notes = gui.add_markdown("", visible=False)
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

    def _set_ready(self) -> None:
        """The first clip or session is in (or failed): finish the GUI, then say so."""
        if self._deferred_tabs:
            self._build_deferred_panels()
        self.ready.set()

    def _on_client_connect(self, client: viser.ClientHandle) -> None:
        self.drain_warnings()

    # ------------------------------------------------------------------------------------------
    # Feedback

    def set_status(self, text: str) -> None:
        dirty = " · ● unsaved changes" if self.state.dirty else ""
        self.status.content = f"**Status:** {text}{dirty}"
        self._status_text = text

    def refresh_status(self) -> None:
        self.set_status(getattr(self, "_status_text", "ready"))
        self.refresh_guide()

    def refresh_guide(self) -> None:
        """The first-run guide: the three steps of the main path, ticked off as they are done."""
        st = self.state
        if st.clip is None:
            self.guide.content = "_Open a clip in the Clip tab to start._"
            return
        steps = [
            (st.sitting_frame_checked, "check the sitting frame (Align tab: scrub to a seated frame, "
                                       "then *Use current frame* or *Sitting frame looks right*)"),
            (st.trajectory is not None, "**Solve clip** (IK tab): plans the COM and solves every frame"),
            (bool(st.sim_summary), "**Send to MuJoCo** (Sim tab): plays the plan on the true robot"),
        ]
        nxt = next((i for i, (done, _) in enumerate(steps) if not done), None)
        lines = []
        for i, (done, text) in enumerate(steps):
            mark = "✓ done:" if done else ("→ **next:**" if i == nxt else "·")
            lines.append(f"{mark} {i + 1}. {text}")
        tail = ("  \n_All done: press Play to watch, or try the Compare tab._" if nxt is None else
                "  \n_Before Solve clip the robot stays seated and only the human moves._"
                if st.trajectory is None else "")
        self.guide.content = "**Next steps**  \n" + "  \n".join(lines) + tail

    def refresh_clip_notes(self) -> None:
        notes = list(self.state.clip_notes)
        if notes:
            self.clip_notes.content = ("**⚠ Notes on this recording**\n" +
                                       "".join(f"- {n}\n" for n in notes))
        self.clip_notes.visible = bool(notes)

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
    # Saving off the callback threads

    def save_in_background(self, path: Path, client: viser.ClientHandle | None) -> None:
        def work() -> None:
            try:
                out = self.state.save(path)
            except StudioError as exc:
                self.notify(client, "Save failed", str(exc), "error")
                self.set_status(f"save failed: {exc}")
                return
            except Exception as exc:  # noqa: BLE001
                log.exception("save failed")
                self.notify(client, "Save failed", plain_error(exc), "error")
                return
            self.set_status(f"saved {_short(out)}")
            self.notify(None, "Session saved", _short(out), "ok")
            self.session_panel.refresh()

        self.set_status(f"saving {_short(path)}…")
        self._saver.submit(work)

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
        self.refresh_clip_notes()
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

    def _playback_loop(self) -> None:
        fps = 30.0
        carry = 0.0
        while True:
            time.sleep(1.0 / fps)
            if not self.timeline.playing or self.state.clip is None:
                carry = 0.0
                continue
            carry += self.timeline.speed * self.state.rate_hz / fps
            step = int(carry)
            if step == 0:
                continue
            carry -= step
            nxt = self.state.frame + step
            if nxt >= self.state.timeline_frames:
                nxt = 0  # loop: a rise is short, and watching it again is what people do
            self.timeline.goto(nxt)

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
        name = path.name

        def work(progress, cancel) -> None:
            self.state.load_clip(path, mot_path, rise_index, progress=progress, cancel=cancel)

        def done(_: Any, error: BaseException | None) -> None:
            if error is None:
                self.after_pipeline_change(f"ready · {name} · the robot sits until you Solve clip")
                for note in self.state.clip_notes:
                    self.notify(None, f"Note on {name}", note, "warn")
                if not self.ready.is_set():
                    log.info("ready: %s loaded, aligned and IK built %.2f s after start "
                             "(process age %.2f s)", name, time.monotonic() - self._t0,
                             process_age_s() or float("nan"))
                self._set_ready()
            elif not self.ready.is_set() and self.state.clip is None:
                self.set_status(f"no clip loaded ({error}); pick one in the Clip tab")
                self._set_ready()

        self.set_status(f"loading {name}…")
        self.run_job(f"Loading {name}", work, client, done)

    def open_session(self, path: Path, client: viser.ClientHandle | None) -> None:
        def work(progress, cancel) -> list[str]:
            return self.state.load(path, progress=progress, cancel=cancel)

        def done(warnings: Any, error: BaseException | None) -> None:
            self._set_ready()
            if error is not None:
                return
            for w in warnings or []:
                self.notify(client, "Session loaded with a warning", w, "warn")
            self.after_pipeline_change(f"loaded session {path.name}")
            self.notify(client, "Session loaded", path.name, "ok")

        self.set_status(f"loading session {path.name}…")
        self.run_job(f"Loading session {path.name}", work, client, done)

    def switch_robot(self, robot_id: str, client: viser.ClientHandle | None) -> Job | None:
        """Rebuild the session and the scene on another robot (a job); the clip stays open."""
        old = robot_label(self.state.desc.robot_id)
        new = robot_label(robot_id)

        def work(progress, cancel) -> bool:
            return self.state.set_robot(robot_id, progress=progress, cancel=cancel)

        def done(changed: Any, error: BaseException | None) -> None:
            if error is not None:
                # The state stayed on the old robot; the picker must say so too.
                self.robot_panel.refresh()
                self.set_status(f"switching to {new} failed, still on {old}: {error}")
                return
            if not changed:
                return
            clip = self.state.clip_summary()
            kept = f" · {clip.name} kept, the robot sits until you Solve clip" if clip else ""
            self.after_pipeline_change(f"robot: {self.state.robot_summary()}{kept}")
            self.notify(None, f"Robot: {new}", f"switched from {old}; the alignment and IK were "
                        "rebuilt, solve the clip again", "ok")

        return self.run_job(f"Switching to {new}", work, client, done)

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
        self._saver.shutdown(wait=True)
        self.server.stop()
        self.jobs.wait(10)
        self.state.close()


def _short(path: Path) -> str:
    from solvers.robot.description import PROJECT_ROOT

    try:
        return Path(path).resolve().relative_to(PROJECT_ROOT.resolve()).as_posix()
    except ValueError:
        return str(path)


def serve(host: str = "127.0.0.1", port: int = 8080, session_path: Path | None = None,
          clip_path: Path | None = None, robot_id: str = DEFAULT_ROBOT) -> Studio:
    """Start the studio and return it (the server runs on its own threads)."""
    return Studio(host=host, port=port, session_path=session_path, clip_path=clip_path,
                  robot_id=robot_id)
