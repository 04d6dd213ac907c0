"""placo IK retargeting (paper section III, step 4): feet and COM HARD, markers SOFT.

A floating-base ``placo.KinematicsSolver`` on the IK mass model (identified by default), with one
task object per concern, each in its module under solvers/retarget/tasks/: ``feet`` (HARD soles),
``com`` (per-axis COM; modes 3d, sagittal, off), ``seat`` (HARD until seat-off, then released and
one-sided), ``pelvis`` (soft pull toward the sitting tilt), ``markers`` (SOFT, weighted from
``IKSettings``) and ``regularization``; plus joint limits and velocity limits from the clip rate.

The COM target is solvers.retarget.com_plan.plan_com: ZMP-feasible, on the slowest clock it
needs. Its seated phase must be reachable with the pelvis on the seat, so ``Retargeter`` tracks
a first plan SOFT through the seat phase, re-plans with the seated COM pinned to what that pass
reached, then solves frame by frame with the COM HARD, warm-started from the previous frame (the
seated frames take the seat pass's poses). A frame the hard COM cannot meet is retried with the
COM soft and flagged.
"""
from __future__ import annotations

import copy
import logging
import threading
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Literal

import numpy as np
import pinocchio as pin
import placo

from solvers.retarget.alignment import Alignment, levelled_soles, sitting_q
from solvers.retarget.com_plan import ComPlan, ComPlanSettings, RobotSummary, SoleBox, plan_com
from solvers.errors import InputError, SolverError
from solvers.geometry import signed_distance_inside
from solvers.human.landmarks import GROUPS, LANDMARK_GROUP
from solvers.retarget.tasks.com import SEATED_PASS_WEIGHT, ComTask, hard_axes
from solvers.retarget.tasks.feet import FeetTask
from solvers.retarget.tasks.markers import MarkerTasks, lowpass_markers, marker_validity
from solvers.retarget.tasks.pelvis import PelvisTiltTask
from solvers.retarget.tasks.regularization import RegularizationTask
from solvers.retarget.tasks.seat import SEAT_FRAME, SeatTask, release_weight
from solvers.retarget.centroidal import CentroidalPath, centroidal_path
from solvers.retarget.floor_clearance import FloorClearance, floor_clearance
from solvers.retarget.held_feet import HeldFeetReplay, held_feet_replay
from solvers.retarget.rehearsal import Rehearsal, rehearse
from solvers.sim.pd_stability import DelayCheck, pd_check
from solvers.retarget.tipping import TipCheck, tipping_check
from solvers.quat import xyzw_to_wxyz
from solvers.robot.description import RobotDescription
from solvers.robot.urdf_spec import kinematic_urdf, urdf_with_extra_frames
from solvers.settings import COM_MODES, IKSettings, SimSettings
from solvers.trajectory import RobotTrajectory, pace

SEAT_PHASE_MARGIN_S = 0.15
FIRST_SOLVE_VELOCITY_SHARE = 0.8
LIMIT_TOLERANCE_RAD = 1e-3

Progress = Callable[[int, int], None]
# What a verdict says, as data (``RetargetResult.verdict_kind``); ``verdict()`` is its English.
VerdictKind = Literal["feasible", "infeasible", "no_plan"]
log = logging.getLogger(__name__)


@dataclass
class FrameReport:
    """What one frame's solve achieved (m). ``before`` holds the same figures before a step."""

    frame: int
    com_error_m: float
    marker_rms_m: float
    marker_max_m: float
    flagged: bool = False
    retried: bool = False  # the hard COM was not met: solved again with the COM soft
    solver_failed: bool = False  # the QP raised (no pose meets every hard task); ``message`` has its text
    # Before seat-off the pose is the seat pass's (``Retargeter._seated_pass``); ``replanned``: this
    # solve re-made the plan and that pass first, because a weight or the COM mode had changed.
    seated: bool = False
    replanned: bool = False
    active_limits: list[str] = field(default_factory=list)
    message: str = ""
    before: dict[str, float] | None = None

    def figures(self) -> dict[str, float]:
        return {"com_error_m": self.com_error_m, "marker_rms_m": self.marker_rms_m,
                "marker_max_m": self.marker_max_m}


