"""The one session every browser tab shares, and what must be recomputed when a setting changes.

Data flows one way: clip -> human -> alignment -> IK (retargeter, trajectory) -> simulation. Each
setter here changes one setting and clears only what lies downstream of it, so changing the scale
rebuilds the alignment and the retargeter but never reloads the clip or re-fits the human.

Every mutation happens under ``lock``. Long work (``solve_clip``, ``simulate``, ``identify``) does
not hold the lock while it computes: it works on the objects it was given and commits its result
only if nothing upstream changed meanwhile (``generation``). While the retargeter is busy solving
the clip, interactive IK calls refuse with a message instead of racing it.

No numerics live here: every computation is a call into ``solvers/``.
"""
from __future__ import annotations

import hashlib
import logging
import re
import shutil
import tempfile
import threading
import weakref
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from solvers.errors import InputError, SolverError
from solvers.robot.description import PROJECT_ROOT, RobotDescription, load_robot
from solvers.settings import AlignmentSettings, IKSettings, SimSettings

log = logging.getLogger(__name__)

ASSETS_DIR = PROJECT_ROOT / "assets"
SESSIONS_DIR = PROJECT_ROOT / "sessions"
CLIPS_DIR = ASSETS_DIR / "clips"
DEFAULT_CLIP = CLIPS_DIR / "sts_natural.c3d"
# What the studio writes on the user's behalf lives here (gitignored), never in assets/: the shipped
# robot files change only through `sts-studio build-robot` / `sts-studio identify`.
USER_DIR = SESSIONS_DIR / "user"
# Uploads kept for saved sessions, one file per content (name-<sha256 prefix>.ext).
SAVED_CLIPS_DIR = SESSIONS_DIR / "clips"
# Sessions that ship with the project open read-only: saving one writes a copy.
EXAMPLE_SESSION_RE = re.compile(r"^example_[A-Za-z0-9_-]+\.json$")
# A motion-capture file of a single rise is a few MB; 50 MB leaves room for long multi-rise sessions.
MAX_UPLOAD_BYTES = 50 * 1024 * 1024
UPLOAD_SUFFIXES = (".c3d", ".trc", ".mot")
MASS_MODELS = ("identified", "cad", "true")

Progress = Callable[[float, float], None]


