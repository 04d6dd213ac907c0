"""The robot's pinocchio model: the one builder of a URDF's kinematics and masses on a free-flyer root.

The IK, the build's sitting posture, the identification, the simulation's COM and the tracker
exports all read a robot through pinocchio with its root free in the world; they build that model
here, from the URDF's text (a description's URDF with its extra frames) or from a file as written.
"""
from __future__ import annotations

from pathlib import Path

import pinocchio as pin


def pin_model_from_urdf_string(urdf: str) -> pin.Model:
    """Pinocchio model (free-flyer root) of a URDF given as text."""
    return pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())


def pin_model_from_urdf_file(path: str | Path) -> pin.Model:
    """Pinocchio model (free-flyer root) of a URDF file, read by pinocchio's own parser."""
    return pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())


__all__ = ["pin_model_from_urdf_string", "pin_model_from_urdf_file"]
