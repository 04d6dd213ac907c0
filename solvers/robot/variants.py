"""Variants of a robot for harder experiments, generated and identified like the original."""
from __future__ import annotations

import functools
from dataclasses import replace
from pathlib import Path

from solvers.errors import InputError
from solvers.robot.description import RobotDescription


def with_heavier_backpack(desc: RobotDescription, extra_kg: float, out_dir: Path,
                          progress=None) -> RobotDescription:
    """The same robot carrying ``extra_kg`` more on its back, which its CAD model does not know.

    Writes the variant's URDF (CAD, unchanged), MJCF (true, heavier) and measured sitting posture
    into ``out_dir``, then identifies its mass model from simulated static postures, exactly as
    ``sts-studio build-robot`` and ``sts-studio identify`` do for the default robot.
    """
    from solvers.robot.build import build_robot
    from solvers.robot.identification import run_identification, write_identified_urdf

    if desc.payload_spec_factory is None or not desc.generated:
        raise InputError(f"robot {desc.robot_id} has no generator; cannot make a heavier variant")
    if not 0.0 < extra_kg <= 50.0:
        raise InputError(f"extra backpack mass must be in (0, 50] kg, got {extra_kg}")
    variant = replace(desc, robot_id=f"{desc.robot_id}+backpack{extra_kg:g}kg", directory=Path(out_dir),
                      spec_factory=functools.partial(desc.payload_spec_factory, extra_kg))
    build_robot(variant)
    write_identified_urdf(variant, run_identification(variant, progress=progress))
    return variant
