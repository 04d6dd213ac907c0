"""MuJoCo scenes: the robot's MJCF plus a chair, assembled with ``mujoco.MjSpec``, and the scene a
playback runs in: compiled once per robot, mass model and chair, with the recording's sensors, the
sole welds, the seat and floor contact sensors, and the gains the settings scale."""
from __future__ import annotations

import copy
import threading
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Callable

import mujoco
import numpy as np

from solvers.errors import InputError
from solvers.robot.description import RobotDescription, SittingPosture
from solvers.robot.writers import CHAIR_BIT, FLOOR_BIT
from solvers.settings import SimSettings
from solvers.sim.mujoco_log import route_mujoco_log
from solvers.trajectory import RobotTrajectory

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


def chair_from_posture(sitting_posture: SittingPosture, fixed: bool = True) -> Chair:
    """The chair the sitting posture was measured on (seat top height and front edge, world m)."""
    return Chair(seat_height_m=sitting_posture.seat_height_m, front_x_m=sitting_posture.seat_front_x_m,
                 depth_m=sitting_posture.seat_depth_m, width_m=sitting_posture.seat_width_m, fixed=fixed)


def chair_for(desc: RobotDescription, trajectory: RobotTrajectory, settings: SimSettings) -> Chair:
    """The chair the plan was made on (which may be the human's, scaled to the robot), fixed or
    free as the settings say; the robot's own where the trajectory does not record one."""
    chair = chair_from_posture(desc.sitting_posture(), fixed=settings.chair_fixed)
    if trajectory.chair_seat_height_m is not None and trajectory.chair_front_x_m is not None:
        chair = replace(chair, seat_height_m=trajectory.chair_seat_height_m,
                        front_x_m=trajectory.chair_front_x_m)
    return chair


# ----------------------------------------------------------------------------------------------
# The playback's scene


@dataclass(frozen=True)
class SimScene:
    """A compiled scene plus the index tables the playback needs."""

    model: mujoco.MjModel
    chair: Chair
    root_qpos: int
    sensor: dict[str, slice]  # sensor name -> slice of sensordata
    floor_contact_bodies: tuple[str, ...]
    robot_mass_kg: float
    held_soles: tuple[tuple[int, int, int], ...] = ()  # (equality, sole site, world site) per held sole


def touches_floor(conaffinity: int) -> bool:
    """Whether a robot geom with this conaffinity collides with the floor (whose contype is
    FLOOR_BIT): visual geoms, and those that only meet the chair, do not."""
    return bool(int(conaffinity) & FLOOR_BIT)


def robot_floor_bodies(spec: mujoco.MjSpec, foot_bodies: tuple[str, ...]) -> list[str]:
    """Bodies with a geom that can touch the floor, except the soles."""
    names = []
    for body in spec.bodies:
        if body.name in foot_bodies or body.name in ("world", "chair"):
            continue
        if any(touches_floor(g.conaffinity) for g in body.geoms):
            names.append(body.name)
    return names


# Compiled models, pristine, by robot and mass model (and chair and welds for a scene): the G1's
# MJCF takes 1.8 s to compile (its meshes) against 0.09 s to copy, and every solve (the floor
# check, the held-feet replay, the PD check: the planner's model), simulation and compare arm (the
# true one) needs one. Callers change their model (gains, welds), so each gets a copy.
_SCENES: dict[tuple, SimScene] = {}
_SCENES_LOCK = threading.Lock()
_SCENES_MAX = 8
FIXED_CHAIR_COMPILED_AT_M = 0.45  # any seat height works: the chair is moved to the one asked for


def _compiled(desc: RobotDescription, what: tuple, compile_it: Callable[[], Any],
              mass_model: str = "true") -> Any:
    """``compile_it()`` once per robot, mass model and ``what`` (kept pristine: callers get copies)."""
    key = (*desc.mjcf_key(mass_model), tuple(desc.sole_sites), tuple(desc.sole_frames), desc.root_link,
           mass_model, *what)
    with _SCENES_LOCK:
        kept = _SCENES.get(key)
    if kept is None:
        kept = compile_it()
        with _SCENES_LOCK:
            if len(_SCENES) >= _SCENES_MAX:
                _SCENES.pop(next(iter(_SCENES)))  # the oldest
            _SCENES[key] = kept
    return kept


