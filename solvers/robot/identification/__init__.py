"""Robot COM identification from static postures (paper section II).

The MuJoCo simulation of the *true* robot stands in for the hardware. The identification reads only
what the robot's sensors would give (joint encoders, joint load cells = actuator torques, the 6-axis
force/torque sensor of each sole). It never reads the true masses: the true centre of mass is read
from MuJoCo (``subtree_com`` of the root) only to *report* ``com_error_vs_truth_m``, and the true
5-link parameters are built from the robot spec only for the report and the tests.

Reduced model (paper II-A): a planar 5-link chain in the sagittal (x-z) plane, rooted at the pelvis
(the robot's floating base)::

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

Non-identifiable combinations (e.g. how the mass splits between the shank and the first moment of
the thigh along its axis, or the foot's first moment along z, which never rotates while the feet
are flat) are handled by a **ridge prior toward CAD**: eq. (8) is solved as a weighted least
squares with a weak Gaussian prior ``phi_g ~ N(phi_cad, sigma_prior^2)``. Well-excited directions
are set by the data (the prior weighs < 1e-3 of the data there); directions the data cannot see
stay at CAD. Those directions do not move the whole-body COM x (the quantity the paper validates),
which is why the split between links can be "wrong" while the aggregate is right (paper II-A).

Frames: "sole frame" below means the world-aligned frame at the sole centre on the floor (midway
between the two soles of a symmetric stance), x forward, z up. COP and COM x are compared there.
"""
from __future__ import annotations

import dataclasses
import json
import math
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from solvers.constants import GRAVITY_M_S2
from solvers.errors import InputError
from solvers.robot.description import DEFAULT_ROBOT, RobotDescription
from solvers.robot.spec import Inertial, RobotSpec

GRAVITY = GRAVITY_M_S2  # read from the model where one is at hand
LINKS: tuple[str, ...] = ("foot", "shank", "thigh", "pelvis", "torso")
JOINTS: tuple[str, ...] = ("ankle", "knee", "hip", "torso")
# Rows of the per-posture regressor: base z, base pitch, then the 4 joints.
ROWS: tuple[str, ...] = ("base_z", "base_pitch", *JOINTS)
N_PARAMS = 3 * len(LINKS)
# Paper: 88 postures, 9 for evaluation.
DEFAULT_N_POSTURES = 88
EVAL_FRACTION = 0.1

ProgressFn = Callable[[int, int], None]


class IdentificationCancelled(RuntimeError):
    """Raised when the caller's ``cancel`` event is set during data collection."""


# ====================================================================== 5-link model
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
        d = pose.sole - pose.origin[_PIVOT[row]]
        contact = my + d[:, 1] * fx - d[:, 0] * fz if "foot" in _DISTAL[row] else 0.0
        tau = joint_torque_nm[:, JOINTS.index(row)] if row in JOINTS else 0.0  # base is unactuated
        f[:, r] = tau + contact
    return f


# ====================================================================== geometry and mass models
def _zero_posture_positions(spec: RobotSpec) -> dict[str, np.ndarray]:
    """Link frame origins (m, root frame) at the zero posture."""
    return {k: p for k, (p, _) in spec.zero_posture_frames().items()}


def _zero_posture_rotations(spec: RobotSpec) -> dict[str, np.ndarray]:
    """Link frame orientations at the zero posture (real URDFs rotate joint frames)."""
    return {k: r for k, (_, r) in spec.zero_posture_frames().items()}


def _joint_child(spec: RobotSpec, joint: str) -> str:
    for link in spec.links:
        if link.joint is not None and link.joint.name == joint:
            return link.name
    raise InputError(f"joint {joint!r} not in the robot spec")


def five_link_geometry(desc: RobotDescription, spec: RobotSpec | None = None) -> FiveLinkGeometry:
    """Read the chain geometry from the robot description (kinematics only; no masses)."""
    spec = spec or _spec(desc)
    pos = _zero_posture_positions(spec)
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


def _spec(desc: RobotDescription) -> RobotSpec:
    return desc.spec()


def group_params(spec: RobotSpec, geometry: FiveLinkGeometry, inertials: dict[str, Inertial],
                 exclude: tuple[str, ...] = ()) -> FiveLinkParams:
    """Lump link inertials (link frames) into the 5-link ``phi_g`` (each group's own frame)."""
    pos = _zero_posture_positions(spec)
    rot = _zero_posture_rotations(spec)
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
    spec = _spec(desc)
    return group_params(spec, geometry, {l.name: l.inertial("cad") for l in spec.links}, exclude)


def true_params_for_report(desc: RobotDescription, geometry: FiveLinkGeometry) -> FiveLinkParams:
    """The simulator's true 5-link parameters. REPORT AND TESTS ONLY: never fed to the estimate."""
    spec = _spec(desc)
    return group_params(spec, geometry, {l.name: l.inertial("true") for l in spec.links})


