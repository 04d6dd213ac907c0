"""A robot's kinematic tree and its two mass models, as plain data.

One ``RobotSpec`` is the single source from which the URDF (pinocchio, placo, viser) and the MJCF
(MuJoCo) are written, so the two can never disagree about kinematics. The generated robots use pure
translations as joint origins, which keeps the zero posture readable (standing upright, X forward,
Y left, Z up, arms hanging down); a tree read from a real URDF (``solvers.robot.urdf_spec``) keeps its
joints' rotations in ``rpy``.

Mass models:
- ``"cad"``: what a manufacturer's CAD would give (``LinkSpec.cad``).
- ``"true"``: CAD plus the masses the CAD misses (``LinkSpec.extras``: hoses, electronics,
  backpack), lumped into one rigid inertial per link. Only the simulator may use it.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

MassModel = Literal["cad", "true"]
Contact = Literal["none", "floor", "floor_chair"]


@dataclass(frozen=True)
class Inertial:
    """A rigid body's mass (kg), COM (m, link frame) and inertia about the COM (kg m^2, link axes)."""

    mass: float
    com: tuple[float, float, float]
    inertia: tuple[tuple[float, float, float], ...]

    @staticmethod
    def box(mass: float, com: tuple[float, float, float], size: tuple[float, float, float]) -> Inertial:
        """Solid box of full edge lengths ``size`` (m)."""
        a, b, c = size
        k = mass / 12.0
        diag = (k * (b * b + c * c), k * (a * a + c * c), k * (a * a + b * b))
        return Inertial(mass, com, _diag(diag))

    @staticmethod
    def cylinder(mass: float, com: tuple[float, float, float], radius: float, length: float) -> Inertial:
        """Solid cylinder with its axis along the link's z axis."""
        side = mass * (3.0 * radius**2 + length**2) / 12.0
        return Inertial(mass, com, _diag((side, side, 0.5 * mass * radius**2)))

    def inertia_matrix(self) -> np.ndarray:
        return np.asarray(self.inertia, dtype=float)


def _diag(d: tuple[float, float, float]) -> tuple[tuple[float, float, float], ...]:
    return ((d[0], 0.0, 0.0), (0.0, d[1], 0.0), (0.0, 0.0, d[2]))