# Where ``robot_model`` puts the chair: out of the robot's reach.
CHAIR_OUT_OF_REACH_X_M = -100.0


def robot_model(desc: RobotDescription, mass_model: str = "true") -> mujoco.MjModel:
    """The robot of ``mass_model`` on its own, as a model of the caller's own: the fixed-chair scene
    with the chair moved out of reach (a static body, it adds no joint and no inertia to the
    robot's), so one compiled model per mass model serves the checks, the settle and the
    simulation. 'true' is the simulated robot; the pre-run checks pass the plan's mass model
    ('identified' or 'cad': the planner's own model, ``solvers.robot.planner_model``)."""
    return build_sim_scene(desc, Chair(front_x_m=CHAIR_OUT_OF_REACH_X_M), mass_model=mass_model).model


def build_sim_scene(desc: RobotDescription, chair: Chair, hold_feet: bool = False,
                    mass_model: str = "true") -> SimScene:
    """Robot MJCF + chair + the extra sensors the recording uses, as a model of the caller's own.

    ``hold_feet``: each sole site also gets a weld to a world site, off until ``hold_soles``
    places the world sites where the soles rest after settling and switches the welds on.
    ``mass_model``: the robot's masses, as in ``robot_model``."""
    if not chair.fixed:
        scene = _compiled(desc, ("scene", chair), lambda: _compile_sim_scene(desc, chair, mass_model),
                          mass_model)
        return replace(scene, model=copy.deepcopy(scene.model), held_soles=scene.held_soles if hold_feet else ())
    # Every fixed chair of one depth and width is one compiled scene, moved (the settle tries a
    # seat height a round, and a G1 scene takes 0.3-1.8 s to compile).
    base = replace(chair, seat_height_m=FIXED_CHAIR_COMPILED_AT_M, front_x_m=0.0)
    scene = _compiled(desc, ("scene", base), lambda: _compile_sim_scene(desc, base, mass_model), mass_model)
    model = copy.deepcopy(scene.model)
    place_fixed_chair(model, chair)
    model.site_pos[model.site("seat_touch_zone").id, 2] = chair.seat_height_m
    return replace(scene, model=model, chair=chair, held_soles=scene.held_soles if hold_feet else ())