# ====================================================================== data collection
@dataclass(frozen=True)
class SensorNoise:
    """Gaussian sensor noise (1 sigma). ``scale`` multiplies all of it (0 = noise-free).

    Load cells: ``torque_fraction_of_range`` of each joint's full range (2 x effort limit) plus
    ``torque_floor_nm``. Foot sensors: per axis. Encoders: per joint.
    """

    torque_fraction_of_range: float = 0.005
    torque_floor_nm: float = 1.0
    foot_force_n: float = 2.0
    foot_torque_nm: float = 0.5
    encoder_rad: float = 1e-3
    scale: float = 1.0

    def torque_sigma_nm(self, effort_nm: np.ndarray) -> np.ndarray:
        return self.scale * (self.torque_fraction_of_range * 2.0 * np.asarray(effort_nm)
                             + self.torque_floor_nm)

    def to_json(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class PostureCommand:
    """A commanded symmetric standing posture: (ankle, knee, hip, torso) in rad."""

    angles_rad: np.ndarray


@dataclass
class StaticRecording:
    """What the sensors gave in N settled postures (SI units, world-aligned sole frame).

    ``angles_rad`` (N, 4) (ankle, knee, hip, torso) encoder angles, mean of each left/right pair;
    ``joint_torque_nm`` (N, 4) load-cell torques summed over each pair; ``foot_force_n`` /
    ``foot_torque_nm`` (N, 3) the ground wrench on the robot summed over both feet, about the sole
    centre; ``cop_x_m`` (N,) the measured COP x in the sole frame; ``torque_sigma_nm`` (4,) the
    load-cell noise of the summed pairs (weights of eq. 8).
    ``true_com_for_report_m`` (N, 2): the simulator's COM in the sole frame. Report only.
    """

    angles_rad: np.ndarray
    joint_torque_nm: np.ndarray
    foot_force_n: np.ndarray
    foot_torque_nm: np.ndarray
    cop_x_m: np.ndarray
    torque_sigma_nm: np.ndarray
    noise: SensorNoise
    gravity: float
    n_commanded: int
    torque_sigma_unit_nm: np.ndarray  # the same at noise scale 1 (relative weights if noise-free)
    true_com_for_report_m: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    # Every joint (``joint_names`` order) and each foot's wrench on the robot in its sensor frame
    # [F, M] (N, 2, 6), for the full-model variant.
    joint_names: tuple[str, ...] = ()
    all_angles_rad: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    all_torque_nm: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 0)))
    foot_wrench_sensor: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2, 6)))
    all_torque_sigma_nm: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return len(self.angles_rad)

    def subset(self, idx: np.ndarray) -> StaticRecording:
        return dataclasses.replace(
            self, angles_rad=self.angles_rad[idx], joint_torque_nm=self.joint_torque_nm[idx],
            foot_force_n=self.foot_force_n[idx], foot_torque_nm=self.foot_torque_nm[idx],
            cop_x_m=self.cop_x_m[idx], true_com_for_report_m=self.true_com_for_report_m[idx],
            all_angles_rad=self.all_angles_rad[idx], all_torque_nm=self.all_torque_nm[idx],
            foot_wrench_sensor=self.foot_wrench_sensor[idx])


# Sampling ranges of the postures (rad). The paper's data spans hip 1.47, knee 1.69, ankle 0.56 and
# torso 0.56 rad; the ankle is solved for balance and ends up spanning about that.
KNEE_RANGE = (0.0, 1.69)
TORSO_RANGE = (0.0, 0.56)
ANKLE_WINDOW = (-0.64, -0.06)  # where the balancing ankle may land (dorsiflexion), paper-like span
COM_MARGIN_M = 0.04  # the settled COP must stay this far inside the foot (heel and toe)
MIN_FOOT_LOAD_N = 100.0  # both feet together; less means the robot is not standing on them


