"""The planner's own MuJoCo model of the robot: the simulated robot's structure with a plan's masses.

In this project the MuJoCo "true" robot (``RobotDescription.mj_spec("true")``) stands in for the
hardware, which the planner cannot consult before a run. The checks that judge a plan before it
is played (the floor check, the held-feet replay, the PD loops) rehearse on what the planner knows
instead: the mass model its IK plans with, the identified URDF or the CAD one.

``planner_mj_spec(desc, mass_model)`` is that rehearsal robot. From the true robot's MJCF it keeps
only the structure: bodies, joints, geoms and contacts, actuators (kp, kv, force ranges), sensors
and sites, and the joints' armature and damping. Armature and damping are the actuator model, part
of the robot's specification (its drives and gearboxes), not a mass parameter the identification
estimates, so they stay as the MJCF has them. Every body's inertial (mass, COM, full inertia) is
replaced by that mass model's URDF, lumped per MuJoCo body the way pinocchio lumps fixed links into
their moving parent: the inertia ``model.inertias[joint]`` of the pinocchio joint with the body's
joint name (the root: the free joint), moved from the joint's frame into the body's frame. The two
frames are fixed to the same link, so the transform between them, measured at the zero posture, is
the same in every posture (for the CB and the G1 it is the identity).

A body with no joint of its own (the CB's and the G1's sole bodies, which carry the force/torque
sites) has no pinocchio joint: pinocchio has already lumped its URDF link into the parent's joint,
so here it gets no mass at all (0 kg, a massless frame welded to its parent). The total mass and
the COM in every posture are then pinocchio's exactly (tests/test_planner_model.py).
"""
from __future__ import annotations

import logging
from typing import TYPE_CHECKING, Protocol

import mujoco
import numpy as np

from solvers.errors import InputError

if TYPE_CHECKING:
    import pinocchio as pin

log = logging.getLogger(__name__)

PLANNER_MASS_MODELS = ("identified", "cad")
PIN_ROOT_JOINT = 1  # a free-flyer pinocchio model: joint 0 is the universe, 1 the root

Frame = tuple[np.ndarray, np.ndarray]  # (position m, rotation matrix), world frame


class PlannedRobot(Protocol):
    """What the planner's model reads of a robot (a ``RobotDescription`` is one). A protocol, so
    that the description can build its planner's model here without this module importing it."""

    @property
    def robot_id(self) -> str: ...

    def mjcf_structure_spec(self) -> mujoco.MjSpec: ...

    def pin_model(self, mass_model: str = "cad") -> pin.Model: ...


def planner_mj_spec(desc: PlannedRobot, mass_model: str) -> mujoco.MjSpec:
    """A fresh ``MjSpec`` of the robot as the planner knows it (see the module docstring)."""
    if mass_model not in PLANNER_MASS_MODELS:
        raise InputError(f"unknown planner mass model {mass_model!r}; expected one of "
                         f"{', '.join(PLANNER_MASS_MODELS)} ('true' is the simulation's own robot)")
    spec = desc.mjcf_structure_spec()
    pin_model = desc.pin_model(mass_model)
    pin_frames = pin_joint_frames(pin_model)
    body_frames = zero_posture_body_frames(spec)
    matched: set[int] = set()
    for body in spec.bodies[1:]:  # the world body carries no robot mass
        joint = pin_joint_of(body, pin_model)
        if joint is None:
            set_inertial(body, 0.0, np.zeros(3), np.zeros((3, 3)))
            log.debug("%s: MJCF body %s has no pinocchio joint; massless in the planner's model",
                      desc.robot_id, body.name)
            continue
        matched.add(joint)
        mass, com, inertia = inertial_in_body(pin_model.inertias[joint], pin_frames[joint],
                                              body_frames[body.name])
        set_inertial(body, mass, com, inertia)
    missing = [pin_model.names[j] for j in range(PIN_ROOT_JOINT, pin_model.njoints) if j not in matched]
    if missing:
        raise InputError(f"robot {desc.robot_id}: the MJCF has no body for the URDF's joints "
                         f"{', '.join(missing)}; their mass would be lost")
    return spec


