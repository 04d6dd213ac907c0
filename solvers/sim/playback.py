"""MuJoCo playback of a retargeted trajectory on the *true* robot (paper section IV).

The scene holds the true robot (MJCF), a chair at the alignment's seat and the floor. The robot
starts seated in the trajectory's first frame, is settled with its contacts at rest, and then joint
PD (the MJCF's position actuators, kp per joint, kv = 0.08 kp) tracks the trajectory at the clip's
own timing. The ankle drives saturate at the torque the loaded sole under them carries
(``solvers.sim.sole_limit``; ``SimSettings.sole_limited_ankles``), as a foot force sensor would
let them. There is no balance controller, no weld and no force on the base: the claim under test
is that kinematic planning with the COM as a hard constraint is enough.

Speed: the plain PD's stepping loop runs inside MuJoCo (``mujoco.rollout``) on precomputed,
interpolated controls (the sole limit, a delay or noise step it from Python, about half as fast),
in chunks so that progress and cancellation are checked between chunks. Everything per step is
recorded by MuJoCo sensors (subtree COM, sole force/torque, sole frames, seat touch, floor
contacts of non-foot bodies) into numpy buffers; COP, margins and the FK-based COM estimates are
computed after the run, vectorised.

This module is the loop and its entry points (``simulate``, ``held_feet_fall``). The scene is
``solvers.sim.scene``, the commands and the controller ``solvers.sim.controller``, what the run
amounts to ``solvers.sim.analysis`` (the ``SimResult`` itself is ``solvers.sim.outcome``'s).

Frames: world (Z up, X forward, origin on the floor between the ankles). Units: SI.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

import mujoco
import numpy as np
from mujoco import rollout

from solvers.errors import InputError
from solvers.robot.description import RobotDescription
from solvers.settings import SimSettings
from solvers.sim.analysis import analyse, detect_fall
from solvers.sim.controller import JointTargets, joint_targets, seated_qpos, settle, start_controller
from solvers.sim.delayed_pd import step_feedback
from solvers.sim.id_playback import actuator_torque_limits, torque_report
from solvers.sim.outcome import AFTER_FALL_S, SimResult
from solvers.sim.scene import Chair, SimScene, apply_gains, build_sim_scene, chair_for, hold_soles
from solvers.trajectory import RobotTrajectory

ProgressFn = Callable[[float, float], None]

CHUNK_S = 0.1  # simulated seconds per rollout call (progress / cancel / fall-check granularity)


def simulate(desc: RobotDescription, trajectory: RobotTrajectory, settings: SimSettings = SimSettings(),
             chair: Chair | None = None, progress: ProgressFn | None = None,
             cancel: threading.Event | None = None, mass_model: str = "true") -> SimResult:
    """Play ``trajectory`` on the true robot under ``settings.controller`` (joint PD by default,
    or "id") and report what happened (``extra``: the controller's torques against their limits).

    ``mass_model`` other than 'true' plays it on the planner's robot of that mass model instead
    (``solvers.robot.planner_model``): the rehearsal a check before the run may make.

    ``chair`` defaults to the chair of the robot's measured sitting posture (fixed or free per
    ``settings.chair_fixed``). ``progress(done_s, total_s)`` is called between chunks with simulated
    seconds; setting ``cancel`` stops the run after the current chunk (the result then has
    ``cancelled=True`` and the traces up to that point).
    """
    run = _play(desc, trajectory, settings, chair, progress, cancel, mass_model=mass_model)
    result = analyse(desc, trajectory, settings, run.scene, run.targets, run.states, run.sens,
                     run.initial_qpos, run.qpos_off, run.fall_idx, run.fall_reason, run.cancelled, run.wall_s)
    figures, torque, limit = controller_figures(run, settings)
    result.extra.update(figures)
    result.torque_time_s, result.torque_over_limit = torque_trace(torque, limit, float(run.scene.model.opt.timestep))
    result.actuator_names = list(figures["torques"])
    return result


# The torque trace a page plots keeps each window's peak (s): a saturated step is never lost.
TORQUE_TRACE_S = 0.01


def torque_trace(torque_nm: np.ndarray, limit_nm: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(times (M,), |torque| / limit (M, nu)) over windows of TORQUE_TRACE_S, each its peak; an
    unlimited drive reads 0."""
    n = torque_nm.shape[0]
    k = max(1, int(round(TORQUE_TRACE_S / dt)))
    m = n // k
    if m == 0:
        return np.zeros(0), np.zeros((0, torque_nm.shape[1]))
    ratio = np.abs(torque_nm[: m * k]) / np.where(np.isfinite(limit_nm) & (limit_nm > 0), limit_nm, np.inf)
    return (np.arange(m) * k + k - 1) * dt, ratio.reshape(m, k, -1).max(axis=1)


