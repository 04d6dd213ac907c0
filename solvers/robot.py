"""The robot description the rest of the code reads.

A ``RobotDescription`` names the files (URDF with the CAD mass model, MJCF of the true robot), the
sole frames, the measured sitting posture, the landmark-to-link table, and the 5-link grouping for
identification. Nothing in solvers/ knows more about a robot than this, so a second robot needs only
a new entry in ``ROBOTS`` (and its generated or shipped files).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from solvers.errors import InputError
from solvers.robot_spec import RobotSpec

PROJECT_ROOT = Path(__file__).resolve().parents[1]
ASSETS = PROJECT_ROOT / "assets"


@dataclass(frozen=True)
class SittingPosture:
    """The robot settled on the chair in MuJoCo (true mass model).

    ``base_pos_m`` / ``base_quat_wxyz`` place the root link in the world frame (origin on the floor
    between the ankles, X forward). ``joints_rad`` is by joint name.
    """

    joints_rad: dict[str, float]
    base_pos_m: tuple[float, float, float]
    base_quat_wxyz: tuple[float, float, float, float]
    seat_height_m: float
    seat_front_x_m: float
    seat_depth_m: float
    seat_width_m: float
    command: str = "sts-studio build-robot"

    def to_json(self) -> dict:
        return {
            "joints_rad": self.joints_rad,
            "base_pos_m": list(self.base_pos_m),
            "base_quat_wxyz": list(self.base_quat_wxyz),
            "seat_height_m": self.seat_height_m,
            "seat_front_x_m": self.seat_front_x_m,
            "seat_depth_m": self.seat_depth_m,
            "seat_width_m": self.seat_width_m,
            "command": self.command,
        }

    @staticmethod
    def from_json(d: dict) -> SittingPosture:
        return SittingPosture(
            joints_rad={str(k): float(v) for k, v in d["joints_rad"].items()},
            base_pos_m=tuple(float(x) for x in d["base_pos_m"]),  # type: ignore[arg-type]
            base_quat_wxyz=tuple(float(x) for x in d["base_quat_wxyz"]),  # type: ignore[arg-type]
            seat_height_m=float(d["seat_height_m"]),
            seat_front_x_m=float(d["seat_front_x_m"]),
            seat_depth_m=float(d["seat_depth_m"]),
            seat_width_m=float(d["seat_width_m"]),
            command=str(d.get("command", "")),
        )


@dataclass(frozen=True)
class RobotDescription:
    """Everything solvers/ needs to know about one robot."""

    robot_id: str
    directory: Path
    urdf_file: str
    mjcf_file: str
    root_link: str
    sole_frames: tuple[str, str]  # (left, right) URDF links at the sole surface centre
    sole_sites: tuple[str, str]  # MJCF sites with force/torque sensors
    foot_length_m: float
    foot_width_m: float
    landmark_to_link: dict[str, str]
    five_link_groups: dict[str, tuple[str, ...]]
    five_link_joints: dict[str, tuple[str, ...]]
    seat_contact_centre: tuple[float, float, float]  # buttock contact centre, root link frame (m)
    seat_contact_radius_m: float
    spec_factory: Callable[[], RobotSpec] | None = None
    identified_urdf_file: str = "cb_identified.urdf"
    sitting_file: str = "sitting.json"
    extra: dict = field(default_factory=dict)
    # A posture measured on another chair (solvers.chair_fit); None: the robot's own, on file.
    sitting_override: SittingPosture | None = None

    @property
    def urdf_path(self) -> Path:
        return self.directory / self.urdf_file

    @property
    def mjcf_path(self) -> Path:
        return self.directory / self.mjcf_file

    @property
    def identified_urdf_path(self) -> Path:
        return self.directory / self.identified_urdf_file

    @property
    def sitting_path(self) -> Path:
        return self.directory / self.sitting_file

    def sitting_posture(self) -> SittingPosture:
        if self.sitting_override is not None:
            return self.sitting_override
        if not self.sitting_path.exists():
            raise InputError(f"no sitting posture at {self.sitting_path}; run 'sts-studio build-robot'")
        return SittingPosture.from_json(json.loads(self.sitting_path.read_text()))

    def with_sitting(self, posture: SittingPosture) -> "RobotDescription":
        """The same robot sitting in ``posture`` (on that posture's chair)."""
        import dataclasses

        return dataclasses.replace(self, sitting_override=posture)

    def urdf_for(self, mass_model: str) -> Path:
        """The URDF carrying the given mass model ('cad' or 'identified')."""
        if mass_model == "cad":
            return self.urdf_path
        if mass_model == "identified":
            if not self.identified_urdf_path.exists():
                raise InputError(
                    f"no identified model at {self.identified_urdf_path}; run 'sts-studio identify'")
            return self.identified_urdf_path
        raise InputError(f"unknown mass model {mass_model!r}; expected 'cad' or 'identified'")

    def support_polygon(self, sole_positions: np.ndarray, sole_yaws: np.ndarray | None = None
                        ) -> np.ndarray:
        """Convex hull (K,2) of both foot rectangles given the two sole centres (2,3) in world."""
        from solvers.geometry import convex_hull_2d

        yaws = np.zeros(2) if sole_yaws is None else sole_yaws
        pts = []
        hl, hw = self.foot_length_m / 2, self.foot_width_m / 2
        for centre, yaw in zip(sole_positions, yaws):
            c, s = np.cos(yaw), np.sin(yaw)
            for dx, dy in ((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw)):
                pts.append([centre[0] + c * dx - s * dy, centre[1] + s * dx + c * dy])
        pts = np.asarray(pts)
        return convex_hull_2d(pts)


def _cb() -> RobotDescription:
    from solvers.robots import cb

    return RobotDescription(
        robot_id="cb",
        directory=ASSETS / "robots" / "cb",
        urdf_file="cb.urdf",
        mjcf_file="cb.xml",
        root_link="pelvis",
        sole_frames=("l_sole", "r_sole"),
        sole_sites=("l_sole_ft", "r_sole_ft"),
        foot_length_m=cb.FOOT_LENGTH,
        foot_width_m=cb.FOOT_WIDTH,
        landmark_to_link=dict(cb.LANDMARK_TO_LINK),
        five_link_groups=dict(cb.FIVE_LINK_GROUPS),
        five_link_joints=dict(cb.FIVE_LINK_JOINTS),
        seat_contact_centre=cb.SEAT_CONTACT_CENTRE,
        seat_contact_radius_m=cb.SEAT_CONTACT_RADIUS,
        spec_factory=cb.cb_spec,
    )


ROBOTS: dict[str, Callable[[], RobotDescription]] = {"cb": _cb}
DEFAULT_ROBOT = "cb"


def load_robot(robot_id: str = DEFAULT_ROBOT) -> RobotDescription:
    if robot_id not in ROBOTS:
        raise InputError(f"unknown robot {robot_id!r}; known robots: {', '.join(sorted(ROBOTS))}")
    return ROBOTS[robot_id]()
