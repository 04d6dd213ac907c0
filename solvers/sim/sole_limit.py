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

    def bind(self, data: mujoco.MjData, kp: np.ndarray | None = None) -> SoleClamp:
        """The per-step clamp on ``data``'s arrays, for the actuators' gains ``kp`` (nu,; None:
        offsets in N m)."""
        return SoleClamp(self, data, kp)

    def clamp(self, data: mujoco.MjData, offsets: np.ndarray, kp: np.ndarray,
              force_noise_n: np.ndarray | None = None) -> None:
        """Clip the drives' entries of ``offsets`` (nu,) (torque / ``kp``, rad) in place to the
        bounds of the soles' forces measured in ``data`` (plus ``force_noise_n``, (D,))."""
        self.bind(data, kp).clamp(offsets, force_noise_n)

    def normal_forces_n(self, data: mujoco.MjData) -> np.ndarray:
        """(D,) the normal force (N, >= 0) on the sole under each drive."""
        return np.array(self.bind(data).normal_forces_n())

    def torque_bounds_nm(self, data: mujoco.MjData, normal_n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) (D,) each drive's torque range that keeps its sole's COP ``SOLE_MARGIN_M`` inside
        under the normal forces ``normal_n`` (D,) and the present joint axes."""
        lo, hi = self.bind(data).torque_bounds_nm([float(f) for f in normal_n])
        return np.array(lo), np.array(hi)


class SoleClamp:
    """``SoleLimit``'s arithmetic on one ``MjData``, run every control step: the tables and the
    array views made once; each step reads the few values it needs (contiguous slices of the
    site, joint and sensor arrays) as Python floats and does scalar arithmetic on the D drives,
    for which numpy's cost per call would be most of the work.

    The sole frame's rotation ``R`` (world from site) turns a world vector ``w`` into the site's
    ``R^T w``. The sums run in index order without fused multiply-adds, as numpy's ``R.T @ w`` on
    a 3x3 adds them, so the bounds are those of the matrix expressions to the bit."""

    __slots__ = ("_xmat", "_xpos", "_sensor", "_xaxis", "_xanchor", "_site_at", "_force_at", "_joint_at",
                 "_sites", "_site_of", "_gains", "_hl", "_hw")

    def __init__(self, limit: SoleLimit, data: mujoco.MjData, kp: np.ndarray | None = None) -> None:
        sites = sorted({d.site for d in limit.drives})
        force_adr = {d.site: d.force_adr for d in limit.drives}
        first_force, first_joint = min(force_adr.values()), min(d.joint for d in limit.drives)
        self._xmat, self._xpos = data.site_xmat, data.site_xpos
        self._xaxis, self._xanchor, self._sensor = data.xaxis, data.xanchor, data.sensordata
        # The rows that hold the drives' sites and joints, and the force sensors' values (a few
        # unused ones between).
        self._site_at = slice(sites[0], sites[-1] + 1)
        self._force_at = slice(first_force, max(force_adr.values()) + 3)
        self._joint_at = slice(first_joint, max(d.joint for d in limit.drives) + 1)
        # Per site: its row in the site rows read, its force's first index in the force values read,
        # and its drives: their index, their joint's row in the joint rows read, and what they may
        # always apply.
        self._sites = tuple((s - sites[0], force_adr[s] - first_force,
                             tuple((i, d.joint - first_joint, d.free_nm) for i, d in enumerate(limit.drives)
                                   if d.site == s)) for s in sites)
        self._site_of = tuple(sites.index(d.site) for d in limit.drives)
        # Per drive: its actuator and that actuator's kp (1: bounds in N m).
        self._gains = tuple((d.actuator, 1.0 if kp is None else float(kp[d.actuator])) for d in limit.drives)
        self._hl, self._hw = limit.half_length_m, limit.half_width_m

    def normal_forces_n(self) -> list[float]:
        """Each drive's sole normal force (N, >= 0): the world z of the site-frame force."""
        return self._normals(self._rotations())

    def torque_bounds_nm(self, normal_n: list[float]) -> tuple[list[float], list[float]]:
        """(lo, hi) per drive under the normal forces ``normal_n`` (see ``SoleLimit.torque_bounds_nm``)."""
        return self._bounds(self._rotations(), normal_n)

    def clamp(self, offsets: np.ndarray, force_noise_n: np.ndarray | None = None) -> None:
        """Clip the drives' entries of ``offsets`` (nu,) (torque / kp, rad) in place to the bounds
        of the soles' present forces (plus ``force_noise_n``, (D,)), as ``np.clip`` would."""
        rot = self._rotations()
        normal = self._normals(rot)
        if force_noise_n is not None:
            normal = [f + e for f, e in zip(normal, force_noise_n.tolist())]
        lo, hi = self._bounds(rot, normal)
        for (a, kp), low, high in zip(self._gains, lo, hi):
            x, low, high = offsets.item(a), low / kp, high / kp
            if x < low:
                offsets[a] = low
            elif x > high:
                offsets[a] = high

    def _rotations(self) -> list[list[float]]:
        return self._xmat[self._site_at].tolist()

    def _normals(self, rot: list[list[float]]) -> list[float]:
        force = self._sensor[self._force_at].tolist()
        site = [abs((rot[r][6] * force[f] + rot[r][7] * force[f + 1]) + rot[r][8] * force[f + 2])
                for r, f, _ in self._sites]
        return [site[s] for s in self._site_of]

    def _bounds(self, rot: list[list[float]], normal_n: list[float]) -> tuple[list[float], list[float]]:
        pos = self._xpos[self._site_at].tolist()
        axis, anchor = self._xaxis[self._joint_at].tolist(), self._xanchor[self._joint_at].tolist()
        hl, hw = self._hl, self._hw
        lo, hi = [0.0] * len(normal_n), [0.0] * len(normal_n)
        for r, _, drives in self._sites:
            r0, r1, _, r3, r4, _, r6, r7, _ = rot[r]
            p0, p1, p2 = pos[r]
            for i, j, free in drives:
                w0, w1, w2 = axis[j]
                ax, ay = (r0 * w0 + r3 * w1) + r6 * w2, (r1 * w0 + r4 * w1) + r7 * w2
                w0, w1, w2 = anchor[j]
                w0, w1, w2 = w0 - p0, w1 - p1, w2 - p2
                cx, cy = (r0 * w0 + r3 * w1) + r6 * w2, (r1 * w0 + r4 * w1) + r7 * w2
                # tau(d) = along(d_x) - across(d_y), linear in the COP: its extremes lie at the
                # rectangle's corners, the least at the least along and the most across. Rounding is
                # monotone, so that is also the least of the four corners' rounded values.
                back, front, right, left = ay * (-hl - cx), ay * (hl - cx), ax * (-hw - cy), ax * (hw - cy)
                along_lo, along_hi = (back, front) if back <= front else (front, back)
                across_lo, across_hi = (right, left) if right <= left else (left, right)
                f = normal_n[i]
                f = 0.0 if f < 0.0 else f
                lo[i] = f * (along_lo - across_hi) - free
                hi[i] = f * (along_hi - across_lo) + free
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
