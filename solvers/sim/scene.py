"""MuJoCo scenes: the robot's MJCF plus a chair, assembled with ``mujoco.MjSpec``."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco

from solvers.robot.writers import CHAIR_BIT, FLOOR_BIT
from solvers.sim.mujoco_log import route_mujoco_log

route_mujoco_log()  # wherever MuJoCo is loaded: its warnings to logging, no MUJOCO_LOG.TXT


CHAIR_SEAT_MASS_FRACTION = 0.6  # of a free chair's mass in its seat slab, the rest in the legs


@dataclass(frozen=True)
class Chair:
    """A stool without backrest. The seat top is at ``seat_height_m``; the seat spans
    ``[front_x_m - depth_m, front_x_m]`` in x and ``width_m`` centred on y = 0 (world frame, m)."""

    seat_height_m: float = 0.45
    front_x_m: float = 0.0
    depth_m: float = 0.42
    width_m: float = 0.46
    fixed: bool = True
    mass_kg: float = 8.0

    @property
    def centre_x_m(self) -> float:
        return self.front_x_m - self.depth_m / 2


SEAT_THICKNESS_M = 0.04


def place_fixed_chair(model: mujoco.MjModel, chair: Chair) -> None:
    """Move a compiled fixed chair (``add_chair``) to ``chair``'s seat height and front edge, as if
    compiled there: of a fixed chair only the seat slab collides (with the robot), so its height and
    the chair's x are all that change; the legs follow for a faithful picture. Depth and width
    stay as compiled."""
    if not chair.fixed:
        raise ValueError("only a fixed chair can be moved after compiling: a free one has a joint")
    body = model.body("chair").id
    model.body_pos[body] = [chair.centre_x_m, 0.0, 0.0]
    model.geom_pos[model.geom("seat").id, 2] = chair.seat_height_m - SEAT_THICKNESS_M / 2
    leg_h = chair.seat_height_m - SEAT_THICKNESS_M
    for k in range(4):
        leg = model.geom(f"chair_leg{k}").id
        model.geom_size[leg, 2] = leg_h / 2
        model.geom_pos[leg, 2] = leg_h / 2


def load_robot_spec(mjcf_path: Path | str) -> mujoco.MjSpec:
    return mujoco.MjSpec.from_file(str(mjcf_path))


def add_chair(spec: mujoco.MjSpec, chair: Chair) -> None:
    """Add the chair as a body named ``chair`` with its seat geom named ``seat``.

    A free-standing chair gets a free joint and legs that rest on the floor; a fixed one is welded
    to the world. The seat top is exactly at ``seat_height_m`` either way.
    """
    thickness = SEAT_THICKNESS_M
    body = spec.worldbody.add_body(name="chair", pos=[chair.centre_x_m, 0.0, 0.0])
    seat = body.add_geom(name="seat", type=mujoco.mjtGeom.mjGEOM_BOX,
                         size=[chair.depth_m / 2, chair.width_m / 2, thickness / 2],
                         pos=[0.0, 0.0, chair.seat_height_m - thickness / 2],
                         rgba=[0.55, 0.38, 0.22, 1.0])
    seat.contype, seat.conaffinity = CHAIR_BIT, 0
    leg_h = chair.seat_height_m - thickness
    for k, (sx, sy) in enumerate(((1, 1), (1, -1), (-1, 1), (-1, -1))):
        leg = body.add_geom(name=f"chair_leg{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                            size=[0.02, 0.02, leg_h / 2],
                            pos=[sx * (chair.depth_m / 2 - 0.03), sy * (chair.width_m / 2 - 0.03), leg_h / 2],
                            rgba=[0.45, 0.3, 0.18, 1.0])
        # Chair legs touch only the floor, never the robot.
        leg.contype, leg.conaffinity = 0, FLOOR_BIT if not chair.fixed else 0
    if not chair.fixed:
        body.add_freejoint(name="chair_free")
        body.mass = chair.mass_kg
        # The COM where a stool's mass is: mostly the seat slab on top, the rest in the legs.
        body.ipos = [0.0, 0.0, CHAIR_SEAT_MASS_FRACTION * (chair.seat_height_m - thickness / 2)
                     + (1.0 - CHAIR_SEAT_MASS_FRACTION) * leg_h / 2]
        body.inertia = [0.3, 0.3, 0.3]
        body.explicitinertial = True