def plan_postures(desc: RobotDescription, n: int, seed: int) -> list[PostureCommand]:
    """Statically stable symmetric postures, from upright to a deep squat.

    Like an operator would, this uses the CAD model only to choose postures: the knee, pelvis lean
    and torso are sampled (stratified on the knee), then the ankle is solved so the CAD COM sits
    ahead of mid-foot (the true COM is further back, so this keeps it well inside the feet).
    """
    rng = np.random.default_rng(seed)
    geometry = five_link_geometry(desc)
    cad = cad_params(desc, geometry)
    spec = _spec(desc)
    limits = {j.name: (j.lower, j.upper) for j in spec.joints}
    lim = {k: limits[desc.five_link_joints[k][0]] for k in JOINTS}
    foot_centre_x = 0.0  # sole frame
    knees = KNEE_RANGE[0] + (KNEE_RANGE[1] - KNEE_RANGE[0]) * (np.arange(n) + rng.uniform(size=n)) / n
    rng.shuffle(knees)
    out: list[PostureCommand] = []
    for knee0 in knees:
        for attempt in range(400):
            # After many misses, wander off the stratum a little rather than drop the posture.
            knee = float(np.clip(knee0 + (attempt // 100) * 0.03 * rng.normal(), *KNEE_RANGE))
            depth = knee / KNEE_RANGE[1]
            # Deeper squats lean the pelvis further forward (thighs near horizontal).
            pelvis_lean = rng.uniform(-0.05, 0.05) + depth * rng.uniform(0.0, 0.40)
            torso = rng.uniform(*TORSO_RANGE)
            target_x = foot_centre_x + rng.uniform(0.01, 0.05)
            ankle = _balance_ankle(cad, knee, pelvis_lean, torso, target_x,
                                   (max(lim["ankle"][0] + 0.02, ANKLE_WINDOW[0]),
                                    min(lim["ankle"][1] - 0.02, ANKLE_WINDOW[1])))
            if ankle is None:
                continue
            hip = -(pelvis_lean + knee + ankle)  # pelvis pitch = -(hip + knee + ankle)
            a = np.array([ankle, knee, hip, torso])
            if all(lim[k][0] + 0.02 <= a[i] <= lim[k][1] - 0.02 for i, k in enumerate(JOINTS)):
                out.append(PostureCommand(a))
                break
    return out


def _balance_ankle(cad: FiveLinkParams, knee: float, pelvis_pitch: float, torso: float,
                   target_x: float, bounds: tuple[float, float]) -> float | None:
    """Ankle angle (rad) putting the CAD COM x at ``target_x`` in the sole frame, or None."""
    from scipy.optimize import brentq

    def com_x(ankle: float) -> float:
        hip = -(pelvis_pitch + knee + ankle)
        return float(five_link_com(cad, np.array([[ankle, knee, hip, torso]]))[0, 0]) - target_x

    lo, hi = bounds
    if com_x(lo) * com_x(hi) > 0:
        return None
    return float(brentq(com_x, lo, hi, xtol=1e-9))


@dataclass(frozen=True)
class SettleConfig:
    """How each posture is reached, held and read.

    The robot is placed in the posture with the soles on the floor and gravity is ramped in over
    ``load_time_s``, like lowering it from a hoist: dropping it at full weight makes the stiff
    ankle PD tip the feet onto heel or toe. Then it is held for ``hold_time_s`` and every sensor is
    averaged over the last ``average_time_s``, as one reads load cells on hardware. A posture is
    static if the encoders moved less than ``static_angle_std_rad`` (std over the window).
    """

    load_time_s: float = 0.8
    hold_time_s: float = 1.5
    average_time_s: float = 1.0
    static_angle_std_rad: float = 1e-3
    max_slip_m: float = 2e-3


@dataclass
class _Window:
    """Sensor averages over the read window (true simulator values, before noise)."""

    qpos: np.ndarray
    actuator_force: np.ndarray
    sensordata: np.ndarray
    site_xpos: np.ndarray
    com: np.ndarray
    angle_std: float


def collect_static_data(desc: RobotDescription, commands: list[PostureCommand],
                        noise: SensorNoise = SensorNoise(), seed: int = 0,
                        settle: SettleConfig = SettleConfig(), progress: ProgressFn | None = None,
                        cancel: threading.Event | None = None,
                        model_hook: Callable[[object], None] | None = None) -> StaticRecording:
    """Settle the true robot (MJCF) in each posture under PD hold and read its sensors.

    ``model_hook(mj_model)`` may alter the loaded model first (tests stiffen the arms with it).
    """
    import mujoco

    model = desc.mj_spec().compile()
    if model_hook is not None:
        model_hook(model)
    data = mujoco.MjData(model)
    spec = _spec(desc)
    geometry = five_link_geometry(desc, spec)
    g = float(np.linalg.norm(model.opt.gravity))
    rng = np.random.default_rng(seed + 7919)  # noise stream independent of the posture sampler
    pairs = [desc.five_link_joints[k] for k in JOINTS]
    names = [n for pair in pairs for n in pair]
    qadr = np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                     for n in names])
    act = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in names])
    if (act < 0).any():
        raise InputError("every sagittal joint needs a position actuator of the same name")
    effort = {j.name: j.effort for j in spec.joints}
    sensors = _sole_sensor_slices(model, desc)
    sites = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, s) for s in desc.sole_sites]
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, spec.root.name)
    sigma_joint = np.array([noise.torque_sigma_nm(effort[n]) for n in names])
    # Every joint's encoder and load cell is recorded too, for the full-model variant.
    all_names = list(spec.joint_names)
    all_qadr = np.array([model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]
                         for n in all_names])
    all_act = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n) for n in all_names])
    all_sigma = np.array([noise.torque_sigma_nm(effort[n]) for n in all_names])
    sag_idx = np.array([all_names.index(n) for n in names])
    pair_of = np.repeat(np.arange(len(pairs)), [len(p) for p in pairs])
    torque_sigma = np.sqrt(np.bincount(pair_of, sigma_joint**2))

    rows: dict[str, list] = {k: [] for k in ("q", "tau", "f", "m", "cop", "com", "q_all", "tau_all",
                                             "wrench")}
    for done, cmd in enumerate(commands):
        if cancel is not None and cancel.is_set():
            raise IdentificationCancelled(f"cancelled after {done} of {len(commands)} postures")
        _place_standing(model, data, geometry, cmd.angles_rad, pairs)
        sole0 = data.site_xpos[sites].copy()
        w = _settle_and_read(model, data, settle, qadr, act, sites, root)
        slip = float(np.abs(w.site_xpos - sole0)[:, :2].max())
        if progress is not None:
            progress(done + 1, len(commands))
        if w.angle_std > settle.static_angle_std_rad or slip > settle.max_slip_m:
            continue
        # ---- what the sensors give, plus noise; only the report truth is read beyond this.
        enc_all = w.qpos[all_qadr] + noise.scale * noise.encoder_rad * rng.normal(size=len(all_names))
        load_all = w.actuator_force[all_act] + all_sigma * rng.normal(size=len(all_names))
        enc, load = enc_all[sag_idx], load_all[sag_idx]
        wrench = np.zeros((len(sensors), 6))
        for k, (fs, ts) in enumerate(sensors):
            # MuJoCo's site force/torque is the wrench the sole (child) exerts on the foot: minus the
            # ground reaction on the robot (checked against the weight in the tests).
            wrench[k, :3] = -(w.sensordata[fs] + noise.scale * noise.foot_force_n * rng.normal(size=3))
            wrench[k, 3:] = -(w.sensordata[ts] + noise.scale * noise.foot_torque_nm * rng.normal(size=3))
        # Feet flat: the sensor axes are the world axes.
        force, torque = wrench[:, :3].sum(axis=0), wrench[:, 3:].sum(axis=0)
        if force[2] < MIN_FOOT_LOAD_N:
            continue  # feet unloaded: not a standing posture
        cop_x = -torque[1] / force[2]  # sensor at the sole surface: COP x = -M_y / F_z
        half = desc.foot_length_m / 2 - COM_MARGIN_M
        if not -half <= cop_x <= half:
            continue
        rows["q"].append(np.bincount(pair_of, enc) / np.bincount(pair_of))
        rows["tau"].append(np.bincount(pair_of, load))
        rows["f"].append(force)
        rows["m"].append(torque)
        rows["cop"].append(cop_x)
        rows["q_all"].append(enc_all)
        rows["tau_all"].append(load_all)
        rows["wrench"].append(wrench)
        # REPORT ONLY: the simulator's COM in the sole frame.
        rows["com"].append((w.com - w.site_xpos.mean(axis=0))[[0, 2]])
    if not rows["q"]:
        raise InputError("no posture settled statically; check the robot model")
    arr = {k: np.asarray(v, dtype=float) for k, v in rows.items()}
    unit = dataclasses.replace(noise, scale=1.0)
    unit_joint = np.array([unit.torque_sigma_nm(effort[n]) for n in names])
    unit_sigma = np.sqrt(np.bincount(pair_of, unit_joint**2))
    return StaticRecording(arr["q"], arr["tau"], arr["f"], arr["m"], arr["cop"], torque_sigma, noise,
                           g, len(commands), unit_sigma, arr["com"], tuple(all_names),
                           arr["q_all"], arr["tau_all"], arr["wrench"], all_sigma)