def controller_figures(run: _Run, settings: SimSettings) -> tuple[dict, np.ndarray, np.ndarray]:
    """What the controller did, for reports: its name, per actuator the peak torque against the
    actuator's force range and the share of saturated steps, and for ``id`` its base state
    (estimated or perfect) with the estimate's RMS errors and the QP failures; and the torques
    themselves (N, nu) with the limits (nu,), N m."""
    model = run.scene.model
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) for a in range(model.nu)]
    limit = actuator_torque_limits(model)
    n = run.states.shape[0]
    out: dict = {"controller": settings.controller}
    if run.id_loop is not None:
        log_ = run.id_loop.log
        torque = log_.torque_nm[:n]
        out["base_state"] = "perfect" if settings.perfect_state else "estimated"
        out["base_position_error_rms_m"] = float(np.sqrt(np.mean(log_.base_pos_error_m[:n] ** 2))) if n else None
        out["base_velocity_error_rms_mps"] = float(np.sqrt(np.mean(log_.base_vel_error_mps[:n] ** 2))) if n else None
        out["qp_failures"] = int(log_.qp_failures)
        out["controller_mass_model"] = settings.controller_mass_model
    else:
        # The PD law at each step's start state on the (clamped) command; the delay is not replayed.
        nq = model.nq
        post = run.states[:, run.qpos_off:run.qpos_off + nq + model.nv]
        start = np.vstack([np.concatenate([run.initial_qpos, np.zeros(model.nv)])[None], post[:-1]]) if n else post
        trn = model.actuator_trnid[:, 0]
        q = start[:, model.jnt_qposadr[trn]]
        v = start[:, nq + model.jnt_dofadr[trn]]
        ctrl = run.targets.ctrl[:n]
        lim_ctrl = model.actuator_ctrllimited.astype(bool)
        ctrl = np.where(lim_ctrl, np.clip(ctrl, model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]), ctrl)
        kp, kv = -model.actuator_biasprm[:, 1], -model.actuator_biasprm[:, 2]
        torque = np.clip(kp * (ctrl - q) - kv * v, -limit, limit)
    out["torques"] = torque_report(names, torque, limit)
    return out, torque, limit


def held_feet_fall(desc: RobotDescription, trajectory: RobotTrajectory, settings: SimSettings,
                   mass_model: str) -> tuple[float | None, str]:
    """The simulation with both soles welded to the floor where they rest after settling: when
    (s on the simulation's clock) and how it first falls, or (None, "").

    Welded, the robot cannot tip or slip, which the balance checks judge; what is left is whether
    the joint PD can follow the planned motion: a fast swing that the PD lags and overshoots puts
    a hand on the floor, weak legs let the pelvis down. Same scene, chair, gains and commands as
    ``simulate``; no traces are analysed. A check before the run, it plays on the planner's own
    robot, ``mass_model`` ('identified' or 'cad', the plan's), never the true one."""
    run = _play(desc, trajectory, settings, None, None, None, hold_feet=True, after_fall_s=0.0,
                mass_model=mass_model)
    if run.fall_idx is None:
        return None, ""
    return run.fall_idx * float(run.scene.model.opt.timestep), run.fall_reason


