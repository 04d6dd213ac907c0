"""What the scene draws at one timeline position, gathered from the pipeline's results.

``frame_view`` is a pure function of a ``ViewSources`` snapshot (taken under the state's lock), so
the drawing code never reaches into the state and the state never knows how things are drawn.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from solvers.errors import InputError, SolverError

if TYPE_CHECKING:
    from solvers.human.clip import Clip
    from solvers.human.segment_model import HumanEstimate
    from solvers.retarget.alignment import Alignment
    from solvers.retarget.retargeter import Retargeter
    from solvers.trajectory import RobotTrajectory

log = logging.getLogger(__name__)

Pose = tuple[np.ndarray, np.ndarray, dict[str, float]]  # base pos, base quat wxyz, joints (rad)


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
    ghost: Pose | None = None  # the simulated robot
    # The compare view's robots: arm name -> pose at this time.
    compare: dict[str, Pose] = field(default_factory=dict)
    sim_time_s: float | None = None  # the simulation's clock at this timeline position
    past_clip_end: bool = False  # the human and the plan hold their last frame


@dataclass
class ViewSources:
    """The results a frame view is drawn from (any of them may be missing)."""

    clip: Clip | None = None
    human: HumanEstimate | None = None
    alignment: Alignment | None = None
    retargeter: Retargeter | None = None  # the live IK (None while it solves the clip)
    live_frame: int | None = None  # the frame of the last interactive solve
    trajectory: RobotTrajectory | None = None
    sitting_pose: Pose | None = None
    marker_groups: list[str] = field(default_factory=list)
    sim_traces: dict[str, np.ndarray] = field(default_factory=dict)
    # Compare arms: name -> (sim traces, joint names).
    compare: dict[str, tuple[dict[str, np.ndarray], list[str]]] = field(default_factory=dict)


def frame_view(src: ViewSources, frame: int, n_frames: int, rate_hz: float,
               sim_time_s: float | None) -> FrameView:
    """What to draw at timeline position ``frame`` (past the clip's end the clip holds its last
    frame while the simulation plays on)."""
    cf = min(frame, n_frames - 1)
    view = FrameView(frame=cf, time_s=cf / rate_hz, past_clip_end=frame > cf, sim_time_s=sim_time_s)
    _human_view(src, view)
    _robot_view(src, view)
    _ghost_view(src, view)
    return view


def _to_robot(src: ViewSources, points: np.ndarray) -> np.ndarray:
    if src.alignment is None:
        return points
    return np.asarray(src.alignment.human_to_robot(points), float)


def _human_view(src: ViewSources, view: FrameView) -> None:
    clip = src.clip
    if clip is None:
        return
    f = min(view.frame, clip.n_frames - 1)
    view.markers = _to_robot(src, clip.markers[f])
    view.marker_groups = list(src.marker_groups)
    human = src.human
    if human is not None:
        view.human_com = _to_robot(src, human.com_m[f][None])[0]
        centres = human.joint_centres
        edges = [(a, b) for a, b in human.skeleton_edges if a in centres and b in centres]
        if edges:
            pts = np.array([[centres[a][f], centres[b][f]] for a, b in edges]).reshape(-1, 3)
            view.skeleton = _to_robot(src, pts).reshape(-1, 2, 3)
    for plate in clip.plates:
        i = int(round(view.time_s * plate.rate_hz))
        if 0 <= i < plate.n_samples and np.all(np.isfinite(plate.cop_m[i])):
            cop = _to_robot(src, plate.cop_m[i][None])[0]
            force = plate.force_n[i]
            if src.alignment is not None:
                # Map the force as a direction: the difference of two mapped points.
                tip = _to_robot(src, (plate.cop_m[i] + force * 1e-3)[None])[0]
                force = (tip - cop) * 1e3
            view.cops.append((cop, force))


def _solver_has(src: ViewSources, f: int) -> bool:
    if src.live_frame == f:
        return True
    solved = getattr(src.retargeter, "solved", None)
    return solved is not None and 0 <= f < len(solved) and bool(solved[f])


def _robot_view(src: ViewSources, view: FrameView) -> None:
    f, r, t = view.frame, src.retargeter, src.trajectory
    # The live solver's pose wins where it has solved this frame (a weight change, a Step);
    # otherwise the solved trajectory (e.g. loaded from a session); otherwise the sitting pose.
    live = r is not None and _solver_has(src, f)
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
    if view.base_pos is None and src.sitting_pose is not None:
        view.base_pos, view.base_quat_wxyz, view.joints_rad = src.sitting_pose


def _ghost_view(src: ViewSources, view: FrameView) -> None:
    t = view.sim_time_s if view.sim_time_s is not None else view.time_s
    fallback = list(src.trajectory.joint_names) if src.trajectory is not None else []
    view.ghost = replay_pose(src.sim_traces, t, fallback)
    for name, (traces, joint_names) in src.compare.items():
        pose = replay_pose(traces, t, joint_names)
        if pose is not None:
            view.compare[name] = pose


def replay_pose(tr: dict, t: float, fallback_names: list[str]) -> Pose | None:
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
