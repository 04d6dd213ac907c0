"""The one session every browser tab shares, as the panels call it.

State flows one way: settings -> pipeline (``solvers.pipeline.Pipeline``, which caches every step,
the solve, the simulation and the compare arms included, each valid while the key of its inputs is
the current one) -> what the page shows of it (``studio.results``: the solved clip on screen and
whether it is stale, the live IK) -> view (``studio.view_state``, drawn through ``studio.frame_view``).
``StudioState`` is a thin face over those parts (``studio.core``): each method is one call into the
module that owns the concept, and the attributes the panels read live on the part that owns them.

- ``studio.clip_edits``: the clip, its rise, the body mass, the robot and the alignment;
- ``studio.ik_edits``: the IK's and the simulation's settings, the interactive solve;
- ``studio.session_jobs``: the long jobs (solve, simulate, compare, batch, identify, robot switch);
- ``studio.session_io``: the document to a session file and back;
- ``studio.readouts``: what the panels read; ``studio.path_policy``: which files the browser may name;
- ``studio.messages``: what the page says.

No numerics live here: every computation is a call into ``solvers/``.
"""
from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from solvers.kept_results import ArmResult
from solvers.paths import ASSETS_DIR, CLIPS_DIR, SESSIONS_DIR, USER_DIR
from solvers.pipeline import Pipeline
from solvers.robot.registry import load_robot
from studio import clip_edits, ik_edits, messages, readouts, session_io, session_jobs
from studio.core import StudioCore
from studio.frame_view import FrameView
from studio.jobs import ProgressFn as Progress
from studio.path_policy import DEFAULT_CLIP, builtin_clips, is_example, saved_sessions, user_robot_dir
from studio.readouts import ClipSummary, robot_label
from studio.uploads import MAX_UPLOAD_BYTES, Uploads

if TYPE_CHECKING:
    from solvers.human.phases import MotionPhases
    from solvers.kept_results import Simulation, SolvedClip
    from solvers.retarget.retargeter import FrameReport
    from solvers.session.model import Session
    from solvers.settings import SimSettings
    from solvers.sim.pd_stability import DelayCheck

__all__ = ["ASSETS_DIR", "CLIPS_DIR", "DEFAULT_CLIP", "SESSIONS_DIR", "USER_DIR", "MAX_UPLOAD_BYTES",
           "ArmResult", "ClipSummary", "FrameView", "StudioState", "builtin_clips",
           "robot_label", "saved_sessions"]


class _On:
    """An attribute of one of the session's parts, under the name the panels know it by."""

    def __init__(self, part: str) -> None:
        self.part = part
        self.name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    def __get__(self, obj: Any, owner: type | None = None) -> Any:
        return self if obj is None else getattr(getattr(obj, self.part), self.name)

    def __set__(self, obj: Any, value: Any) -> None:
        setattr(getattr(obj, self.part), self.name, value)