def _settle_and_read(model, data, cfg: SettleConfig, qadr: np.ndarray, act: np.ndarray,
                     sites: list[int], root: int) -> _Window:
    import mujoco

    dt = model.opt.timestep
    g_full = model.opt.gravity.copy()
    n_load = max(1, int(round(cfg.load_time_s / dt)))
    try:
        for k in range(n_load):
            model.opt.gravity[:] = g_full * (k + 1) / n_load
            mujoco.mj_step(model, data)
    finally:
        model.opt.gravity[:] = g_full
    n_avg = max(1, int(round(cfg.average_time_s / dt)))
    mujoco.mj_step(model, data, nstep=max(0, int(round(cfg.hold_time_s / dt)) - n_avg) or 1)
    acc = {"qpos": 0.0, "af": 0.0, "sd": 0.0, "site": 0.0, "com": 0.0}
    q_sq = np.zeros(len(qadr))
    q_sum = np.zeros(len(qadr))
    for _ in range(n_avg):
        mujoco.mj_step(model, data)
        acc["qpos"] = acc["qpos"] + data.qpos
        acc["af"] = acc["af"] + data.actuator_force
        acc["sd"] = acc["sd"] + data.sensordata
        acc["site"] = acc["site"] + data.site_xpos[sites]
        acc["com"] = acc["com"] + data.subtree_com[root]
        q_sum += data.qpos[qadr]
        q_sq += data.qpos[qadr] ** 2
    std = np.sqrt(np.maximum(q_sq / n_avg - (q_sum / n_avg) ** 2, 0.0))
    return _Window(acc["qpos"] / n_avg, acc["af"] / n_avg, acc["sd"] / n_avg, acc["site"] / n_avg,
                   acc["com"] / n_avg, float(std.max()))


def _sole_sensor_slices(model, desc: RobotDescription) -> list[tuple[slice, slice]]:
    import mujoco

    out = []
    for site in desc.sole_sites:
        fs = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{site}_force")
        ts = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, f"{site}_torque")
        if fs < 0 or ts < 0:
            raise InputError(f"MJCF lacks the force/torque sensors of site {site!r}")
        a, b = int(model.sensor_adr[fs]), int(model.sensor_adr[ts])
        out.append((slice(a, a + 3), slice(b, b + 3)))
    return out


def _place_standing(model, data, geometry: FiveLinkGeometry, angles: np.ndarray,
                    pairs: list[tuple[str, ...]]) -> None:
    """Reset to the commanded posture with both soles flat on the floor, ctrl = targets."""
    import mujoco

    theta = float(feet_flat_base_pitch(angles[None])[0])
    pose = chain_pose(geometry, np.array([theta]), angles[None])
    mujoco.mj_resetData(model, data)
    free = [j for j in range(model.njnt) if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE]
    root_q = int(model.jnt_qposadr[free[0]])
    sole = pose.sole[0]
    # Pelvis origin so the sole centre lands at x = 0, just touching the floor.
    data.qpos[root_q:root_q + 3] = [-sole[0], 0.0, -sole[1]]
    data.qpos[root_q + 3:root_q + 7] = [math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0]
    data.ctrl[:] = 0.0
    for value, pair in zip(angles, pairs):
        for name in pair:
            j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
            data.qpos[model.jnt_qposadr[j]] = value
            data.ctrl[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, name)] = value
    mujoco.mj_forward(model, data)


# ====================================================================== estimation, eq. (8)
@dataclass(frozen=True)
class RidgePrior:
    """Weak Gaussian prior toward CAD for directions the data cannot see (1 sigma)."""

    mass_kg: float = 20.0
    first_moment_kgm: float = 2.0

    def sigma(self) -> np.ndarray:
        return np.tile([self.mass_kg, self.first_moment_kgm, self.first_moment_kgm], len(LINKS))


def row_sigma(rec: StaticRecording, geometry: FiveLinkGeometry) -> np.ndarray:
    """1-sigma noise of each row of f (N, 6): load cells plus the foot wrench's share."""
    n = len(rec)
    sig = np.zeros((n, len(ROWS)))
    # Noise-free runs keep the default noise's relative weights, 1000x sharper than the prior.
    scale = rec.noise.scale if rec.noise.scale > 0 else 1e-3
    nf = math.sqrt(2.0) * scale  # two feet summed
    sf, sm = nf * rec.noise.foot_force_n, nf * rec.noise.foot_torque_nm
    torque_sigma = rec.torque_sigma_nm if rec.noise.scale > 0 else scale * rec.torque_sigma_unit_nm
    pose = chain_pose(geometry, feet_flat_base_pitch(rec.angles_rad), rec.angles_rad)
    sig[:, 0] = sf
    for r, row in enumerate(ROWS[1:], start=1):
        d = pose.sole - pose.origin[_PIVOT[row]]
        contact2 = sm**2 + (d[:, 1] ** 2 + d[:, 0] ** 2) * sf**2 if "foot" in _DISTAL[row] else 0.0
        tau2 = torque_sigma[JOINTS.index(row)] ** 2 if row in JOINTS else 0.0
        sig[:, r] = np.sqrt(tau2 + contact2)
    return sig


def estimate_phi(rec: StaticRecording, geometry: FiveLinkGeometry, prior_mean: np.ndarray,
                 prior: RidgePrior = RidgePrior()) -> np.ndarray:
    """Weighted least squares of eq. (8) with the ridge prior toward CAD; phi_g (15,)."""
    k = gravity_regressor(geometry, rec.angles_rad, rec.gravity).reshape(-1, N_PARAMS)
    f = generalized_force(geometry, rec.angles_rad, rec.joint_torque_nm, rec.foot_force_n,
                          rec.foot_torque_nm).reshape(-1)
    w = 1.0 / row_sigma(rec, geometry).reshape(-1)
    # Noise-free data: scale the prior down with the data weights so it still only breaks ties.
    p = 1.0 / prior.sigma()
    a = np.vstack([k * w[:, None], np.diag(p)])
    b = np.concatenate([f * w, p * prior_mean])
    phi, *_ = np.linalg.lstsq(a, b, rcond=None)
    return phi


