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

import logging
import threading
import time
from typing import Callable

import numpy as np
import pinocchio as pin
import placo

from solvers.retarget.alignment import Alignment, augmented_urdf, levelled_soles, sitting_q
from solvers.retarget.com_plan import ComPlan, ComPlanSettings, RobotSummary, plan_com
from solvers.errors import InputError, SolverError
from solvers.geometry import signed_distance_inside
from solvers.human.landmarks import GROUPS, LANDMARK_GROUP
from solvers.retarget.tasks.com import ComTask, hard_axes
from solvers.retarget.tasks.feet import FeetTask
from solvers.retarget.tasks.markers import MarkerTasks, lowpass_markers, marker_validity
from solvers.retarget.tasks.pelvis import PelvisTiltTask
from solvers.retarget.tasks.regularization import RegularizationTask
from solvers.retarget.tasks.seat import SEAT_FRAME, SeatTask, release_weight
from solvers.retarget import planner
from solvers.retarget.centroidal import CentroidalPath
from solvers.retarget.result import FrameReport, RetargetResult, VerdictKind
from solvers.quat import xyzw_to_wxyz
from solvers.robot.description import RobotDescription
from solvers.robot.urdf_spec import kinematic_urdf
from solvers.settings import COM_MODES, IKSettings, SimSettings
from solvers.trajectory import RobotTrajectory

SEAT_PHASE_MARGIN_S = 0.15
FIRST_SOLVE_VELOCITY_SHARE = 0.8
LIMIT_TOLERANCE_RAD = 1e-3

Progress = Callable[[int, int], None]
log = logging.getLogger(__name__)


class Retargeter:
    """Frame-by-frame IK of one clip. The studio drives it live; ``solve_clip`` runs it headless."""

    def __init__(self, clip, human, desc: RobotDescription, alignment: Alignment,
                 settings: IKSettings | None = None, plan_settings: ComPlanSettings | None = None,
                 time_scale: float | None = None, sim_settings: SimSettings | None = None):
        """``time_scale`` None lets the COM plan choose the smallest feasible slow-down; a number
        fixes it. ``settings`` are frozen: the live API swaps the retargeter's own for changed
        copies, never the caller's. ``sim_settings``: the simulation the motion is meant for,
        which the held-feet replay plays it with (``solvers.retarget.held_feet``; default: the
        defaults)."""
        self.clip, self.human, self.desc, self.alignment = clip, human, desc, alignment
        self.settings = IKSettings() if settings is None else settings
        self.sim_settings = SimSettings() if sim_settings is None else sim_settings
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
        return planner.robot_max_com_z(self)

    def robot_summary(self) -> RobotSummary:
        """What the COM plan needs of this robot, from the IK model in its sitting posture."""
        return planner.robot_summary(self)

    def _plan(self) -> ComPlan:
        return planner.plan_com_for(self)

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
        return planner.slower_plan_may_help(self, result)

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
        return planner.seated_pass(self, com_target)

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
                field = "group_weights"
            elif marker_or_group in self.marker_tasks:
                field = "marker_weights"
            else:
                raise InputError(f"{marker_or_group!r} is neither a marker group {GROUPS} nor a marker")
            weights = {**getattr(self.settings, field), marker_or_group: float(weight)}
            self.settings = self.settings.with_changes(**{field: weights})
            self.markers.configure(self.settings)

    def clear_marker_weight(self, label: str) -> None:
        """Drop ``label``'s own weight: its group's weight applies again. No rebuild."""
        if label not in self.marker_tasks:
            raise InputError(f"{label!r} is not a marker of this clip")
        with self._lock:
            weights = {k: w for k, w in self.settings.marker_weights.items() if k != label}
            self.settings = self.settings.with_changes(marker_weights=weights)
            self.markers.configure(self.settings)

    def set_com_mode(self, mode: str) -> None:
        if mode not in COM_MODES:
            raise InputError(f"unknown COM mode {mode!r}; expected one of {COM_MODES}")
        with self._lock:
            self.com.configure(mode)
            self.settings = self.settings.with_changes(com_mode=mode)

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
        """Solve every frame, check the result and re-plan slower while a check refuses it
        (``solvers.retarget.planner.solve_clip``)."""
        return planner.solve_clip(self, progress, cancel, on_replan)

    def _fastest_rehearsed(self, result: RetargetResult, progress: Progress | None,
                           cancel: threading.Event | None) -> RetargetResult:
        return planner.fastest_rehearsed(self, result, progress, cancel)

    def _solve_pass(self, progress: Progress | None, cancel: threading.Event | None) -> RetargetResult:
        return planner.solve_pass(self, progress, cancel)

    def result(self, fps: float = float("nan"), cancelled: bool = False) -> RetargetResult:
        """The solved frames so far and every pre-run check on them (``planner.clip_result``)."""
        return planner.clip_result(self, fps, cancelled)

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
        return planner.zmp_preview(self, traj, path)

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


__all__ = ["Retargeter", "RetargetResult", "FrameReport", "VerdictKind", "signed_distance_inside",
           "SolverError"]
