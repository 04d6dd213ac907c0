"""The one session every browser tab shares: the pipeline's settings and results, and what the page
shows of them.

State flows one way: settings -> pipeline (``solvers.pipeline.Pipeline``, which caches each step and
clears only what lies downstream of a change) -> results (IK, trajectory, simulation) -> view
(``studio.frame_view``). The panels call the public methods here and read the results; they never
reach into the pipeline.

Every mutation happens under ``lock``. Long work (``solve_clip``, ``simulate``, ``compare``,
``identify``) does not hold the lock while it computes: it works on the objects it was given and
commits its result only if nothing upstream changed meanwhile (``generation``). While the
retargeter is busy solving the clip, interactive IK calls refuse with a message instead of racing it.

No numerics live here: every computation is a call into ``solvers/``.
"""
from __future__ import annotations

import logging
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from solvers.errors import InputError
from solvers.field_rules import text
from solvers.paths import ASSETS_DIR, CLIPS_DIR, SESSIONS_DIR, USER_DIR
from solvers.pipeline import ARMS, CHAIR_MISMATCH_TOLERANCE_M, Pipeline, Placement, Recording, Rise
from solvers.robot.description import RobotDescription, load_robot
from solvers.settings import AlignmentSettings, IKSettings, SimSettings
from studio.frame_view import FrameView, ViewSources, frame_view
from studio.jobs import JobCancelled, is_cancelled, may_commit, stop_if_cancelled
from studio.uploads import MAX_UPLOAD_BYTES, Uploads

if TYPE_CHECKING:
    from solvers.human.clip import Clip
    from solvers.human.segment_model import HumanEstimate
    from solvers.human.phases import MotionPhases
    from solvers.retarget.alignment import Alignment
    from solvers.retarget.retargeter import FrameReport, Retargeter, RetargetResult
    from solvers.robot.spec import SittingPosture
    from solvers.session.model import Session
    from solvers.sim.pd_stability import DelayCheck
    from solvers.sim.playback import SimResult
    from solvers.trajectory import RobotTrajectory

log = logging.getLogger(__name__)

DEFAULT_CLIP = CLIPS_DIR / "sts_natural.c3d"
# Sessions that ship with the project open read-only: saving one writes a copy.
from solvers.session.outputs import EXAMPLE_SESSION_RE  # noqa: E402 - one rule for the studio and the CLI

Progress = Callable[[float, float], None]

__all__ = ["ASSETS_DIR", "CLIPS_DIR", "DEFAULT_CLIP", "SESSIONS_DIR", "USER_DIR", "MAX_UPLOAD_BYTES",
           "ClipSummary", "CompareArm", "FrameView", "StudioState", "builtin_clips",
           "robot_label", "saved_sessions"]


@dataclass
class ClipSummary:
    name: str
    rate_hz: float
    duration_s: float
    n_markers: int
    n_plates: int
    events: dict[str, float]
    n_rises: int
    rise_index: int | None
    lead_in_s: float = 0.0


# Robot-to-human leg-length ratios outside this band mean a marker or model problem more often
# than a person that size (the CB robot is about an adult's size).
PLAUSIBLE_SCALE = (0.7, 1.45)
# The Sim tab's slider reaches this far (s); the setting's own rule (SimSettings.RULES) allows 60 s.
MAX_HOLD_S = 30.0
ARM_LABELS = {"identified": "identified COM", "cad": "CAD COM", "markers": "markers only (COM off)"}
# What a job's snapshot leaves alone: the lock, the upload folder, and the pipeline (kept apart).
_NOT_SNAPSHOT = frozenset({"lock", "uploads", "pipeline"})


@dataclass
class CompareArm:
    """One arm of the compare view: how it was planned and what the simulation did."""

    name: str
    label: str
    retarget_summary: dict
    sim_summary: dict
    sim_traces: dict[str, np.ndarray]
    trajectory_time_s: np.ndarray
    joint_names: list[str]
    error: str | None = None