def identifiability(geometry: FiveLinkGeometry, angles: np.ndarray, tol: float = 1e-8) -> dict:
    """Rank and condition of the stacked K_g: how many of the 15 parameter combinations the
    postures excite (the rest are fixed by the prior)."""
    k = gravity_regressor(geometry, angles).reshape(-1, N_PARAMS)
    s = np.linalg.svd(k, compute_uv=False)
    rank = int((s > tol * s[0]).sum())
    return {"rank": rank, "n_params": N_PARAMS, "condition": float(s[0] / s[rank - 1])}


# ====================================================================== the whole run
@dataclass
class IdentificationResult:
    """Everything one identification produced. Parameters are full-robot 5-link ``phi_g`` (the
    links below the sole sensors enter at CAD, since no sensor sees them)."""

    phi_identified: FiveLinkParams
    phi_cad: FiveLinkParams
    phi_true_for_report: FiveLinkParams
    recording: StaticRecording
    train_idx: np.ndarray
    eval_idx: np.ndarray
    com_identified_m: np.ndarray  # (N, 2) sole frame, all recorded postures
    com_cad_m: np.ndarray
    seed: int
    rank: int
    discarded: int

    def rms_x(self, com: np.ndarray, idx: np.ndarray | None = None) -> float:
        idx = self.eval_idx if idx is None else idx
        return float(np.sqrt(np.mean((com[idx, 0] - self.recording.cop_x_m[idx]) ** 2)))

    def summary(self) -> dict:
        ev = self.eval_idx
        truth = self.recording.true_com_for_report_m
        err = np.linalg.norm(self.com_identified_m[ev] - truth[ev], axis=1)
        a = self.recording.angles_rad
        return {
            "n_postures": int(len(self.recording)),
            "n_eval": int(len(ev)),
            "rms_identified_m": self.rms_x(self.com_identified_m),
            "rms_cad_m": self.rms_x(self.com_cad_m),
            "total_mass_identified_kg": self.phi_identified.total_mass_kg,
            "total_mass_cad_kg": self.phi_cad.total_mass_kg,
            "com_error_vs_truth_m": float(np.sqrt(np.mean(err**2))),
            "com_x_error_vs_truth_m": float(np.sqrt(np.mean((self.com_identified_m[ev, 0]
                                                             - truth[ev, 0]) ** 2))),
            "rms_identified_train_m": self.rms_x(self.com_identified_m, self.train_idx),
            "total_mass_true_kg": self.phi_true_for_report.total_mass_kg,
            "n_discarded": int(self.discarded),
            "regressor_rank": int(self.rank),
            "joint_range_rad": {k: float(np.ptp(a[:, i])) for i, k in enumerate(JOINTS)},
            "seed": int(self.seed),
            "noise_scale": float(self.recording.noise.scale),
        }


def split_eval(n: int, seed: int, fraction: float = EVAL_FRACTION) -> tuple[np.ndarray, np.ndarray]:
    """Seeded 90/10 split (9 of 88): (train, eval) index arrays, each sorted."""
    n_eval = max(1, int(round(fraction * n)))
    perm = np.random.default_rng(seed + 104729).permutation(n)
    return np.sort(perm[n_eval:]), np.sort(perm[:n_eval])


def run_identification(desc: RobotDescription, n_postures: int = DEFAULT_N_POSTURES, seed: int = 0,
                       noise: SensorNoise = SensorNoise(), progress: ProgressFn | None = None,
                       cancel: threading.Event | None = None,
                       settle: SettleConfig = SettleConfig()) -> IdentificationResult:
    """Collect static postures in simulation, identify phi_g, validate on a held-out 10 %."""
    if n_postures < 10:
        raise InputError(f"need at least 10 postures, got {n_postures}")
    geometry = five_link_geometry(desc)
    commands = plan_postures(desc, n_postures, seed)
    rec = collect_static_data(desc, commands, noise, seed, settle, progress, cancel)
    train, ev = split_eval(len(rec), seed)
    below = cad_params(desc, geometry)
    sensed_prior = cad_params(desc, geometry, exclude=geometry.sensor_links)
    below_phi = below.phi - sensed_prior.phi  # the soles: under the sensors, CAD is all we know
    phi = estimate_phi(rec.subset(train), geometry, sensed_prior.phi)
    identified = FiveLinkParams(phi + below_phi, geometry)
    cad = FiveLinkParams(below.phi, geometry)
    return IdentificationResult(
        phi_identified=identified, phi_cad=cad,
        phi_true_for_report=true_params_for_report(desc, geometry),
        recording=rec, train_idx=train, eval_idx=ev,
        com_identified_m=five_link_com(identified, rec.angles_rad),
        com_cad_m=five_link_com(cad, rec.angles_rad),
        seed=seed, rank=identifiability(geometry, rec.angles_rad[train])["rank"],
        discarded=len(commands) - len(rec),
    )


