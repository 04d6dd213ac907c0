"""The robot description the rest of the code reads.

A ``RobotDescription`` names the files (URDF with the CAD mass model, MJCF of the true robot), the
sole frames, the measured sitting posture, the landmark-to-link table, the joint groups, and the
5-link grouping for identification. Nothing in solvers/ knows more about a robot than this: each
robot's names live in its module under ``solvers/robot/robots/``, which builds its description and
registers it (``solvers.robot.registry``), so a new robot is one such module.

A robot is either *generated* (``generated=True``: its ``spec_factory`` writes URDF and MJCF, as
the CB's does) or *shipped* (a manufacturer's URDF read as it is; ``mjcf_builder`` assembles the
true robot's MuJoCo model from the shipped MJCF plus what the project adds to it).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

from typing import Callable

import numpy as np

from solvers.errors import InputError
from solvers.paths import PROJECT_ROOT  # noqa: F401 - tests and studio/app.py import it from here
from solvers.robot.spec import RobotSpec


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
    identified_urdf_file: str = ""  # "" -> "<robot_id>_identified.urdf"
    sitting_file: str = "sitting.json"
    extra: dict = field(default_factory=dict)
    # A posture measured on another chair (solvers.robot.chair_fit); None: the robot's own, on file.
    sitting_override: SittingPosture | None = None
    # True: spec_factory writes the URDF and MJCF (sts-studio build-robot); False: files shipped.
    generated: bool = True
    # Massless frames the URDF lacks (name -> (parent link, xyz in m)), added wherever it is loaded.
    extra_frames: dict[str, tuple[str, tuple[float, float, float]]] = field(default_factory=dict)
    # The true robot's MuJoCo model (called with 'true'); None: the MJCF file as is.
    mjcf_builder: Callable[[str], object] | None = None
    # Joints commanded before the robot is lowered onto its chair (rad, by name; others at 0).
    sitting_command_rad: dict[str, float] = field(default_factory=dict)
    # Seat front edge ahead of the lowest buttock contact point (m).
    seat_front_ahead_m: float = 0.06
    # Joint groups (group -> joint names) for the studio's weight sliders.
    joint_groups: dict[str, tuple[str, ...]] = field(default_factory=dict)
    # Light distal joints (arms, wrists, neck) whose motion the IK's regularisation weighs heavier.
    distal_joints: tuple[str, ...] = ()
    # The generator with extra payload mass the CAD model does not know (kg -> RobotSpec).
    payload_spec_factory: Callable[[float], RobotSpec] | None = None
    # PD gains of the true robot's position actuators, as its module documents them.
    pd_gains_note: str = ""

    @property
    def urdf_path(self) -> Path:
        return self.directory / self.urdf_file

    @property
    def mjcf_path(self) -> Path:
        return self.directory / self.mjcf_file

    def mjcf_key(self, mass_model: str = "true") -> tuple:
        """What identifies the compiled MJCF of ``mass_model``, for caches of it: the robot, its
        file and the file's time (a robot rebuilt in place is another model), and its builder;
        for the planner's models ('identified', 'cad') also the URDF and its time (a robot
        identified again is another model)."""
        path = self.mjcf_path
        key = (self.robot_id, str(path), path.stat().st_mtime_ns if path.exists() else 0,
               self.mjcf_builder)
        if mass_model == "true":
            return key
        urdf = self.urdf_for(mass_model)
        return (*key, mass_model, str(urdf), urdf.stat().st_mtime_ns)

    @property
    def identified_urdf_path(self) -> Path:
        return self.directory / (self.identified_urdf_file or f"{self.robot_id}_identified.urdf")

    @property
    def ankle_joints(self) -> tuple[str, ...]:
        return tuple(self.five_link_joints["ankle"])

    def spec(self) -> RobotSpec:
        """The link tree with both mass models (generated, or read from the shipped URDF)."""
        if self.spec_factory is None:
            raise InputError(f"robot {self.robot_id} has no spec; identification needs its link tree")
        return self.spec_factory()

    def urdf_text(self, mass_model: str = "cad") -> str:
        """The URDF for ``mass_model`` with the description's extra frames (sole centres)."""
        from solvers.robot.urdf_spec import urdf_with_extra_frames

        return urdf_with_extra_frames(self.urdf_for(mass_model).read_text(), self.extra_frames)

    def pin_model(self, mass_model: str = "cad"):
        """Pinocchio model (free-flyer root) of ``urdf_text(mass_model)``."""
        from solvers.robot.kinematics import pin_model_from_urdf_string

        return pin_model_from_urdf_string(self.urdf_text(mass_model))

    def mj_spec(self, mass_model: str = "true"):
        """A fresh ``mujoco.MjSpec`` of the robot: the simulator's 'true' robot by default, or the
        planner's own model of it for a plan's mass model ('identified' or 'cad': the true
        robot's structure with that URDF's inertials, ``solvers.robot.planner_model``)."""
        if mass_model == "true":
            return self.mjcf_structure_spec()
        from solvers.robot.planner_model import planner_mj_spec

        return planner_mj_spec(self, mass_model)

    def mjcf_structure_spec(self):
        """The true robot's MJCF as a fresh ``mujoco.MjSpec``. ``mj_spec("true")`` is this robot;
        the planner's model reads only its structure here and replaces every inertial."""
        import mujoco

        if self.mjcf_builder is not None:
            return self.mjcf_builder("true")
        return mujoco.MjSpec.from_file(str(self.mjcf_path))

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
