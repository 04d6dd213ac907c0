"""The chair a motion starts on, as MJCF next to the export, and a scene of the robot with it.

A sit-to-stand starts seated (the CB's pelvis at 0.5 m) and no tracker's scene has a chair: without
one the robot falls off a seat that is not there. The chair is the plan's own (``RobotTrajectory``
records its seat height and front edge), else the robot's; depth and width are the sitting
posture's. World frame of the motion (Z up, X forward), m.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from solvers.session.export.tables import write_bytes_atomically
from solvers.trajectory import RobotTrajectory

# As the project's simulated chair (solvers.sim.scene): a stool, seat slab 4 cm thick.
SEAT_THICKNESS_M = 0.04
LEG_HALF_WIDTH_M = 0.02
LEG_INSET_M = 0.03
CHAIR_MASS_KG = 8.0


@dataclass(frozen=True)
class ChairPose:
    """A stool: seat top at ``seat_height_m``, spanning ``[front_x_m - depth_m, front_x_m]`` in x and
    ``width_m`` centred on y = 0 (world frame of the motion, m)."""

    seat_height_m: float
    front_x_m: float
    depth_m: float
    width_m: float

    @property
    def centre_x_m(self) -> float:
        return self.front_x_m - self.depth_m / 2


def chair_of(trajectory: RobotTrajectory, robot_id: str) -> ChairPose:
    """The chair ``trajectory`` sits on at frame 0."""
    from solvers.robot.registry import load_robot

    posture = load_robot(robot_id).sitting_posture()
    height = trajectory.chair_seat_height_m
    front = trajectory.chair_front_x_m
    return ChairPose(seat_height_m=float(posture.seat_height_m if height is None else height),
                     front_x_m=float(posture.seat_front_x_m if front is None else front),
                     depth_m=float(posture.seat_depth_m), width_m=float(posture.seat_width_m))


def _v(*values: float) -> str:
    return " ".join(f"{v:.6g}" for v in values)


def chair_mjcf(chair: ChairPose, motion_name: str = "", seat_contype: int = 1) -> str:
    """A stand-alone MJCF of the chair, welded to the world; ``<include>`` it into any scene. The
    seat meets the robot geoms whose conaffinity holds ``seat_contype`` (the robot's chair bit)."""
    leg_h = chair.seat_height_m - SEAT_THICKNESS_M
    legs = []
    for k, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        x = sx * (chair.depth_m / 2 - LEG_INSET_M)
        y = sy * (chair.width_m / 2 - LEG_INSET_M)
        legs.append(f'      <geom name="chair_leg{k}" type="box" size="{_v(LEG_HALF_WIDTH_M, LEG_HALF_WIDTH_M, leg_h / 2)}" '
                    f'pos="{_v(x, y, leg_h / 2)}" contype="0" conaffinity="0" rgba="0.45 0.3 0.18 1"/>')
    about = f" of {motion_name}" if motion_name else ""
    # No <compiler> here: an included file's compiler settings would apply to the robot too; the
    # explicit inertial keeps the body valid whatever the including file says.
    return "\n".join([
        f'<mujoco model="chair">',
        f"  <!-- The chair{about} at its first frame: seat top {chair.seat_height_m:.4g} m high, front edge at",
        f"       x = {chair.front_x_m:.4g} m, {chair.depth_m:.3g} m deep, {chair.width_m:.3g} m wide, centred on y = 0;",
        "       the motion's world frame (Z up, X forward, m). Only the seat collides, with robot geoms whose",
        f"       conaffinity holds bit {seat_contype}. -->",
        "  <worldbody>",
        f'    <body name="chair" pos="{_v(chair.centre_x_m, 0.0, 0.0)}">',
        f'      <inertial pos="{_v(0.0, 0.0, chair.seat_height_m / 2)}" mass="{CHAIR_MASS_KG:g}" diaginertia="0.3 0.3 0.3"/>',
        f'      <geom name="seat" type="box" size="{_v(chair.depth_m / 2, chair.width_m / 2, SEAT_THICKNESS_M / 2)}" '
        f'pos="{_v(0.0, 0.0, chair.seat_height_m - SEAT_THICKNESS_M / 2)}" contype="{seat_contype}" '
        'conaffinity="0" rgba="0.55 0.38 0.22 1"/>',
        *legs,
        "    </body>",
        "  </worldbody>",
        "</mujoco>",
        "",
    ])


def scene_mjcf(robot_mjcf: Path, chair_file: Path, scene_file: Path, add_floor: bool,
               asset_dirs: dict[str, str] | None = None) -> str:
    """A scene that includes the robot's MJCF and the chair's (paths relative to the scene) plus a
    floor where the robot's file has none. ``asset_dirs`` (``meshdir``/``texturedir`` -> the robot
    file's own setting) are restated after the include, relative to the scene: MuJoCo resolves an
    included file's asset folders against the main file, so the robot's meshes would not be found."""
    def ref(path: Path) -> str:
        try:
            return os.path.relpath(path.resolve(), scene_file.resolve().parent)
        except ValueError:  # another drive
            return str(path.resolve())

    folder = robot_mjcf.resolve().parent
    dirs = " ".join(f'{key}="{ref(folder / value)}"' for key, value in sorted((asset_dirs or {}).items()))

    floor = ('    <geom name="floor" type="plane" size="5 5 0.1" contype="1" conaffinity="1" '
             'rgba="0.85 0.86 0.88 1"/>') if add_floor else ""
    return "\n".join(line for line in [
        '<mujoco model="sit_to_stand_scene">',
        "  <!-- The robot's own MJCF with the chair its motion starts on. Load with MuJoCo from this folder. -->",
        f'  <include file="{ref(robot_mjcf)}"/>',
        f"  <compiler {dirs}/>" if dirs else "",
        f'  <include file="{ref(chair_file)}"/>',
        "  <worldbody>" if floor else "",
        floor,
        '    <light name="scene_light" pos="0 0 4" dir="0 0 -1" directional="true"/>' if floor else "",
        "  </worldbody>" if floor else "",
        "</mujoco>",
        "",
    ] if line != "")


def robot_file_facts(robot_mjcf: Path) -> tuple[bool, dict[str, str]]:
    """Whether the robot's MJCF already holds a floor plane (the CB's does, the G1's not), and its
    asset folders (``meshdir``, ``texturedir``) as the file states them."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(robot_mjcf))
    floor = any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.worldbody.geoms)
    dirs = {key: getattr(spec, key) for key in ("meshdir", "texturedir") if getattr(spec, key)}
    return floor, dirs


def companion_path(out: Path, what: str) -> Path:
    """``motion.pkl`` -> ``motion_chair.xml`` (``what`` = "chair") beside it."""
    return out.with_name(f"{out.stem}_{what}.xml")


def write_chair(out: Path, chair: ChairPose, motion_name: str = "", seat_contype: int = 1) -> Path:
    path = companion_path(out, "chair")
    write_bytes_atomically(path, chair_mjcf(chair, motion_name, seat_contype).encode("utf-8"))
    return path


def write_scene(out: Path, robot_mjcf: Path, chair_file: Path) -> Path:
    path = companion_path(out, "scene")
    floor, dirs = robot_file_facts(robot_mjcf)
    text = scene_mjcf(robot_mjcf, chair_file, path, add_floor=not floor, asset_dirs=dirs)
    write_bytes_atomically(path, text.encode("utf-8"))
    return path
