"""Forward kinematics of a robot's URDF on a free-flyer, for the tracker formats' bodies.

Joints are the URDF's actuated joints in pinocchio's order and bodies its links in pinocchio's
frame order, matched by name to a trajectory's columns. World frame, positions in m.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from solvers.errors import InputError
from solvers.paths import file_version
from solvers.quat import wxyz_to_xyzw


@dataclass(frozen=True)
class RobotKinematics:
    """Pinocchio FK of one URDF on a free-flyer: actuated joints and bodies (links) by name."""

    urdf: Path
    model: Any  # pinocchio.Model
    joint_names: tuple[str, ...]  # actuated joints, pinocchio order
    body_names: tuple[str, ...]  # URDF links, pinocchio frame order (root first)
    body_frame_ids: tuple[int, ...]

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    def joints_in_robot_order(self, names: tuple[str, ...] | list[str], joints_rad: np.ndarray,
                              what: str) -> np.ndarray:
        """(T, n) in this robot's joint order from columns named ``names``; every joint must be there."""
        index = {name: i for i, name in enumerate(names)}
        missing = [j for j in self.joint_names if j not in index]
        extra = [j for j in names if j not in set(self.joint_names)]
        if missing or extra:
            parts = []
            if missing:
                parts.append(f"lacks joints {', '.join(missing[:4])}{' ...' if len(missing) > 4 else ''}")
            if extra:
                parts.append(f"has joints the robot does not ({', '.join(extra[:4])}"
                             f"{' ...' if len(extra) > 4 else ''})")
            raise InputError(f"{what}: the trajectory {' and '.join(parts)} ({self.urdf.name})")
        return np.asarray(joints_rad, float)[:, [index[j] for j in self.joint_names]]

    def configuration(self, base_pos_m: np.ndarray, base_quat_wxyz: np.ndarray,
                      joints_rad: np.ndarray) -> np.ndarray:
        """pinocchio q (xyz, quat xyzw, joints) of one frame; joints in this robot's order."""
        import pinocchio as pin

        q = pin.neutral(self.model)
        q[0:3] = base_pos_m
        quat = np.asarray(base_quat_wxyz, float)
        q[3:7] = wxyz_to_xyzw(quat / np.linalg.norm(quat))
        for k, jid in enumerate(self._actuated_ids):
            joint = self.model.joints[jid]
            if joint.nq == 1:
                q[joint.idx_q] = joints_rad[k]
            else:  # unbounded revolute: (cos, sin)
                q[joint.idx_q], q[joint.idx_q + 1] = math.cos(joints_rad[k]), math.sin(joints_rad[k])
        return q

    def in_order(self, joint_names: tuple[str, ...], body_names: tuple[str, ...], target: str
                 ) -> RobotKinematics:
        """The same FK with a reader's joint order and body set (``target`` names that reader's
        model in errors): every name must be one of this URDF's actuated joints or links, and every
        actuated joint must be in ``joint_names``, else :class:`InputError` names them."""
        import pinocchio as pin

        joints = set(self.joint_names)
        links = {str(f.name): i for i, f in enumerate(self.model.frames) if f.type == pin.FrameType.BODY}
        problems = []
        if [j for j in joint_names if j not in joints]:
            problems.append(f"joints {_listed([j for j in joint_names if j not in joints])} of {target} "
                            f"are not in {self.urdf.name}")
        if [j for j in self.joint_names if j not in set(joint_names)]:
            problems.append(f"{target} lacks joints {_listed([j for j in self.joint_names if j not in set(joint_names)])}")
        if [b for b in body_names if b not in links]:
            problems.append(f"bodies {_listed([b for b in body_names if b not in links])} of {target} are not "
                            f"links of {self.urdf.name}")
        if problems:
            raise InputError(f"cannot export for {target}: {'; '.join(problems)}")
        return RobotKinematics(self.urdf, self.model, tuple(joint_names), tuple(body_names),
                               tuple(links[b] for b in body_names))

    @functools.cached_property
    def _actuated_ids(self) -> tuple[int, ...]:
        return tuple(self.model.getJointId(name) for name in self.joint_names)

    def body_poses(self, base_pos_m: np.ndarray, base_quat_wxyz: np.ndarray, joints_rad: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
        """World positions (T, B, 3) and rotation matrices (T, B, 3, 3) of every body."""
        import pinocchio as pin

        data = self.model.createData()
        n = int(np.asarray(joints_rad).shape[0])
        pos = np.zeros((n, len(self.body_names), 3))
        rot = np.zeros((n, len(self.body_names), 3, 3))
        for t in range(n):
            q = self.configuration(base_pos_m[t], base_quat_wxyz[t], joints_rad[t])
            pin.framesForwardKinematics(self.model, data, q)
            for b, fid in enumerate(self.body_frame_ids):
                placement = data.oMf[fid]
                pos[t, b] = placement.translation
                rot[t, b] = placement.rotation
        return pos, rot


def _listed(names: list[str]) -> str:
    return ", ".join(names)


def kinematics_of_urdf(urdf: str | Path) -> RobotKinematics:
    """FK of any URDF on a free-flyer (cached per file version: a rebuilt robot is re-read)."""
    return _kinematics(*file_version(urdf, f"no URDF at {urdf}; run 'sts-studio build-robot'"))


@functools.lru_cache(maxsize=4)
def _kinematics(urdf: str, _mtime_ns: int, _size: int) -> RobotKinematics:
    import pinocchio as pin

    from solvers.robot.kinematics import pin_model_from_urdf_file

    path = Path(urdf)
    try:
        model = pin_model_from_urdf_file(path)
    except (RuntimeError, ValueError) as exc:
        raise InputError(f"{path.name}: pinocchio cannot read it ({exc})") from None
    names = []
    for jid in range(2, model.njoints):  # 0 is the universe, 1 the free-flyer
        joint = model.joints[jid]
        if joint.nv != 1 or joint.nq not in (1, 2):
            raise InputError(f"{path.name}: joint {model.names[jid]!r} ({joint.shortname()}) is not a "
                             "1-DOF joint; the tracker formats hold one angle per joint")
        names.append(str(model.names[jid]))
    bodies = [(str(f.name), i) for i, f in enumerate(model.frames) if f.type == pin.FrameType.BODY]
    return RobotKinematics(path, model, tuple(names), tuple(b for b, _ in bodies),
                           tuple(i for _, i in bodies))


def robot_kinematics(robot_id: str) -> RobotKinematics:
    """FK of the robot's planning URDF; kinematics are the same for every mass model, so the CAD one."""
    from solvers.robot.registry import load_robot

    return kinematics_of_urdf(load_robot(robot_id).urdf_for("cad"))
