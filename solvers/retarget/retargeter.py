"""placo IK retargeting (paper section III, step 4): feet and COM HARD, markers SOFT.

A floating-base ``placo.KinematicsSolver`` on the IK mass model (identified by default), with one
task object per concern, each in its module under solvers/retarget/tasks/: ``feet`` (HARD soles),
``com`` (per-axis COM; modes 3d, sagittal, off), ``seat`` (HARD until seat-off, then released and
one-sided), ``pelvis`` (soft pull toward the sitting tilt), ``markers`` (SOFT, weighted from
``IKSettings``) and ``regularization``; plus joint limits and velocity limits from the clip rate.

The ``Retargeter`` is the per-frame solver: a frame's targets in (the COM plan's target, the
markers, the seat and the pelvis), its configuration out, warm-started from the previous frame
with the COM HARD; a frame the hard COM cannot meet is retried with the COM soft and flagged.
Before seat-off a frame takes the seat-aware pass's pose. The plan around it (the COM plan and
that pass, the solve over every frame, the checks, the slower plan when one refuses) is
solvers.retarget.planner's; what the solved frames amount to, solvers.retarget.solved_frames'.
"""
from __future__ import annotations

import threading

import numpy as np
import pinocchio as pin
import placo

from solvers.retarget.alignment import Alignment, augmented_urdf, levelled_soles, sitting_q
from solvers.retarget.com_plan import ComPlan, ComPlanSettings
from solvers.errors import InputError, SolverError
from solvers.geometry import signed_distance_inside
from solvers.human.landmarks import GROUPS
from solvers.retarget.tasks.com import ComTask, hard_axes
from solvers.retarget.tasks.feet import FeetTask
from solvers.retarget.tasks.markers import MarkerTasks
from solvers.retarget.tasks.pelvis import PelvisTiltTask
from solvers.retarget.tasks.regularization import RegularizationTask
from solvers.retarget.tasks.seat import SeatTask, release_weight
from solvers.retarget import planner
from solvers.retarget.clip_targets import clip_targets, marker_group
from solvers.retarget.result import FrameReport, RetargetResult, VerdictKind
from solvers.quat import xyzw_to_wxyz
from solvers.robot.description import RobotDescription
from solvers.robot.urdf_spec import kinematic_urdf
from solvers.settings import COM_MODES, IKSettings, SimSettings

FIRST_SOLVE_VELOCITY_SHARE = 0.8
LIMIT_TOLERANCE_RAD = 1e-3


class Retargeter:
    """Frame-by-frame IK of one clip. The studio drives it live; ``planner.solve_clip`` runs it
    over the clip."""

    def __init__(self, clip, human, desc: RobotDescription, alignment: Alignment,
                 settings: IKSettings | None = None, plan_settings: ComPlanSettings | None = None,
                 time_scale: float | None = None, sim_settings: SimSettings | None = None):
        """``time_scale`` None lets the COM plan choose the smallest feasible slow-down; a number
        fixes it. ``settings`` are frozen: the live API swaps in changed copies. ``sim_settings``:
        the simulation the motion is meant for, which the pre-run checks play (default: the defaults)."""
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
        targets = clip_targets(clip, human, alignment, list(self.marker_tasks))
        self.marker_labels, self.marker_targets = targets.labels, targets.markers_m
        self.marker_valid, self.com_human_robot = targets.valid, targets.com_human_m
        self.seat_off_frame = targets.seat_off_frame
        self.pelvis.set_rise(self.seat_off_frame, targets.end_of_rise_frame, self.n_frames)
        self.set_time_scale(self.time_scale)
        # The planner's state between solves (solvers.retarget.planner): the plan, the settings
        # it was made with, the faster plans refused.
        self.plan: ComPlan | None = None
        self._plan_key: tuple | None = None
        self.refused = planner.RefusedPlans()
        # A solved clip's verdict plays it free on the planner's robot (solvers.retarget.rehearsal).
        self.rehearse_plans = True
        planner.ensure_plan(self)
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
        groups = {label: marker_group(self.clip, label) for label in self.marker_frames}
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

    def hard_com_axes(self) -> list[int]:
        return hard_axes(self.settings.com_mode)

    # ------------------------------------------------------------------ a frame's targets and solves
    def release_frames(self) -> int:
        return max(1, int(round(self.settings.seat_release_s * self.rate_hz)))

    def seat_weight(self, frame: int) -> float | None:
        """None while the seat is HARD; then the soft weight of the smooth release."""
        return release_weight(frame, self.seat_off_frame, self.release_frames())

    def set_time_scale(self, scale: float) -> None:
        """Play the clip ``scale`` times slower: same frames, a slower clock (and velocity limits
        per frame that follow it)."""
        self.time_scale = float(scale)
        self.rate_hz = self.clip_rate_hz / self.time_scale
        self.solver.dt = 1.0 / self.rate_hz

    def set_frame_targets(self, frame: int, com: np.ndarray) -> None:
        self.pelvis.set_target(frame)
        self.com.set_target(com)
        self.markers.set_targets(self.marker_targets[frame], self.marker_valid[frame], self.settings)
        self.seat.set_target(self.seat_weight(frame))

    def _solve_once(self) -> None:
        self.solver.solve(True)
        self.robot.update_kinematics()

    def iterate(self, n: int) -> None:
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
            self.set_frame_targets(frame, self.com_target[frame])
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
            replanned = frame < self.seat_off_frame and planner.plan_is_stale(self)
            if replanned:
                # The seated poses are the seat pass's, made with the weights of the last plan: a
                # weight (or the COM mode) changed since, so plan again as Solve clip will, and this
                # frame shows the change. The plan moved, so no frame solved on the old one counts.
                planner.ensure_plan(self)
                self.solved[:] = False
            self._warm_start(frame)
            q_start = self.robot.state.q.copy()
            if frame < min(self.seat_off_frame, len(self.q_seated)):
                # On the seat the plan *is* the COM the seat-aware pass reached (plan_com pins
                # it), so that pass's configuration meets every hard task of this frame exactly.
                self.robot.state.q = self.q_seated[frame].copy()
                self.robot.update_kinematics()
                self.set_frame_targets(frame, self.com_target[frame])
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
        self.set_frame_targets(frame, self.com_target[frame])
        message, failed = "", False
        try:
            self.iterate(self.settings.iterations)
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
            self.iterate(self.settings.iterations)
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

    # ------------------------------------------------------------------ a solved frame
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

    def com_target_at(self, frame: int) -> np.ndarray:
        return self.com_target[frame].copy()

    def _check_frame(self, frame: int) -> None:
        if not 0 <= frame < self.n_frames:
            raise InputError(f"frame {frame} is outside the clip (0..{self.n_frames - 1})")


__all__ = ["Retargeter", "RetargetResult", "FrameReport", "VerdictKind", "signed_distance_inside",
           "SolverError"]