@dataclass
class FrameView:
    """Everything the scene draws at one frame, already in the robot's world frame (m).

    Human arrays are mapped through the alignment (the overlay layout); the side-by-side layout only
    shifts the human's parent node.
    """

    frame: int
    time_s: float
    markers: np.ndarray | None = None  # (M,3)
    marker_groups: list[str] = field(default_factory=list)
    skeleton: np.ndarray | None = None  # (E,2,3)
    human_com: np.ndarray | None = None  # (3,)
    cops: list[tuple[np.ndarray, np.ndarray]] = field(default_factory=list)  # (cop (3,), force_n (3,))
    base_pos: np.ndarray | None = None
    base_quat_wxyz: np.ndarray | None = None
    joints_rad: dict[str, float] = field(default_factory=dict)
    virtual_markers: np.ndarray | None = None
    marker_targets: np.ndarray | None = None
    com_planned: np.ndarray | None = None
    zmp: np.ndarray | None = None
    ghost: tuple[np.ndarray, np.ndarray, dict[str, float]] | None = None  # the simulated robot
    # The compare view's robots: arm name -> (base pos, base quat wxyz, joints) at this time.
    compare: dict[str, tuple[np.ndarray, np.ndarray, dict[str, float]]] = field(default_factory=dict)
    sim_time_s: float | None = None  # the simulation's clock at this timeline position
    past_clip_end: bool = False  # the human and the plan hold their last frame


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
ARM_LABELS = {"identified": "identified COM", "cad": "CAD COM", "markers": "markers only (COM off)"}
# A seat-off this early means the recording starts as the person leaves the seat.
EARLY_SEAT_OFF_S = 0.05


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
        self.desc: RobotDescription = load_robot(robot_id)
        self.posture = self.desc.sitting_posture()
        # The robot on the chair the plan uses (the human's, scaled, unless the settings say).
        self.plan_desc: RobotDescription = self.desc
        if upload_dir is None:
            upload_dir = Path(tempfile.mkdtemp(prefix="sts-studio-uploads-"))
            # Our own temp folder goes with us: on close(), or at exit if nobody closed us.
            self._remove_uploads = weakref.finalize(self, shutil.rmtree, upload_dir, True)
        else:
            self._remove_uploads = None
        self.upload_dir = upload_dir
        self.uploaded: set[Path] = set()

        # Settings: what a session file saves.
        self.clip_path: Path | None = None
        self.mot_path: Path | None = None
        self.rise_index: int | None = None
        self.alignment_settings = AlignmentSettings()
        self.ik_settings = IKSettings()
        self.sim_settings = SimSettings()

        # Computed from the settings, in pipeline order.
        self.full_clip: Any = None  # the recording as loaded
        self.n_rises = 0
        self.clip: Any = None  # the rise being retargeted
        self.human: Any = None
        self.alignment: Any = None
        self.retargeter: Any = None
        self.trajectory: Any = None  # RobotTrajectory
        self.diagnostics: dict[str, np.ndarray] = {}
        self.retarget_summary: dict | None = None
        self.support_polygon: np.ndarray | None = None
        self.sim_result: Any = None
        self.sim_traces: dict[str, np.ndarray] = {}
        self.sim_summary: dict | None = None
        self.identification: Any = None
        self.last_report: Any = None  # FrameReport of the last interactive solve
        # What solvers/ logged while loading this clip / solving it (shown in the page).
        self.clip_notes: list[str] = []
        self._recording_notes: list[str] = []  # the clip's own notes, without the alignment's
        self.solve_notes: list[str] = []
        self.compare_arms: dict[str, CompareArm] = {}
        self.compare_generation = -1
        self.batch_rows: list[dict] = []
        # What the user has done, for the first-run guide.
        self.sitting_frame_checked = False
        self.warnings: list[str] = []  # things the user should know, drained by the app
        self.errors: list[str] = []  # failures the user must see (drained as error notifications)
        self.ik_error: str | None = None  # why the IK could not be built on this alignment
        # Why a loaded session's saved results were not used (a refused or stale sidecar), if so.
        self.results_refused: str | None = None

        self.frame = 0
        self.dirty = False
        self.session_path: Path | None = None
        # A shipped example: Save writes a copy instead of changing a tracked file.
        self.read_only = False
        # Bumped whenever the clip/human/alignment/retargeter change, so a long job that started
        # on an older pipeline does not commit a result that no longer matches the settings.
        self.generation = 0
        self.retargeter_busy = False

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

    def _sim_clock(self) -> tuple[np.ndarray, float] | None:
        """The simulation's time at each clip frame (s, from 0) and its step past the clip's end."""
        t = self.trajectory
        if t is not None:
            time_s = np.asarray(t.time_s, float)
        else:
            # The compare arms share one clock (the identified arm's time scale).
            arm = next((a for a in self.compare_arms.values() if len(a.trajectory_time_s) > 1), None)
            if arm is None or self.compare_generation != self.generation:
                return None
            time_s = arm.trajectory_time_s
        if len(time_s) < 2:
            return None
        scale = float(getattr(self.sim_settings, "time_scale", 1.0) or 1.0)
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
        arms = list(self.compare_arms.values()) if self.compare_generation == self.generation else []
        for tr in [self.sim_traces] + [a.sim_traces for a in arms]:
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
        if self.alignment is not None and getattr(self.alignment, "marker_links", None):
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
    # Clip

    def check_path(self, path: str | Path) -> Path:
        """A path the browser named, refused unless inside sessions/, assets/ or an upload."""
        from solvers.session.files import is_allowed_path

        p = Path(path)
        if not p.is_absolute():
            p = PROJECT_ROOT / p
        if p.resolve() in {u.resolve() for u in self.uploaded}:
            return p
        if not is_allowed_path(p, (SESSIONS_DIR, ASSETS_DIR, self.upload_dir)):
            raise InputError(f"{path}: outside sessions/ and assets/; refused")
        return p

    def accept_upload(self, name: str, content: bytes) -> Path:
        """Store an uploaded file in the upload folder and return its path (validates name and size)."""
        safe = Path(name).name  # drop any folders the browser sent
        if not safe or safe.startswith("."):
            raise InputError(f"upload {name!r}: not a usable file name")
        if Path(safe).suffix.lower() not in UPLOAD_SUFFIXES:
            raise InputError(f"upload {safe}: expected a .c3d, .trc or .mot file")
        if len(content) > MAX_UPLOAD_BYTES:
            raise InputError(f"upload {safe}: {len(content) / 1e6:.1f} MB is over the "
                             f"{MAX_UPLOAD_BYTES / 1e6:.0f} MB limit")
        if not content:
            raise InputError(f"upload {safe}: the file is empty")
        # One folder per content: a second upload of the same name never replaces the clip in use.
        target = self.upload_dir / hashlib.sha256(content).hexdigest()[:16] / safe
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(content)
        self.uploaded.add(target)
        return target

    def close(self) -> None:
        """Delete the upload folder this state created (saved sessions keep their own copies)."""
        if self._remove_uploads is not None:
            self._remove_uploads()
        self.uploaded.clear()

    def load_clip(self, path: Path, mot_path: Path | None = None, rise_index: int | None = None,
                  progress: Progress | None = None, from_session: bool = False) -> None:
        """Load a recording, pick a rise, fit the human, align and build the retargeter.

        Everything is computed into locals first and committed at the end, so a bad file leaves
        the current session as it was. A clip opened on its own starts from the default settings
        (a session's settings are applied by ``load`` afterwards).
        """
        from solvers.human.clip import load_clip
        from studio.log_capture import captured_warnings

        report = progress or (lambda d, t: None)
        report(0, 4)
        with captured_warnings() as notes:
            full = load_clip(path, mot_path=mot_path)
            n_rises = _count_rises(full)
            if n_rises > 1:
                rise_index = 0 if rise_index is None else rise_index
                if not 0 <= rise_index < n_rises:
                    raise InputError(f"{Path(path).name}: rise {rise_index} does not exist "
                                     f"(rises 0-{n_rises - 1})")
            else:
                rise_index = None
            clip, human, early = _prepare(full, rise_index)
        report(2, 4)
        with self.lock:
            reset = not from_session and (self.ik_settings.to_json() != IKSettings().to_json())
            self.full_clip, self.n_rises, self.clip = full, n_rises, clip
            self.clip_path, self.mot_path, self.rise_index = Path(path), mot_path, rise_index
            self.human = human
            self.alignment_settings = AlignmentSettings()
            if not from_session:
                self.ik_settings = IKSettings()
            self.frame = 0
            self.last_report = None
            self.sitting_frame_checked = False
            self.clip_notes = list(notes) + early
            self._recording_notes = list(self.clip_notes)
            self._invalidate_alignment()
        self._rebuild_with_notes()
        with self.lock:
            # A freshly opened clip is a new, untouched session: nothing to save yet.
            self.session_path, self.dirty, self.read_only = None, False, False
            self.results_refused = None
            if reset:
                self.warnings.append(f"{Path(path).name} opened with the default weights, COM mode and "
                                     "mass model (the previous clip's settings were not carried over)")
        report(4, 4)

    def select_rise(self, rise_index: int) -> None:
        from studio.log_capture import captured_warnings

        if self.full_clip is None or self.n_rises <= 1:
            raise InputError("this recording holds a single rise")
        if not 0 <= rise_index < self.n_rises:
            raise InputError(f"rise {rise_index} does not exist (rises 0-{self.n_rises - 1})")
        with captured_warnings() as notes:
            clip, human, early = _prepare(self.full_clip, rise_index)
        with self.lock:
            self.clip, self.rise_index, self.human = clip, rise_index, human
            self.frame = 0
            self.last_report = None
            self.sitting_frame_checked = False
            self.clip_notes = list(notes) + early
            self._recording_notes = list(self.clip_notes)
            self.alignment_settings = AlignmentSettings()
            self._invalidate_alignment()
        self._rebuild_with_notes()

    def _rebuild_with_notes(self) -> None:
        """Rebuild the alignment, keeping what it logs (e.g. the chair-height clamp) with the clip."""
        from studio.log_capture import captured_warnings

        with captured_warnings() as notes:
            self.rebuild_alignment()
        with self.lock:
            extra = [n for n in notes if n not in self.clip_notes]
            extra += self._alignment_notes()
            self.clip_notes = self.clip_notes + [n for n in extra if n not in self.clip_notes]

    def _alignment_notes(self) -> list[str]:
        a = self.alignment
        scale = getattr(a, "scale", None) if a is not None else None
        if isinstance(scale, (int, float)) and not PLAUSIBLE_SCALE[0] <= scale <= PLAUSIBLE_SCALE[1]:
            return [f"the robot-to-human scale is {scale:.2f}, outside the usual "
                    f"{PLAUSIBLE_SCALE[0]:.2f}-{PLAUSIBLE_SCALE[1]:.2f}: check the leg markers, or set the "
                    "scale by hand in the Align tab"]
        return []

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
        self.alignment = None
        self.retargeter = None
        self._invalidate_trajectory()

    def _invalidate_trajectory(self) -> None:
        self.trajectory, self.diagnostics, self.retarget_summary = None, {}, None
        self.support_polygon = None
        self._invalidate_sim()

    def _invalidate_sim(self) -> None:
        self.sim_result, self.sim_traces, self.sim_summary = None, {}, None

    def rebuild_alignment(self) -> None:
        """Align the human to the robot's sitting posture and rebuild the retargeter on it."""
        with self.lock:
            if self.clip is None or self.human is None:
                return
            if self.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before changing the alignment")
            self._invalidate_alignment()
            from solvers.retarget.alignment import align
            from solvers.retarget.retargeter import robot_on_chair

            self.plan_desc = robot_on_chair(self.clip, self.human, self.desc, self.alignment_settings)
            self.posture = self.plan_desc.sitting_posture()
            self.alignment = align(self.clip, self.human, self.plan_desc, self.alignment_settings)
            self.retargeter = self._make_retargeter()
            self.dirty = True

    def _make_retargeter(self) -> Any:
        """Build the IK on the current alignment; a failure is an error the user sees, and leaves
        the studio usable without the IK (``ik_error`` says why)."""
        try:
            retargeter = self._new_retargeter()
        except InputError:
            raise
        except Exception as exc:  # noqa: BLE001 - e.g. placo's QPError on an impossible alignment
            log.exception("building the IK failed")
            from studio.words import plain_solver_message

            self.ik_error = plain_solver_message(str(exc))
            self.errors.append(f"the IK could not be set up on this alignment ({self.ik_error}); "
                               "try another sitting frame or scale")
            return None
        self.ik_error = None
        return retargeter

    def _new_retargeter(self) -> Any:
        from solvers.retarget.retargeter import Retargeter

        if self.ik_settings.mass_model == "identified" and not self.desc.identified_urdf_path.exists():
            # The studio must open on a fresh checkout; plan with CAD until an identification runs.
            self.warnings.append("no identified mass model yet: the IK plans with the CAD model; "
                                 "run the identification in the Robot tab")
            self.ik_settings.mass_model = "cad"
        return Retargeter(self.clip, self.human, self.plan_desc, self.alignment, self.ik_settings)

    def set_sitting_frame(self, frame: int | None) -> None:
        with self.lock:
            self.alignment_settings.sitting_frame = None if frame is None else min(int(frame), self.n_frames - 1)
            self.sitting_frame_checked = True
        self.rebuild_alignment()

    def confirm_sitting_frame(self) -> None:
        """The user looked at the automatic sitting frame and keeps it (the guide's first step)."""
        with self.lock:
            self.sitting_frame_checked = True

    def set_scale(self, scale: float | None) -> None:
        with self.lock:
            self.alignment_settings.scale = None if scale is None else float(scale)
        self.rebuild_alignment()

    def set_heading(self, heading_rad: float) -> None:
        with self.lock:
            self.alignment_settings.heading_rad = float(heading_rad)
        self.rebuild_alignment()

    def set_marker_link(self, label: str, link: str) -> None:
        if link not in self.robot_links():
            raise InputError(f"{link!r} is not a link of robot {self.desc.robot_id}")
        with self.lock:
            self.alignment_settings.marker_links[label] = link
        self.rebuild_alignment()

    # ------------------------------------------------------------------------------------------
    # IK

    def _ready_retargeter(self) -> Any:
        if self.retargeter_busy:
            raise InputError("the clip is being solved; the setting applies when it finishes")
        if self.retargeter is None:
            why = f": {self.ik_error}" if self.ik_error else " (no clip, or the solver is still loading)"
            raise InputError(f"the IK is not ready{why}")
        return self.retargeter

    def set_weight(self, key: str, weight: float) -> Any:
        """Set a group's (or one marker's) weight and re-solve the current frame.

        The weight is stored even while the clip is being solved, and applied after.
        """
        from solvers.human.landmarks import GROUPS

        with self.lock:
            if key in GROUPS:
                self.ik_settings.group_weights[key] = float(weight)
            else:
                self.ik_settings.marker_weights[key] = float(weight)
            self.dirty = True
            self._mark_trajectory_stale()
            r = self._ready_retargeter()
            r.set_weight(key, float(weight))
            self._warm_up(r, self.ik_frame)
            self.last_report = r.solve_frame(self.ik_frame)
            return self.last_report

    def clear_marker_weight(self, label: str) -> Any:
        with self.lock:
            self.ik_settings.marker_weights.pop(label, None)
            group = self.ik_settings.group_weights
            # The retargeter has no "unset": give the marker its group's weight back.
            from solvers.human.landmarks import LANDMARK_GROUP

            lm = {self.clip.labels[c]: l for l, c in self.clip.landmarks.items()}.get(label) if self.clip else None
            g = LANDMARK_GROUP.get(lm, "") if lm else ""
            r = self._ready_retargeter()
            # The retargeter has no "unset" and may share the settings object: drop the override
            # there too, then re-apply the group's weight (which re-weights every marker of it).
            r.settings.marker_weights.pop(label, None)
            if g in group:
                r.set_weight(g, float(group[g]))
            else:
                r.set_weight(label, 1.0)
                r.settings.marker_weights.pop(label, None)
            self.ik_settings.marker_weights.pop(label, None)
            self.dirty = True
            self._warm_up(r, self.ik_frame)
            self.last_report = r.solve_frame(self.ik_frame)
            return self.last_report

    def set_com_mode(self, mode: str) -> Any:
        with self.lock:
            self.ik_settings.com_mode = mode  # type: ignore[assignment]
            self.dirty = True
            self._mark_trajectory_stale()
            r = self._ready_retargeter()
            r.set_com_mode(mode)
            # Frames solved under the old mode hold a COM far from the new target: warm-starting
            # from them made the hard COM infeasible. Re-solve from the start (once, ~0.1 s).
            solved = getattr(r, "solved", None)
            if solved is not None:
                solved[:] = False
            self._warm_up(r, self.ik_frame)
            self.last_report = r.solve_frame(self.ik_frame)
            return self.last_report

    def set_iterations(self, n: int) -> None:
        with self.lock:
            self.ik_settings.iterations = int(n)
            self.dirty = True
            if self.retargeter is not None:
                self.retargeter.settings.iterations = int(n)

    def set_mass_model(self, model: str) -> None:
        """The mass model the IK plans with. 'true' is for display only: the IK never knows it."""
        if model not in ("identified", "cad"):
            raise InputError("the IK plans with the 'identified' or the 'cad' mass model")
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

    def step(self) -> Any:
        with self.lock:
            self.last_report = self._ready_retargeter().step(self.ik_frame)
            return self.last_report

    def solve_frame(self) -> Any:
        with self.lock:
            r = self._ready_retargeter()
            self._warm_up(r, self.ik_frame)
            self.last_report = r.solve_frame(self.ik_frame)
            return self.last_report

    @staticmethod
    def _warm_up(r: Any, frame: int) -> None:
        """Solve the frames before ``frame`` that are not solved yet: the IK warm-starts from the
        previous frame, and a cold start far into the rise (from the sitting pose) cannot meet the
        hard COM and feet at once. Done once; later changes at this frame are warm."""
        solved = getattr(r, "solved", None)
        if solved is None or frame <= 0 or bool(solved[frame - 1]):
            return
        done = np.flatnonzero(np.asarray(solved[:frame], bool))
        start = int(done[-1]) + 1 if done.size else 0
        for f in range(start, frame):
            r.solve_frame(f)

    def solve_clip(self, progress: Progress, cancel: threading.Event) -> Any:
        """Solve every frame (runs in a job thread, without the lock)."""
        with self.lock:
            r = self._ready_retargeter()
            self.retargeter_busy = True
            generation = self.generation
        from studio.log_capture import captured_warnings

        try:
            with captured_warnings() as notes:
                result = r.solve_clip(progress=progress, cancel=cancel)
        finally:
            with self.lock:
                self.retargeter_busy = False
                # Weights set while solving were stored but not sent to the busy solver.
                self._apply_settings_to(r)
        if cancel.is_set() or getattr(result, "cancelled", False):
            return None
        with self.lock:
            if generation != self.generation:
                raise InputError("the alignment changed while solving; solve the clip again")
            self.trajectory = result.trajectory
            self.diagnostics = {k: np.asarray(v) for k, v in (result.diagnostics() or {}).items()}
            self.retarget_summary = dict(result.summary())
            self.support_polygon = getattr(result, "support_polygon", None)
            self._invalidate_sim()
            self.results_refused = None
            self.last_report = None
            self.solve_notes = list(notes)
            self.dirty = True
        return result

    def _apply_settings_to(self, r: Any) -> None:
        for group, w in self.ik_settings.group_weights.items():
            r.set_weight(group, float(w))
        for label, w in self.ik_settings.marker_weights.items():
            r.set_weight(label, float(w))
        r.set_com_mode(self.ik_settings.com_mode)

    def flagged_frames(self) -> np.ndarray:
        if self.trajectory is None or self.trajectory.flagged is None:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(np.asarray(self.trajectory.flagged, bool))

    # ------------------------------------------------------------------------------------------
    # Simulation and identification

    def simulate(self, progress: Progress, cancel: threading.Event) -> Any:
        from solvers.sim.playback import simulate

        with self.lock:
            if self.trajectory is None:
                raise InputError("solve the clip first: there is no trajectory to send to MuJoCo")
            trajectory, settings, generation = self.trajectory, self.sim_settings, self.generation
        # The session's chair (fixed or free) at the height the plan sat on, as `sts-studio
        # simulate` plays the same session.
        result = simulate(self.desc, trajectory, settings, progress=progress, cancel=cancel)
        if cancel.is_set():
            return None
        from solvers.session.files import Session, attach_sim_result

        holder = attach_sim_result(Session(clip_path=""), result)
        with self.lock:
            if generation != self.generation or trajectory is not self.trajectory:
                raise InputError("the trajectory changed while simulating; send it again")
            self.sim_result = result
            self.sim_traces, self.sim_summary = holder.sim_traces, holder.sim_summary
            self.dirty = True
        return result

    def compare(self, progress: Progress, cancel: threading.Event) -> dict[str, CompareArm]:
        """Identified, CAD and markers-only, each planned and simulated on this rise (a job).

        As ``sts-studio batch`` runs them: the identified arm first, the others at its time scale,
        so the arms differ only in the mass model or the COM task. Alignment settings are the
        session's, so all three sit on the same chair and share the timeline.
        """
        from solvers.batch import MODELS
        from solvers.retarget.retargeter import retarget_clip
        from solvers.sim.playback import simulate

        with self.lock:
            if self.full_clip is None:
                raise InputError("open a clip first: there is nothing to compare")
            full, rise, desc = self.full_clip, self.rise_index, self.desc
            align_settings = AlignmentSettings.from_json(self.alignment_settings.to_json())
            sim_settings, generation = self.sim_settings, self.generation
        arms: dict[str, CompareArm] = {}
        time_scale: float | None = None
        order = sorted(MODELS, key=lambda m: m != "identified")
        for k, name in enumerate(order):
            if cancel.is_set():
                return {}

            def part(done: float, total: float, k: int = k) -> None:
                progress(k + (done / total if total else 0.0), len(order))

            try:
                out = retarget_clip(full, robot=desc, ik_settings=IKSettings(**MODELS[name]),
                                    rise_index=rise, time_scale=time_scale,
                                    alignment_settings=align_settings, cancel=cancel,
                                    progress=lambda d, t: part(0.4 * d / max(t, 1), 1.0))
                if cancel.is_set():
                    return {}
                result = out.result
                if name == "identified":
                    time_scale = result.time_scale
                sim = simulate(desc, result.trajectory, sim_settings, cancel=cancel,
                               progress=lambda d, t: part(0.4 + 0.6 * d / max(t, 1e-9), 1.0))
                if cancel.is_set():
                    return {}
                from solvers.session.files import Session, attach_sim_result

                holder = attach_sim_result(Session(clip_path=""), sim)
                arms[name] = CompareArm(
                    name=name, label=ARM_LABELS[name], retarget_summary=dict(result.summary()),
                    sim_summary=dict(holder.sim_summary or {}), sim_traces=holder.sim_traces,
                    trajectory_time_s=np.asarray(result.trajectory.time_s, float),
                    joint_names=list(result.trajectory.joint_names))
            except InputError as exc:
                arms[name] = CompareArm(name, ARM_LABELS[name], {}, {}, {}, np.zeros(0), [], error=str(exc))
        with self.lock:
            if generation != self.generation:
                raise InputError("the clip or alignment changed while comparing; compare again")
            self.compare_arms = arms
            self.compare_generation = self.generation
        return arms

    def clear_compare(self) -> None:
        with self.lock:
            self.compare_arms = {}
            self.compare_generation = -1

    def run_batch(self, paths: list[Path], progress: Progress, cancel: threading.Event) -> list[dict]:
        """Every rise of every recording in ``paths`` through the three arms (``sts-studio batch``)."""
        from solvers.batch import MODELS, RiseJob, find_recordings, plan_jobs, run_job

        recordings = find_recordings(paths)
        if not recordings:
            raise InputError("no .c3d or .trc recordings to run")
        jobs, rows = plan_jobs(recordings, tuple(MODELS), self.desc.robot_id, {})
        for k, job in enumerate(jobs):
            if cancel.is_set():
                return []
            progress(k, len(jobs))
            rows += run_job(RiseJob(job.clip, job.mot, job.rise, job.models, job.robot, job.sim,
                                    job.chair_height_m))
        progress(len(jobs), len(jobs))
        with self.lock:
            self.batch_rows = rows
        return rows

    def user_robot_dir(self) -> Path:
        return USER_DIR / "robots" / self.desc.robot_id

    def identify(self, progress: Progress, cancel: threading.Event) -> Any:
        """Re-identify the mass model into the user area and plan with it from now on.

        The shipped ``assets/robots/<id>/`` files are never written here (they are tracked and the
        example sessions record their hash); ``sts-studio identify`` is the explicit way to change them.
        """
        from solvers.robot.identification import run_identification, write_identification_json, write_identified_urdf

        result = run_identification(self.desc, progress=progress, cancel=cancel)
        if cancel.is_set():
            return None
        folder = self.user_robot_dir()
        urdf = write_identified_urdf(self.desc, result, folder / self.desc.identified_urdf_path.name)
        write_identification_json(self.desc, result, folder / "identification.json")
        with self.lock:
            # An absolute file name replaces the directory in RobotDescription's path join.
            self.desc = replace(self.desc, identified_urdf_file=str(urdf.resolve()))
            # The IK plans on the robot re-seated on this clip's chair: give that one the model too.
            self.plan_desc = replace(self.plan_desc, identified_urdf_file=str(urdf.resolve()))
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

    def set_robot(self, robot_id: str, progress: Progress | None = None) -> bool:
        """Put the session on another robot: the clip and human stay, everything the robot shapes
        (posture, chair, alignment, IK, results) is rebuilt. False if it already is that robot.

        A failure leaves the session on the robot it was on.
        """
        report = progress or (lambda d, t: None)
        with self.lock:
            if robot_id == self.desc.robot_id:
                return False
            if self.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before changing the robot")
            old = (self.desc, self.plan_desc, self.posture, self.alignment_settings,
                   IKSettings.from_json(self.ik_settings.to_json()), self.identification)
        report(0, 3)
        desc = load_robot(robot_id)
        posture = desc.sitting_posture()
        report(1, 3)
        try:
            with self.lock:
                self._use_robot(desc, posture)
                if self.clip is not None:
                    self.clip_notes = list(self._recording_notes)
                    # Links, scale and chair height of one robot mean nothing on another.
                    self.alignment_settings = AlignmentSettings(
                        sitting_frame=self.alignment_settings.sitting_frame,
                        heading_rad=self.alignment_settings.heading_rad)
                    self._rebuild_with_notes()
        except BaseException:
            with self.lock:
                (self.desc, self.plan_desc, self.posture, self.alignment_settings, self.ik_settings,
                 self.identification) = old
                if self.clip is not None:
                    self._rebuild_with_notes()
            raise
        report(3, 3)
        return True

    def _use_robot(self, desc: RobotDescription, posture: Any) -> None:
        """Swap the robot and drop what was computed on the old one (under ``lock``)."""
        self.desc, self.plan_desc, self.posture = desc, desc, posture
        self.identification = None
        self.compare_arms, self.compare_generation = {}, -1
        self.last_report = None
        self._invalidate_alignment()
        self.dirty = True

    def robot_summary(self) -> str:
        """The robot in words: its id, joint count and mass model file, for the page."""
        names = self.retargeter.joint_names if self.retargeter is not None and hasattr(
            self.retargeter, "joint_names") else None
        n = len(names) if names is not None else len(self.posture.joints_rad)
        return f"{robot_label(self.desc.robot_id)}: {n} joints"

    # ------------------------------------------------------------------------------------------
    # Sessions

    def to_session(self, name: str = "") -> Any:
        from solvers.session.files import Session, clip_ref, sha256_file

        with self.lock:
            if self.clip_path is None:
                raise InputError("there is nothing to save: no clip is loaded")
            clip_file = self._persistent_clip_path(self.clip_path)
            mot = self._persistent_clip_path(self.mot_path) if self.mot_path else None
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
                alignment=_plain_alignment(self.alignment),
                ik_settings=IKSettings.from_json(self.ik_settings.to_json()),
                sim_settings=SimSettings.from_json(self.sim_settings.to_json()),
                name=name, trajectory=self.trajectory, diagnostics=dict(self.diagnostics),
                sim_traces=dict(self.sim_traces), sim_summary=self.sim_summary,
                retarget_summary=self.retarget_summary)

    def _persistent_clip_path(self, path: Path) -> Path:
        # An upload lives in a temp folder that dies with the server; a saved session must keep
        # pointing at its clip, so uploads are copied next to the sessions first. The copy is named
        # by content: an upload of the same name must never change an older session's clip.
        if path.resolve() in {u.resolve() for u in self.uploaded}:
            from solvers.session.files import sha256_file

            digest = sha256_file(path)[:16]
            keep = SAVED_CLIPS_DIR / f"{path.stem}-{digest}{path.suffix}"
            keep.parent.mkdir(parents=True, exist_ok=True)
            if not keep.exists() or sha256_file(keep)[:16] != digest:
                tmp = keep.with_name(f".{keep.name}.tmp")
                shutil.copyfile(path, tmp)
                tmp.replace(keep)
            return keep
        return path

    def is_example(self, path: Path) -> bool:
        """A session that ships with the project (``sessions/example_*.json``)."""
        try:
            real = Path(path).resolve()
        except OSError:
            return False
        return real.parent == SESSIONS_DIR.resolve() and bool(EXAMPLE_SESSION_RE.match(real.name))

    def save(self, path: Path) -> Path:
        from solvers.session.files import save_session

        path = self.check_path(path)
        if self.is_example(path):
            raise InputError(f"{path.name} is an example that ships with the project and opens read-only; "
                             "type a new name and press Save as")
        session = self.to_session(name=path.stem)
        with self.lock:
            revision_saved = (self.generation, id(self.trajectory), id(self.sim_result))
        out = save_session(session, path)
        with self.lock:
            self.session_path, self.read_only = out, False
            # Only clear the dirty marker if nothing changed while the file was being written.
            if revision_saved == (self.generation, id(self.trajectory), id(self.sim_result)):
                self.dirty = False
        return out

    def load(self, path: Path, progress: Progress | None = None) -> list[str]:
        """Load a session file: settings first, then the clip, then the saved arrays if valid."""
        from solvers.session.files import load_session, resolve_clip_path

        from solvers.session.files import check_frames_against_clip

        path = self.check_path(path)
        session = load_session(path, allowed_roots=(SESSIONS_DIR, ASSETS_DIR))
        clip_file = resolve_clip_path(session.clip_path)
        mot = resolve_clip_path(session.mot_path, "clip.mot_path") if session.mot_path else None
        switched_from = None
        if session.robot_id != self.desc.robot_id:
            desc = load_robot(session.robot_id)
            posture = desc.sitting_posture()
            with self.lock:
                if self.retargeter_busy:
                    raise InputError("the clip is being solved; cancel it before loading a session")
                switched_from = (self.desc, self.plan_desc, self.posture, self.identification)
                self._use_robot(desc, posture)
        try:
            self.load_clip(clip_file, mot, session.rise_index, progress=progress, from_session=True)
            check_frames_against_clip(session, self.n_frames)
        except BaseException:
            if switched_from is not None:
                with self.lock:
                    self._use_robot(*switched_from[:3])
                    self.identification = switched_from[3]
                    if self.clip is not None:
                        self._rebuild_with_notes()
            raise
        with self.lock:
            self.alignment_settings = session.alignment_settings
            self.ik_settings = session.ik_settings
            self.sim_settings = session.sim_settings
        self._rebuild_with_notes()
        warnings = list(session.warnings)
        with self.lock:
            if self.retargeter is not None:
                self._apply_settings_to(self.retargeter)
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
                refused = [w for w in session.warnings if w.startswith("sidecar")]
                reason = refused[0].removesuffix("; results will be recomputed") if refused else ""
                self.results_refused = reason or "the saved results are stale or missing"
            self.session_path = path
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
            cf = min(f, self.n_frames - 1)
            view = FrameView(frame=cf, time_s=cf / self.rate_hz, past_clip_end=f > cf)
            view.sim_time_s = self.sim_time_at(f)
            self._human_view(view)
            self._robot_view(view)
            self._ghost_view(view)
            return view

    def _to_robot(self, points: np.ndarray) -> np.ndarray:
        if self.alignment is None:
            return points
        return np.asarray(self.alignment.human_to_robot(points), float)

    def _human_view(self, view: FrameView) -> None:
        clip, f = self.clip, view.frame
        if clip is None:
            return
        f = min(f, clip.n_frames - 1)
        view.markers = self._to_robot(clip.markers[f])
        view.marker_groups = self.marker_groups()
        human = self.human
        if human is not None:
            view.human_com = self._to_robot(human.com_m[f][None])[0]
            centres = human.joint_centres
            edges = [(a, b) for a, b in human.skeleton_edges if a in centres and b in centres]
            if edges:
                pts = np.array([[centres[a][f], centres[b][f]] for a, b in edges]).reshape(-1, 3)
                view.skeleton = self._to_robot(pts).reshape(-1, 2, 3)
        for plate in clip.plates:
            i = int(round(view.time_s * plate.rate_hz))
            if 0 <= i < plate.n_samples and np.all(np.isfinite(plate.cop_m[i])):
                cop = self._to_robot(plate.cop_m[i][None])[0]
                force = plate.force_n[i]
                if self.alignment is not None and hasattr(self.alignment, "human_to_robot"):
                    # Map the force as a direction: the difference of two mapped points.
                    tip = self._to_robot((plate.cop_m[i] + force * 1e-3)[None])[0]
                    force = (tip - cop) * 1e3
                view.cops.append((cop, force))

    def _robot_view(self, view: FrameView) -> None:
        f = view.frame
        r = None if self.retargeter_busy else self.retargeter
        t = self.trajectory
        # The live solver's pose wins where it has solved this frame (a weight change, a Step);
        # otherwise the solved trajectory (e.g. loaded from a session); otherwise the sitting pose.
        live = r is not None and self._solver_has(r, f)
        if not live and t is not None and f < t.n_frames:
            view.base_pos, view.base_quat_wxyz = t.base_pos_m[f], t.base_quat_wxyz[f]
            view.joints_rad = dict(zip(t.joint_names, t.joints_rad[f]))
            view.com_planned = t.com_planned_m[f]
        elif r is not None:
            try:
                view.base_pos, view.base_quat_wxyz, view.joints_rad = r.robot_pose(f)
            except (InputError, SolverError, IndexError) as exc:
                log.debug("no robot pose at frame %d: %s", f, exc)
        if r is not None:
            try:
                view.com_planned = np.asarray(r.com_target_at(f))
                virtual, targets, _ = r.marker_points(f)
                view.virtual_markers, view.marker_targets = np.asarray(virtual), np.asarray(targets)
            except (InputError, SolverError, IndexError) as exc:
                log.debug("no marker points at frame %d: %s", f, exc)
        if t is not None and t.zmp_m is not None and f < len(t.zmp_m):
            view.zmp = t.zmp_m[f]
        if view.base_pos is None:
            p = self.posture
            view.base_pos, view.base_quat_wxyz = np.asarray(p.base_pos_m), np.asarray(p.base_quat_wxyz)
            view.joints_rad = dict(p.joints_rad)

    def _solver_has(self, r: Any, f: int) -> bool:
        if self.last_report is not None and getattr(self.last_report, "frame", None) == f:
            return True
        solved = getattr(r, "solved", None)
        return solved is not None and 0 <= f < len(solved) and bool(solved[f])

    def _ghost_view(self, view: FrameView) -> None:
        t = view.sim_time_s if view.sim_time_s is not None else view.time_s
        fallback = list(self.trajectory.joint_names) if self.trajectory is not None else []
        view.ghost = _replay_pose(self.sim_traces, t, fallback)
        if self.compare_generation == self.generation:
            for name, arm in self.compare_arms.items():
                pose = _replay_pose(arm.sim_traces, t, arm.joint_names)
                if pose is not None:
                    view.compare[name] = pose

    def set_frame(self, frame: int) -> int:
        with self.lock:
            self.frame = int(np.clip(frame, 0, self.timeline_frames - 1))
            return self.frame