# ====================================================================== identified robot model
def identified_inertials(desc: RobotDescription, params: FiveLinkParams) -> dict[str, Inertial]:
    """Corrected CAD inertials whose 5-link lumping equals ``params``.

    Each group's main link(s) (a left/right pair shares equally) take what the identified group has
    beyond the other members' CAD inertials; their rotational inertia scales with the mass, so it
    stays positive definite. If that would leave a main link with less than 20 % of its CAD mass,
    all members' masses scale by the group's mass ratio instead and the main link's COM absorbs
    the first moment. y stays as in CAD (symmetric).
    """
    spec = _spec(desc)
    geometry = params.geometry
    pos = _zero_posture_positions(spec)
    rot = _zero_posture_rotations(spec)
    cad = {l.name: l.inertial("cad") for l in spec.links}
    out = dict(cad)
    for i, name in enumerate(LINKS):
        frame = pos[geometry.main_links[name][0]]
        mains = geometry.main_links[name]
        others = [l for l in geometry.groups[name] if l not in mains]
        m_id, s_id = params.phi[3 * i], params.phi[3 * i + 1:3 * i + 3]
        m_cad_group = sum(cad[l].mass for l in geometry.groups[name])
        scale = 1.0
        m_main = m_id - sum(cad[l].mass for l in others)
        if m_main < 0.2 * sum(cad[l].mass for l in mains):
            scale = m_id / m_cad_group
            m_main = scale * sum(cad[l].mass for l in mains)
        s_main = s_id.copy()
        for l in others:
            inert = cad[l]
            c = pos[l] + rot[l] @ np.asarray(inert.com) - frame
            s_main -= scale * inert.mass * np.array([c[0], c[2]])
            if scale != 1.0:
                out[l] = Inertial(scale * inert.mass, inert.com,
                                  tuple(tuple(scale * v for v in row) for row in inert.inertia))
        for l in mains:
            inert = cad[l]
            m = m_main / len(mains)
            # Main-link frames coincide with the group frame in x-z (pairs differ only in y).
            cx, cz = (s_main / m_main) + (np.array([frame[0], frame[2]]) - np.array([pos[l][0], pos[l][2]]))
            k = m / inert.mass
            # The COM in zero-posture axes, back into the link's own (possibly rotated) frame.
            c_world = np.array([cx, (rot[l] @ np.asarray(inert.com))[1], cz])
            com = rot[l].T @ c_world
            out[l] = Inertial(float(m), (float(com[0]), float(com[1]), float(com[2])),
                              tuple(tuple(float(k * v) for v in row) for row in inert.inertia))
    return out


def write_identified_urdf(desc: RobotDescription, result: IdentificationResult | FiveLinkParams,
                          path: Path | None = None) -> Path:
    """Write the CAD URDF with identified inertials to ``desc.identified_urdf_path`` (or ``path``)."""
    from solvers.robot.writers import urdf_string

    params = result.phi_identified if isinstance(result, IdentificationResult) else result
    spec = _spec(desc)
    # Rounded (1e-9 kg, 1e-9 m, 1e-12 kg m^2) so the file is byte-stable across BLAS builds.
    inertials = {k: Inertial(round(v.mass, 9), tuple(round(c, 9) for c in v.com),
                             tuple(tuple(round(x, 12) for x in row) for row in v.inertia))
                 for k, v in identified_inertials(desc, params).items()}
    if not desc.generated:
        from solvers.robot.urdf_spec import urdf_with_inertials

        # A shipped URDF keeps everything but the inertials (its meshes resolve as before).
        path = desc.identified_urdf_path if path is None else Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        changed = {k: v for k, v in inertials.items() if k not in desc.extra_frames}
        path.write_text(urdf_with_inertials(desc.urdf_path.read_text(), changed))
        return path
    links = [dataclasses.replace(l, cad=inertials[l.name], extras=()) for l in spec.links]
    new_spec = dataclasses.replace(spec, links=links)
    mesh_dir = desc.directory / "meshes"
    mesh_files = {l.name: f"{l.name}.stl" for l in spec.links if (mesh_dir / f"{l.name}.stl").exists()}
    path = desc.identified_urdf_path if path is None else Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = urdf_string(new_spec, "cad", mesh_files)
    if path.parent != desc.directory:
        text = text.replace('filename="meshes/', f'filename="{mesh_dir.as_posix()}/')
    path.write_text(text)
    return path


def _round(x, nd: int = 9):
    if isinstance(x, dict):
        return {k: _round(v, nd) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_round(v, nd) for v in x]
    if isinstance(x, float):
        return round(x, nd)
    return x


def write_identification_json(desc: RobotDescription, result: IdentificationResult,
                              path: Path | None = None) -> Path:
    """Store the identified parameters and the report figures beside the URDF."""
    path = desc.directory / "identification.json" if path is None else Path(path)
    doc = {
        "command": f"sts-studio identify --seed {result.seed}"
                   + (f" --robot {desc.robot_id}" if desc.robot_id != DEFAULT_ROBOT else ""),
        "method": "weighted least squares of eq. (8), ridge prior toward CAD",
        "noise": result.recording.noise.to_json(),
        "report": result.summary(),
        "links": list(LINKS),
        "phi_g_order": "per link: m (kg), m c_x (kg m), m c_z (kg m) in the link's own frame",
        "phi_g_identified": result.phi_identified.phi.tolist(),
        "phi_g_cad": result.phi_cad.phi.tolist(),
        "phi_identified": result.phi_identified.to_json(),
        "phi_cad": result.phi_cad.to_json(),
    }
    path.write_text(json.dumps(_round(doc), indent=2) + "\n")
    return path


def load_identified_params(desc: RobotDescription, path: Path | None = None) -> FiveLinkParams:
    """The identified 5-link parameters stored by ``sts-studio identify`` (for ``five_link_com``)."""
    path = desc.directory / "identification.json" if path is None else Path(path)
    if not path.exists():
        raise InputError(f"no identification at {path}; run 'sts-studio identify'")
    doc = json.loads(path.read_text())
    return FiveLinkParams(np.asarray(doc["phi_g_identified"], dtype=float), five_link_geometry(desc))


