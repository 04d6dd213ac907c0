"""Map configurations between pinocchio (placo) and MuJoCo by joint *name*, never by index."""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from solvers.quat import wxyz_to_xyzw, xyzw_to_wxyz
from solvers.sim.mujoco_log import route_mujoco_log

route_mujoco_log()  # wherever MuJoCo is loaded: its warnings to logging, no MUJOCO_LOG.TXT


@dataclass(frozen=True)
class JointMap:
    """Index tables between a pinocchio model with a free-flyer and a MuJoCo model with a free joint.

    ``pin_q_idx[k]`` and ``mj_qpos_idx[k]`` address the same 1-DOF joint ``names[k]``; likewise for
    velocities.
    """

    names: tuple[str, ...]
    pin_q_idx: np.ndarray
    pin_v_idx: np.ndarray
    mj_qpos_idx: np.ndarray
    mj_dof_idx: np.ndarray
    mj_root_qpos: int
    mj_root_dof: int

    @staticmethod
    def build(pin_model, mj_model: mujoco.MjModel) -> JointMap:
        names, pq, pv, mq, mv = [], [], [], [], []
        root_q = root_v = -1
        for j in range(mj_model.njnt):
            if mj_model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                root_q, root_v = int(mj_model.jnt_qposadr[j]), int(mj_model.jnt_dofadr[j])
        for jid in range(1, pin_model.njoints):
            name = pin_model.names[jid]
            if pin_model.joints[jid].nq != 1:
                continue  # the free-flyer
            mj_id = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)
            if mj_id < 0:
                raise KeyError(f"joint {name!r} of the URDF is missing from the MJCF")
            names.append(name)
            pq.append(pin_model.joints[jid].idx_q)
            pv.append(pin_model.joints[jid].idx_v)
            mq.append(mj_model.jnt_qposadr[mj_id])
            mv.append(mj_model.jnt_dofadr[mj_id])
        if root_q < 0:
            raise KeyError("the MJCF has no free joint for the floating base")
        return JointMap(tuple(names), np.array(pq), np.array(pv), np.array(mq), np.array(mv),
                        root_q, root_v)

    def pin_to_mj_qpos(self, q: np.ndarray, qpos: np.ndarray | None = None, nq_mj: int | None = None
                       ) -> np.ndarray:
        """pinocchio q (xyz, quat xyzw, joints) -> MuJoCo qpos (xyz, quat wxyz, joints)."""
        out = np.zeros(nq_mj) if qpos is None else qpos.copy()
        out[self.mj_root_qpos:self.mj_root_qpos + 3] = q[0:3]
        out[self.mj_root_qpos + 3:self.mj_root_qpos + 7] = xyzw_to_wxyz(q[3:7])
        out[self.mj_qpos_idx] = q[self.pin_q_idx]
        return out

    def mj_to_pin_q(self, qpos: np.ndarray, nq_pin: int) -> np.ndarray:
        q = np.zeros(nq_pin)
        q[0:3] = qpos[self.mj_root_qpos:self.mj_root_qpos + 3]
        q[3:7] = wxyz_to_xyzw(qpos[self.mj_root_qpos + 3:self.mj_root_qpos + 7])
        q[self.pin_q_idx] = qpos[self.mj_qpos_idx]
        return q
