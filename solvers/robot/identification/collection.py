"""Static data collection: settle the true robot (MuJoCo) in each posture and read its sensors.

The MuJoCo simulation of the *true* robot stands in for the hardware. Beyond the sensors a real
robot has, only the simulator's COM is read, and only for the report (``com_error_vs_truth_m``).
"""
from __future__ import annotations

import dataclasses
import math
import threading
from dataclasses import dataclass
from typing import Callable

import numpy as np

from solvers.errors import InputError
from solvers.robot.description import RobotDescription
from solvers.robot.identification.five_link import (
    JOINTS,
    FiveLinkGeometry,
    chain_pose,
    feet_flat_base_pitch,
    five_link_geometry,
)
from solvers.robot.identification.postures import PostureCommand, foot_scale
from solvers.robot.identification.recording import SensorNoise, StaticRecording

ProgressFn = Callable[[int, int], None]


class IdentificationCancelled(RuntimeError):
    """Raised when the caller's ``cancel`` event is set during data collection."""


# The settled COP must stay this far inside the reference foot at the heel and at the toe, scaled to
# the robot's foot length: a fixed 4 cm would leave a foot shorter than 8 cm no room at all.
COP_MARGIN_M = 0.04
MIN_FOOT_LOAD_N = 100.0  # both feet together; less means the robot is not standing on them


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

    from solvers.sim.scene import robot_model

    model = robot_model(desc)
    if model_hook is not None:
        model_hook(model)
    data = mujoco.MjData(model)
    spec = desc.spec()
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
        half = desc.foot_length_m / 2 - COP_MARGIN_M * foot_scale(desc)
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