def rpy_matrix(rpy) -> np.ndarray:
    """URDF roll-pitch-yaw (rad) as a rotation matrix: Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def combine_inertials(parts: list[Inertial]) -> Inertial:
    """Lump rigidly attached bodies into one inertial (parallel-axis theorem)."""
    mass = sum(p.mass for p in parts)
    if mass <= 0.0:
        return Inertial(0.0, (0.0, 0.0, 0.0), _diag((0.0, 0.0, 0.0)))
    com = sum(p.mass * np.asarray(p.com) for p in parts) / mass
    inertia = np.zeros((3, 3))
    for p in parts:
        d = np.asarray(p.com) - com
        inertia += p.inertia_matrix() + p.mass * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return Inertial(
        float(mass),
        (float(com[0]), float(com[1]), float(com[2])),
        tuple(tuple(float(v) for v in row) for row in inertia),  # type: ignore[misc]
    )


@dataclass(frozen=True)
class Geom:
    """A simple shape in a link's frame, used for visuals and (where ``contact`` says) collisions.

    ``kind`` is ``box`` (``size`` = full edge lengths), ``capsule`` (``size`` = (radius,), from
    ``start`` to ``end``) or ``sphere`` (``size`` = (radius,)).
    """

    kind: Literal["box", "capsule", "sphere"]
    size: tuple[float, ...]
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    end: tuple[float, float, float] | None = None
    contact: Contact = "none"
    rgba: tuple[float, float, float, float] = (0.7, 0.72, 0.76, 1.0)


@dataclass(frozen=True)
class Actuator:
    """Geared electric drives on one joint: each motor's rotor inertia seen through its gearbox.

    The joint feels ``drives * rotor_inertia * gear_ratio**2`` (kg m^2), the reflected inertia
    that MuJoCo calls armature; it adds to the link inertia on that joint's own axis only.
    ``drives`` > 1 is a parallel linkage whose motors all turn when this joint turns.
    """

    name: str
    rotor_inertia_kgm2: float
    gear_ratio: float
    drives: int = 1

    @property
    def reflected_inertia_kgm2(self) -> float:
        return self.drives * self.rotor_inertia_kgm2 * self.gear_ratio ** 2


@dataclass(frozen=True)
class JointSpec:
    """A revolute joint between ``parent`` and the link that owns it.

    ``origin`` (m) is the joint's position in the parent link frame; ``axis`` is a unit vector.
    Limits are rad, rad/s and N m. ``kp`` is the default PD stiffness (N m/rad). ``actuator``
    drives the joint; its reflected inertia is the joint's armature.
    """

    name: str
    parent: str
    origin: tuple[float, float, float]
    axis: tuple[float, float, float]
    lower: float
    upper: float
    effort: float
    velocity: float
    kp: float
    actuator: Actuator
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)  # URDF origin rotation (rad, fixed axes)

    @property
    def armature(self) -> float:
        return self.actuator.reflected_inertia_kgm2


@dataclass(frozen=True)
class LinkSpec:
    """A link with its CAD inertial, the true extras, its shapes, and the joint to its parent.

    A link with ``joint is None`` and ``fixed_parent`` set is rigidly attached (a URDF fixed joint, an
    MJCF body without joint). The root has neither.
    """

    name: str
    cad: Inertial
    joint: JointSpec | None = None
    fixed_parent: str | None = None
    fixed_origin: tuple[float, float, float] = (0.0, 0.0, 0.0)
    extras: tuple[Inertial, ...] = ()
    fixed_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    geoms: tuple[Geom, ...] = ()

    @property
    def parent(self) -> str | None:
        return self.joint.parent if self.joint is not None else self.fixed_parent

    @property
    def origin(self) -> tuple[float, float, float]:
        return self.joint.origin if self.joint is not None else self.fixed_origin

    @property
    def rpy(self) -> tuple[float, float, float]:
        return self.joint.rpy if self.joint is not None else self.fixed_rpy

    def inertial(self, mass_model: MassModel) -> Inertial:
        if mass_model == "cad" or not self.extras:
            return self.cad
        return combine_inertials([self.cad, *self.extras])


@dataclass(frozen=True)
class Site:
    """A named frame on a link (e.g. a sole force/torque sensor), pure translation."""

    name: str
    link: str
    pos: tuple[float, float, float]


@dataclass
class RobotSpec:
    """The whole kinematic tree. ``links`` are in topological order, root first."""

    name: str
    links: list[LinkSpec]
    sites: list[Site] = field(default_factory=list)

    @property
    def root(self) -> LinkSpec:
        return self.links[0]

    def link(self, name: str) -> LinkSpec:
        for link in self.links:
            if link.name == name:
                return link
        raise KeyError(name)

    def children(self, name: str) -> list[LinkSpec]:
        return [link for link in self.links if link.parent == name]

    @property
    def joints(self) -> list[JointSpec]:
        return [link.joint for link in self.links if link.joint is not None]

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    def zero_posture_frames(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each link frame's (position m, rotation) in the root frame with every joint at zero."""
        out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for link in self.links:
            local = rpy_matrix(link.rpy)
            if link.parent is None:
                out[link.name] = (np.zeros(3), np.eye(3))
                continue
            p, r = out[link.parent]
            out[link.name] = (p + r @ np.asarray(link.origin, float), r @ local)
        return out

    def total_mass(self, mass_model: MassModel) -> float:
        return float(sum(link.inertial(mass_model).mass for link in self.links))

    def validate(self) -> None:
        names = [link.name for link in self.links]
        if len(set(names)) != len(names):
            raise ValueError("duplicate link names")
        seen: set[str] = set()
        for link in self.links:
            if link is not self.root and link.parent not in seen:
                raise ValueError(f"link {link.name} comes before its parent {link.parent}")
            seen.add(link.name)