# ====================================================================== plots
def plot_com_over_postures(result: IdentificationResult, path: Path | str) -> Path:
    """PNG: measured COP x vs CAD and identified COM x over all postures (eval marked), plus COM z."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rec = result.recording
    order = np.argsort(rec.angles_rad[:, 1])  # upright to deep squat
    k = np.arange(len(order))
    is_eval = np.isin(order, result.eval_idx)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    ax1.plot(k, rec.cop_x_m[order] * 100, "k.", label="measured COP x")
    ax1.plot(k, result.com_identified_m[order, 0] * 100, "r+-", lw=0.6, label="identified COM x")
    ax1.plot(k, result.com_cad_m[order, 0] * 100, "gx--", lw=0.6, label="CAD COM x")
    ax1.plot(k[is_eval], rec.cop_x_m[order][is_eval] * 100, "bo", mfc="none", label="evaluation posture")
    s = result.summary()
    ax1.set_ylabel("x in sole frame (cm)")
    ax1.set_title(f"COM identification: eval RMS {s['rms_identified_m'] * 100:.2f} cm identified, "
                  f"{s['rms_cad_m'] * 100:.2f} cm CAD")
    ax1.legend(fontsize=8, loc="best")
    ax2.plot(k, rec.true_com_for_report_m[order, 1] * 100, "k.", label="simulator COM z (truth)")
    ax2.plot(k, result.com_identified_m[order, 1] * 100, "r-", label="identified COM z")
    ax2.plot(k, result.com_cad_m[order, 1] * 100, "g--", label="CAD COM z")
    ax2.set_ylabel("z (cm)")
    ax2.set_xlabel("posture (sorted by knee flexion)")
    ax2.legend(fontsize=8, loc="best")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_com_over_trajectory(time_s: np.ndarray, com_identified_m: np.ndarray, com_cad_m: np.ndarray,
                             path: Path | str, com_true_m: np.ndarray | None = None,
                             cop_x_m: np.ndarray | None = None, seat_off_time_s: float | None = None
                             ) -> Path:
    """PNG of a sit-to-stand trajectory: COM (x, z) over time and in the sagittal plane (paper
    fig. 7) with identified vs CAD parameters. Arrays are (T,) and (T, 2) = (x, z), m and s."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.asarray(time_s)
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for com, style, label in ((com_identified_m, "r-", "identified"), (com_cad_m, "g--", "CAD"),
                              (com_true_m, "k:", "true")):
        if com is None:
            continue
        com = np.asarray(com)
        ax1.plot(t, com[:, 0], style, label=f"COM x {label}")
        ax2.plot(com[:, 0], com[:, 1], style, label=label)
    if cop_x_m is not None:
        ax1.plot(t, cop_x_m, "b-", lw=0.8, label="COP x measured")
    if seat_off_time_s is not None:
        ax1.axvline(seat_off_time_s, color="0.5", lw=0.8)
    ax1.set_xlabel("time (s)")
    ax1.set_ylabel("x (m)")
    ax1.legend(fontsize=8)
    ax2.set_xlabel("COM x (m)")
    ax2.set_ylabel("COM z (m)")
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ====================================================================== checks
def placo_com_check(desc: RobotDescription, params: FiveLinkParams, urdf_path: Path, n: int = 20,
                    seed: int = 0) -> np.ndarray:
    """|placo COM - 5-link COM| (n, 2) in m (x, z) over random feet-flat postures."""
    import placo

    from solvers.robot.urdf_spec import urdf_with_extra_frames

    text = urdf_with_extra_frames(Path(urdf_path).read_text(), desc.extra_frames)
    robot = placo.RobotWrapper(str(Path(urdf_path).parent), placo.Flags.ignore_collisions, text)
    rng = np.random.default_rng(seed)
    spec = _spec(desc)
    limits = {j.name: (j.lower, j.upper) for j in spec.joints}
    errs = []
    for _ in range(n):
        a = np.array([rng.uniform(*limits[desc.five_link_joints[k][0]]) for k in JOINTS])
        theta = float(feet_flat_base_pitch(a[None])[0])
        for value, k in zip(a, JOINTS):
            for name in desc.five_link_joints[k]:
                robot.set_joint(name, float(value))
        t = np.eye(4)
        c, s = math.cos(theta), math.sin(theta)
        t[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]
        robot.set_T_world_fbase(t)
        robot.update_kinematics()
        soles = np.array([robot.get_T_world_frame(f)[:3, 3] for f in desc.sole_frames]).mean(axis=0)
        com = robot.com_world() - soles
        errs.append(np.abs(np.array([com[0], com[2]]) - five_link_com(params, a[None])[0]))
    return np.asarray(errs)


# ====================================================================== optional: full model
@dataclass
class FullModelResult:
    """The full-model variant: every body's 10 inertial parameters from pinocchio's joint-torque
    regressor, all load cells and each foot's 6-axis wrench (same postures and split).

    ``phi`` (10 per body, pinocchio order: m, m c, I about the joint frame) solved with the same
    ridge prior toward CAD; ``inconsistent_bodies`` lists bodies whose pseudo-inertia matrix is not
    positive semi-definite (not physically realisable). Static postures do not excite the rotational
    inertias at all, so they stay at CAD about the joint frame, which a moved COM can make
    inconsistent; ``inconsistent_after_repair`` re-derives them from the CAD inertia about the COM
    (scaled by the mass) and checks again: what is left there has a non-positive mass.
    """

    phi: np.ndarray
    body_names: tuple[str, ...]
    com_m: np.ndarray  # (N, 2) sole frame
    rms_m: float
    total_mass_kg: float
    inconsistent_bodies: tuple[str, ...]
    inconsistent_after_repair: tuple[str, ...]

    def summary(self) -> dict:
        return {"rms_full_model_m": self.rms_m, "total_mass_full_model_kg": self.total_mass_kg,
                "n_bodies": len(self.body_names),
                "n_physically_inconsistent": len(self.inconsistent_bodies),
                "n_physically_inconsistent_after_repair": len(self.inconsistent_after_repair),
                "physically_inconsistent_after_repair": list(self.inconsistent_after_repair)}