class StudioState:
    """Shared session state. Call the setters from any thread; they serialise on ``lock``."""

    def __init__(self, robot_id: str = "cb", upload_dir: Path | None = None) -> None:
        from solvers.sim.mujoco_log import route_mujoco_log

        route_mujoco_log()  # MuJoCo warnings to the server log, not a MUJOCO_LOG.TXT in the cwd
        self.lock = threading.RLock()
        # Settings and the cached steps up to the placement (rise, human, chair, alignment).
        self.pipeline = Pipeline(load_robot(robot_id))
        self.uploads = Uploads(upload_dir)
        self.clip_path: Path | None = None
        self.mot_path: Path | None = None

        # Results downstream of the pipeline's placement.
        self.retargeter: Retargeter | None = None
        self.trajectory: RobotTrajectory | None = None
        self.diagnostics: dict[str, np.ndarray] = {}
        self.retarget_summary: dict | None = None
        self.support_polygon: np.ndarray | None = None
        self.sim_result: SimResult | None = None
        self.sim_traces: dict[str, np.ndarray] = {}
        self.sim_summary: dict | None = None
        self.identification: Any = None  # IdentificationResult of a run in this session
        self.last_report: FrameReport | None = None  # the last interactive solve
        self.compare_arms: dict[str, CompareArm] = {}
        self.compare_generation = -1
        self.batch_rows: list[dict] = []
        self.batch_table: Path | None = None  # the results table batch_rows were read from or written to
        self._phases_of: tuple[Clip, MotionPhases] | None = None  # the rise and its phases

        # What the page says about them.
        self.clip_notes: list[str] = []  # what solvers/ logged loading this clip, shown in the page
        self._recording_notes: list[str] = []  # the clip's own notes, without the alignment's
        self.solve_notes: list[str] = []
        self.sitting_frame_checked = False  # for the first-run guide
        self.warnings: list[str] = []  # things the user should know, drained by the app
        self.errors: list[str] = []  # failures the user must see (drained as error notifications)
        self.ik_error: str | None = None  # why the IK could not be built on this alignment
        # Why a loaded session's saved results were not used (a refused or stale sidecar), if so.
        self.results_refused: str | None = None

        self.frame = 0
        self.dirty = False
        self.session_path: Path | None = None
        # The document's identity: the session file it was loaded from or saved to, with the clip
        # (and .mot) it held then. Save may replace that file only while the clip is the same.
        self._document: tuple[Path, Path | None, Path | None] | None = None
        # Held by a Save from its snapshot to its last write, and by a Load from reading the file
        # to the end of applying it, so the two never interleave. Taken before ``lock``, never
        # while holding it.
        self.document_lock = threading.Lock()
        # A shipped example: Save writes a copy instead of changing a tracked file.
        self.read_only = False
        # Bumped whenever the clip/human/alignment/retargeter change, so a long job that started
        # on an older pipeline does not commit a result that no longer matches the settings.
        self.generation = 0
        self.retargeter_busy = False

    # ------------------------------------------------------------------------------------------
    # The pipeline's settings and cached steps, read-only (change them through the setters)

    @property
    def desc(self) -> RobotDescription:
        return self.pipeline.robot

    @property
    def alignment_settings(self) -> AlignmentSettings:
        return self.pipeline.alignment_settings

    @property
    def ik_settings(self) -> IKSettings:
        return self.pipeline.ik_settings

    @property
    def sim_settings(self) -> SimSettings:
        return self.pipeline.sim_settings

    @sim_settings.setter
    def sim_settings(self, settings: SimSettings) -> None:
        # The next simulation reads these, and so does the verdict's held-feet replay: a verdict
        # solved for other settings is stale until the next Solve clip.
        if settings.to_json() != self.pipeline.sim_settings.to_json():
            self._mark_trajectory_stale()
        self.pipeline.sim_settings = settings

    @property
    def rise_index(self) -> int | None:
        return self.pipeline.rise_index

    @property
    def full_clip(self) -> Clip | None:
        rec = self.pipeline.recording
        return None if rec is None else rec.clip

    @property
    def n_rises(self) -> int:
        rec = self.pipeline.recording
        return 0 if rec is None else rec.n_rises

    @property
    def _rise(self) -> Rise | None:
        return self.pipeline.cached_rise

    @property
    def clip(self) -> Clip | None:
        """The rise being retargeted, as the plan uses it."""
        return None if self._rise is None else self._rise.clip

    def phases(self) -> MotionPhases | None:
        """The motion phases of the rise being retargeted (solvers.human.phases), labelled once
        per clip; None without a clip."""
        from solvers.human.phases import label_phases

        clip = self.clip
        if clip is None:
            return None
        kept = self._phases_of
        if kept is None or kept[0] is not clip:
            kept = self._phases_of = (clip, label_phases(clip))
        return kept[1]

    @property
    def human(self) -> HumanEstimate | None:
        return None if self._rise is None else self._rise.human

    @property
    def _placement(self) -> Placement | None:
        return self.pipeline.cached_placement

    @property
    def plan_desc(self) -> RobotDescription:
        """The robot on the chair the plan uses (the human's, scaled, unless the settings say)."""
        return self.desc if self._placement is None else self._placement.robot

    @property
    def posture(self) -> SittingPosture:
        return self.plan_desc.sitting_posture()

    @property
    def alignment(self) -> Alignment | None:
        return None if self._placement is None else self._placement.alignment

    @property
    def upload_dir(self) -> Path:
        return self.uploads.folder

    @property
    def uploaded(self) -> set[Path]:
        return self.uploads.files

    # ------------------------------------------------------------------------------------------
    # Queries

    @property
    def n_frames(self) -> int:
        return int(self.clip.n_frames) if self.clip is not None else 1

    @property
    def rate_hz(self) -> float:
        return float(self.clip.rate_hz) if self.clip is not None else 100.0

    @property
    def ik_frame(self) -> int:
        """The clip frame the IK acts on: past the clip's end the timeline holds the last frame."""
        return min(self.frame, self.n_frames - 1)

    def _live_compare(self) -> dict[str, CompareArm]:
        return self.compare_arms if self.compare_generation == self.generation else {}

    def _sim_clock(self) -> tuple[np.ndarray, float] | None:
        """The simulation's time at each clip frame (s, from 0) and its step past the clip's end."""
        t = self.trajectory
        if t is not None:
            time_s = np.asarray(t.time_s, float)
        else:
            # The compare arms share one clock (the identified arm's time scale).
            arm = next((a for a in self._live_compare().values() if len(a.trajectory_time_s) > 1), None)
            if arm is None:
                return None
            time_s = arm.trajectory_time_s
        if len(time_s) < 2:
            return None
        scale = float(self.sim_settings.time_scale or 1.0)
        clock = (time_s - float(time_s[0])) * scale
        return clock, float(np.median(np.diff(clock)))

    def sim_time_at(self, frame: int) -> float | None:
        """Where the simulation is at timeline position ``frame`` (None before any trajectory)."""
        sc = self._sim_clock()
        if sc is None:
            return None
        clock, dt = sc
        if frame < len(clock):
            return float(clock[max(frame, 0)])
        return float(clock[-1] + (frame - len(clock) + 1) * dt)

    def sim_end_s(self) -> float | None:
        """The last simulated instant of the simulation or of any compare arm."""
        ends = []
        for tr in [self.sim_traces] + [a.sim_traces for a in self._live_compare().values()]:
            rt = tr.get("replay_time_s") if tr else None
            if rt is not None and len(rt):
                ends.append(float(np.asarray(rt)[-1]))
        return max(ends) if ends else None

    @property
    def timeline_frames(self) -> int:
        """Timeline positions: the clip's frames, then on at the same step to the simulation's end,
        so the standing hold or a fall after the clip can be watched."""
        n = self.n_frames
        end, sc = self.sim_end_s(), self._sim_clock()
        if end is None or sc is None:
            return n
        clock, dt = sc
        if end <= clock[-1] or dt <= 0:
            return n
        return n + int(np.ceil((end - clock[-1]) / dt - 1e-9))

    def seat_off_frame(self) -> int | None:
        if self.clip is None or "seat_off" not in self.clip.events:
            return None
        return int(np.clip(round(self.clip.events["seat_off"] * self.clip.rate_hz), 0, self.n_frames - 1))

    def clip_summary(self) -> ClipSummary | None:
        if self.clip is None:
            return None
        c = self.clip
        return ClipSummary(
            name=Path(c.source).name if c.source else "?", rate_hz=float(c.rate_hz),
            duration_s=float(c.duration_s), n_markers=len(c.labels), n_plates=len(c.plates),
            events={k: float(v) for k, v in c.events.items() if k != "lead_in_s"}, n_rises=self.n_rises,
            rise_index=self.rise_index, lead_in_s=float(c.events.get("lead_in_s", 0.0)))

    def marker_groups(self) -> list[str]:
        """The weight group of each marker column ('' for markers no landmark names)."""
        from solvers.human.landmarks import LANDMARK_GROUP

        if self.clip is None:
            return []
        by_col = {col: LANDMARK_GROUP.get(lm, "") for lm, col in self.clip.landmarks.items()}
        return [by_col.get(i, "") for i in range(len(self.clip.labels))]

    def marker_links(self) -> dict[str, str]:
        """Marker label -> robot link, as the alignment uses it (defaults plus user overrides)."""
        if self.alignment is not None and self.alignment.marker_links:
            return dict(self.alignment.marker_links)
        if self.clip is None:
            return {}
        out = {}
        for lm, col in self.clip.landmarks.items():
            link = self.desc.landmark_to_link.get(lm)
            if link:
                out[self.clip.labels[col]] = link
        out.update(self.alignment_settings.marker_links)
        return out

    def robot_links(self) -> list[str]:
        return sorted(set(self.desc.landmark_to_link.values()) | {self.desc.root_link})

    # ------------------------------------------------------------------------------------------
    # Files the browser names

    def check_path(self, path: str | Path) -> Path:
        """A path the browser named, refused unless inside sessions/, assets/ or an upload."""
        return self.uploads.check_path(path)

    def accept_upload(self, name: str, content: bytes) -> Path:
        """Store an uploaded file in the upload folder and return its path (validates name and size)."""
        return self.uploads.accept(name, content)

    def close(self) -> None:
        """Delete the upload folder this state created (saved sessions keep their own copies)."""
        self.uploads.close()

    # ------------------------------------------------------------------------------------------
    # Clip

    def load_clip(self, path: Path, mot_path: Path | None = None, rise_index: int | None = None,
                  progress: Progress | None = None, from_session: bool = False,
                  cancel: threading.Event | None = None) -> None:
        """Load a recording, pick a rise, fit the human, align and build the retargeter.

        Everything up to the human is computed into locals; the alignment and the IK are built on
        the state under one hold of the lock and put back as they were if that fails or ``cancel``
        is set, so a bad file or a cancel leaves the current session as it was. A cancel raises
        ``JobCancelled`` (a session load must not go on with its settings on the old clip). A clip
        opened on its own starts from the default settings (a session's are applied by ``load``).
        """
        from solvers.pipeline import load_recording, prepare_rise
        from studio.log_capture import captured_warnings

        report = progress or (lambda d, t: None)
        say = _note_fn(progress)
        # Reading a long recording takes seconds with nothing to count: say what is being read
        # rather than sit at 0 %.
        say(f"reading {Path(path).name} ({_size_mb(path)})", 0.0)
        report(0, 4)
        with captured_warnings() as notes:
            recording = load_recording(path, mot_path)
            stop_if_cancelled(cancel)
            say(f"finding the rise and fitting the human on {recording.clip.n_frames} frames", 0.25)
            report(1, 4)
            rise_index = recording.check_rise(rise_index)
            rise = prepare_rise(recording.clip, rise_index)
        say("", 0.5)
        report(2, 4)
        stop_if_cancelled(cancel)
        with self.lock:
            before = self._snapshot()
            try:
                reset = not from_session and (self.ik_settings.to_json() != IKSettings().to_json())
                self.pipeline.open(recording, rise_index, rise)
                self.clip_path, self.mot_path = Path(path), mot_path
                self.pipeline.set_alignment_settings(AlignmentSettings())
                if not from_session:
                    self.pipeline.ik_settings = IKSettings()
                self._new_rise_notes(list(notes) + list(rise.notes))
                report(3, 4)
                self._rebuild_with_notes()
                # A freshly opened clip is a new, untouched session: nothing to save yet.
                self.session_path, self.dirty, self.read_only = None, False, False
                self.results_refused = None
                if reset:
                    self.warnings.append(f"{Path(path).name} opened with the default weights, COM mode "
                                         "and mass model (the previous clip's settings were not carried over)")
                report(4, 4)
                if not may_commit(cancel):
                    raise JobCancelled("cancelled")
            except BaseException:
                self._restore(before)
                raise

    def select_rise(self, rise_index: int) -> None:
        from solvers.pipeline import prepare_rise
        from studio.log_capture import captured_warnings

        recording: Recording | None = self.pipeline.recording
        if recording is None or recording.n_rises <= 1:
            raise InputError("this recording holds a single rise")
        rise_index = recording.check_rise(rise_index)
        with captured_warnings() as notes:
            rise = prepare_rise(recording.clip, rise_index, mass_kg=self.pipeline.body_mass_kg)
        with self.lock:
            self.pipeline.set_rise(rise_index, rise)
            self.pipeline.set_alignment_settings(AlignmentSettings())
            self._new_rise_notes(list(notes) + list(rise.notes))
        self._rebuild_with_notes()

    @property
    def body_mass_kg(self) -> float | None:
        """The human's body mass as the user gave it (kg); None: measured from the force data."""
        return self.pipeline.body_mass_kg

    def set_body_mass(self, mass_kg: float | None) -> bool:
        """The human's body mass (kg) as the user gives it; None or 0 measures it from the force
        data. The human is estimated again on the same rise; False if nothing changed."""
        from solvers.human.body_mass import check_given_mass_kg
        from solvers.pipeline import prepare_rise
        from studio.log_capture import captured_warnings

        if mass_kg is not None and (isinstance(mass_kg, bool) or not isinstance(mass_kg, (int, float))):
            raise InputError(f"the body mass must be a number of kg, got {mass_kg!r}")
        mass_kg = None if not mass_kg else check_given_mass_kg(mass_kg, "the body mass")
        recording: Recording | None = self.pipeline.recording
        if recording is None:
            raise InputError("open a clip first")
        with self.lock:
            if mass_kg == self.pipeline.body_mass_kg:
                return False
            if self.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before changing the body mass")
        with captured_warnings() as notes:
            rise = prepare_rise(recording.clip, self.pipeline.rise_index, mass_kg=mass_kg)
        with self.lock:
            self.pipeline.set_body_mass(mass_kg, rise)
            self._new_rise_notes(list(notes) + list(rise.notes))
        self._rebuild_with_notes()
        return True

    def _new_rise_notes(self, notes: list[str]) -> None:
        """A new rise is on screen (under ``lock``): back to its first frame, with its notes."""
        self.frame = 0
        self.last_report = None
        self.sitting_frame_checked = False
        self.clip_notes = notes
        self._recording_notes = list(notes)
        self._invalidate_alignment()

    def _rebuild_with_notes(self) -> None:
        """Rebuild the alignment, keeping what it logs (e.g. the chair-height clamp) with the clip."""
        from studio.log_capture import captured_warnings

        with captured_warnings() as notes:
            self.rebuild_alignment()
        with self.lock:
            # The recording's own notes, then what this alignment says now (not what an earlier
            # alignment of the same clip said).
            fresh = list(self._recording_notes)
            for n in list(notes) + self._alignment_notes():
                if n not in fresh:
                    fresh.append(n)
            self.clip_notes = fresh

    def _alignment_notes(self) -> list[str]:
        notes = []
        scale = None if self.alignment is None else self.alignment.scale
        if isinstance(scale, (int, float)) and not PLAUSIBLE_SCALE[0] <= scale <= PLAUSIBLE_SCALE[1]:
            notes.append(f"the robot-to-human scale is {scale:.2f}, outside the usual "
                         f"{PLAUSIBLE_SCALE[0]:.2f}-{PLAUSIBLE_SCALE[1]:.2f}: check the leg markers, or set "
                         "the scale by hand in the Align tab")
        seat, own = self.posture.seat_height_m, self.desc.sitting_posture().seat_height_m
        if self._placement is not None and abs(seat - own) >= CHAIR_MISMATCH_TOLERANCE_M:
            whose = "the human's chair scaled to it" if self.alignment_settings.chair_height_m is None \
                else "as set in the Align tab"
            notes.append(f"the robot sits on a {seat:.3f} m seat, {whose} (its own chair is {own:.3f} m)")
        return notes

    def body_mass_note(self) -> str:
        """The human's body mass and where it came from, in words."""
        h = self.human
        if h is None:
            return ""
        mass, source = float(h.mass_kg), getattr(h, "mass_source", "")
        if source == "argument":
            return f"body mass {mass:.1f} kg, as given"
        if source == "plates":
            how = (getattr(h, "mass_measurement", None) or {}).get("source")
            checked = "checked" if how == "force_dynamic" else "not checked"
            return f"body mass {mass:.1f} kg from the force plates ({checked} against the markers)"
        return f"body mass {mass:.0f} kg by default: the force data measure none (see the notes)"

    def human_note(self) -> str:
        """Whether the human model's segment scaling can be trusted, in words."""
        h = self.human
        if h is None:
            return ""
        trusted = getattr(h, "scaling_trusted", None)
        if trusted is None:
            return "human COM from average segment masses (de Leva); scaling not checked"
        if trusted:
            return "human COM from de Leva segments, scaled to match the measured COP (scaling trusted)"
        why = getattr(h, "scaling_untrusted_reason", None) or "no reason given"
        return f"human COM from unscaled de Leva segments: the scaling was not trusted ({why})"

    # ------------------------------------------------------------------------------------------
    # Alignment

    def _invalidate_alignment(self) -> None:
        self.generation += 1
        self.retargeter = None
        self._invalidate_trajectory()

    def _invalidate_trajectory(self) -> None:
        self.trajectory, self.diagnostics, self.retarget_summary = None, {}, None
        self.support_polygon = None
        self._invalidate_sim()

    def _invalidate_sim(self) -> None:
        self.sim_result, self.sim_traces, self.sim_summary = None, {}, None

    def rebuild_alignment(self) -> None:
        """Seat the robot on the plan's chair, align the human to it and rebuild the retargeter."""
        with self.lock:
            if self.clip is None:
                return
            if self.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before changing the alignment")
            self._invalidate_alignment()
            self.pipeline.placement()
            self.retargeter = self._make_retargeter()
            self.dirty = True

    def _change_alignment(self, **changes: Any) -> None:
        with self.lock:
            if self.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before changing the alignment")
            # Checked by the rules a session file is loaded with, before anything is stored.
            self.pipeline.set_alignment_settings(self.alignment_settings.with_changes(**changes))
        self._rebuild_with_notes()

    def _make_retargeter(self) -> Retargeter | None:
        """Build the IK on the current alignment; a failure is an error the user sees, and leaves
        the studio usable without the IK (``ik_error`` says why)."""
        if self.ik_settings.mass_model == "identified" and not self.desc.identified_urdf_path.exists():
            # The studio must open on a fresh checkout; plan with CAD until an identification runs.
            self.warnings.append("no identified mass model yet: the IK plans with the CAD model; "
                                 "run the identification in the Robot tab")
            self.pipeline.ik_settings = replace(self.ik_settings, mass_model="cad")
        try:
            retargeter = self.pipeline.new_retargeter()
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - e.g. placo's QPError on an impossible alignment
            log.exception("building the IK failed")
            from solvers.errors import user_words

            self.ik_error = user_words(exc)
            self.errors.append(f"the IK could not be set up on this alignment ({self.ik_error}); "
                               "try another sitting frame or scale")
            return None
        self.ik_error = None
        return retargeter

    def set_sitting_frame(self, frame: int | None) -> None:
        frame = AlignmentSettings.check("sitting_frame", _integral(frame))
        with self.lock:
            self.sitting_frame_checked = True
            frame = None if frame is None else min(frame, self.n_frames - 1)
        self._change_alignment(sitting_frame=frame)

    def confirm_sitting_frame(self) -> None:
        """The user looked at the automatic sitting frame and keeps it (the guide's first step)."""
        with self.lock:
            self.sitting_frame_checked = True

    def set_scale(self, scale: float | None) -> None:
        self._change_alignment(scale=AlignmentSettings.check("scale", scale))

    def set_heading(self, heading_rad: float) -> None:
        self._change_alignment(heading_rad=AlignmentSettings.check("heading_rad", heading_rad))

    def set_chair_height(self, seat_height_m: float | None) -> None:
        """The seat the robot sits on (m); None: the human's, scaled to the robot."""
        self._change_alignment(chair_height_m=AlignmentSettings.check("chair_height_m", seat_height_m))

    def set_marker_link(self, label: str, link: str) -> None:
        AlignmentSettings.check("marker_links", {text(label, "alignment_settings.marker_links key"): link})
        if link not in self.robot_links():
            raise InputError(f"{link!r} is not a link of robot {self.desc.robot_id}")
        self._change_alignment(marker_links={**self.alignment_settings.marker_links, label: link})

    # ------------------------------------------------------------------------------------------
    # IK: the settings change here first, then go to the live solver

    def _ready_retargeter(self) -> Retargeter:
        if self.retargeter_busy:
            raise InputError("the clip is being solved; the setting applies when it finishes")
        if self.retargeter is None:
            why = f": {self.ik_error}" if self.ik_error else " (no clip, or the solver is still loading)"
            raise InputError(f"the IK is not ready{why}")
        return self.retargeter

    def _resolve_here(self, r: Retargeter) -> FrameReport:
        self._warm_up(r, self.ik_frame)
        self.last_report = r.solve_frame(self.ik_frame)
        return self.last_report

    def set_weight(self, key: str, weight: float) -> FrameReport:
        """Set a group's (or one marker's) weight and re-solve the current frame.

        The weight is stored even while the clip is being solved, and applied after.
        """
        from solvers.human.landmarks import GROUPS

        with self.lock:
            s = self.ik_settings
            field = "group_weights" if key in GROUPS else "marker_weights"
            text(key, f"ik_settings.{field} key")
            weights = IKSettings.check(field, {**getattr(s, field), key: weight})
            weight = weights[key]
            setattr(s, field, weights)
            self.dirty = True
            self._mark_trajectory_stale()
            r = self._ready_retargeter()
            r.set_weight(key, float(weight))
            return self._resolve_here(r)

    def clear_marker_weight(self, label: str) -> FrameReport:
        """Drop a marker's own weight: its group's weight applies again."""
        with self.lock:
            s = self.ik_settings
            s.marker_weights = {k: v for k, v in s.marker_weights.items() if k != label}
            self.dirty = True
            r = self._ready_retargeter()
            r.clear_marker_weight(label)
            return self._resolve_here(r)

    def set_com_mode(self, mode: str) -> FrameReport:
        mode = IKSettings.check("com_mode", mode)
        with self.lock:
            self.ik_settings.com_mode = mode  # type: ignore[assignment]
            self.dirty = True
            self._mark_trajectory_stale()
            r = self._ready_retargeter()
            r.set_com_mode(mode)
            # Frames solved under the old mode hold a COM far from the new target: warm-starting
            # from them made the hard COM infeasible. Re-solve from the start (once, ~0.1 s).
            r.solved[:] = False
            return self._resolve_here(r)

    def set_sim_controller(self, gain_scale: float | None = None, delay_ms: float | None = None,
                           hold_s: float | None = None, controller: str | None = None) -> SimSettings:
        """The simulated robot's controller ("pd" or "id", checked by ``SimSettings.RULES``), its
        gain scale and actuation delay, and the standing hold after the clip (the Sim tab). The
        verdict's held-feet replay plays them too, so a solved verdict goes stale. Returns the
        settings now in force."""
        given = {"hold_s": hold_s, "gain_scale": gain_scale, "delay_ms": delay_ms, "controller": controller}
        changes = {k: v for k, v in given.items() if v is not None}
        with self.lock:
            new = self.sim_settings.with_changes(**changes)
            if new.to_json() != self.sim_settings.to_json():
                self.sim_settings = new
                self.dirty = True
            return self.sim_settings

    def pd_check(self) -> DelayCheck:
        """The joint PD loops under the Sim tab's gain and delay, judged before the run on the
        planner's model (the IK's mass model), as the verdict's own check is."""
        from solvers.sim.pd_stability import pd_check

        with self.lock:
            desc, settings = self.desc, replace(self.sim_settings)
            mass_model = self.ik_settings.mass_model
        return pd_check(desc, settings, mass_model)

    def set_iterations(self, n: int) -> None:
        n = IKSettings.check("iterations", _integral(n))
        with self.lock:
            self.ik_settings.iterations = n
            self.dirty = True
            if self.retargeter is not None:
                self.retargeter.settings.iterations = n

    def set_mass_model(self, model: str) -> None:
        """The mass model the IK plans with. 'true' is for display only: the IK never knows it."""
        model = IKSettings.check("mass_model", model)
        with self.lock:
            if self.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before changing the mass model")
            self.ik_settings.mass_model = model  # type: ignore[assignment]
            self.dirty = True
            if self.alignment is not None:
                self.generation += 1
                self._invalidate_trajectory()
                self.retargeter = self._make_retargeter()

    def _mark_trajectory_stale(self) -> None:
        # A solved clip stays on screen after a weight change but is no longer what the settings
        # say; the summary says so until the next Solve clip.
        if self.retarget_summary is not None:
            self.retarget_summary = {**self.retarget_summary, "stale": True}

    def step(self) -> FrameReport:
        with self.lock:
            self.last_report = self._ready_retargeter().step(self.ik_frame)
            return self.last_report

    def solve_frame(self) -> FrameReport:
        with self.lock:
            return self._resolve_here(self._ready_retargeter())

    @staticmethod
    def _warm_up(r: Retargeter, frame: int) -> None:
        """Solve the frames before ``frame`` that are not solved yet: the IK warm-starts from the
        previous frame, and a cold start far into the rise (from the sitting pose) cannot meet the
        hard COM and feet at once. Done once; later changes at this frame are warm."""
        if frame <= 0 or bool(r.solved[frame - 1]):
            return
        done = np.flatnonzero(np.asarray(r.solved[:frame], bool))
        start = int(done[-1]) + 1 if done.size else 0
        for f in range(start, frame):
            r.solve_frame(f)

    def solve_clip(self, progress: Progress, cancel: threading.Event) -> RetargetResult | None:
        """Solve every frame (runs in a job thread, without the lock)."""
        with self.lock:
            r = self._ready_retargeter()
            r.sim_settings = SimSettings.from_json(self.sim_settings.to_json())  # what the verdict is for
            self.retargeter_busy = True
            generation = self.generation
        from studio.log_capture import captured_warnings

        try:
            with captured_warnings() as notes:
                # A re-planning pass restarts the bar; the job's note says why.
                result = r.solve_clip(progress=progress, cancel=cancel,
                                      on_replan=getattr(progress, "set_note", None))
        finally:
            with self.lock:
                self.retargeter_busy = False
                # Weights set while solving were stored but not sent to the busy solver.
                self._apply_settings_to(r)
        if cancel.is_set() or result.cancelled:
            return None
        with self.lock:
            if not may_commit(cancel):
                return None
            if generation != self.generation:
                raise InputError("the alignment changed while solving; solve the clip again")
            self.trajectory = result.trajectory
            self.diagnostics = {k: np.asarray(v) for k, v in result.diagnostics().items()}
            self.retarget_summary = dict(result.summary())
            self.support_polygon = result.support_polygon
            self._invalidate_sim()
            self.results_refused = None
            self.last_report = None
            self.solve_notes = list(notes)
            self.dirty = True
        return result

    def _apply_settings_to(self, r: Retargeter) -> None:
        """Bring the live solver to the settings (the settings are the one source of the weights)."""
        for group, w in self.ik_settings.group_weights.items():
            r.set_weight(group, float(w))
        for label in list(r.settings.marker_weights):
            if label not in self.ik_settings.marker_weights:
                r.clear_marker_weight(label)
        for label, w in self.ik_settings.marker_weights.items():
            r.set_weight(label, float(w))
        r.set_com_mode(self.ik_settings.com_mode)
        r.settings.iterations = self.ik_settings.iterations

    def flagged_frames(self) -> np.ndarray:
        if self.trajectory is None or self.trajectory.flagged is None:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(np.asarray(self.trajectory.flagged, bool))

    # ------------------------------------------------------------------------------------------
    # Simulation, compare, batch and identification (jobs)

    def simulate(self, progress: Progress, cancel: threading.Event) -> SimResult | None:
        from solvers.session.results import sim_arrays
        from solvers.sim.playback import simulate

        with self.lock:
            if self.trajectory is None:
                raise InputError("solve the clip first: there is no trajectory to send to MuJoCo")
            trajectory, settings, generation = self.trajectory, self.sim_settings, self.generation
            desc = self.desc
        # The session's chair (fixed or free) at the height the plan sat on, as `sts-studio
        # simulate` plays the same session.
        result = simulate(desc, trajectory, settings, progress=progress, cancel=cancel)
        if cancel.is_set():
            return None
        traces, summary = sim_arrays(result)
        summary = {**summary, "controller": settings.in_words()}  # what this run played
        with self.lock:
            if generation != self.generation or trajectory is not self.trajectory:
                raise InputError("the trajectory changed while simulating; send it again")
            self.sim_result = result
            self.sim_traces, self.sim_summary = traces, summary
            self.dirty = True
        return result

    def compare(self, progress: Progress, cancel: threading.Event) -> dict[str, CompareArm]:
        """Identified, CAD and markers-only, each planned and simulated on this rise (a job).

        As ``sts-studio batch`` runs them (``solvers.pipeline.run_arms``): on this rise, chair and
        alignment, the identified arm first and the others at its time scale, so the arms differ
        only in the mass model or the COM task and share the timeline.
        """
        from solvers.pipeline import run_arms
        from solvers.session.results import sim_arrays

        with self.lock:
            rise, placement = self._rise, self._placement
            if rise is None or placement is None:
                raise InputError("open a clip first: there is nothing to compare")
            desc, sim_settings, generation = self.desc, self.sim_settings, self.generation
        outcomes = run_arms(rise, placement, desc, sim_settings, tuple(ARMS), progress, cancel)
        if cancel.is_set():
            return {}
        arms: dict[str, CompareArm] = {}
        for name, arm in outcomes.items():
            if arm.output is None or arm.sim is None:
                arms[name] = CompareArm(name, ARM_LABELS[name], {}, {}, {}, np.zeros(0), [],
                                        error=arm.error or "not run")
                continue
            result = arm.output.result
            traces, summary = sim_arrays(arm.sim)
            summary = {**(summary or {}), "controller": sim_settings.in_words()}  # what it played
            arms[name] = CompareArm(
                name=name, label=ARM_LABELS[name], retarget_summary=dict(result.summary()),
                sim_summary=dict(summary or {}), sim_traces=traces,
                trajectory_time_s=np.asarray(result.trajectory.time_s, float),
                joint_names=list(result.trajectory.joint_names))
        with self.lock:
            if not may_commit(cancel):
                return {}
            if generation != self.generation:
                raise InputError("the clip or alignment changed while comparing; compare again")
            self.compare_arms = arms
            self.compare_generation = self.generation
        return arms

    def clear_compare(self) -> None:
        with self.lock:
            self.compare_arms = {}
            self.compare_generation = -1

    def run_batch(self, paths: list[Path], progress: Progress, cancel: threading.Event,
                  out: Path | None = None,
                  on_rows: Callable[[list[dict]], None] | None = None) -> list[dict]:
        """Every rise of every recording in ``paths`` through the three arms (``sts-studio batch``),
        simulated with the Sim tab's settings (each row's ``setting`` names them).

        With ``out`` each rise's rows land in that results table as it finishes (as ``batch --out``
        writes it), so a cancelled or crashed run keeps what finished on disk; ``on_rows`` sees
        the rows so far after each rise. The state's rows change only when the whole batch is done.
        """
        import solvers.batch
        from solvers.batch.results import ResultsTable, tool_version

        recordings = [solvers.batch.Recording(p, m) for p, m in solvers.batch.find_recordings(paths)]
        if not recordings:
            raise InputError("no .c3d or .trc recordings to run")
        with self.lock:
            # The Sim tab's controller, as Compare and Send to MuJoCo play: the rows are for it.
            robot_id, sim = self.desc.robot_id, self.sim_settings.to_json()
        jobs = solvers.batch.plan_rises(recordings, tuple(ARMS), robot_id, [sim])
        version = tool_version()
        table = ResultsTable(out) if out is not None else None
        if table is not None:
            table.open(fresh=True)
        rows: list[dict] = []
        try:
            runs = [j for j in jobs if j.refusal is None]
            for job in [j for j in jobs if j.refusal is not None]:
                rows += self._batch_rows(job, None, version, table)
            for k, job in enumerate(runs):
                progress(k, len(runs))
                if cancel.is_set():
                    return []
                rows += self._batch_rows(job, solvers.batch.run_job(job), version, table)
                if on_rows is not None:
                    on_rows(list(rows))
            progress(len(runs), len(runs))
        finally:
            if table is not None:
                table.close()
        with self.lock:
            if not may_commit(cancel):
                return []
            self.batch_rows = rows
            self.batch_table = out
        return rows

    @staticmethod
    def _batch_rows(job: Any, rows: list[dict] | None, version: str, table: Any) -> list[dict]:
        from solvers.batch import run_job
        from solvers.batch.runner import with_provenance

        full = with_provenance(job, rows if rows is not None else run_job(job), None, version)
        if table is not None:
            table.append(full)
        return full

    def open_results(self, path: str | Path) -> list[dict]:
        """A results table written by ``sts-studio batch --out`` (or by a batch run here), shown
        as this session's batch rows. Refused outside sessions/ and assets/, as every file the
        browser names."""
        from solvers.batch.results import journal_path, read_rows

        p = self.check_path(path)
        if not (p.is_file() or journal_path(p).is_file()):
            raise InputError(f"{path}: no such results table")
        rows = read_rows(p)
        with self.lock:
            self.batch_rows = rows
            self.batch_table = p
        return rows

    def user_robot_dir(self) -> Path:
        return USER_DIR / "robots" / self.desc.robot_id

    def identify(self, progress: Progress, cancel: threading.Event) -> Any:
        """Re-identify the mass model into the user area and plan with it from now on.

        The shipped ``assets/robots/<id>/`` files are never written here (they are tracked and the
        example sessions record their hash); ``sts-studio identify`` is the explicit way to change them.
        """
        from solvers.robot.identification import (IdentificationCancelled, run_identification,
                                                  write_identification_json, write_identified_urdf)

        desc = self.desc
        try:
            result = run_identification(desc, progress=progress, cancel=cancel)
        except IdentificationCancelled:
            return None
        with self.lock:
            # Before the files are written: a cancel must not change the model a later IK loads.
            if not may_commit(cancel):
                return None
        folder = self.user_robot_dir()
        urdf = write_identified_urdf(desc, result, folder / desc.identified_urdf_path.name)
        write_identification_json(desc, result, folder / "identification.json")
        with self.lock:
            # The chair and the alignment stay; the IK plans with the new model.
            self.pipeline.set_identified_model(urdf)
            self.identification = result
            if self.ik_settings.mass_model == "identified" and self.alignment is not None:
                self.generation += 1
                self._invalidate_trajectory()
                self.retargeter = self._make_retargeter()
        return result

    def identification_summary(self) -> dict | None:
        """The last run's figures, or the shipped identification's report."""
        if self.identification is not None:
            return dict(self.identification.summary())
        shipped = self.desc.directory / "identification.json"
        if shipped.is_file():
            import json

            try:
                return dict(json.loads(shipped.read_text()).get("report") or {}) or None
            except (OSError, ValueError):
                return None
        return None

    # ------------------------------------------------------------------------------------------
    # Robot

    def set_robot(self, robot_id: str, progress: Progress | None = None,
                  cancel: threading.Event | None = None) -> bool:
        """Put the session on another robot: the clip and human stay, everything the robot shapes
        (posture, chair, alignment, IK, results) is rebuilt. False if it already is that robot, or
        if ``cancel`` stopped it.

        A failure or a cancel leaves the session as it was, on the robot it was on.
        """
        report = progress or (lambda d, t: None)
        with self.lock:
            if robot_id == self.desc.robot_id:
                return False
            if self.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before changing the robot")
        report(0, 3)
        if is_cancelled(cancel):
            return False
        desc = load_robot(robot_id)
        report(1, 3)
        if is_cancelled(cancel):
            return False
        with self.lock:
            # One hold of the lock from the snapshot to the commit: no one sees a half-switched
            # session, and putting the snapshot back restores exactly what was there.
            if robot_id == self.desc.robot_id:
                return False
            if self.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before changing the robot")
            before = self._snapshot()
            try:
                self._use_robot(desc)
                if self.clip is not None:
                    self.clip_notes = list(self._recording_notes)
                    # Links, scale and chair height of one robot mean nothing on another.
                    self.pipeline.set_alignment_settings(AlignmentSettings(
                        sitting_frame=self.alignment_settings.sitting_frame,
                        heading_rad=self.alignment_settings.heading_rad))
                    self._rebuild_with_notes()
                report(3, 3)
                if not may_commit(cancel):
                    self._restore(before)
                    return False
            except BaseException:
                self._restore(before)
                raise
        return True

    def _use_robot(self, desc: RobotDescription) -> None:
        """Swap the robot and drop what was computed on the old one (under ``lock``)."""
        self.pipeline.set_robot(desc)
        self.identification = None
        self.compare_arms, self.compare_generation = {}, -1
        self.last_report = None
        self._invalidate_alignment()
        self.dirty = True

    def _snapshot(self) -> dict[str, Any]:
        """What a job may change, to put back if it fails or is cancelled (under ``lock``)."""
        saved = {k: (list(v) if isinstance(v, list) else dict(v) if isinstance(v, dict) else v)
                 for k, v in vars(self).items() if k not in _NOT_SNAPSHOT}
        # The settings are mutated in place by the setters: keep a copy, not the object.
        saved["pipeline"] = {**vars(self.pipeline),
                             "ik_settings": IKSettings.from_json(self.ik_settings.to_json())}
        return saved

    def _restore(self, saved: dict[str, Any]) -> None:
        """Put back a ``_snapshot`` (under ``lock``): the session as it was, messages included."""
        saved = dict(saved)
        vars(self.pipeline).update(saved.pop("pipeline"))
        vars(self).update(saved)

    def robot_summary(self) -> str:
        """The robot in words: its id and joint count, for the page."""
        r = self.retargeter
        n = len(r.joint_names) if r is not None else len(self.posture.joints_rad)
        return f"{robot_label(self.desc.robot_id)}: {n} joints"

    # ------------------------------------------------------------------------------------------
    # Sessions

    def to_session(self, name: str = "") -> Session:
        from solvers.jsonable import to_jsonable
        from solvers.session.model import Session
        from solvers.session.paths import clip_ref, sha256_file

        with self.lock:
            if self.clip_path is None:
                raise InputError("there is nothing to save: no clip is loaded")
            clip_file = self.uploads.persistent(self.clip_path)
            mot = self.uploads.persistent(self.mot_path) if self.mot_path else None
            try:
                model_sha = sha256_file(self.desc.urdf_for(self.ik_settings.mass_model))
            except (InputError, OSError):
                model_sha = ""
            return Session(
                clip_path=clip_ref(clip_file), clip_sha256=sha256_file(clip_file),
                rise_index=self.rise_index, mot_path=clip_ref(mot) if mot else None,
                mot_sha256=sha256_file(mot) if mot else "",
                robot_id=self.desc.robot_id, robot_model_sha256=model_sha,
                alignment_settings=AlignmentSettings.from_json(self.alignment_settings.to_json()),
                alignment=None if self.alignment is None else to_jsonable(self.alignment.to_json()),
                ik_settings=IKSettings.from_json(self.ik_settings.to_json()),
                sim_settings=SimSettings.from_json(self.sim_settings.to_json()),
                name=name, trajectory=self.trajectory, diagnostics=dict(self.diagnostics),
                sim_traces=dict(self.sim_traces), sim_summary=self.sim_summary,
                retarget_summary=self.retarget_summary)

    def is_example(self, path: Path) -> bool:
        """A session that ships with the project (``sessions/example_*.json``)."""
        try:
            real = Path(path).resolve()
        except OSError:
            return False
        return real.parent == SESSIONS_DIR.resolve() and bool(EXAMPLE_SESSION_RE.match(real.name))

    def _is_own_file(self, path: Path) -> bool:
        """``path`` is the session file the document came from or went to, with the same clip."""
        with self.lock:
            doc, current = self._document, self.session_path
            if doc is None or current is None:
                return False
            try:
                same_file = doc[0].resolve() == path.resolve() == current.resolve()
            except OSError:
                return False
            return same_file and doc[1:] == (self.clip_path, self.mot_path)

    def check_save_target(self, path: Path) -> Path:
        """``path`` if Save may write it; InputError asking for a name if it is an example, or a
        session file that is not this document's (another session, or this one before another
        clip was opened or another session loaded)."""
        path = self.check_path(path)
        if self.is_example(path):
            raise InputError(f"{path.name} is an example that ships with the project and opens read-only; "
                             "type a new name and press Save as")
        if path.exists() and not self._is_own_file(path):
            clip = self.clip_path.name if self.clip_path is not None else "no clip"
            raise InputError(f"sessions/{path.name} holds another session, not the one open now ({clip}); "
                             "type a new name for it and press Save as")
        return path

    def save(self, path: Path) -> Path:
        """Write the document to ``path`` (see :meth:`check_save_target`), keeping the replaced
        file's older generations in ``sessions/.backup/``. One transaction: a Load that starts
        meanwhile waits, and a Save that starts during a Load waits for it and is then judged
        against the document the Load left."""
        from solvers.session.files import keep_generations, save_session

        with self.document_lock:
            path = self.check_save_target(path)
            with self.lock:
                revision_saved = (self.generation, id(self.trajectory), id(self.sim_result))
                identity = (self.clip_path, self.mot_path)
            try:
                session = self.to_session(name=path.stem)  # copies an upload next to the sessions
                keep_generations(path)
                out = save_session(session, path)
            except OSError as exc:  # read-only, full disk, permissions, a name too long
                raise InputError(_save_failure(path, exc)) from None
            with self.lock:
                self.session_path, self.read_only = out, False
                self._document = (out, *identity)
                # Only clear the dirty marker if nothing changed while the file was being written.
                if revision_saved == (self.generation, id(self.trajectory), id(self.sim_result)):
                    self.dirty = False
            return out

    def load(self, path: Path, progress: Progress | None = None,
             cancel: threading.Event | None = None) -> list[str]:
        """Load a session file (one transaction: see :meth:`save`). A failure or a cancel, at any
        step, puts the studio back as it was before, robot, clip and results included."""
        with self.document_lock:
            with self.lock:
                before = self._snapshot()
            try:
                return self._load(path, progress, cancel)
            except BaseException:
                with self.lock:
                    self._restore(before)
                raise

    def _load(self, path: Path, progress: Progress | None = None,
              cancel: threading.Event | None = None) -> list[str]:
        """Load a session file: settings first, then the clip, then the saved arrays if valid."""
        from solvers.session.files import load_session, saved_alignment
        from solvers.session.paths import resolve_clip_path
        from solvers.session.validation import check_frames_against_clip

        path = self.check_path(path)
        session = load_session(path, allowed_roots=(SESSIONS_DIR, ASSETS_DIR))
        clip_file = resolve_clip_path(session.clip_path)
        mot = resolve_clip_path(session.mot_path, "clip.mot_path") if session.mot_path else None
        switched_from = None
        if session.robot_id != self.desc.robot_id:
            desc = load_robot(session.robot_id)
            with self.lock:
                if self.retargeter_busy:
                    raise InputError("the clip is being solved; cancel it before loading a session")
                switched_from = (self.desc, self.identification)
                self._use_robot(desc)
        # A failure from here on is undone by load's snapshot, the robot switch included.
        self.load_clip(clip_file, mot, session.rise_index, progress=progress, from_session=True,
                       cancel=cancel)
        check_frames_against_clip(session, self.n_frames)
        with self.lock:
            self.pipeline.set_alignment_settings(session.alignment_settings, saved_alignment(session))
            self.pipeline.ik_settings = session.ik_settings
            self.pipeline.sim_settings = session.sim_settings
        self._rebuild_with_notes()
        warnings = list(session.warnings)
        with self.lock:
            if session.trajectory is not None and not session.needs_recompute:
                self.trajectory = session.trajectory
                self.diagnostics = dict(session.diagnostics)
                self.retarget_summary = session.retarget_summary
                poly = self.diagnostics.get("support_polygon")
                self.support_polygon = np.asarray(poly, float) if poly is not None else None
                self.sim_traces, self.sim_summary = dict(session.sim_traces), session.sim_summary
                self.sitting_frame_checked = True
            elif session.needs_recompute:
                warnings.append("saved results are stale or missing: press Solve clip to recompute")
                self.results_refused = session.sidecar_refused or "the saved results are stale or missing"
            self.session_path = path
            self._document = (path, self.clip_path, self.mot_path)
            self.read_only = self.is_example(path)
            if self.read_only:
                warnings.append(f"{path.name} ships with the project and opens read-only: "
                                "Save writes a copy under the name you give (Save as)")
            self.dirty = False
            if switched_from is not None:
                warnings.append(f"the session was made on {robot_label(self.desc.robot_id)}: the studio "
                                f"switched from {robot_label(switched_from[0].robot_id)}")
        return warnings

    # ------------------------------------------------------------------------------------------
    # Drawing data

    def frame_view(self, frame: int | None = None) -> FrameView:
        """What to draw at ``frame`` (default: the current frame)."""
        with self.lock:
            f = self.frame if frame is None else int(frame)
            p = self.posture
            src = ViewSources(
                clip=self.clip, human=self.human, alignment=self.alignment,
                retargeter=None if self.retargeter_busy else self.retargeter,
                live_frame=None if self.last_report is None else self.last_report.frame,
                trajectory=self.trajectory,
                sitting_pose=(np.asarray(p.base_pos_m), np.asarray(p.base_quat_wxyz), dict(p.joints_rad)),
                marker_groups=self.marker_groups(), sim_traces=self.sim_traces,
                compare={n: (a.sim_traces, a.joint_names) for n, a in self._live_compare().items()})
            return frame_view(src, f, self.n_frames, self.rate_hz, self.sim_time_at(f))

    def set_frame(self, frame: int) -> int:
        if isinstance(frame, bool) or not isinstance(frame, (int, float, np.integer)) or not np.isfinite(frame):
            raise InputError(f"frame: must be a frame number, got {frame!r}")
        with self.lock:
            self.frame = int(np.clip(frame, 0, self.timeline_frames - 1))
            return self.frame