def _replay_pose(tr: dict, t: float, fallback_names: list[str]
                 ) -> tuple[np.ndarray, np.ndarray, dict[str, float]] | None:
    """The replayed robot at simulation time ``t`` (the last pose once the replay has ended)."""
    if not tr or "replay_time_s" not in tr or "replay_joints_rad" not in tr:
        return None
    times = np.asarray(tr["replay_time_s"], float)
    if not len(times):
        return None
    names = [str(n) for n in tr.get("replay_joint_names", tr.get("joint_names", []))] or fallback_names
    i = int(np.clip(np.searchsorted(times, t - 1e-9), 0, len(times) - 1))
    return (tr["replay_base_pos_m"][i], tr["replay_base_quat_wxyz"][i],
            dict(zip(names, tr["replay_joints_rad"][i])))


def _prepare(full: Any, rise_index: int | None) -> tuple[Any, Any, list[str]]:
    """The rise as the pipeline plans it, its human model, and notes on a seat-off at the start."""
    from solvers.retarget.lead_in import prepared_rise

    clip = full.select_rise(rise_index) if rise_index is not None else full
    notes = []
    seat_off = clip.events.get("seat_off")
    if seat_off is not None and float(seat_off) < EARLY_SEAT_OFF_S:
        notes.append(f"seat-off detected at {float(seat_off):.2f} s: the recording starts as the person "
                     "leaves the seat, so there is no measured seated phase")
    clip = prepared_rise(clip)
    lead = float(clip.events.get("lead_in_s", 0.0))
    if lead > 0:
        notes.append(f"a seated lead-in of {lead:.2f} s was added in front of the recording "
                     "(too little seated time before seat-off to plan the rise)")
    return clip, _estimate_human(clip), notes


def _count_rises(clip: Any) -> int:
    from solvers.human.events import split_rises

    try:
        return max(1, len(split_rises(clip)))
    except InputError:
        return 1


def _estimate_human(clip: Any) -> Any:
    from solvers.human.segment_model import estimate_human

    return estimate_human(clip)


def _plain_alignment(alignment: Any) -> dict | None:
    if alignment is None or not hasattr(alignment, "to_json"):
        return None
    from solvers.jsonable import to_jsonable

    return to_jsonable(alignment.to_json())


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
    if not SESSIONS_DIR.is_dir():
        return {}
    return {p.name: p for p in sorted(SESSIONS_DIR.glob("*.json"))}