def _compile_sim_scene(desc: RobotDescription, chair: Chair, mass_model: str = "true") -> SimScene:
    """Every scene has the sole welds, off: an equality that is off takes no part in the step, so
    the scenes with and without held feet are one compiled model."""
    spec = desc.mj_spec(mass_model)
    add_chair(spec, chair)
    for site in desc.sole_sites:
        spec.worldbody.add_site(name=f"held_{site}")
        weld = spec.add_equality(name=f"hold_{site}", type=mujoco.mjtEq.mjEQ_WELD,
                                 objtype=mujoco.mjtObj.mjOBJ_SITE, name1=site, name2=f"held_{site}")
        # data = anchor (3), relative pose (position 3, wxyz 4), torque scale: the frames meet.
        # Left at zero, the compiler would take the relative pose from qpos0 instead.
        weld.data[:11] = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1]
        weld.active = False
    chair_body = spec.body("chair")
    # The touch zone straddles the seat top, so it sees every robot-seat contact and nothing else.
    chair_body.add_site(name="seat_touch_zone", type=mujoco.mjtGeom.mjGEOM_BOX,
                        size=[chair.depth_m / 2 + 0.01, chair.width_m / 2 + 0.01, 0.02],
                        pos=[0.0, 0.0, chair.seat_height_m], rgba=[0, 0, 0, 0])
    spec.add_sensor(name="seat_touch", type=mujoco.mjtSensor.mjSENS_TOUCH,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname="seat_touch_zone")
    for site in desc.sole_sites:
        spec.add_sensor(name=f"{site}_pos", type=mujoco.mjtSensor.mjSENS_FRAMEPOS,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site)
        spec.add_sensor(name=f"{site}_quat", type=mujoco.mjtSensor.mjSENS_FRAMEQUAT,
                        objtype=mujoco.mjtObj.mjOBJ_SITE, objname=site)
    floor_bodies = robot_floor_bodies(spec, tuple(desc.sole_frames))
    for body in floor_bodies:
        # data="found" (bit 0), reduce none, one match: 1 if the body touches the floor.
        spec.add_sensor(name=f"floor_touch_{body}", type=mujoco.mjtSensor.mjSENS_CONTACT,
                        objtype=mujoco.mjtObj.mjOBJ_GEOM, objname="floor",
                        reftype=mujoco.mjtObj.mjOBJ_BODY, refname=body, intprm=[1, 0, 1])
    # Any touch between the robot (the root's subtree) and the chair (seat top, front edge, legs): a
    # robot that ends up leaning on the chair has not stood up, whatever the seat-top force says.
    # Only robot touches count: a free chair's legs always touch the floor.
    spec.add_sensor(name="chair_touch_any", type=mujoco.mjtSensor.mjSENS_CONTACT,
                    objtype=mujoco.mjtObj.mjOBJ_BODY, objname="chair",
                    reftype=mujoco.mjtObj.mjOBJ_XBODY, refname=desc.root_link, intprm=[1, 0, 1])
    model = spec.compile()
    sensors = {}
    for s in range(model.nsensor):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SENSOR, s)
        adr, dim = int(model.sensor_adr[s]), int(model.sensor_dim[s])
        sensors[name] = slice(adr, adr + dim)
    root = -1
    for j in range(model.njnt):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE and model.jnt_bodyid[j] == model.body(desc.root_link).id:
            root = int(model.jnt_qposadr[j])
    pelvis = model.body(desc.root_link).id
    mass = float(model.body_subtreemass[pelvis])
    held = tuple((model.equality(f"hold_{site}").id, model.site(site).id, model.site(f"held_{site}").id)
                 for site in desc.sole_sites)
    return SimScene(model, chair, root, sensors, tuple(floor_bodies), mass, held)


def hold_soles(model: mujoco.MjModel, data: mujoco.MjData, scene: SimScene) -> None:
    """Weld each held sole to the floor where it rests now (the site welds make the frames meet)."""
    for eq, sole, world in scene.held_soles:
        model.site_sameframe[world] = 0  # compiled at the world origin, so flagged as its frame
        model.site_pos[world] = data.site_xpos[sole]
        mujoco.mju_mat2Quat(model.site_quat[world], data.site_xmat[sole])
        # On in the model too: a rollout starts each chunk from the physics state only, and takes
        # eq_active from the model's default.
        model.eq_active0[eq] = 1
        data.eq_active[eq] = 1
    if scene.held_soles:
        mujoco.mj_forward(model, data)


def apply_gains(model: mujoco.MjModel, settings: SimSettings) -> None:
    """Scale each position actuator's kp and kv by ``gain_scale * kp_scale[joint]`` in place."""
    for a in range(model.nu):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a)
        s = float(settings.gain_scale) * float(settings.kp_scale.get(name, 1.0))
        if s <= 0:
            raise InputError(f"gain scale for {name} must be positive, got {s}")
        model.actuator_gainprm[a, 0] *= s
        model.actuator_biasprm[a, 1] *= s
        model.actuator_biasprm[a, 2] *= s


def joint_tables(model: mujoco.MjModel, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Each named joint's qpos address and its actuator's id (-1: unactuated), by name."""
    qidx, aidx = [], []
    for n in names:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)
        if j < 0:
            raise InputError(f"trajectory joint {n!r} is not in the robot MJCF")
        qidx.append(int(model.jnt_qposadr[j]))
        aidx.append(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, n))
    return np.array(qidx), np.array(aidx)

