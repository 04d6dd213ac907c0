"""Whole-body inverse dynamics (placo ``DynamicsSolver``) on the planner's model of the robot.

The controller knows the robot only as the planner does: the URDF of the plan's mass model
('identified' or 'cad') for every mass, COM and inertia, plus the drives from the planner's MuJoCo
model (``solvers.robot.planner_model.planner_mj_spec``: joint armature and damping, actuator force
ranges, which are the robot's specification, not mass parameters). It never receives the
simulated (true) robot's model: ``WholeBodyController`` is built from a description and a mass
model name, and returns joint torques by joint name.

The QP, as a torque-control trial found it works (../shared/DESIGN.md):
- four unilateral point contacts per sole (friction 0.5) at the sole's corners: a planar 6-D
  contact leaves the yaw moment free and asked the G1 for +-80 N m, and its feet spun;
- a seat point contact under the pelvis, released over ``SEAT_RELEASE_S`` *before* the planned
  seat-off by raising its force penalty from 1e-7 to 1e-1 (starting at seat-off saturated the
  torques), then removed;
- soft tasks: COM (weight 1000 here, kp 100, feed-forward acceleration), pelvis orientation (10, kp
  200), joints (1, kp 400), each critically damped; ``gain_scale`` scales every kp;
- a torque cost of 1e-3 (at 1e-5, internal forces between the feet blew the hip yaw up) and the
  torque limits of the robot's drives (``planner_drives``).
Units: SI; frames: world, pinocchio's free-flyer convention (base velocity in the base frame).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from solvers.robot.description import RobotDescription
from solvers.sim.id_reference import ReferenceSample

log = logging.getLogger(__name__)

FOOT_FRICTION = 0.5
SEAT_FRICTION = 0.5
SEAT_RELEASE_S = 0.15  # on the simulation clock, ending at the planned seat-off
SEAT_WEIGHT_HELD = 1e-7  # force penalty of the seat contact while it carries the robot
SEAT_WEIGHT_RELEASED = 1e-1
# COM weight 1000, not the trial's 100: against 29 joint errors at kp 400 the COM task at 100 lost,
# and a G1 rise from another lab drifted 3 cm ahead of its plan at seat-off and tipped forward.
COM_WEIGHT, COM_KP = 1000.0, 100.0
# Pelvis weight 100, not 10: at 10 the G1's pelvis pitched 28 deg forward in the rise of s4_STS1
# rise 2 and was still 20 deg off its plan half a second into the hold (chosen on that rise;
# checked on the other 19 G1 and the 20 CB shared rises: G1 18 -> 19 of 20 stood, CB 20 of 20 as
# before, the COP 1 cm inside the feet on at least 0.96 of every stance).
PELVIS_WEIGHT, PELVIS_KP = 100.0, 200.0
JOINTS_WEIGHT, JOINTS_KP = 1.0, 400.0
CONTACT_TASK_WEIGHT = 1e3  # the contact points' motion tasks (keep still), above every tracking task
CONTACT_KD = 50.0  # 1/s: a sole corner that slips is braked (undamped, a G1 sole slid 11 cm at seat-off)
TORQUE_COST = 1e-3
# The contact corners sit this share of the half length and width out from the sole centre: the
# QP may put the COP no closer to the edge than 10 % of the foot, a margin for the model's error
# (on the G1's 18 cm foot, corners at the edge let it push the COP to the toes and tip over them).
SUPPORT_INSET = 0.8
CORNER = "sts_id_corner"  # prefix of the sole-corner frames added to the URDF
SEAT_POINT = "sts_id_seat"


@dataclass(frozen=True)
class Drives:
    """What the controller knows of each joint's drive, by joint name: armature (kg m^2, reflected
    rotor inertia), viscous damping (N m s/rad) and the torque it may ask for (N m: the drive's
    force range in the planner's MuJoCo model; the URDF's effort limit only for a joint whose drive
    states none)."""

    armature: dict[str, float]
    damping: dict[str, float]
    torque_limit_nm: dict[str, float]


def planner_drives(desc: RobotDescription, mass_model: str, urdf_effort: dict[str, float]) -> Drives:
    """The drives from the planner's MuJoCo model of ``mass_model`` (its structure only: no
    inertial of it is read).

    The torque bound is the drive's, the same range the joint PD's torques are clipped at, not the
    tighter of it and the URDF's effort: the G1's URDF says 35 N m on the waist roll and pitch and
    the ankles, where its drives deliver 50. Held to 35, the controller saturated the waist pitch
    for about half of every s4_STS1 rise, the pelvis pitched up to 0.8 rad off its plan, and whether
    the robot stood came down to whether it came upright again before the run ended (rise 1: the
    rehearsal on the identified model did by 20 ms, the true robot, 3 kg heavier in the torso, was
    30 ms late). With the drives' 50 N m the five rises follow the plan within 0.12 rad and stand."""
    from solvers.robot.planner_model import planner_mj_spec  # noqa: PLC0415

    spec = planner_mj_spec(desc, mass_model)
    armature = {j.name: _first(j.armature) for j in spec.joints if j.name}
    damping = {j.name: _first(j.damping) for j in spec.joints if j.name}
    drive: dict[str, float] = {}

    def within(name: str, lo_hi) -> None:
        lo, hi = float(lo_hi[0]), float(lo_hi[1])
        if name in urdf_effort and hi > lo:  # an empty range is "not limited" (limited="auto")
            drive[name] = min(drive.get(name, np.inf), abs(lo), abs(hi))

    # The drive's bound is the actuator's force range (the CB) or the joint's (the G1's MJCF),
    # the tighter where both are given (as the simulation applies them).
    for act in spec.actuators:
        within(act.target, act.forcerange)
    for joint in spec.joints:
        if joint.name:
            within(joint.name, joint.actfrcrange)
    limits = {name: drive.get(name, effort) for name, effort in urdf_effort.items()}
    return Drives(armature, damping, limits)


