"""Does the planned motion put part of the robot into the floor? A geometric check of the solved IK
on the true robot's collision geometry, before any simulation.

The IK keeps the soles on the floor and tracks the markers; nothing in it stops another link from
going below the floor. On a chair much lower than the robot's own, a hand tracking a low human hand
can be planned through the floor: in MuJoCo that link touches the floor and the run is a fall. The
check replays every planned frame kinematically in the simulation's own MJCF and takes, for every
body that can touch the floor (all but the soles), its signed distance to the floor plane
(MuJoCo's ``mj_geomDistance``: negative when the geoms overlap).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from solvers.robot.description import RobotDescription
from solvers.sim.playback import joint_tables, robot_floor_bodies
from solvers.trajectory import RobotTrajectory

# Farther than this from the floor a geom is "clear" without its exact distance (m): mj_geomDistance
# stops looking beyond it, which keeps the check to a few ms per clip.
SEARCH_DISTANCE_M = 0.10


@dataclass(frozen=True)
class FloorClearance:
    """The lowest any non-sole body of the planned motion comes to the floor."""

    min_m: float  # signed distance to the floor (m); < 0: inside it; SEARCH_DISTANCE_M: at least that
    body: str = ""
    time_s: float | None = None  # on the trajectory's clock

    @property
    def into_floor(self) -> bool:
        return self.min_m < 0.0

    def reason(self) -> str:
        if not self.into_floor:
            return ""
        return (f"the planned motion puts the {self.body} {-self.min_m * 100:.1f} cm into the floor at "
                f"{self.time_s:.2f} s (in MuJoCo that touch is a fall); a higher chair or a lower "
                f"weight on the markers of that limb keeps it clear")


class _FloorScene:
    """The robot's MJCF compiled once, with the geoms that may touch the floor."""

    def __init__(self, desc: RobotDescription) -> None:
        spec = desc.mj_spec()
        bodies = set(robot_floor_bodies(spec, tuple(desc.sole_frames)))
        self.model = spec.compile()  # read-only from here: each check makes its own MjData
        self.floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        self.geoms = [g for g in range(self.model.ngeom)
                      if self.model.body(int(self.model.geom_bodyid[g])).name in bodies]
        root = self.model.body(desc.root_link).id
        self.root_qpos = next(int(self.model.jnt_qposadr[j]) for j in range(self.model.njnt)
                              if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
                              and self.model.jnt_bodyid[j] == root)

    def clearance(self, traj: RobotTrajectory) -> FloorClearance:
        m = self.model
        d = mujoco.MjData(m)
        if self.floor < 0 or not self.geoms or traj.n_frames == 0:
            return FloorClearance(SEARCH_DISTANCE_M)
        qidx, _ = joint_tables(m, traj.joint_names)
        r = self.root_qpos
        best, body, when = SEARCH_DISTANCE_M, "", None
        fromto = np.zeros(6)
        for f in range(traj.n_frames):
            d.qpos[:] = m.qpos0
            d.qpos[r:r + 3] = traj.base_pos_m[f]
            d.qpos[r + 3:r + 7] = traj.base_quat_wxyz[f] / np.linalg.norm(traj.base_quat_wxyz[f])
            d.qpos[qidx] = traj.joints_rad[f]
            mujoco.mj_kinematics(m, d)
            for g in self.geoms:
                dist = float(mujoco.mj_geomDistance(m, d, self.floor, g, SEARCH_DISTANCE_M, fromto))
                if dist < best:
                    best, body, when = dist, m.body(int(m.geom_bodyid[g])).name, float(traj.time_s[f])
        return FloorClearance(best, body, when)


_SCENES: dict[tuple[str, str, int], _FloorScene] = {}


def floor_clearance(desc: RobotDescription, traj: RobotTrajectory) -> FloorClearance:
    """The planned motion's lowest non-sole body above the floor (see the module docstring)."""
    path = desc.mjcf_path
    key = (desc.robot_id, str(path), path.stat().st_mtime_ns if path.exists() else 0)
    scene = _SCENES.get(key)
    if scene is None:
        scene = _SCENES[key] = _FloorScene(desc)
    return scene.clearance(traj)


__all__ = ["FloorClearance", "floor_clearance", "SEARCH_DISTANCE_M"]
