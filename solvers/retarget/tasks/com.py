"""The COM: one placo COM task per world axis, so each axis can be HARD or soft on its own."""
from __future__ import annotations

import numpy as np
import placo

from solvers.errors import InputError
from solvers.settings import COM_MODES

# Soft COM weight of the seat-aware pass: high enough to follow the plan wherever the seat allows.
SEATED_PASS_WEIGHT = 1e4
# Soft COM weight of a frame retried after the hard COM failed: close, but no longer a constraint.
RETRY_WEIGHT = 1e4
AXES = "xyz"


def hard_axes(mode: str) -> list[int]:
    """World axes (0 x, 1 y, 2 z) the COM mode makes HARD."""
    return [0, 1, 2] if mode == "3d" else [0, 2] if mode == "sagittal" else []


class ComTask:
    """Modes: ``3d`` all axes HARD; ``sagittal`` x and z HARD, y soft (weight 1); ``off`` no pull."""

    def __init__(self, solver: placo.KinematicsSolver, com0: np.ndarray):
        self.axes: dict[str, placo.CoMTask] = {}
        for axis in AXES:
            task = solver.add_com_task(com0)
            task.mask.set_axises(axis)
            self.axes[axis] = task

    def configure(self, mode: str, retry: bool = False) -> None:
        """Set the mode; ``retry`` makes every axis the mode uses soft at ``RETRY_WEIGHT``."""
        if mode not in COM_MODES:
            raise InputError(f"unknown COM mode {mode!r}; expected one of {COM_MODES}")
        for axis, task in self.axes.items():
            if retry:
                task.configure(f"com_{axis}", "soft", RETRY_WEIGHT if mode != "off" else 0.0)
            elif mode == "3d" or (mode == "sagittal" and axis != "y"):
                task.configure(f"com_{axis}", "hard", 1.0)
            elif mode == "sagittal":
                task.configure(f"com_{axis}", "soft", 1.0)
            else:
                task.configure(f"com_{axis}", "soft", 0.0)

    def configure_soft(self, weight: float = SEATED_PASS_WEIGHT) -> None:
        """Every axis soft at ``weight`` (the seat-aware pass: the seat wins where they disagree)."""
        for axis, task in self.axes.items():
            task.configure(f"com_{axis}", "soft", weight)

    def set_target(self, com: np.ndarray) -> None:
        for task in self.axes.values():
            task.target_world = com