def _first(value) -> float:
    """A spec attribute as a number (MuJoCo 4 keeps damping as an array: its linear term first)."""
    return float(np.ravel(value)[0])


def controller_urdf(desc: RobotDescription, mass_model: str) -> str:
    """The plan's URDF without shapes, with the contact frames the QP needs: four corners per sole
    and the seat point under the pelvis (massless fixed frames)."""
    from solvers.robot.urdf_spec import kinematic_urdf, urdf_with_extra_frames  # noqa: PLC0415

    hl, hw = SUPPORT_INSET * desc.foot_length_m / 2, SUPPORT_INSET * desc.foot_width_m / 2
    frames: dict[str, tuple[str, tuple[float, float, float]]] = {}
    for side, sole in enumerate(desc.sole_frames):
        for c, (dx, dy) in enumerate(((hl, hw), (hl, -hw), (-hl, -hw), (-hl, hw))):
            frames[f"{CORNER}_{side}_{c}"] = (sole, (dx, dy, 0.0))
    frames[SEAT_POINT] = (desc.root_link, tuple(float(v) for v in desc.seat_contact_centre))
    return urdf_with_extra_frames(kinematic_urdf(desc.urdf_text(mass_model)), frames)


class WholeBodyController:
    """One QP per control step: joint torques (by name) for a measured or estimated state."""

    def __init__(self, desc: RobotDescription, mass_model: str, dt: float, planned_seat_off_s: float,
                 gain_scale: float = 1.0, joint_names: list[str] | None = None):
        import placo  # noqa: PLC0415

        self.desc = desc
        self.mass_model = mass_model
        text = controller_urdf(desc, mass_model)
        directory = desc.urdf_for(mass_model).parent
        self.robot = placo.RobotWrapper(str(directory), placo.Flags.ignore_collisions, text)
        model = self.robot.model
        self.joint_names = list(self.robot.joint_names())
        self.v_idx = np.array([model.joints[model.getJointId(j)].idx_v for j in self.joint_names])
        self.q_idx = np.array([model.joints[model.getJointId(j)].idx_q for j in self.joint_names])
        effort = {j: float(model.effortLimit[i]) for j, i in zip(self.joint_names, self.v_idx)}
        self.drives = planner_drives(desc, mass_model, effort)
        for j in self.joint_names:
            arm = self.drives.armature.get(j, 0.0)
            if arm > 0:
                self.robot.set_rotor_inertia(j, arm)
            self.robot.set_torque_limit(j, self.drives.torque_limit_nm[j])
        self.damping = np.array([self.drives.damping.get(j, 0.0) for j in self.joint_names])
        self.torque_limit_nm = np.array([self.drives.torque_limit_nm[j] for j in self.joint_names])
        self.dt = float(dt)
        self.seat_release_end_s = float(planned_seat_off_s)
        self.seat_release_start_s = self.seat_release_end_s - SEAT_RELEASE_S
        self.gain_scale = float(gain_scale)
        self.tracked = list(joint_names) if joint_names is not None else list(self.joint_names)
        self._solver = None
        self.failures = 0
        self._last_tau = np.zeros(len(self.joint_names))

    # ------------------------------------------------------------------ model facts (for tests)
    def total_mass_kg(self) -> float:
        return float(self.robot.total_mass())

    # ------------------------------------------------------------------ QP
    def start(self, q: np.ndarray, qd: np.ndarray, hold_joints: dict[str, float]) -> None:
        """Build the QP at the measured start: contacts where the corners and the seat point are now."""
        import placo  # noqa: PLC0415

        self.robot.state.q = q.copy()
        self.robot.state.qd = qd.copy()
        self.robot.update_kinematics()
        solver = placo.DynamicsSolver(self.robot)
        solver.dt = self.dt
        solver.mask_fbase(False)
        solver.enable_torque_limits(True)
        solver.torque_cost = TORQUE_COST
        self._contacts = []
        for name in self.robot.frame_names():
            if name.startswith(CORNER):
                self._contacts.append(self._point_contact(solver, name, FOOT_FRICTION))
        self._seat_task, self._seat = self._point_contact(solver, SEAT_POINT, SEAT_FRICTION)
        self._seat.weight_forces = SEAT_WEIGHT_HELD
        s = self.gain_scale
        self.com_task = solver.add_com_task(self.robot.com_world())
        self.com_task.configure("com", "soft", COM_WEIGHT)
        self._gains(self.com_task, COM_KP * s)
        self.pelvis_task = solver.add_orientation_task(self.desc.root_link,
                                                       self.robot.get_T_world_frame(self.desc.root_link)[:3, :3])
        self.pelvis_task.configure("pelvis", "soft", PELVIS_WEIGHT)
        self._gains(self.pelvis_task, PELVIS_KP * s)
        self.joints_task = solver.add_joints_task()
        self.joints_task.configure("joints", "soft", JOINTS_WEIGHT)
        self._gains(self.joints_task, JOINTS_KP * s)
        self._hold = dict(hold_joints)
        self._solver = solver
        self._seat_on = True

    @staticmethod
    def _gains(task, kp: float) -> None:
        task.kp = kp
        task.kd = 2.0 * np.sqrt(kp)

    def _point_contact(self, solver, frame: str, mu: float):
        task = solver.add_position_task(frame, self.robot.get_T_world_frame(frame)[:3, 3].copy())
        task.configure(frame, "soft", CONTACT_TASK_WEIGHT)
        # Keep the contact point still: its velocity damped to zero, never pulled back to where it
        # started (an estimated base drifts, and a position pull would fight the estimate).
        task.kp = 0.0
        task.kd = CONTACT_KD
        contact = solver.add_point_contact(task)
        contact.unilateral = True
        contact.mu = mu
        return task, contact

    def torques(self, q: np.ndarray, qd: np.ndarray, t: float, ref: ReferenceSample) -> np.ndarray:
        """Joint torques (N m, by ``joint_names``) for state ``q`` (pinocchio, xyzw base) and ``qd``
        (base velocity in the base frame) at simulation time ``t``, tracking ``ref`` (by
        ``tracked``). On a failed QP, the last torques again."""
        robot = self.robot
        robot.state.q = q
        robot.state.qd = qd
        robot.update_kinematics()
        self._seat_schedule(t)
        self.com_task.target_world = ref.com
        self.com_task.dtarget_world = ref.com_vel
        self.com_task.ddtarget_world = ref.com_acc
        self.pelvis_task.R_world_frame = ref.pelvis_rot
        self.pelvis_task.omega_world = ref.pelvis_omega
        self.pelvis_task.domega_world = ref.pelvis_domega
        targets = dict(self._hold)
        targets.update({n: float(v) for n, v in zip(self.tracked, ref.q)})
        velocities = {n: 0.0 for n in self._hold}
        velocities.update({n: float(v) for n, v in zip(self.tracked, ref.qd)})
        self.joints_task.set_joints(targets)
        self.joints_task.set_joints_velocities(velocities)
        try:
            result = self._solver.solve(False)
            ok = bool(result.success)
        except RuntimeError as exc:  # placo raises QPError as RuntimeError
            log.debug("id QP failed at %.3f s: %s", t, exc)
            ok = False
        if not ok:
            self.failures += 1
            return self._last_tau.copy()
        tau = np.asarray(result.tau)[self.v_idx]
        # The drives' viscous damping is known: compensate it.
        tau = tau + self.damping * qd[self.v_idx]
        self._last_tau = tau
        return tau

    def _seat_schedule(self, t: float) -> None:
        if not self._seat_on:
            return
        if t >= self.seat_release_end_s:
            self._solver.remove_contact(self._seat)
            self._solver.remove_task(self._seat_task)
            self._seat_on = False
            return
        if t > self.seat_release_start_s:
            u = (t - self.seat_release_start_s) / SEAT_RELEASE_S
            # Geometric ramp: the penalty spans six decades.
            self._seat.weight_forces = SEAT_WEIGHT_HELD * (SEAT_WEIGHT_RELEASED / SEAT_WEIGHT_HELD) ** u