def _save_failure(path: Path, exc: OSError) -> str:
    """A file system's refusal of a Save in one line: the file and the reason."""
    import errno

    reason = exc.strerror or str(exc)
    hint = {errno.EROFS: "the folder is read-only", errno.ENOSPC: "the disk is full",
            errno.EACCES: "no permission to write there", errno.ENAMETOOLONG: "the name is too long"}
    name = Path(exc.filename).name if exc.filename else path.name
    where = path.name if name == path.name else f"{path.name} ({name})"
    extra = f"; {hint[exc.errno]}" if exc.errno in hint else ""
    return f"cannot save {where}: {reason}{extra}; the session file was not replaced"


def _integral(value: Any) -> Any:
    """A whole float (3.0, as a number widget may send it) as an int; anything else unchanged, for
    the setting's rule to judge."""
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        return int(value)
    return value


def robot_label(robot_id: str) -> str:
    """How the page names a robot: its id as people write it (G1, CB). Derived, never listed, so a
    new robot needs nothing here."""
    return robot_id.upper()


def builtin_clips() -> dict[str, Path]:
    """The clips that ship under assets/clips, by display name."""
    if not CLIPS_DIR.is_dir():
        return {}
    return {p.name: p for p in sorted(CLIPS_DIR.iterdir()) if p.suffix.lower() in (".c3d", ".trc")}


def saved_sessions() -> dict[str, Path]:
    """The sessions in sessions/, by file name; the backups in sessions/.backup/ are not listed."""
    if not SESSIONS_DIR.is_dir():
        return {}
    return {p.name: p for p in sorted(SESSIONS_DIR.glob("*.json"))}


def _note_fn(progress: Progress | None) -> Callable[[str, float], None]:
    """The job's ``set_note(text, fraction)`` if the progress has one (``studio.jobs``), else nothing."""
    note = getattr(progress, "set_note", None)
    return note if note is not None else (lambda text, fraction: None)


def _size_mb(path: Path) -> str:
    try:
        return f"{Path(path).stat().st_size / 2**20:.1f} MB"
    except OSError:
        return "size unknown"