@dataclass
class _Run:
    """One rollout: its scene and commands, the per-step states and sensors, and the first fall."""

    scene: SimScene
    targets: JointTargets
    states: np.ndarray
    sens: np.ndarray
    initial_qpos: np.ndarray
    qpos_off: int
    fall_idx: int | None
    fall_reason: str
    cancelled: bool
    wall_s: float
    id_loop: Any = None  # the id controller's loop (its log), None under the PD


def _play(desc: RobotDescription, trajectory: RobotTrajectory, settings: SimSettings, chair: Chair | None,
          progress: ProgressFn | None, cancel: threading.Event | None, hold_feet: bool = False,
          after_fall_s: float = AFTER_FALL_S, mass_model: str = "true") -> _Run:
    """Settle, then roll the PD (or, with ``settings.controller == "id"``, the whole-body inverse
    dynamics of ``solvers.sim.id_playback``) out over the trajectory in chunks, stopping
    ``after_fall_s`` after the first fall, on the robot of ``mass_model`` (``scene.robot_model``)."""
    trajectory.validate()  # MuJoCo segfaults on NaN joints or a zero quaternion
    if trajectory.n_frames < 2:
        raise InputError("the trajectory needs at least two frames to simulate")
    # The buffers are sized from the delay, the clock from the time scale: within their rules.
    settings.validate()
    if chair is None:
        chair = chair_for(desc, trajectory, settings)
    scene = build_sim_scene(desc, chair, hold_feet, mass_model)
    model = scene.model
    apply_gains(model, settings)
    data = mujoco.MjData(model)
    dt = float(model.opt.timestep)

    qpos0 = seated_qpos(model, scene, trajectory)
    tg = joint_targets(model, trajectory, qpos0, float(settings.playback_time_scale), float(settings.hold_s))
    settle(model, data, scene, qpos0, tg.qref[0])
    hold_soles(model, data, scene)

    n = tg.ctrl.shape[0]
    state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    nstate = mujoco.mj_stateSize(model, state_spec)
    qpos_off = mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_TIME)
    states = np.empty((n, nstate))
    sens = np.empty((n, model.nsensordata))
    state = np.empty(nstate)
    mujoco.mj_getState(model, data, state, state_spec)
    initial_qpos = data.qpos.copy()
    id_loop, feedback = start_controller(desc, model, data, scene, trajectory, settings, tg.ctrl)
    floor_cols = [scene.sensor[f"floor_touch_{b}"].start for b in scene.floor_contact_bodies]
    r = scene.root_qpos
    chunk = max(1, int(round(CHUNK_S / dt)))
    total_s = n * dt

    done = 0
    fall_idx: int | None = None
    fall_reason = ""
    cancelled = False
    stop_at = n
    t_wall = time.perf_counter()
    while done < stop_at:
        if cancel is not None and cancel.is_set():
            cancelled = True
            break
        k1 = min(done + chunk, stop_at)
        if id_loop is not None:
            id_loop.step(model, data, done, k1, states, sens, state_spec)
        elif feedback is None:
            st, sd = states[done:k1][None], sens[done:k1][None]
            rollout.rollout(model, data, state[None], tg.ctrl[done:k1][None], state=st, sensordata=sd,
                            initial_warmstart=data.qacc_warmstart[None].copy())
            state = states[k1 - 1].copy()
        else:
            step_feedback(model, data, feedback, done, k1, states, sens, state_spec)
        if fall_idx is None:
            fall_idx, fall_reason = detect_fall(states[done:k1, qpos_off + r:qpos_off + r + 7],
                                                sens[done:k1][:, floor_cols], scene.floor_contact_bodies,
                                                chair.seat_height_m)
            if fall_idx is not None:
                fall_idx += done
                stop_at = min(n, fall_idx + int(round(after_fall_s / dt)))
        done = k1
        if progress is not None:
            progress(done * dt, total_s)
    wall = time.perf_counter() - t_wall
    return _Run(scene, tg, states[:done], sens[:done], initial_qpos, qpos_off, fall_idx, fall_reason,
                cancelled, wall, id_loop)

