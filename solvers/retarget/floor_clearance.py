"""Does the planned motion put part of the robot into the floor? A geometric check of the solved IK
on the robot's collision geometry, before any simulation, in the planner's own model of the robot
(the MJCF with the plan's mass model, ``solvers.robot.planner_model``; never the simulated true
robot, which stands in for hardware the planner cannot consult).

The IK keeps the soles on the floor and tracks the markers; nothing in it stops another link from
going below the floor. On a chair much lower than the robot's own, a hand tracking a low human hand
can be planned through the floor: in MuJoCo that link touches the floor and the run is a fall. The
check replays every planned frame kinematically in that MJCF and takes, for every
body that can touch the floor (all but the soles), its signed distance to the floor plane
(MuJoCo's ``mj_geomDistance``: negative when the geoms overlap).

The simulation's joint PD does not hold the planned angles exactly. With the velocity fed forward
(``solvers.sim.playback``) a joint's tracking error ``e = q_ref - q`` obeys ``kp e + kv e' = tau``,
``tau`` being the torque the planned motion needs there. A hand planned 1.7 cm above the floor on a
0.16 m chair came down onto it that way ("r_hand touched the floor"). So each frame is checked as
the PD will hold it, ``q_ref - tau_g / kp``, with ``tau_g`` the gravity torque of the planned pose
(MuJoCo's inverse dynamics at rest, no contacts, the plan's masses) and the MJCF's kp, on every
joint whose subtree carries no sole: waist, neck and arms. A leg's load runs through the floor and the chair, which this
check does not know. How closely the predicted errors of those joints follow MuJoCo's on the CB's
natural rise is pinned by a test. Inertial torques are left out: with them (inverse dynamics of
the IK's motion, derivatives by Savitzky-Golay over 0.1 s) the check refused rises that stood in
MuJoCo and still missed the fast plans whose hands reached the floor (``benchmarks/
feasibility_sweep.py`` measures what the verdict predicts). Those dynamics are the held-feet replay's (``solvers.retarget.held_feet``: the plan
played in MuJoCo under the PD with the soles welded), which runs after this check passes. The
studio's gain scale and delays are not known here either.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from solvers.robot.description import RobotDescription
from solvers.settings import IKSettings
from solvers.sim.scene import joint_tables, robot_floor_bodies, robot_model, touches_floor
from solvers.trajectory import RobotTrajectory

# Farther than this from the floor a geom is "clear" without its exact distance (m): mj_geomDistance
# stops looking beyond it, which keeps the check to a few ms per clip.
SEARCH_DISTANCE_M = 0.10


@dataclass(frozen=True)
class FloorClearance:
    """The lowest any non-sole body of the planned motion comes to the floor."""

    min_m: float  # signed distance to the floor (m) as the PD holds the pose; < 0: inside it;
    # SEARCH_DISTANCE_M: at least that
    body: str = ""
    time_s: float | None = None  # on the trajectory's clock
    planned_min_m: float = SEARCH_DISTANCE_M  # that body at that time at the planned angles (m)

    @property
    def into_floor(self) -> bool:
        return self.min_m < 0.0

    def reason(self) -> str:
        if not self.into_floor:
            return ""
        where = (f"puts the {self.body} {-self.min_m * 100:.1f} cm into the floor" if self.planned_min_m < 0
                 else f"holds the {self.body} {self.planned_min_m * 100:.1f} cm above the floor, and the "
                      f"joint PD, sagging under gravity, lowers it to {-self.min_m * 100:.1f} cm "
                      f"into it")
        return (f"the planned motion {where} at {self.time_s:.2f} s (in MuJoCo that touch is a "
                f"fall); a higher chair or a lower weight on the markers of that limb keeps it clear")


class _FloorScene:
    """The planner's model of the robot (``mass_model``) compiled once, with the geoms that may
    touch the floor."""

    def __init__(self, desc: RobotDescription, mass_model: str = IKSettings().mass_model) -> None:
        bodies = set(robot_floor_bodies(desc.mj_spec(mass_model), tuple(desc.sole_frames)))
        self.model = robot_model(desc, mass_model)  # read-only from here: each check makes its own MjData
        # Inverse dynamics of the free limbs: no contacts, no joint limits (neither changes the
        # kinematics or the geom distances the check also reads from this model).
        self.model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT) | \
            int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
        self.floor = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, "floor")
        # Only the geoms MuJoCo collides with the floor: a visual mesh (the G1's) may pass through
        # it without a contact, and the simulation's floor-touch sensors would not see it either.
        self.geoms = [g for g in range(self.model.ngeom)
                      if self.model.body(int(self.model.geom_bodyid[g])).name in bodies
                      and touches_floor(self.model.geom_conaffinity[g])]
        root = self.model.body(desc.root_link).id
        self.root_qpos = next(int(self.model.jnt_qposadr[j]) for j in range(self.model.njnt)
                              if self.model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE
                              and self.model.jnt_bodyid[j] == root)
        self.soles = [self.model.body(name).id for name in desc.sole_frames
                      if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name) >= 0]

    def _sag_tables(self, joint_names: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For the trajectory's joints: qpos index, dof index, and 1/kp where the joint's subtree
        carries no sole (else 0: no tracking error modelled)."""
        m = self.model
        qidx, aidx = joint_tables(m, joint_names)
        dof = np.array([int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)])
                        for n in joint_names], int)
        inv_kp = np.zeros(len(joint_names))
        for k, (name, a) in enumerate(zip(joint_names, aidx)):
            body = int(m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)])
            kp = -float(m.actuator_biasprm[a, 1]) if a >= 0 else 0.0
            # Without the soles in the MJCF nothing tells a free limb from a loaded leg: no sag.
            if kp > 0 and self.soles and not any(self._is_ancestor(body, sole) for sole in self.soles):
                inv_kp[k] = 1.0 / kp
        return qidx, dof, inv_kp

    def _qpos(self, traj: RobotTrajectory, qidx: np.ndarray) -> np.ndarray:
        """(T, nq) the planned motion as MuJoCo positions (unlisted joints at qpos0)."""
        q = np.tile(self.model.qpos0, (traj.n_frames, 1))
        r = self.root_qpos
        q[:, r:r + 3] = traj.base_pos_m
        q[:, r + 3:r + 7] = traj.base_quat_wxyz / np.linalg.norm(traj.base_quat_wxyz, axis=1, keepdims=True)
        q[:, qidx] = traj.joints_rad
        return q

    def tracking_error(self, traj: RobotTrajectory) -> np.ndarray:
        """(T, n_joints) ``e = q_ref - q`` the PD settles at on the free limbs' joints under the
        planned pose's gravity torque, ``tau_g / kp`` (rad; 0 on the other joints)."""
        qidx, dof, inv_kp = self._sag_tables(traj.joint_names)
        q = self._qpos(traj, qidx)
        d = mujoco.MjData(self.model)
        return np.array([self._held_error(d, q[f], dof, inv_kp) for f in range(traj.n_frames)])

    def _held_error(self, d: mujoco.MjData, q: np.ndarray, dof: np.ndarray, inv_kp: np.ndarray) -> np.ndarray:
        """``tau_g / kp`` at the pose ``q`` (zero velocity and acceleration: the torque that holds
        it against gravity); leaves ``d`` posed at ``q``."""
        d.qpos[:], d.qvel[:], d.qacc[:] = q, 0.0, 0.0
        mujoco.mj_inverse(self.model, d)
        return d.qfrc_inverse[dof] * inv_kp

    def _is_ancestor(self, body: int, of: int) -> bool:
        while of > 0:
            if of == body:
                return True
            of = int(self.model.body_parentid[of])
        return False

    def clearance(self, traj: RobotTrajectory) -> FloorClearance:
        m = self.model
        d = mujoco.MjData(m)
        if self.floor < 0 or not self.geoms or traj.n_frames == 0:
            return FloorClearance(SEARCH_DISTANCE_M)
        qidx, dof, inv_kp = self._sag_tables(traj.joint_names)
        q = self._qpos(traj, qidx)
        best, body, when, planned = SEARCH_DISTANCE_M, "", None, SEARCH_DISTANCE_M
        fromto = np.zeros(6)
        for f in range(traj.n_frames):
            err = self._held_error(d, q[f], dof, inv_kp)  # also poses d at the planned angles
            as_planned = self._distances(d, fromto)
            d.qpos[qidx] = traj.joints_rad[f] - err
            mujoco.mj_kinematics(m, d)
            as_held = self._distances(d, fromto)
            k = int(np.argmin(as_held))
            if as_held[k] < best:
                best, planned, when = float(as_held[k]), float(as_planned[k]), float(traj.time_s[f])
                body = m.body(int(m.geom_bodyid[self.geoms[k]])).name
        return FloorClearance(best, body, when, planned)

    def _distances(self, d: mujoco.MjData, fromto: np.ndarray) -> np.ndarray:
        """Each floor-touching geom's distance to the floor at ``d``'s pose (capped at
        SEARCH_DISTANCE_M)."""
        return np.array([mujoco.mj_geomDistance(self.model, d, self.floor, g, SEARCH_DISTANCE_M, fromto)
                         for g in self.geoms], float)


_SCENES: dict[tuple, _FloorScene] = {}


def floor_clearance(desc: RobotDescription, traj: RobotTrajectory,
                    mass_model: str = IKSettings().mass_model) -> FloorClearance:
    """The planned motion's lowest non-sole body above the floor, on the planner's robot of
    ``mass_model`` (the plan's; default the IK's default), see the module docstring."""
    key = (*desc.mjcf_key(mass_model), tuple(desc.sole_frames), mass_model)
    scene = _SCENES.get(key)
    if scene is None:
        scene = _SCENES[key] = _FloorScene(desc, mass_model)
    return scene.clearance(traj)


__all__ = ["FloorClearance", "floor_clearance", "SEARCH_DISTANCE_M"]