@dataclass
class RetargetResult:
    """A solved clip: trajectory, per-frame diagnostics and the stability preview."""

    trajectory: RobotTrajectory
    reports: list[FrameReport]
    zmp_margin_m: np.ndarray  # (T,) signed distance of the planned ZMP inside the feet (NaN before release)
    support_polygon: np.ndarray  # (K,2)
    seat_off_frame: int
    fps: float
    cancelled: bool = False
    time_scale: float = 1.0
    plan_feasible: bool | None = None  # None when the COM is off (no plan)
    plan_reason: str = ""
    planned_margin_min_m: float = float("nan")  # cart-table ZMP of the COM plan, after seat-off
    lead_in_s: float = 0.0
    joint_speed_ratio_max: float = float("nan")  # planned joint speed / URDF limit, worst frame
    chair_height_m: float | None = None  # the seat the robot plans on
    human_chair_height_m: float | None = None  # the human's seat scaled to the robot, if estimated
    # The pivot model on the solved IK's multibody ZMP (solvers.retarget.tipping); None: not run.
    tip: TipCheck | None = None
    # The faster plans that were solved and refused because the robot tipped over (time scale,
    # the edge it tipped on), fastest first; empty when the first plan solved was kept.
    tipped_at: tuple[tuple[float, str], ...] = ()
    # The lowest any non-sole body of the solved motion comes to the floor, on the true robot's
    # collision geometry (solvers.retarget.floor_clearance); None: not checked.
    floor: FloorClearance | None = None
    # The plan played under the joint PD with the feet welded (solvers.retarget.held_feet); None:
    # not run (another check had already refused the plan).
    held: HeldFeetReplay | None = None
    # The faster plans refused because the PD could not follow them with the feet held (time
    # scale, what happened), fastest first.
    held_fell_at: tuple[tuple[float, str], ...] = ()
    # The faster plans refused because, after seat-off, a body went into the floor as the PD holds
    # the pose (time scale, the body), fastest first.
    floor_at: tuple[tuple[float, str], ...] = ()
    # Each joint's PD loop under the simulation settings' gains and delay (solvers.sim.pd_stability):
    # a property of the controller, not of the plan, so it warns and never refuses; None: not run.
    pd: DelayCheck | None = None
    # The plan played free on the planner's robot under the simulation settings
    # (solvers.retarget.rehearsal); None: not run (another check had already refused the plan).
    rehearsal: Rehearsal | None = None
    # The faster plans refused because their rehearsal did not stand (time scale, how), fastest first.
    rehearsed_at: tuple[tuple[float, str], ...] = ()

    @property
    def into_floor(self) -> bool:
        return self.floor is not None and self.floor.into_floor

    @property
    def falls_held(self) -> bool:
        return self.held is not None and self.held.falls

    @property
    def rehearsal_fails(self) -> bool:
        return self.rehearsal is not None and self.rehearsal.fails

    @property
    def into_floor_after_seat_off(self) -> bool:
        """The floor touch comes in the rise, whose poses follow the COM plan and so its clock;
        before seat-off the pose is the seated pass's, which a slower clock does not move."""
        if not self.into_floor or self.floor is None or self.floor.time_s is None:
            return False
        t = self.trajectory.time_s
        return len(t) > self.seat_off_frame >= 0 and self.floor.time_s >= float(t[self.seat_off_frame])

    @property
    def statically_feasible(self) -> bool:
        """Every check but the held-feet replay passes (the replay only runs then)."""
        return bool(self.plan_feasible) and not self.flagged_frames and \
            self.joint_speed_ratio_max <= 1.0 + 1e-6 and not self.into_floor and not self.tips_over

    @property
    def tips_over(self) -> bool:
        return self.tip is not None and self.tip.tips_over

    @property
    def feasible(self) -> bool:
        """The plan keeps the ZMP inside the soles, the IK met it on every frame within the
        joint speed limits, the whole-body motion the IK found neither goes into the floor nor
        tips the robot over, the joint PD can follow it, and the planner's robot, played free
        under the simulation settings, stands up."""
        return self.statically_feasible and not self.falls_held and not self.rehearsal_fails

    def verdict(self) -> str:
        """One line a user reads before simulating."""
        if self.plan_feasible is None:
            return f"no COM plan (markers only): nothing guarantees balance{self._pd_caveat()}"
        if self.feasible:
            slow = pace(self.time_scale)
            refused = []
            if self.tipped_at:
                refused.append(f"at {_listed(self.tipped_at)} the whole-body motion tips the robot "
                               f"over its {self.tipped_at[-1][1]}")
            if self.held_fell_at:
                refused.append(f"at {_listed(self.held_fell_at)} the joint PD lags the motion: with "
                               f"the feet held, the {self.held_fell_at[-1][1]}")
            if self.floor_at:
                refused.append(f"at {_listed(self.floor_at)} the {self.floor_at[-1][1]} goes into "
                               f"the floor in the rise")
            if self.rehearsed_at:
                refused.append(f"at {_listed(self.rehearsed_at)} the rehearsal on the planner's model "
                               f"did not stand ({self.rehearsed_at[-1][1]})")
            why = f" ({'; '.join(refused)})" if refused else ""
            return (f"feasible {slow}: planned ZMP at least {self.planned_margin_min_m * 100:.1f} cm "
                    f"inside the feet after seat-off{why}{self._pd_caveat()}")
        if not self.plan_feasible:
            return f"infeasible: {self.plan_reason}"
        if self.flagged_frames:
            return (f"infeasible: the IK could not meet the COM plan on {len(self.flagged_frames)} "
                    f"frame(s), first at frame {self.flagged_frames[0]}")
        if self.joint_speed_ratio_max > 1.0 + 1e-6:
            return (f"infeasible: planned joint speeds reach {self.joint_speed_ratio_max:.2f}x the "
                    f"velocity limits")
        if self.into_floor:
            assert self.floor is not None
            return f"infeasible: {self.floor.reason()}"
        if self.tips_over:
            assert self.tip is not None
            return f"infeasible: {self.tip.reason()}"
        if self.falls_held:
            assert self.held is not None
            return f"infeasible: {self.held.reason()}"
        assert self.rehearsal is not None
        slower = [r for r in self.rehearsed_at if r[0] > self.time_scale + 1e-9]
        also = f"; played at {_listed(tuple(slower))} it did not stand either" if slower else ""
        return f"infeasible: {self.rehearsal.reason()}{also}{self._pd_caveat()}"

    @property
    def verdict_kind(self) -> VerdictKind:
        """"no_plan" with the COM task off (nothing plans the balance), else whether it is feasible."""
        if self.plan_feasible is None:
            return "no_plan"
        return "feasible" if self.feasible else "infeasible"

    def verdict_headline(self) -> str:
        """The verdict without its PD caveat, which ``pd.warning()`` (``pd_warning``) says alone."""
        verdict, caveat = self.verdict(), self._pd_caveat()
        return verdict[: len(verdict) - len(caveat)] if caveat and verdict.endswith(caveat) else verdict

    def _pd_caveat(self) -> str:
        """" · but <the unstable PD loops>", or "" when every loop is stable at the delay."""
        warning = "" if self.pd is None else self.pd.warning()
        return f" · but {warning}" if warning else ""

    @property
    def flagged_frames(self) -> list[int]:
        return [r.frame for r in self.reports if r.flagged]

    def active_limit_frames(self) -> dict[str, int]:
        """How many frames each joint spent at a position limit."""
        counts: dict[str, int] = {}
        for r in self.reports:
            for name in r.active_limits:
                counts[name] = counts.get(name, 0) + 1
        return dict(sorted(counts.items(), key=lambda kv: -kv[1]))

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {
            "com_error_m": np.array([r.com_error_m for r in self.reports]),
            "marker_rms_m": np.array([r.marker_rms_m for r in self.reports]),
            "marker_max_m": np.array([r.marker_max_m for r in self.reports]),
            "flagged": np.array([r.flagged for r in self.reports]),
            "active_limit_count": np.array([len(r.active_limits) for r in self.reports]),
            "zmp_margin_m": self.zmp_margin_m,
            "support_polygon": self.support_polygon,
        }

    def summary(self) -> dict:
        com = np.array([r.com_error_m for r in self.reports])
        rms = np.array([r.marker_rms_m for r in self.reports])
        after = self.zmp_margin_m[np.isfinite(self.zmp_margin_m)]
        return {
            "frames": len(self.reports),
            "fps": float(self.fps),
            "com_error_max_m": float(np.max(com)) if com.size else float("nan"),
            "com_error_rms_m": float(np.sqrt(np.mean(com**2))) if com.size else float("nan"),
            "marker_rms_m": float(np.sqrt(np.mean(rms**2))) if rms.size else float("nan"),
            "flagged_frames": self.flagged_frames,
            "active_limit_frames": self.active_limit_frames(),
            "zmp_margin_min_m": float(np.min(after)) if after.size else float("nan"),
            "feasible": self.feasible,
            "verdict": self.verdict(),
            "verdict_kind": self.verdict_kind,
            "verdict_headline": self.verdict_headline(),
            "time_scale": float(self.time_scale),
            "planned_margin_min_m": float(self.planned_margin_min_m),
            "lead_in_s": float(self.lead_in_s),
            "chair_height_m": self.chair_height_m,
            "human_chair_height_m": self.human_chair_height_m,
            "joint_speed_ratio_max": float(self.joint_speed_ratio_max),
            "tips_over": self.tips_over,
            "tip_angle_max_rad": float("nan") if self.tip is None else float(self.tip.angle_max_rad),
            "tip_over_s": None if self.tip is None else self.tip.tip_over_s,
            "tip_edge": None if self.tip is None or not self.tip.angle_max_rad else self.tip.edge,
            "tipped_at_time_scales": [scale for scale, _ in self.tipped_at],
            "floor_clearance_min_m": None if self.floor is None else float(self.floor.min_m),
            "floor_clearance_body": None if self.floor is None else (self.floor.body or None),
            # The same body at the same time at the planned angles, before the PD's gravity sag.
            "floor_clearance_planned_m": None if self.floor is None else float(self.floor.planned_min_m),
            "held_feet_fall_s": None if self.held is None else self.held.fall_s,
            "held_feet_fall": None if self.held is None else (self.held.what or None),
            "held_feet_settings": None if self.held is None else self.held.settings,
            "held_fell_at_time_scales": [scale for scale, _ in self.held_fell_at],
            "floor_at_time_scales": [scale for scale, _ in self.floor_at],
            "rehearsal_stood_up": None if self.rehearsal is None else self.rehearsal.stood_up,
            "rehearsal_fall_s": None if self.rehearsal is None else self.rehearsal.fall_s,
            "rehearsal_failure": None if self.rehearsal is None else (self.rehearsal.what or None),
            "rehearsal_mass_model": None if self.rehearsal is None else self.rehearsal.mass_model,
            "rehearsed_at_time_scales": [scale for scale, _ in self.rehearsed_at],
            # The joint PD's delay margin at the simulation's gains, and the loops unstable at its delay.
            "pd_delay_margin_ms": None if self.pd is None else _finite_or_none(self.pd.margin_s * 1e3),
            "pd_delay_margin_joint": None if self.pd is None else (self.pd.margin_joint or None),
            "pd_unstable_joints": [] if self.pd is None else [u.joint for u in self.pd.unstable],
            "pd_warning": None if self.pd is None else (self.pd.warning() or None),
            "cancelled": self.cancelled,
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _listed(at: tuple[tuple[float, str], ...]) -> str:
    """The time scales of refused passes, "1x" or "1x, 1.2x and 1.4x"."""
    scales = [f"{scale:g}x" for scale, _ in at]
    return scales[0] if len(scales) == 1 else f"{', '.join(scales[:-1])} and {scales[-1]}"


def augmented_urdf(urdf: str, alignment: Alignment, desc: RobotDescription) -> tuple[str, dict[str, str]]:
    """The IK model's URDF plus one massless frame per marker and one at the seat contact.

    Returns the URDF text and the frame name of each marker label.
    """
    frames: dict[str, str] = {}
    extra: dict[str, tuple[str, tuple[float, float, float]]] = {}
    for k, (label, offset) in enumerate(sorted(alignment.marker_offsets.items())):
        name = f"marker_{k:03d}"
        frames[label] = name
        extra[name] = (alignment.marker_links[label], tuple(np.asarray(offset, float)))
    extra[SEAT_FRAME] = (desc.root_link, tuple(np.asarray(desc.seat_contact_centre, float)))
    extra.update(desc.extra_frames)
    return urdf_with_extra_frames(urdf, extra), frames


class Retargeter:
    """Frame-by-frame IK of one clip. The studio drives it live; ``solve_clip`` runs it headless."""

    def __init__(self, clip, human, desc: RobotDescription, alignment: Alignment,
                 settings: IKSettings | None = None, plan_settings: ComPlanSettings | None = None,
                 time_scale: float | None = None, sim_settings: SimSettings | None = None):
        """``time_scale`` None lets the COM plan choose the smallest feasible slow-down; a number
        fixes it. ``settings`` is copied: the live API changes the retargeter's own settings,
        never the caller's. ``sim_settings``: the simulation the motion is meant for, which the
        held-feet replay plays it with (``solvers.retarget.held_feet``; default: the defaults)."""
        self.clip, self.human, self.desc, self.alignment = clip, human, desc, alignment
        self.settings = IKSettings() if settings is None else copy.deepcopy(settings)
        self.sim_settings = SimSettings() if sim_settings is None else copy.deepcopy(sim_settings)
        self.plan_settings = ComPlanSettings() if plan_settings is None else plan_settings
        if self.settings.com_mode not in COM_MODES:
            raise InputError(f"unknown COM mode {self.settings.com_mode!r}; expected one of {COM_MODES}")
        if time_scale is not None and not (np.isfinite(time_scale) and 0.2 <= time_scale <= 10.0):
            raise InputError(f"time scale must be between 0.2 and 10, got {time_scale!r}")
        self.fixed_time_scale = time_scale
        self.clip_rate_hz = float(clip.rate_hz)
        self.time_scale = 1.0 if time_scale is None else float(time_scale)
        self.rate_hz = self.clip_rate_hz / self.time_scale
        self.n_frames = int(clip.n_frames)
        self._lock = threading.RLock()
        self.posture = desc.sitting_posture()
        self._build_solver()
        self._map_targets()
        self.seat_off_frame = self._seat_off_frame()
        self.pelvis.set_rise(self.seat_off_frame, self._end_of_rise_frame(), self.n_frames)
        self._set_time_scale(self.time_scale)
        self.plan: ComPlan | None = None
        self._plan_key: tuple | None = None
        # Plans at this time scale or faster were refused when solved, because they tipped the robot
        # over or the PD could not follow them with the feet held (None: none was).
        self._refused_scale: float | None = None
        self._tipped_at: tuple[tuple[float, str], ...] = ()
        self._held_fell_at: tuple[tuple[float, str], ...] = ()
        self._floor_at: tuple[tuple[float, str], ...] = ()
        self._rehearsed_at: tuple[tuple[float, str], ...] = ()
        # A solved clip's verdict plays it free on the planner's robot (solvers.retarget.rehearsal).
        self.rehearse_plans = True
        self._ensure_plan()
        self.q_frames = np.tile(self.q_sit, (self.n_frames, 1))
        self.solved = np.zeros(self.n_frames, dtype=bool)
        self.reports: list[FrameReport | None] = [None] * self.n_frames
        self.current_frame = 0

    # ------------------------------------------------------------------ model and tasks
    def _build_solver(self) -> None:
        urdf_path = self.desc.urdf_for(self.settings.mass_model)
        text, self.marker_frames = augmented_urdf(kinematic_urdf(urdf_path.read_text()), self.alignment,
                                                  self.desc)
        self.robot = placo.RobotWrapper(str(urdf_path.parent), placo.Flags.ignore_collisions, text)
        model = self.robot.model
        self.q_sit = levelled_soles(model, sitting_q(model, self.posture), self.desc.sole_frames)
        self.robot.state.q = self.q_sit.copy()
        self.robot.update_kinematics()
        self.joint_names = list(self.robot.joint_names())
        self._joint_q_idx = np.array([model.joints[model.getJointId(j)].idx_q for j in self.joint_names])
        self._q_lower = model.lowerPositionLimit[self._joint_q_idx]
        self._q_upper = model.upperPositionLimit[self._joint_q_idx]
        scale = self.settings.velocity_limit_scale
        for name in self.joint_names:
            jid = model.getJointId(name)
            self.robot.set_velocity_limit(name, float(model.velocityLimit[model.joints[jid].idx_v]) * scale)
        solver = placo.KinematicsSolver(self.robot)
        solver.mask_fbase(False)
        solver.enable_joint_limits(True)
        solver.enable_velocity_limits(True)
        solver.dt = 1.0 / self.rate_hz
        self.solver = solver
        groups = {label: self._group_of(label) for label in self.marker_frames}
        self.feet = FeetTask(solver, self.robot, self.desc.sole_frames)
        self.com = ComTask(solver, self.robot.com_world().copy())
        self.seat = SeatTask(solver, self.robot, self.desc.root_link, self.desc.seat_contact_radius_m)
        self.markers = MarkerTasks(solver, self.robot, self.marker_frames, groups)
        self.pelvis = PelvisTiltTask(solver, self.robot, self.desc.root_link)
        self.regularization = RegularizationTask(solver, self.settings.regularization)
        self.regularization.configure(self.joint_names, self.desc.distal_joints)
        self.markers.configure(self.settings)
        self.com.configure(self.settings.com_mode)
        self.total_mass_kg = float(self.robot.total_mass())

    @property
    def marker_tasks(self) -> dict[str, placo.PositionTask]:
        return self.markers.tasks

    @property
    def marker_weights(self) -> dict[str, float]:
        """Each marker's weight as ``settings`` gives it (read-only: change it with ``set_weight``)."""
        return self.markers.weights(self.settings)

    def _group_of(self, label: str) -> str:
        column = self.clip.labels.index(label)
        for landmark, c in self.clip.landmarks.items():
            if c == column:
                return LANDMARK_GROUP.get(landmark, "trunk")
        return "trunk"

    def hard_com_axes(self) -> list[int]:
        return hard_axes(self.settings.com_mode)

    # ------------------------------------------------------------------ targets
    def _map_targets(self) -> None:
        labels = list(self.marker_tasks)
        cols = [self.clip.labels.index(lb) for lb in labels]
        self.marker_labels = labels
        points = self.clip.markers[:, cols, :]
        self.marker_valid = marker_validity(self.clip.valid[:, cols], points)
        raw = self.alignment.human_to_robot(points)
        self.marker_targets = lowpass_markers(raw, self.marker_valid, self.clip_rate_hz)
        self.com_human_robot = self.alignment.human_to_robot(self.human.com_m)

    def _seat_off_frame(self) -> int:
        t = self.clip.events.get("seat_off")
        if t is None:
            raise InputError("the clip has no seat-off event; cannot plan the seated phase")
        return int(np.clip(round(t * self.clip_rate_hz), 1, self.n_frames - 1))

    def _release_frames(self) -> int:
        return max(1, int(round(self.settings.seat_release_s * self.rate_hz)))

    def seat_weight(self, frame: int) -> float | None:
        """None while the seat is HARD; then the soft weight of the smooth release."""
        return release_weight(frame, self.seat_off_frame, self._release_frames())

    def _robot_max_com_z(self) -> float:
        """COM height of the IK model standing straight with the feet where they are."""
        model = self.robot.model
        data = model.createData()
        q = pin.neutral(model)
        pin.framesForwardKinematics(model, data, q)
        soles = [data.oMf[model.getFrameId(f)].translation for f in self.desc.sole_frames]
        return float(pin.centerOfMass(model, data, q)[2] - np.mean([s[2] for s in soles]))

    def robot_summary(self) -> RobotSummary:
        """What the COM plan needs of this robot, from the IK model in its sitting posture."""
        self.robot.state.q = self.q_sit.copy()
        self.robot.update_kinematics()
        soles = np.array([self.robot.get_T_world_frame(f)[:3, 3] for f in self.desc.sole_frames])
        floor_z = float(soles[:, 2].mean())
        return RobotSummary(seated_com_m=self.robot.com_world().copy(),
                            standing_com_height_max_m=floor_z + self._robot_max_com_z(),
                            soles=SoleBox.from_polygon(self.desc.support_polygon(soles)),
                            floor_z_m=floor_z)

    def _plan(self) -> ComPlan:
        """The feasible COM plan (com_plan.plan_com), made consistent with the seat.

        A human-like COM path during trunk flexion is not always reachable with the pelvis on the
        seat, so the first plan is tracked SOFT through the seated phase with the seat as planned;
        the second plan pins the seated phase to what that pass reached and re-plans the rest.
        """
        summary = self.robot_summary()
        # The robot starts every clip in its sitting posture: that is where the plan starts too.
        f_sit = 0
        human = self.com_human_robot
        scales = self._time_scales()
        # This first plan is always re-planned below: what would make it feasible is asked there.
        plan = plan_com(human, self.clip_rate_hz, f_sit, self.seat_off_frame, summary,
                        self.plan_settings, time_scales=scales, suggest=False)
        # Pin the seated phase to what the seat pass reached at the plan's clock; once more if
        # pinning it asked for a slower clock, since the seat pass depends on it.
        for _ in range(2):
            scale = plan.time_scale
            self._set_time_scale(scale)
            reached = self._seated_pass(plan.com_target_m)
            plan = plan_com(human, self.clip_rate_hz, f_sit, self.seat_off_frame, summary,
                            self.plan_settings, seated_com_m=reached[: self.seat_off_frame],
                            time_scales=tuple(s for s in scales if s >= scale))
            if plan.time_scale == scale:
                break
        self._set_time_scale(plan.time_scale)
        self.robot.state.q = self.q_sit.copy()
        self.robot.update_kinematics()
        self.com.configure(self.settings.com_mode)
        return plan

    def _settings_key(self) -> tuple:
        return (self.settings.com_mode, tuple(sorted(self.marker_weights.items())))

    def _ensure_plan(self) -> None:
        """(Re)plan when the COM mode or a marker weight changed since the last plan: the seated
        phase of the plan is what the seat-aware pass reached with those weights."""
        key = self._settings_key()
        if key == self._plan_key:
            return
        self._plan_key = key
        self.q_seated = np.zeros((0, self.robot.model.nq))
        if self.settings.com_mode == "off":
            # Markers only: no COM in any pass. The reference is kept for display only.
            self.plan = None
            self._set_time_scale(self.time_scale if self.fixed_time_scale is None
                                 else self.fixed_time_scale)
            self.com_target = self.com_human_robot.copy()
        else:
            self.plan = self._plan()
            self.com_target = self.plan.com_target_m

    def _time_scales(self) -> tuple[float, ...]:
        if self.fixed_time_scale is not None:
            return (float(self.fixed_time_scale),)
        if self._refused_scale is None:
            return self.plan_settings.time_scales
        return tuple(s for s in self.plan_settings.time_scales if s > self._refused_scale + 1e-9)

    def _slower_plan_may_help(self, result: RetargetResult) -> bool:
        """The solved plan tips over, the joint PD cannot follow it with the feet held, or it puts a
        body into the floor after seat-off, and a slower one the plan may choose exists: a slower
        rise needs less angular momentum, so less floor moment beyond the feet, slower swings,
        which the PD lags less, and another COM path through the rise, so other poses."""
        if self.fixed_time_scale is not None or self.settings.com_mode == "off":
            return False
        if not (result.tips_over or result.falls_held or result.into_floor_after_seat_off
                or result.rehearsal_fails):
            return False
        if result.rehearsal_fails and not (result.tips_over or result.falls_held) and \
                result.pd is not None and result.pd.unstable_legs:
            return False  # a leg loop unstable at this delay is the controller's, at any pace
        if not result.plan_feasible or result.flagged_frames or \
                (result.into_floor and not result.into_floor_after_seat_off):
            return False  # a slower clock changes none of these
        return any(s > result.time_scale + 1e-9 for s in self.plan_settings.time_scales)

    def _set_time_scale(self, scale: float) -> None:
        """Play the clip ``scale`` times slower: same frames, a slower clock (and velocity limits
        per frame that follow it)."""
        self.time_scale = float(scale)
        self.rate_hz = self.clip_rate_hz / self.time_scale
        self.solver.dt = 1.0 / self.rate_hz

    def _seat_phase_end(self) -> int:
        """Last frame planned by the seat-aware pass: seat-off, the release, and a short margin."""
        extra = int(round(SEAT_PHASE_MARGIN_S * self.rate_hz))
        return min(self.n_frames - 1, self.seat_off_frame + self._release_frames() + extra)

    def _seated_pass(self, com_target: np.ndarray) -> np.ndarray:
        """Solve the seat phase (frames up to ``_seat_phase_end``) with the seat as it is planned
        (HARD, then released, then one-sided) and the COM SOFT toward ``com_target``. Returns the
        COM reached."""
        last = self._seat_phase_end()
        reached = np.zeros((last + 1, 3))
        self.q_seated = np.zeros((last + 1, self.robot.model.nq))
        self.com.configure_soft(SEATED_PASS_WEIGHT)
        self.robot.state.q = self.q_sit.copy()
        self.robot.update_kinematics()
        self.seat.reset()
        for f in range(last + 1):
            self._set_frame_targets(f, com_target[f])
            if f > 0:  # frame 0 is the sitting posture itself
                self._iterate(self.settings.iterations)
            reached[f] = self.robot.com_world()
            self.q_seated[f] = self.robot.state.q
            if f == self.seat_off_frame:
                self.pelvis.record_seat_off()
        self.seat.reset()
        return reached

    def _end_of_rise_frame(self) -> int:
        t = self.clip.events.get("end_of_rise")
        if t is None:
            return self.n_frames - 1
        return int(np.clip(round(t * self.clip_rate_hz), self.seat_off_frame + 1, self.n_frames - 1))

    def _set_frame_targets(self, frame: int, com: np.ndarray) -> None:
        self.pelvis.set_target(frame)
        self.com.set_target(com)
        self.markers.set_targets(self.marker_targets[frame], self.marker_valid[frame], self.settings)
        self.seat.set_target(self.seat_weight(frame))

    def _solve_once(self) -> None:
        self.solver.solve(True)
        self.robot.update_kinematics()

    def _iterate(self, n: int) -> None:
        """``n`` solves of one frame. placo limits the joint speed per solve, so one frame's
        velocity budget is shared out: most to the first solve, which does the frame's motion,
        the rest to the refining solves. The joint speeds then hold per frame."""
        for k in range(n):
            if k > 0 and self.seat.released:
                self.seat.update_one_sided()
            share = 1.0 if n == 1 else (FIRST_SOLVE_VELOCITY_SHARE if k == 0
                                         else (1.0 - FIRST_SOLVE_VELOCITY_SHARE) / (n - 1))
            self.solver.dt = share / self.rate_hz
            self._solve_once()

    # ------------------------------------------------------------------ measures
    def _measure(self, frame: int) -> FrameReport:
        com = self.robot.com_world()
        axes = self.hard_com_axes()
        err = float(np.linalg.norm((com - self.com_target[frame])[axes])) if axes else 0.0
        valid = self.marker_valid[frame]
        if valid.any():
            points = np.array([self.robot.get_T_world_frame(self.marker_frames[lb])[:3, 3]
                               for lb, ok in zip(self.marker_labels, valid) if ok])
            d = np.linalg.norm(points - self.marker_targets[frame, valid], axis=1)
        else:
            d = np.zeros(1)
        return FrameReport(frame=frame, com_error_m=err, marker_rms_m=float(np.sqrt(np.mean(d**2))),
                           marker_max_m=float(d.max()), active_limits=self._active_limits())

    def _active_limits(self) -> list[str]:
        q = self.robot.state.q[self._joint_q_idx]
        near = (q <= self._q_lower + LIMIT_TOLERANCE_RAD) | (q >= self._q_upper - LIMIT_TOLERANCE_RAD)
        return [self.joint_names[i] for i in np.flatnonzero(near)]

    # ------------------------------------------------------------------ live API
    def set_weight(self, marker_or_group: str, weight: float) -> None:
        """Set a group's weight (head, trunk, ...) or one marker's override. No rebuild."""
        if not np.isfinite(weight) or weight < 0:
            raise InputError(f"weight must be a finite number >= 0, got {weight!r}")
        with self._lock:
            if marker_or_group in GROUPS:
                self.settings.group_weights[marker_or_group] = float(weight)
            elif marker_or_group in self.marker_tasks:
                self.settings.marker_weights[marker_or_group] = float(weight)
            else:
                raise InputError(f"{marker_or_group!r} is neither a marker group {GROUPS} nor a marker")
            self.markers.configure(self.settings)

    def clear_marker_weight(self, label: str) -> None:
        """Drop ``label``'s own weight: its group's weight applies again. No rebuild."""
        if label not in self.marker_tasks:
            raise InputError(f"{label!r} is not a marker of this clip")
        with self._lock:
            self.settings.marker_weights.pop(label, None)
            self.markers.configure(self.settings)

    def set_com_mode(self, mode: str) -> None:
        if mode not in COM_MODES:
            raise InputError(f"unknown COM mode {mode!r}; expected one of {COM_MODES}")
        with self._lock:
            self.com.configure(mode)
            self.settings.com_mode = mode  # type: ignore[assignment]

    def _warm_start(self, frame: int) -> None:
        # From the previous frame, so that the per-frame velocity limits hold along the clip.
        if frame > 0 and self.solved[frame - 1]:
            self.robot.state.q = self.q_frames[frame - 1].copy()
        elif self.solved[frame]:
            self.robot.state.q = self.q_frames[frame].copy()
        elif frame == 0:
            self.robot.state.q = self.q_sit.copy()
        self.robot.update_kinematics()
        if frame == 0:
            self.seat.reset()

    def step(self, frame: int) -> FrameReport:
        """One solver iteration at ``frame`` from the current configuration."""
        with self._lock:
            self._check_frame(frame)
            if frame != self.current_frame:
                self._warm_start(frame)
                self.current_frame = frame
            before = self._measure(frame).figures()
            self._set_frame_targets(frame, self.com_target[frame])
            try:
                self._solve_once()
            except RuntimeError as exc:
                report = self._measure(frame)
                report.flagged, report.message, report.before = True, f"solver failed: {exc}", before
                report.solver_failed = True
                return report
            report = self._measure(frame)
            report.before = before
            self.q_frames[frame] = self.robot.state.q.copy()
            return report

    def solve_frame(self, frame: int) -> FrameReport:
        """Solve one frame (warm-started from the previous one) with the set iteration count."""
        with self._lock:
            self._check_frame(frame)
            replanned = frame < self.seat_off_frame and self._settings_key() != self._plan_key
            if replanned:
                # The seated poses are the seat pass's, made with the weights of the last plan: a
                # weight (or the COM mode) changed since, so plan again as Solve clip will, and this
                # frame shows the change. The plan moved, so no frame solved on the old one counts.
                self._ensure_plan()
                self.solved[:] = False
            self._warm_start(frame)
            q_start = self.robot.state.q.copy()
            if frame < min(self.seat_off_frame, len(self.q_seated)):
                # On the seat the plan *is* the COM the seat-aware pass reached (plan_com pins
                # it), so that pass's configuration meets every hard task of this frame exactly.
                self.robot.state.q = self.q_seated[frame].copy()
                self.robot.update_kinematics()
                self._set_frame_targets(frame, self.com_target[frame])
                report = self._measure(frame)
                report.seated, report.replanned = True, replanned
            else:
                report = self._solve_frame_from(frame, q_start)
            if frame == self.seat_off_frame and self.pelvis.R_seat_off is None:
                self.pelvis.record_seat_off()
            self.q_frames[frame] = self.robot.state.q.copy()
            self.solved[frame] = True
            self.reports[frame] = report
            self.current_frame = frame
            return report

    def _solve_frame_from(self, frame: int, q_start: np.ndarray) -> FrameReport:
        self._set_frame_targets(frame, self.com_target[frame])
        message, failed = "", False
        try:
            self._iterate(self.settings.iterations)
            report = self._measure(frame)
            if report.com_error_m <= self.settings.com_error_tolerance_m:
                return report
            message = f"hard COM error {report.com_error_m * 1000:.1f} mm after {self.settings.iterations} iterations"
        except RuntimeError as exc:
            message = f"solver failed ({exc})"
            failed = True
        # Infeasible: retry from the warm start with the COM soft at a high weight, and flag it.
        self.robot.state.q = q_start.copy()
        self.robot.update_kinematics()
        self.com.configure(self.settings.com_mode, retry=True)
        try:
            self._iterate(self.settings.iterations)
        except RuntimeError as exc:
            self.robot.state.q = q_start.copy()
            self.robot.update_kinematics()
            message += f"; retry failed ({exc}), kept the previous pose"
            failed = True
        finally:
            self.com.configure(self.settings.com_mode)
        report = self._measure(frame)
        report.flagged, report.retried, report.solver_failed = True, True, failed
        report.message = message + "; retried with the COM soft"
        return report

    def solve_clip(self, progress: Progress | None = None, cancel: threading.Event | None = None,
                   on_replan: Callable[[str], None] | None = None) -> RetargetResult:
        """Solve every frame in order. ``cancel`` stops early; solved frames are kept.

        Unless the time scale is fixed, a solved plan that tips the robot over (the pivot model of
        ``solvers.retarget.tipping``), that the joint PD cannot follow with the feet held
        (``solvers.retarget.held_feet``) or that puts a body into the floor after seat-off
        (``solvers.retarget.floor_clearance``) is re-planned at the next slower time scale and
        solved again, until one passes or none is left. Every call starts again from the fastest plan the
        COM plan allows: the weights may have changed since the last one. Each further pass
        starts ``progress`` again from 0; ``on_replan`` gets one line saying why, first.
        """
        with self._lock:
            if self._refused_scale is not None:
                self._refused_scale, self._tipped_at, self._held_fell_at, self._floor_at = None, (), (), ()
                self._rehearsed_at = ()
                self._plan_key = None
            while True:
                result = self._solve_pass(progress, cancel)
                if result.cancelled or not self._slower_plan_may_help(result):
                    return self._fastest_rehearsed(result, progress, cancel)
                self._refused_scale = result.time_scale
                self._plan_key = None
                if result.into_floor:
                    assert result.floor is not None
                    self._floor_at = self._floor_at + ((result.time_scale, result.floor.body),)
                    why = f"the {result.floor.body} goes into the floor in the rise"
                elif result.tips_over:
                    assert result.tip is not None
                    self._tipped_at = self._tipped_at + ((result.time_scale, result.tip.edge),)
                    why = f"the robot tips over its {result.tip.edge}"
                elif result.falls_held:
                    assert result.held is not None
                    self._held_fell_at = self._held_fell_at + ((result.time_scale, result.held.what),)
                    why = f"the joint PD lags the motion and the {result.held.what}"
                else:
                    assert result.rehearsal is not None
                    self._rehearsed_at = self._rehearsed_at + ((result.time_scale, result.rehearsal.what),)
                    why = f"the rehearsal on the planner's model does not stand ({result.rehearsal.what})"
                passes = (len(self._tipped_at) + len(self._held_fell_at) + len(self._floor_at)
                          + len(self._rehearsed_at) + 1)
                note = f"pass {passes}: {pace(result.time_scale)}, {why}; solving a slower plan"
                log.info("solve clip: %s", note)
                if on_replan is not None:
                    on_replan(note)

    def _fastest_rehearsed(self, result: RetargetResult, progress: Progress | None,
                           cancel: threading.Event | None) -> RetargetResult:
        """Where the search ends on a plan whose rehearsal does not stand, and a faster plan already
        failed only its rehearsal, slowing down did not help: the fastest such plan (closest to
        the demonstration) is solved again and kept, its verdict naming the rehearsal."""
        if result.cancelled or not result.rehearsal_fails or not self._rehearsed_at:
            return result
        fastest = self._rehearsed_at[0][0]
        if fastest >= result.time_scale - 1e-9:
            return result
        kept_fixed, kept_refused = self.fixed_time_scale, self._rehearsed_at
        self.fixed_time_scale, self._plan_key = fastest, None
        try:
            # The slower passes stay named: each one's rehearsal did not stand either.
            self._rehearsed_at = tuple(r for r in kept_refused if r[0] > fastest + 1e-9) + \
                ((result.time_scale, result.rehearsal.what if result.rehearsal else ""),)
            again = self._solve_pass(progress, cancel)
        finally:
            self.fixed_time_scale = kept_fixed
        return again if not again.cancelled else result

    def _solve_pass(self, progress: Progress | None, cancel: threading.Event | None) -> RetargetResult:
        self._ensure_plan()
        t0 = time.perf_counter()
        cancelled = False
        self.solved[:] = False
        done = 0
        for f in range(self.n_frames):
            if cancel is not None and cancel.is_set():
                cancelled = True
                break
            self.solve_frame(f)
            done += 1
            if progress is not None and (f % 10 == 0 or f == self.n_frames - 1):
                progress(f + 1, self.n_frames)
        elapsed = time.perf_counter() - t0
        return self.result(fps=done / max(elapsed, 1e-9), cancelled=cancelled)

    def result(self, fps: float = float("nan"), cancelled: bool = False) -> RetargetResult:
        n = int(np.argmin(self.solved)) if not self.solved.all() else self.n_frames
        reports = [r for r in self.reports[:n] if r is not None]
        traj = self.trajectory(n)
        path = centroidal_path(self.robot.model, self.q_frames[:n], self.rate_hz) if n >= 7 else None
        margin, polygon = self.zmp_preview(traj, path)
        tip = None if path is None or traj.zmp_m is None else \
            tipping_check(path, traj.zmp_m, polygon, self.seat_off_frame + self._release_frames())
        plan = self.plan
        result = RetargetResult(
            trajectory=traj, reports=reports, zmp_margin_m=margin, support_polygon=polygon,
            seat_off_frame=self.seat_off_frame, fps=fps, cancelled=cancelled,
            time_scale=self.time_scale, plan_feasible=None if plan is None else plan.feasible,
            plan_reason="" if plan is None else plan.reason,
            planned_margin_min_m=float("nan") if plan is None else plan.margin_min_m,
            lead_in_s=float(self.clip.events.get("lead_in_s", 0.0)),
            joint_speed_ratio_max=self.joint_speed_ratio(n),
            chair_height_m=float(self.posture.seat_height_m),
            human_chair_height_m=self.desc.extra.get("human_chair_height_m"), tip=tip,
            tipped_at=self._tipped_at,
            floor=floor_clearance(self.desc, traj, self.settings.mass_model) if n else None,
            held_fell_at=self._held_fell_at, floor_at=self._floor_at, rehearsed_at=self._rehearsed_at)
        if n >= 2 and not cancelled and result.statically_feasible:
            result = replace(result, held=held_feet_replay(self.desc, traj, self.sim_settings,
                                                           self.settings.mass_model))
        result = replace(result, pd=pd_check(self.desc, self.sim_settings, self.settings.mass_model))
        if self.rehearse_plans and n == self.n_frames and not cancelled and result.statically_feasible \
                and not result.falls_held:
            result = replace(result, rehearsal=rehearse(self.desc, traj, self.sim_settings,
                                                        self.settings.mass_model))
        return result

    def joint_speed_ratio(self, n: int | None = None) -> float:
        """Largest planned joint speed over its URDF velocity limit, over the first ``n`` frames."""
        n = self.n_frames if n is None else n
        if n < 2:
            return 0.0
        model = self.robot.model
        limits = np.array([model.velocityLimit[model.joints[model.getJointId(j)].idx_v]
                           for j in self.joint_names])
        speed = np.abs(np.diff(self.q_frames[:n, self._joint_q_idx], axis=0)) * self.rate_hz
        return float(np.max(speed / np.maximum(limits, 1e-9)))

    # ------------------------------------------------------------------ outputs
    def trajectory(self, n: int | None = None) -> RobotTrajectory:
        n = self.n_frames if n is None else n
        q = self.q_frames[:n]
        model = self.robot.model
        idx = [model.joints[model.getJointId(j)].idx_q for j in self.joint_names]
        data = model.createData()
        com_ik = np.array([pin.centerOfMass(model, data, qi) for qi in q]) if n else np.zeros((0, 3))
        return RobotTrajectory(
            time_s=np.arange(n) / self.rate_hz, joint_names=list(self.joint_names),
            joints_rad=q[:, idx].copy(), base_pos_m=q[:, :3].copy(),
            base_quat_wxyz=xyzw_to_wxyz(q[:, 3:7]), com_planned_m=self.com_target[:n].copy(),
            com_ik_m=com_ik, seat_off_s=self.seat_off_frame / self.rate_hz,
            flagged=np.array([bool(r and r.flagged) for r in self.reports[:n]]),
            com_human_m=np.asarray(self.human.com_m[:n], float),
            chair_seat_height_m=self.posture.seat_height_m, chair_front_x_m=self.posture.seat_front_x_m,
        )

    def zmp_preview(self, traj: RobotTrajectory,
                    path: CentroidalPath | None) -> tuple[np.ndarray, np.ndarray]:
        """Planned multibody ZMP on the IK mass model (``path``, None for under 7 frames) and its
        signed margin inside the feet."""
        soles = np.array([self.robot.get_T_world_frame(f)[:3, 3] for f in self.desc.sole_frames])
        polygon = self.desc.support_polygon(soles)
        n = traj.n_frames
        margin = np.full(n, np.nan)
        if path is None:
            traj.zmp_m = np.full((n, 3), np.nan)
            return margin, polygon
        zmp = path.zmp_m()
        traj.zmp_m = zmp
        start = self.seat_off_frame + self._release_frames()
        for f in range(min(start, n), n):
            margin[f] = signed_distance_inside(polygon, zmp[f, :2])
        return margin, polygon

    def robot_pose(self, frame: int) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
        q = self.q_frames[frame]
        model = self.robot.model
        joints = {j: float(q[model.joints[model.getJointId(j)].idx_q]) for j in self.joint_names}
        return q[:3].copy(), xyzw_to_wxyz(q[3:7]), joints

    def marker_points(self, frame: int) -> tuple[np.ndarray, np.ndarray, list[str]]:
        """Virtual robot markers and their targets (M,3) at ``frame`` (world, m)."""
        with self._lock:
            model = self.robot.model
            data = model.createData()
            pin.framesForwardKinematics(model, data, self.q_frames[frame])
            virtual = np.array([data.oMf[model.getFrameId(self.marker_frames[lb])].translation
                                for lb in self.marker_labels])
        return virtual, self.marker_targets[frame].copy(), list(self.marker_labels)

    def seat_penetration_max_m(self) -> float:
        """Deepest the buttock contact goes below the seat surface over the solved frames (m)."""
        model = self.robot.model
        data = model.createData()
        fid = model.getFrameId(SEAT_FRAME)
        seat_z = self.posture.seat_height_m + self.desc.seat_contact_radius_m
        depth = 0.0
        for f in np.flatnonzero(self.solved):
            pin.framesForwardKinematics(model, data, self.q_frames[f])
            depth = max(depth, seat_z - float(data.oMf[fid].translation[2]))
        return depth

    def com_target_at(self, frame: int) -> np.ndarray:
        return self.com_target[frame].copy()

    def _check_frame(self, frame: int) -> None:
        if not 0 <= frame < self.n_frames:
            raise InputError(f"frame {frame} is outside the clip (0..{self.n_frames - 1})")


__all__ = ["Retargeter", "RetargetResult", "FrameReport", "signed_distance_inside",
           "augmented_urdf", "SolverError"]
