"""Whose model each export is for: the joint order and body set of the reader's own robot model.

A tracker indexes a motion by its own robot model, not by ours: mjlab by its entity's MJCF bodies
and hinge joints, GMR and BeyondMimic by their fixed G1 joint list, a plain MuJoCo user by the
``qpos`` of the robot's MJCF. Pinocchio orders the URDF differently (legs first on the CB, while
``cb.xml`` orders waist, neck, arms, legs) and keeps fixed links (the G1's ``logo_link``,
``imu_in_pelvis``, ...) that no MJCF body carries, so each export asks here for its order.

One function per robot holds that robot's mapping (``TARGETS``); a robot without one is exported
in its URDF's own order (pinocchio's), as before.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Callable

from solvers.errors import InputError
from solvers.paths import file_version

@dataclass(frozen=True)
class TargetModel:
    """A reader's robot model: ``joint_names`` in the order its qpos holds them after the free joint,
    ``body_names`` its moving bodies (root first, no fixed links), ``mjcf`` the file it loads."""

    reader: str  # who reads the file, for errors and metadata ("mjlab's G1 entity (g1.xml)")
    mjcf: Path | None
    joint_names: tuple[str, ...]
    body_names: tuple[str, ...]
    # The contact bit the robot's geoms meet a chair with (conaffinity): a chair's seat gets it as contype.
    chair_contype: int = 1


def mjcf_order(mjcf: Path) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Hinge/slide joints (qpos order after the free joint) and bodies (world excluded) of an MJCF,
    in MuJoCo's order. Parsed, not compiled: no mesh is read."""
    return _mjcf_order(*file_version(mjcf, f"no MJCF at {mjcf}"))


@functools.lru_cache(maxsize=8)
def _mjcf_order(mjcf: str, _mtime_ns: int, _size: int) -> tuple[tuple[str, ...], tuple[str, ...]]:
    import mujoco

    try:
        spec = mujoco.MjSpec.from_file(mjcf)
    except ValueError as exc:
        raise InputError(f"{Path(mjcf).name}: MuJoCo cannot read it ({exc})") from None
    one_angle = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
    if any(j.type == mujoco.mjtJoint.mjJNT_BALL for j in spec.joints):
        raise InputError(f"{Path(mjcf).name}: a ball joint; the exports hold one angle per joint")
    joints = [j for j in spec.joints if j.type in one_angle]
    bodies = tuple(b.name for b in spec.bodies if b.name != "world")
    return tuple(j.name for j in joints), bodies


def _mjcf_target(reader: str, mjcf: Path, chair_contype: int) -> TargetModel:
    joints, bodies = mjcf_order(mjcf)
    return TargetModel(reader, Path(mjcf), joints, bodies, chair_contype)


def cb_target(fmt: str) -> TargetModel:
    """The CB: every reader loads our own ``assets/robots/cb/cb.xml``, so every format follows its
    qpos order (waist, neck, arms, legs) and its bodies. Only its seat contact (the pelvis) meets
    the chair, as in the project's own simulation: its thighs rest a few mm into the seat's box."""
    from solvers.robot.registry import load_robot
    from solvers.robot.writers import CHAIR_BIT

    return _mjcf_target(f"the CB's MJCF ({fmt})", load_robot("cb").mjcf_path, CHAIR_BIT)


def g1_target(fmt: str) -> TargetModel:
    """The G1: the MJCF the project ships (the Menagerie ``unitree_g1/g1.xml``, whose bodies, joints
    and body placements equal those of mjlab 1.6.0's G1 entity) gives the bodies (its 30 moving ones:
    the URDF's fixed links are folded into them) and the joint order of mjlab and qpos; GMR and
    BeyondMimic get their own joint list, which equals it. Its collision geoms (Menagerie's and
    mjlab's) meet anything of contact bit 1, the chair too."""
    from solvers.robot.robots import g1

    target = _mjcf_target(f"the G1's MJCF ({fmt})", g1.mjcf_file(), chair_contype=1)
    if fmt == "gmr":
        return replace(target, reader="GMR's G1 (g1_mocap_29dof.xml)", joint_names=g1.GMR_JOINTS)
    if fmt == "beyondmimic":
        return replace(target, reader="BeyondMimic's G1 joint_names", joint_names=g1.GMR_JOINTS)
    if fmt == "mjlab":
        return replace(target, reader="mjlab's G1 entity (g1.xml)")
    return target


TARGETS: dict[str, Callable[[str], TargetModel]] = {"cb": cb_target, "g1": g1_target}


def target_model(robot_id: str, fmt: str) -> TargetModel | None:
    """The reader's model of ``robot_id`` for format ``fmt``; None: no mapping, the URDF's order."""
    target = TARGETS.get(robot_id)
    return None if target is None else target(fmt)
