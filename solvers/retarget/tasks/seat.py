"""The seat contact: a point at the front edge of the seat pad, about which the pelvis pivots.

HARD until seat-off (the pelvis neither sinks into the chair nor lifts off it early), then soft
along a geometric release ramp, and one-sided from then on: it only pushes the buttock back up
when it dips to the seat.
"""
from __future__ import annotations

import numpy as np
import placo

from solvers.retarget.tasks.pelvis import pelvis_pitch
from solvers.retarget.tasks.ramps import quintic

SEAT_FRAME = "seat_contact"
SEAT_SOFT_WEIGHT = 1e4
SEAT_PUSH_BAND_M = 0.002
SEAT_PUSH_MEMORY = 0.99  # per solver iteration: the push fades over about 0.3 s
SEAT_RELEASE_FLOOR = 1e-4  # the release ramp ends at SEAT_SOFT_WEIGHT * this


def release_weight(frame: int, seat_off_frame: int, release_frames: int) -> float | None:
    """None while the seat is HARD (before seat-off); then the soft weight of the release, 0 after."""
    if frame < seat_off_frame:
        return None
    u = (frame - seat_off_frame) / release_frames
    if u >= 1.0:
        return 0.0
    # Geometric ramp: the seat loses authority over the other tasks evenly across the window
    # rather than in the last frame or two, where a linear ramp crosses their weights.
    return SEAT_SOFT_WEIGHT * SEAT_RELEASE_FLOOR ** quintic(u)


class SeatTask:
    """The seat contact's position task, its rolling target and the one-sided push's memory."""

    def __init__(self, solver: placo.KinematicsSolver, robot: placo.RobotWrapper, root_link: str,
                 contact_radius_m: float):
        self.robot, self.root_link = robot, root_link
        self.contact_radius_m = float(contact_radius_m)
        self.centre0 = robot.get_T_world_frame(SEAT_FRAME)[:3, 3].copy()
        self.pitch0 = pelvis_pitch(robot, root_link)
        self.task = solver.add_position_task(SEAT_FRAME, self.centre0)
        self.configure(None)
        self.push = 0.0

    def configure(self, release: float | None) -> None:
        """``release`` None: HARD. A number: released, with that weight when nothing pushes."""
        self.release = release
        if release is None:
            self.task.configure("seat", "hard", 1.0)

    @property
    def released(self) -> bool:
        return self.release is not None

    def reset(self) -> None:
        """Forget the push: the robot is back on the seat."""
        self.push = 0.0

    def rolling_target(self) -> np.ndarray:
        # Rolling without slipping: the contact centre moves forward by radius x tilt change.
        tilt = pelvis_pitch(self.robot, self.root_link) - self.pitch0
        target = self.centre0.copy()
        target[0] += self.contact_radius_m * tilt
        return target

    def set_target(self, release: float | None) -> None:
        """The frame's seat: HARD on the rolling contact, or released (``release_weight``)."""
        self.configure(release)
        if release is None:
            self.task.target_world = self.rolling_target()
            return
        self.update_one_sided()

    def update_one_sided(self) -> None:
        """Released (or being released), the seat is one-sided: it pushes the buttock back up when
        it comes within ``SEAT_PUSH_BAND_M`` of the seat surface, with a weight that grows smoothly
        with depth, and otherwise fades out along the release ramp. Re-evaluated every solver
        iteration (an active set), since a once-per-frame switch makes the hips chatter."""
        weight = self.release
        here = self.robot.get_T_world_frame(SEAT_FRAME)[:3, 3]
        floor_z = self.centre0[2] + SEAT_PUSH_BAND_M
        depth = floor_z - here[2]
        push = SEAT_SOFT_WEIGHT * quintic(depth / (2.0 * SEAT_PUSH_BAND_M)) if depth > 0.0 else 0.0
        # The push decays over a few frames instead of vanishing as soon as the buttock is clear:
        # on/off pushing from frame to frame is a period-2 oscillation of the pelvis.
        push = max(push, SEAT_PUSH_MEMORY * self.push)
        self.push = push
        if push > weight:
            self.task.target_world = np.array([here[0], here[1], max(floor_z, here[2])])
            self.task.configure("seat", "soft", push)
        else:
            self.task.target_world = self.rolling_target()
            self.task.configure("seat", "soft", weight)