def pin_joint_of(body: mujoco.MjsBody, pin_model: pin.Model) -> int | None:
    """The pinocchio joint that moves ``body``: its hinge's namesake, the root for the free joint,
    None for a body without a joint."""
    joints = list(body.joints)
    if not joints:
        return None
    if len(joints) > 1:
        raise InputError(f"MJCF body {body.name} has {len(joints)} joints; the planner's model maps "
                         f"one joint per body")
    if joints[0].type == mujoco.mjtJoint.mjJNT_FREE:
        return PIN_ROOT_JOINT
    if not pin_model.existJointName(joints[0].name):
        raise InputError(f"MJCF joint {joints[0].name} (body {body.name}) is not in the URDF")
    return int(pin_model.getJointId(joints[0].name))


def pin_joint_frames(pin_model: pin.Model) -> list[Frame]:
    """Each pinocchio joint's frame at the neutral posture (root at the origin, joints at zero)."""
    import pinocchio as pin

    data = pin_model.createData()
    pin.forwardKinematics(pin_model, data, pin.neutral(pin_model))
    return [(np.array(m.translation), np.array(m.rotation)) for m in data.oMi]


def zero_posture_body_frames(spec: mujoco.MjSpec) -> dict[str, Frame]:
    """Each body's frame with the root at the origin and every hinge at zero, from a copy of
    ``spec`` compiled without its meshes (they only take time: 25 ms against 1-2 s for the G1)."""
    bare = spec.copy()
    for geom in list(bare.geoms):
        if geom.type == mujoco.mjtGeom.mjGEOM_MESH:
            bare.delete(geom)
    for mesh in list(bare.meshes):
        bare.delete(mesh)
    model = bare.compile()
    data = mujoco.MjData(model)
    data.qpos[:] = 0.0
    for j in range(model.njnt):
        if model.jnt_type[j] in (mujoco.mjtJoint.mjJNT_FREE, mujoco.mjtJoint.mjJNT_BALL):
            quat = int(model.jnt_qposadr[j]) + (3 if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE else 0)
            data.qpos[quat] = 1.0  # identity orientation, wxyz
    mujoco.mj_kinematics(model, data)
    return {model.body(b).name: (data.xpos[b].copy(), data.xmat[b].reshape(3, 3).copy())
            for b in range(model.nbody)}


def inertial_in_body(inertia: pin.Inertia, joint_frame: Frame, body_frame: Frame
                     ) -> tuple[float, np.ndarray, np.ndarray]:
    """A joint-frame spatial inertia as (mass kg, COM m, inertia about the COM kg m^2) in the body's
    frame, both frames given in the world at the same posture."""
    (pj, rj), (pb, rb) = joint_frame, body_frame
    rot = rb.T @ rj  # joint axes in the body's axes
    com = rb.T @ (pj - pb) + rot @ np.asarray(inertia.lever)
    return float(inertia.mass), com, rot @ np.asarray(inertia.inertia) @ rot.T


def set_inertial(body: mujoco.MjsBody, mass: float, com: np.ndarray, inertia: np.ndarray) -> None:
    """Give ``body`` an explicit inertial: MuJoCo diagonalises ``fullinertia`` itself."""
    body.mass = float(mass)
    body.ipos = [float(v) for v in com]
    body.iquat = [1.0, 0.0, 0.0, 0.0]
    body.inertia = [0.0, 0.0, 0.0]
    # A massless body has no inertia to diagonalise (NaN: fullinertia unset).
    body.fullinertia = [np.nan, 0.0, 0.0, 0.0, 0.0, 0.0] if mass <= 0.0 else \
        [inertia[0, 0], inertia[1, 1], inertia[2, 2], inertia[0, 1], inertia[0, 2], inertia[1, 2]]
    body.explicitinertial = True


__all__ = ["PLANNER_MASS_MODELS", "PlannedRobot", "planner_mj_spec", "pin_joint_frames",
           "zero_posture_body_frames"]
