"""A soft pull on the pelvis toward its sitting tilt, carried through seat-off.

The pelvis is the cheapest lever for the seated COM: without this pull it rolls far forward on
the seat and snaps back upright right after the release, a motion joint PD cannot follow. Held
near the sitting tilt, the waist flexes instead.
"""
from __future__ import annotations

import numpy as np
import placo

from solvers.quat import slerp_matrices
from solvers.retarget.tasks.ramps import quintic

PELVIS_TILT_WEIGHT = 10.0


def pelvis_pitch(robot: placo.RobotWrapper, root_link: str) -> float:
    """Forward tilt of the pelvis about world y (rad), from its current pose."""
    rot = robot.get_T_world_frame(root_link)[:3, :3]
    return float(np.arctan2(rot[0, 2], rot[2, 2]))


class PelvisTiltTask:
    """Sitting tilt while seated; after seat-off, from the tilt reached at seat-off back to the
    sitting tilt by the end of the rise, so releasing the seat does not snap the pelvis upright."""

    def __init__(self, solver: placo.KinematicsSolver, robot: placo.RobotWrapper, root_link: str):
        self.robot, self.root_link = robot, root_link
        self.R_sit = robot.get_T_world_frame(root_link)[:3, :3].copy()
        self.R_seat_off: np.ndarray | None = None
        self.task = solver.add_orientation_task(root_link, self.R_sit)
        self.configure()
        self.seat_off_frame = 0
        self.end_of_rise_frame = 1
        self.n_frames = 1
        self._rise_targets: np.ndarray | None = None  # (n_frames - seat_off_frame - 1, 3, 3)

    def configure(self, weight: float = PELVIS_TILT_WEIGHT) -> None:
        self.task.configure("pelvis_tilt", "soft", weight)

    def set_rise(self, seat_off_frame: int, end_of_rise_frame: int, n_frames: int) -> None:
        """The frames the pelvis blends over: from seat-off to the end of the rise."""
        self.seat_off_frame = int(seat_off_frame)
        self.end_of_rise_frame = max(int(end_of_rise_frame), self.seat_off_frame + 1)
        self.n_frames = int(n_frames)
        self._rise_targets = None

    def record_seat_off(self) -> None:
        """The tilt the robot has now is the one reached at seat-off."""
        self.R_seat_off = self.robot.get_T_world_frame(self.root_link)[:3, :3].copy()
        self._rise_targets = None

    def target(self, frame: int) -> np.ndarray:
        start = self.seat_off_frame
        if frame <= start or self.R_seat_off is None:
            return self.R_sit
        if self._rise_targets is None:
            # All rise frames in one batch: one rotation interpolation per frame cost more than
            # the frame's QP solve.
            span = self.end_of_rise_frame - start
            u = np.array([quintic((f - start) / span) for f in range(start + 1, self.n_frames)])
            self._rise_targets = slerp_matrices(self.R_seat_off, self.R_sit, u)
        return self._rise_targets[frame - start - 1]

    def set_target(self, frame: int) -> None:
        self.task.R_world_frame = self.target(frame)
