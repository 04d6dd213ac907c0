"""The reduced model of paper II-A: a planar 5-link chain and its gravity regressor.

The chain lies in the sagittal (x-z) plane, rooted at the pelvis (the robot's floating base)::

    torso --(torso)-- pelvis --(hip)-- thigh --(knee)-- shank --(ankle)-- foot

Left and right legs move together, so each leg link lumps both sides and each leg joint's torque is
the sum of the pair. Every link i has ``phi_g,i = [m_i, m_i c_x,i, m_i c_z,i]`` (kg, kg m) in its own
frame (the frame of the URDF link that follows the 5-link joint; pelvis: the root link), 15
parameters in all. Because the first moments are in each link's own frame, the gravity regressor
``K_g(q)`` is linear in ``phi_g``.

Generalised coordinates of the planar model: base (x, z, pitch) and the 4 joint angles. Static
equilibrium, eq. (3)/(5)::

    K_g(q) phi_g = S^T tau + J_c^T lambda

with one row per coordinate except base x (its gravity row is identically zero). The base z row
carries the total mass through the measured foot force F_z; the base pitch row carries the whole
body's first moment through the foot moment; the joint rows use the load cells.

Frames: "sole frame" means the world-aligned frame at the sole centre on the floor (midway between
the two soles of a symmetric stance), x forward, z up. COP and COM x are compared there.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.errors import InputError
from solvers.robot.description import RobotDescription
from solvers.robot.spec import Inertial, RobotSpec

GRAVITY = GRAVITY_M_S2  # read from the model where one is at hand
LINKS: tuple[str, ...] = ("foot", "shank", "thigh", "pelvis", "torso")
JOINTS: tuple[str, ...] = ("ankle", "knee", "hip", "torso")
# Rows of the per-posture regressor: base z, base pitch, then the 4 joints.
ROWS: tuple[str, ...] = ("base_z", "base_pitch", *JOINTS)
N_PARAMS = 3 * len(LINKS)


@dataclass(frozen=True)
class FiveLinkGeometry:
    """Fixed geometry of the sagittal chain: joint positions in the parent's frame (x, z; m).

    ``main_links[name]`` lists the URDF links whose frame is the 5-link link's frame (a left/right
    pair for the legs). ``sensor_links`` are the links below the sole force/torque sensors: their
    weight goes straight to the ground, so no sensor sees it.
    """

    waist_in_pelvis: np.ndarray
    hip_in_pelvis: np.ndarray
    knee_in_thigh: np.ndarray
    ankle_in_shank: np.ndarray
    sole_in_foot: np.ndarray
    main_links: dict[str, tuple[str, ...]]
    groups: dict[str, tuple[str, ...]]
    sensor_links: tuple[str, ...]


@dataclass(frozen=True)
class FiveLinkParams:
    """``phi`` (15,) = [m, m c_x, m c_z] per link in ``LINKS`` order (kg, kg m, link frames)."""

    phi: np.ndarray
    geometry: FiveLinkGeometry

    @property
    def masses_kg(self) -> np.ndarray:
        return self.phi[0::3].copy()

    @property
    def total_mass_kg(self) -> float:
        return float(self.phi[0::3].sum())

    def link(self, name: str) -> tuple[float, np.ndarray]:
        i = LINKS.index(name)
        m = float(self.phi[3 * i])
        first = self.phi[3 * i + 1:3 * i + 3]
        return m, first.copy()

    def to_json(self) -> dict:
        out = {}
        for i, name in enumerate(LINKS):
            m, (sx, sz) = self.phi[3 * i], self.phi[3 * i + 1:3 * i + 3]
            out[name] = {"mass_kg": float(m), "mcx_kgm": float(sx), "mcz_kgm": float(sz),
                         "com_x_m": float(sx / m) if m > 0 else None,
                         "com_z_m": float(sz / m) if m > 0 else None}
        return out


def _rot(theta: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate sagittal vectors v (..., 2) = (x, z) by pitch theta about +Y (world x-z plane)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([c * v[..., 0] + s * v[..., 1], -s * v[..., 0] + c * v[..., 1]], axis=-1)


@dataclass(frozen=True)
class ChainPose:
    """World placement of the 5 links for N postures, relative to the pelvis origin (m, rad)."""

    origin: dict[str, np.ndarray]  # link -> (N, 2) frame origin
    pitch: dict[str, np.ndarray]  # link -> (N,) world pitch
    sole: np.ndarray  # (N, 2) sole centre


def feet_flat_base_pitch(angles: np.ndarray) -> np.ndarray:
    """Base pitch (rad) that keeps the feet flat: pelvis + hip + knee + ankle pitch = 0."""
    angles = np.atleast_2d(angles)
    return -(angles[:, 0] + angles[:, 1] + angles[:, 2])


def chain_pose(geometry: FiveLinkGeometry, base_pitch: np.ndarray, angles: np.ndarray) -> ChainPose:
    """Forward kinematics of the planar chain. ``angles`` (N, 4) = (ankle, knee, hip, torso) rad."""
    angles = np.atleast_2d(np.asarray(angles, dtype=float))
    n = len(angles)
    th_p = np.broadcast_to(np.asarray(base_pitch, dtype=float), (n,))
    ankle, knee, hip, torso = angles.T
    th_t = th_p + torso
    th_th = th_p + hip
    th_sh = th_th + knee
    th_f = th_sh + ankle
    g = geometry
    p_pelvis = np.zeros((n, 2))
    p_torso = _rot(th_p, np.broadcast_to(g.waist_in_pelvis, (n, 2)))
    p_thigh = _rot(th_p, np.broadcast_to(g.hip_in_pelvis, (n, 2)))
    p_shank = p_thigh + _rot(th_th, np.broadcast_to(g.knee_in_thigh, (n, 2)))
    p_foot = p_shank + _rot(th_sh, np.broadcast_to(g.ankle_in_shank, (n, 2)))
    sole = p_foot + _rot(th_f, np.broadcast_to(g.sole_in_foot, (n, 2)))
    return ChainPose(
        origin={"foot": p_foot, "shank": p_shank, "thigh": p_thigh, "pelvis": p_pelvis, "torso": p_torso},
        pitch={"foot": th_f, "shank": th_sh, "thigh": th_th, "pelvis": th_p, "torso": th_t},
        sole=sole,
    )


def _first_moment_basis(pose: ChainPose, link: str) -> tuple[np.ndarray, np.ndarray]:
    """World (x, z) first moment of ``link`` = A @ [m, mcx, mcz]; returns A_x, A_z each (N, 3)."""
    p, th = pose.origin[link], pose.pitch[link]
    c, s = np.cos(th), np.sin(th)
    a_x = np.stack([p[:, 0], c, s], axis=-1)
    a_z = np.stack([p[:, 1], -s, c], axis=-1)
    return a_x, a_z


def five_link_com(params: FiveLinkParams, sagittal_angles: np.ndarray) -> np.ndarray:
    """Whole-body COM (N, 2) = (x, z) in m of the 5-link model.

    ``sagittal_angles`` (N, 4) = (ankle, knee, hip, torso) rad with both feet flat on the floor: the
    COM is returned in the sole frame (origin at the sole centre on the floor, world axes).
    With (N, 5) = (base pitch, ankle, knee, hip, torso) the COM is returned relative to the pelvis
    origin, in world axes (for a floating base, e.g. the seated phase).
    """
    a = np.atleast_2d(np.asarray(sagittal_angles, dtype=float))
    if a.shape[1] == 4:
        pose = chain_pose(params.geometry, feet_flat_base_pitch(a), a)
        ref = pose.sole
    elif a.shape[1] == 5:
        pose = chain_pose(params.geometry, a[:, 0], a[:, 1:])
        ref = np.zeros((len(a), 2))
    else:
        raise InputError(f"sagittal_angles must have 4 or 5 columns, got {a.shape[1]}")
    first = np.zeros((len(a), 2))
    for i, name in enumerate(LINKS):
        a_x, a_z = _first_moment_basis(pose, name)
        phi_i = params.phi[3 * i:3 * i + 3]
        first[:, 0] += a_x @ phi_i
        first[:, 1] += a_z @ phi_i
    return first / params.total_mass_kg - ref


# Links moved by each coordinate of the pelvis-rooted chain, and the point it turns about.
_DISTAL: dict[str, tuple[str, ...]] = {
    "base_pitch": LINKS,
    "ankle": ("foot",),
    "knee": ("shank", "foot"),
    "hip": ("thigh", "shank", "foot"),
    "torso": ("torso",),
}
_PIVOT: dict[str, str] = {"base_pitch": "pelvis", "ankle": "foot", "knee": "shank", "hip": "thigh",
                          "torso": "torso"}


def sole_lever_arm(pose: ChainPose, row: str) -> np.ndarray | None:
    """Sole centre relative to the point ``row``'s coordinate turns about (N, 2), or None when that
    coordinate does not move the feet, so the ground wrench has no share in its row."""
    if "foot" not in _DISTAL[row]:
        return None
    return pose.sole - pose.origin[_PIVOT[row]]


def gravity_regressor(geometry: FiveLinkGeometry, angles: np.ndarray, g: float = GRAVITY) -> np.ndarray:
    """K_g(q) for N feet-flat postures: (N, 6, 15), rows ``ROWS``, columns ``phi_g``.

    Row k is the gravity generalised force dV/dq_k (N or N m; MuJoCo's ``qfrc_bias`` sign). A
    rotation about +Y through o lifts a point at horizontal offset d_x by -d_x per rad, so
    dV/dq_k = -g sum_i (first moment x of link i about o_k) over the links q_k moves.
    """
    angles = np.atleast_2d(angles)
    n = len(angles)
    pose = chain_pose(geometry, feet_flat_base_pitch(angles), angles)
    k = np.zeros((n, len(ROWS), N_PARAMS))
    for i in range(len(LINKS)):
        k[:, 0, 3 * i] = g  # base z: the weight of every link
    for r, row in enumerate(ROWS[1:], start=1):
        o = pose.origin[_PIVOT[row]]
        for name in _DISTAL[row]:
            i = LINKS.index(name)
            a_x, _ = _first_moment_basis(pose, name)
            a_x = a_x.copy()
            a_x[:, 0] -= o[:, 0]  # mass times the horizontal lever arm about the pivot
            k[:, r, 3 * i:3 * i + 3] = -g * a_x
    return k


def generalized_force(geometry: FiveLinkGeometry, angles: np.ndarray, joint_torque_nm: np.ndarray,
                      foot_force_n: np.ndarray, foot_torque_nm: np.ndarray) -> np.ndarray:
    """f = S^T tau + J_c^T lambda for N postures: (N, 6), rows ``ROWS``.

    ``joint_torque_nm`` (N, 4) summed over left/right; ``foot_force_n`` / ``foot_torque_nm`` (N, 3)
    the total ground wrench on the robot (both feet) about the sole centre, world axes.
    """
    angles = np.atleast_2d(angles)
    pose = chain_pose(geometry, feet_flat_base_pitch(angles), angles)
    f = np.zeros((len(angles), len(ROWS)))
    fx, fz, my = foot_force_n[:, 0], foot_force_n[:, 2], foot_torque_nm[:, 1]
    f[:, 0] = fz
    for r, row in enumerate(ROWS[1:], start=1):
        d = sole_lever_arm(pose, row)
        contact = 0.0 if d is None else my + d[:, 1] * fx - d[:, 0] * fz
        tau = joint_torque_nm[:, JOINTS.index(row)] if row in JOINTS else 0.0  # base is unactuated
        f[:, r] = tau + contact
    return f


def zero_posture_positions(spec: RobotSpec) -> dict[str, np.ndarray]:
    """Link frame origins (m, root frame) at the zero posture."""
    return {k: p for k, (p, _) in spec.zero_posture_frames().items()}


def zero_posture_rotations(spec: RobotSpec) -> dict[str, np.ndarray]:
    """Link frame orientations at the zero posture (real URDFs rotate joint frames)."""
    return {k: r for k, (_, r) in spec.zero_posture_frames().items()}


def _joint_child(spec: RobotSpec, joint: str) -> str:
    for link in spec.links:
        if link.joint is not None and link.joint.name == joint:
            return link.name
    raise InputError(f"joint {joint!r} not in the robot spec")


def five_link_geometry(desc: RobotDescription, spec: RobotSpec | None = None) -> FiveLinkGeometry:
    """Read the chain geometry from the robot description (kinematics only; no masses)."""
    spec = spec or desc.spec()
    pos = zero_posture_positions(spec)
    mains = {"pelvis": (spec.root.name,)}
    for five, joint in (("foot", "ankle"), ("shank", "knee"), ("thigh", "hip"), ("torso", "torso")):
        mains[five] = tuple(_joint_child(spec, j) for j in desc.five_link_joints[joint])
    xz = lambda v: np.array([v[0], v[2]])  # noqa: E731
    first = {k: pos[v[0]] for k, v in mains.items()}
    sole = pos[desc.sole_frames[0]]
    sensor_links = tuple(site.link for site in spec.sites if site.name in desc.sole_sites)
    return FiveLinkGeometry(
        waist_in_pelvis=xz(first["torso"] - first["pelvis"]),
        hip_in_pelvis=xz(first["thigh"] - first["pelvis"]),
        knee_in_thigh=xz(first["shank"] - first["thigh"]),
        ankle_in_shank=xz(first["foot"] - first["shank"]),
        sole_in_foot=xz(sole - first["foot"]),
        main_links=mains,
        groups={k: tuple(v) for k, v in desc.five_link_groups.items()},
        sensor_links=sensor_links,
    )


def group_params(spec: RobotSpec, geometry: FiveLinkGeometry, inertials: dict[str, Inertial],
                 exclude: tuple[str, ...] = ()) -> FiveLinkParams:
    """Lump link inertials (link frames) into the 5-link ``phi_g`` (each group's own frame)."""
    pos = zero_posture_positions(spec)
    rot = zero_posture_rotations(spec)
    phi = np.zeros(N_PARAMS)
    for i, name in enumerate(LINKS):
        frame = pos[geometry.main_links[name][0]]
        for link in geometry.groups[name]:
            if link in exclude:
                continue
            inertial = inertials[link]
            c = pos[link] + rot[link] @ np.asarray(inertial.com) - frame
            phi[3 * i] += inertial.mass
            phi[3 * i + 1] += inertial.mass * c[0]
            phi[3 * i + 2] += inertial.mass * c[2]
    return FiveLinkParams(phi, geometry)


def cad_params(desc: RobotDescription, geometry: FiveLinkGeometry, exclude: tuple[str, ...] = ()
               ) -> FiveLinkParams:
    spec = desc.spec()
    return group_params(spec, geometry, {l.name: l.inertial("cad") for l in spec.links}, exclude)


def true_params_for_report(desc: RobotDescription, geometry: FiveLinkGeometry) -> FiveLinkParams:
    """The simulator's true 5-link parameters. REPORT AND TESTS ONLY: never fed to the estimate."""
    spec = desc.spec()
    return group_params(spec, geometry, {l.name: l.inertial("true") for l in spec.links})