def _pin_configuration(model, desc: RobotDescription, rec: StaticRecording, i: int) -> np.ndarray:
    """Measured encoders with the base placed so the (flat) soles lie on the world axes at z = 0."""
    import pinocchio as pin

    q = pin.neutral(model)
    for name, value in zip(rec.joint_names, rec.all_angles_rad[i]):
        q[model.joints[model.getJointId(name)].idx_q] = value
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    soles = [data.oMf[model.getFrameId(f)] for f in desc.sole_frames]
    rot = soles[0].rotation  # feet flat: the sole frame is world-aligned
    mid = 0.5 * (soles[0].translation + soles[1].translation)
    base = pin.SE3(rot.T, -rot.T @ mid)  # world <- old world, so that the sole midpoint is at 0
    q[:7] = pin.SE3ToXYZQUAT(base * pin.XYZQUATToSE3(q[:7]))
    return q


def pseudo_inertia_is_psd(dyn: np.ndarray, tol: float = -1e-9) -> bool:
    """Physical consistency of one body's 10 parameters (Wensing et al. 2017): J = [[S, h], [h^T, m]]
    with S = tr(I)/2 * 1 - I must be positive semi-definite."""
    m, h = dyn[0], dyn[1:4]
    ixx, ixy, iyy, ixz, iyz, izz = dyn[4:10]
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    s = 0.5 * np.trace(inertia) * np.eye(3) - inertia
    j = np.block([[s, h[:, None]], [h[None, :], np.array([[m]])]])
    return bool(np.linalg.eigvalsh(j).min() >= tol * max(1.0, m))


def identify_full_model(desc: RobotDescription, result: IdentificationResult,
                        prior_mass_kg: float = 5.0, prior_first_moment_kgm: float = 0.5,
                        prior_inertia_kgm2: float = 0.05) -> FullModelResult:
    """Full-model variant of eq. (8) on the CAD URDF's kinematics, same training postures.

    Static rows: K(q) phi = S^T tau + sum_feet J_sole(q)^T w_sole with the regressor from
    ``pinocchio.computeJointTorqueRegressor`` (v = a = 0) and each sole wrench in its sensor frame
    (LOCAL). The soles are fused into the feet by pinocchio, so their 0.02 kg are mis-attributed
    (0.04 % of the weight).
    """
    import pinocchio as pin

    rec = result.recording
    if not rec.joint_names:
        raise InputError("the recording lacks the all-joint data the full model needs")
    model = desc.pin_model("cad")
    data = model.createData()
    phi_cad = np.concatenate([model.inertias[j].toDynamicParameters() for j in range(1, model.njoints)])
    zero = np.zeros(model.nv)
    v_idx = {n: model.joints[model.getJointId(n)].idx_v for n in rec.joint_names}
    sole_ids = [model.getFrameId(f) for f in desc.sole_frames]
    sig_v = np.full(model.nv, math.sqrt(2.0) * max(rec.noise.scale, 1e-3)
                    * max(rec.noise.foot_force_n, rec.noise.foot_torque_nm))
    for n, s in zip(rec.joint_names, rec.all_torque_sigma_nm if rec.noise.scale > 0 else
                    1e-3 * np.ones(len(rec.joint_names))):
        sig_v[v_idx[n]] = math.hypot(s, sig_v[v_idx[n]])

    def rows(i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        q = _pin_configuration(model, desc, rec, i)
        k = pin.computeJointTorqueRegressor(model, data, q, zero, zero).copy()
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        f = np.zeros(model.nv)
        for n, tau in zip(rec.joint_names, rec.all_torque_nm[i]):
            f[v_idx[n]] += tau
        for fid, w in zip(sole_ids, rec.foot_wrench_sensor[i]):
            f += pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL).T @ w
        return k, f, q

    ks, fs = [], []
    for i in result.train_idx:
        k, f, _ = rows(int(i))
        ks.append(k / sig_v[:, None])
        fs.append(f / sig_v)
    prior_sigma = np.tile([prior_mass_kg, *[prior_first_moment_kgm] * 3, *[prior_inertia_kgm2] * 6],
                          model.njoints - 1)
    p = 1.0 / prior_sigma
    a = np.vstack([*ks, np.diag(p)])
    b = np.concatenate([*fs, p * phi_cad])
    phi, *_ = np.linalg.lstsq(a, b, rcond=None)

    com = np.zeros((len(rec), 2))
    masses = phi[0::10]
    for i in range(len(rec)):
        q = _pin_configuration(model, desc, rec, i)
        pin.forwardKinematics(model, data, q)
        first = np.zeros(3)
        for j in range(1, model.njoints):
            dyn = phi[10 * (j - 1):10 * j]
            first += dyn[0] * data.oMi[j].translation + data.oMi[j].rotation @ dyn[1:4]
        c = first / masses.sum()
        com[i] = c[[0, 2]]  # the base put the sole midpoint at the origin
    ev = result.eval_idx
    rms = float(np.sqrt(np.mean((com[ev, 0] - rec.cop_x_m[ev]) ** 2)))
    names = tuple(model.names[j] for j in range(1, model.njoints))
    bad = tuple(n for j, n in enumerate(names) if not pseudo_inertia_is_psd(phi[10 * j:10 * j + 10]))
    repaired = [_repair_rotational_inertia(phi[10 * j:10 * j + 10], model.inertias[j + 1])
                for j in range(len(names))]
    still_bad = tuple(n for n, dyn in zip(names, repaired) if not pseudo_inertia_is_psd(dyn))
    return FullModelResult(phi, names, com, rms, float(masses.sum()), bad, still_bad)


def _repair_rotational_inertia(dyn: np.ndarray, cad) -> np.ndarray:
    """Keep m and m c; rotational inertia = CAD's about the COM scaled by mass, moved to the frame."""
    m, h = float(dyn[0]), dyn[1:4]
    if m <= 0:
        return dyn
    c = h / m
    i_c = cad.inertia * (m / cad.mass) if cad.mass > 0 else np.zeros((3, 3))
    i_o = i_c + m * (float(c @ c) * np.eye(3) - np.outer(c, c))
    return np.array([m, *h, i_o[0, 0], i_o[0, 1], i_o[1, 1], i_o[0, 2], i_o[1, 2], i_o[2, 2]])
