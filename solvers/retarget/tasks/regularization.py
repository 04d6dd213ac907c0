"""Regularisation of the joint motion of each solve, heavier on the light distal joints.

placo regularises the step from the warm start (the previous frame), so this task keeps the
motion small; about 1e-3 keeps the hard COM error under 0.1 mm (DESIGN.md).
"""
from __future__ import annotations

from collections.abc import Collection, Iterable

import placo

# Light distal joints (arms, wrists, neck) are the cheapest way to nudge the hard COM by a
# millimetre, and with a uniform regularisation they thrash at their velocity limits. Weighting
# their motion by this gain leaves the COM to the trunk and legs.
DISTAL_REGULARIZATION_GAIN = 10.0


class RegularizationTask:
    def __init__(self, solver: placo.KinematicsSolver, magnitude: float):
        self.task = solver.add_regularization_task(magnitude)

    def configure(self, joint_names: Iterable[str], distal_joints: Collection[str],
                  gain: float = DISTAL_REGULARIZATION_GAIN) -> None:
        """Weight the motion of the ``distal_joints`` among ``joint_names`` by ``gain``."""
        for name in joint_names:
            if name in distal_joints:
                self.task.set_joint_weight(name, gain)