class StudioState(StudioCore):
    """Shared session state. Call the methods from any thread; they serialise on ``lock``."""

    def __init__(self, robot_id: str = "cb", upload_dir: Path | None = None) -> None:
        from solvers.sim.mujoco_log import route_mujoco_log

        route_mujoco_log()  # MuJoCo warnings to the server log, not a MUJOCO_LOG.TXT in the cwd
        super().__init__(pipeline=Pipeline(load_robot(robot_id)), uploads=Uploads(upload_dir))

    # -- the parts' attributes, by the names the panels read --

    # The solved clip, the simulation and the compare arms are read from the pipeline (the
    # properties of ``StudioCore``), never written here.
    batch_rows, batch_table = _On("results"), _On("results")
    frame, last_report = _On("view"), _On("view")
    sitting_frame_checked, retargeter_busy = _On("view"), _On("view")
    clip_notes, solve_notes, warnings, errors = _On("messages"), _On("messages"), _On("messages"), _On("messages")
    ik_error, results_refused = _On("messages"), _On("messages")
    clip_path, mot_path, session_path = _On("document"), _On("document"), _On("document")
    read_only, dirty = _On("document"), _On("document")

    @property
    def sim_settings(self) -> SimSettings:
        return self.pipeline.sim_settings

    @sim_settings.setter
    def sim_settings(self, settings: SimSettings) -> None:
        ik_edits.set_sim_settings(self, settings)

    @property
    def upload_dir(self) -> Path:
        return self.uploads.folder

    @property
    def uploaded(self) -> set[Path]:
        return self.uploads.files

    # -- what the panels read --

    def phases(self) -> MotionPhases | None:
        return readouts.phases(self)

    def sim_time_at(self, frame: int) -> float | None:
        return readouts.sim_time_at_frame(self, frame)

    def sim_end_s(self) -> float | None:
        return readouts.simulated_until_s(self)

    @property
    def timeline_frames(self) -> int:
        return readouts.n_timeline_frames(self)

    def seat_off_frame(self) -> int | None:
        return readouts.seat_off_frame(self)

    def clip_summary(self) -> ClipSummary | None:
        return readouts.clip_summary(self)

    def marker_groups(self) -> list[str]:
        return readouts.marker_groups(self)

    def marker_links(self) -> dict[str, str]:
        return readouts.marker_links(self)

    def robot_links(self) -> list[str]:
        return readouts.robot_links(self.desc)

    def body_mass_note(self) -> str:
        return messages.body_mass_note(self.human)

    def human_note(self) -> str:
        return messages.human_note(self.human)

    def robot_summary(self) -> str:
        return readouts.robot_summary(self)

    def identification_summary(self) -> dict | None:
        return readouts.identification_summary(self)

    def frame_view(self, frame: int | None = None) -> FrameView:
        return readouts.view_at(self, frame)

    def set_frame(self, frame: int) -> int:
        with self.lock:
            return self.view.go_to(frame, self.timeline_frames)

    # -- files the browser names --

    def check_path(self, path: str | Path) -> Path:
        """A path the browser named, refused unless inside sessions/, assets/ or an upload."""
        return self.uploads.check_path(path)

    def accept_upload(self, name: str, content: bytes) -> Path:
        return self.uploads.accept(name, content)

    def close(self) -> None:
        """Delete the upload folder this state created (saved sessions keep their own copies)."""
        self.uploads.close()

    def is_example(self, path: Path) -> bool:
        return is_example(path)

    def user_robot_dir(self) -> Path:
        return user_robot_dir(self.desc.robot_id)

    # -- the clip, the robot and the alignment --

    def load_clip(self, path: Path, mot_path: Path | None = None, rise_index: int | None = None,
                  progress: Progress | None = None, from_session: bool = False,
                  cancel: threading.Event | None = None) -> None:
        clip_edits.load_clip(self, path, mot_path, rise_index, progress, from_session, cancel)

    def select_rise(self, rise_index: int) -> None:
        clip_edits.select_rise(self, rise_index)

    def set_body_mass(self, mass_kg: float | None) -> bool:
        return clip_edits.set_body_mass(self, mass_kg)

    def set_robot(self, robot_id: str, progress: Progress | None = None,
                  cancel: threading.Event | None = None) -> bool:
        return session_jobs.set_robot(self, robot_id, progress, cancel)

    def rebuild_alignment(self) -> None:
        clip_edits.rebuild_alignment(self)

    def set_sitting_frame(self, frame: int | None) -> None:
        clip_edits.set_sitting_frame(self, frame)

    def confirm_sitting_frame(self) -> None:
        """The user looked at the automatic sitting frame and keeps it (the guide's first step)."""
        with self.lock:
            self.view.sitting_frame_checked = True

    def set_scale(self, scale: float | None) -> None:
        clip_edits.set_scale(self, scale)

    def set_heading(self, heading_rad: float) -> None:
        clip_edits.set_heading(self, heading_rad)

    def set_chair_height(self, seat_height_m: float | None) -> None:
        clip_edits.set_chair_height(self, seat_height_m)

    def set_marker_link(self, label: str, link: str) -> None:
        clip_edits.set_marker_link(self, label, link)

    # -- the IK and the simulation's settings --

    def set_weight(self, key: str, weight: float) -> FrameReport:
        return ik_edits.set_weight(self, key, weight)

    def clear_marker_weight(self, label: str) -> FrameReport:
        return ik_edits.clear_marker_weight(self, label)

    def set_com_mode(self, mode: str) -> FrameReport:
        return ik_edits.set_com_mode(self, mode)

    def set_iterations(self, n: int) -> None:
        ik_edits.set_iterations(self, n)

    def set_mass_model(self, model: str) -> None:
        ik_edits.set_mass_model(self, model)

    def set_sim_controller(self, gain_scale: float | None = None, delay_ms: float | None = None,
                           hold_s: float | None = None, controller: str | None = None,
                           perfect_state: bool | None = None, sole_limited_ankles: bool | None = None,
                           chair_fixed: bool | None = None, noise: float | None = None, seed: int | None = None
                           ) -> SimSettings:
        return ik_edits.set_sim_controller(self, gain_scale, delay_ms, hold_s, controller, perfect_state,
                                           sole_limited_ankles, chair_fixed, noise, seed)

    def pd_check(self) -> DelayCheck:
        return ik_edits.pd_check(self)

    def step(self) -> FrameReport:
        return ik_edits.step(self)

    def solve_frame(self) -> FrameReport:
        return ik_edits.solve_frame(self)

    # -- long jobs --

    def solve_clip(self, progress: Progress, cancel: threading.Event) -> SolvedClip | None:
        return session_jobs.solve_clip(self, progress, cancel)

    def simulate(self, progress: Progress, cancel: threading.Event) -> Simulation | None:
        return session_jobs.simulate(self, progress, cancel)

    def compare(self, progress: Progress, cancel: threading.Event) -> dict[str, ArmResult]:
        return session_jobs.compare(self, progress, cancel)

    def run_batch(self, paths: list[Path], progress: Progress, cancel: threading.Event,
                  out: Path | None = None,
                  on_rows: Callable[[list[dict]], None] | None = None) -> list[dict]:
        return session_jobs.run_batch(self, paths, progress, cancel, out, on_rows)

    def open_results(self, path: str | Path) -> list[dict]:
        return session_jobs.open_results(self, path)

    def identify(self, progress: Progress, cancel: threading.Event) -> Any:
        return session_jobs.identify(self, progress, cancel)

    # -- sessions --

    def to_session(self, name: str = "") -> Session:
        return session_io.to_session(self, name)

    def check_save_target(self, path: Path) -> Path:
        return session_io.check_save_target(self, path)

    def save(self, path: Path) -> Path:
        return session_io.save(self, path)

    def load(self, path: Path, progress: Progress | None = None,
             cancel: threading.Event | None = None) -> list[str]:
        return session_io.load(self, path, progress, cancel)
