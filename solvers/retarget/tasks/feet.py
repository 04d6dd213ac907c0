"""Both soles: HARD 6-D frame tasks that hold the feet where they stand."""
from __future__ import annotations

from collections.abc import Sequence

import placo


class FeetTask:
    """One HARD frame task per sole, targeted at the sole's pose when the task is built."""

    def __init__(self, solver: placo.KinematicsSolver, robot: placo.RobotWrapper,
                 sole_frames: Sequence[str]):
        self.frames = list(sole_frames)
        self.tasks = [solver.add_frame_task(f, robot.get_T_world_frame(f)) for f in self.frames]
        self.configure()

    def configure(self) -> None:
        """The feet never slide or lift in a sit-to-stand: HARD."""
        for frame, task in zip(self.frames, self.tasks):
            task.configure(frame, "hard", 1.0)
