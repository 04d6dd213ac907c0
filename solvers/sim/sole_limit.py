"""The ankle drives' torque held to what each loaded sole can carry.

A foot on the floor transmits an ankle torque only while the centre of pressure stays on the sole:
the ground's moment about the ankle axis is the sole's normal force times the COP's lever arm. A
joint PD that asks for more (a stiff ankle against a small sway error: on the G1, kp 1000 N m/rad
against 1 deg is 17 N m, which 200 N on an 18 cm foot cannot carry) does not get more torque: it
tips the foot onto its toe or heel edge, and the whole robot then rocks on that edge. Under the
plain PD the G1 stood the shared rises with its COP within 1 cm of an edge for a median 24 % of
the stance, rocking heel to toe for seconds (solvers/sim analysis of the batch, this module's commit).

So the drives of the joints between each sole and its ankle pitch axis (ankle pitch and roll)
saturate where the COP would come within ``SOLE_MARGIN_M`` of the sole's edge, from that sole's
measured normal force: a current limit set by the foot's force sensor, as a position-controlled
humanoid's stabiliser limits its ankles. It is not a balance controller: nothing is fed back to
the posture, the PD still tracks the plan's joints, and what the ankle cannot hold the hips and
knees do not make up for.

For an ankle axis ``a`` (unit, in the sole frame) at ``d0`` from the sole centre, the torque that
puts the COP at ``d`` (sole frame, on the sole plane) under a normal force ``F`` is
``tau = F (a_y (d_x - d0_x) - a_x (d_y - d0_y))`` (the ground's moment about the axis; the shear's
moment and the foot's own weight are left out: a few N m at most). The limits are that expression's
extremes over the sole's rectangle shrunk by the margin.

Units: SI (N, N m, m).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.robot.description import RobotDescription

# The COP is kept this far inside the sole's edge: the margin the COM plan keeps its ZMP inside the
# soles (solvers.retarget.com_plan.ComPlanSettings.zmp_margin_m, a test keeps them equal), so the
# drives limit only what the plan itself would not ask for. Not fitted: the first value tried, on
# three G1 rises (s4_STS1 rise 2, labval_sts_5cycles rise 0, sts_natural); 3 cm let s4_STS1 rise 2
# fall. Checked on every shared rise of both robots (the commit).
SOLE_MARGIN_M = 0.02
# Foot force sensor noise at SimSettings.noise = 1 (N, per sole), as the id controller's.
FOOT_FORCE_NOISE_STD_N = 2.0


@dataclass(frozen=True)
class SoleLimitedDrive:
    """One drive whose torque the sole under it limits."""

    actuator: int
    joint: int
    site: int  # the sole's force/torque site
    force_adr: int  # sensordata address of the site's 3-D force sensor
    free_nm: float  # what the drive may always apply: the weight of the links below it at full lever


@dataclass(frozen=True)
class SoleLimit:
    """The sole-limited drives of a scene, and the sole's shrunk half extents (m)."""

    drives: tuple[SoleLimitedDrive, ...]
    half_length_m: float
    half_width_m: float

    @property
    def actuators(self) -> np.ndarray:
        return np.array([d.actuator for d in self.drives], dtype=int)

    def clamp(self, data: mujoco.MjData, offsets: np.ndarray, kp: np.ndarray,
              force_noise_n: np.ndarray | None = None) -> None:
        """Clip the drives' entries of ``offsets`` (nu,) (torque / ``kp``, rad) in place to the
        bounds of the soles' forces measured in ``data`` (plus ``force_noise_n``, (D,))."""
        forces = self.normal_forces_n(data)
        if force_noise_n is not None:
            forces = forces + force_noise_n
        lo, hi = self.torque_bounds_nm(data, forces)
        a = self._actuators
        offsets[a] = np.clip(offsets[a], lo / kp[a], hi / kp[a])

    def __post_init__(self) -> None:
        # The drives' actuator ids, once: clamp runs every control step.
        object.__setattr__(self, "_actuators", self.actuators)

    def normal_forces_n(self, data: mujoco.MjData) -> np.ndarray:
        """(D,) the normal force (N, >= 0) on the sole under each drive."""
        out = np.empty(len(self.drives))
        for i, d in enumerate(self.drives):
            rot = data.site_xmat[d.site].reshape(3, 3)
            out[i] = abs(float(rot[2] @ data.sensordata[d.force_adr:d.force_adr + 3]))
        return out

    def torque_bounds_nm(self, data: mujoco.MjData, normal_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (D,) each drive's torque range that keeps its sole's COP ``SOLE_MARGIN_M`` inside
        under the normal forces ``normal_n`` (D,) and the present joint axes."""
        lo, hi = np.empty(len(self.drives)), np.empty(len(self.drives))
        hl, hw = self.half_length_m, self.half_width_m
        for i, d in enumerate(self.drives):
            rot = data.site_xmat[d.site].reshape(3, 3)
            axis = rot.T @ data.xaxis[d.joint]
            anchor = rot.T @ (data.xanchor[d.joint] - data.site_xpos[d.site])
            # tau(d) is linear in the COP (d_x, d_y): its extremes lie at the rectangle's corners.
            ends = [axis[1] * (sx * hl - anchor[0]) - axis[0] * (sy * hw - anchor[1])
                    for sx in (-1.0, 1.0) for sy in (-1.0, 1.0)]
            f = max(float(normal_n[i]), 0.0)
            lo[i], hi[i] = f * min(ends) - d.free_nm, f * max(ends) + d.free_nm
        return lo, hi


def sole_limit(desc: RobotDescription, model: mujoco.MjModel, data: mujoco.MjData,
               sensor: dict[str, slice]) -> SoleLimit:
    """The drives from each sole up to and including its ankle pitch joint (``desc.ankle_joints``),
    with the sole force sensors of ``sensor`` (the scene's table, ``{site}_force``).

    Each drive may always hold the links below it against gravity (``free_nm``, from ``data``'s
    kinematics): an unloaded foot, lifted while seated, must still be placed for its landing."""
    ankles = set(desc.ankle_joints)
    drives: list[SoleLimitedDrive] = []
    for site_name in desc.sole_sites:
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, site_name)
        force = sensor[f"{site_name}_force"].start
        body = int(model.site_bodyid[site])
        reached = False
        while body > 0 and not reached:
            for j in range(int(model.body_jntadr[body]), int(model.body_jntadr[body] + model.body_jntnum[body])):
                name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j)
                lever = float(np.linalg.norm(data.subtree_com[body] - data.xanchor[j]))
                free = float(model.body_subtreemass[body]) * GRAVITY_M_S2 * lever
                for a in np.flatnonzero(model.actuator_trnid[:, 0] == j):
                    drives.append(SoleLimitedDrive(int(a), j, site, force, free))
                reached = reached or name in ankles
            body = int(model.body_parentid[body])
        if not reached:
            raise ValueError(f"no ankle joint of {sorted(ankles)} above sole site {site_name!r}")
    return SoleLimit(tuple(drives), max(desc.foot_length_m / 2 - SOLE_MARGIN_M, 0.0),
                     max(desc.foot_width_m / 2 - SOLE_MARGIN_M, 0.0))
