"""What a playback's recorded steps amount to, computed after the run and vectorised over samples:
foot and combined COPs, the COP's margin inside the loaded feet, seat-off, falls, the standing
checks, the COM the robot would estimate by forward kinematics, and the ``SimResult``.

Frames: world (Z up, X forward, origin on the floor between the ankles). Units: SI.
"""
from __future__ import annotations

import logging

import mujoco
import numpy as np
import pinocchio as pin

from solvers.constants import GRAVITY_M_S2
from solvers.geometry import signed_distance_inside
from solvers.quat import quat_wxyz_to_matrix, tilt_from_vertical_rad, wxyz_to_xyzw
from solvers.robot.kinematics import pin_model_from_urdf_string
from solvers.robot.description import RobotDescription
from solvers.robot.joint_map import JointMap
from solvers.settings import IKSettings, SimSettings
from solvers.sim.controller import JointTargets
from solvers.sim.outcome import FALL_TILT_RAD, EndOfRunCom, SimResult
from solvers.sim.scene import SimScene
from solvers.trajectory import RobotTrajectory

log = logging.getLogger(__name__)

FK_SAMPLE_S = 0.01  # FK COM estimates are evaluated at 100 Hz and interpolated to the step rate
SEAT_OFF_FORCE_N = 5.0  # chair normal force below which the seat counts as unloaded
SEAT_OFF_HOLD_S = 0.2  # the seat must stay unloaded this long for seat-off
FOOT_LOADED_FRACTION = 0.05  # a foot carries at least this share of body weight to count in the polygon
# Standing: pelvis tilt within this of the plan's final pelvis tilt. Relative, because a plan may
# end with the pelvis pitched (a person standing with a forward lean).
STAND_TILT_TOL_RAD = 0.3
STAND_COM_HEIGHT_TOL_M = 0.10  # standing: COM within this of the planned final COM height
STAND_COM_SPEED_MPS = 0.15  # balanced: horizontal COM speed below this at the end
STAND_WINDOW_S = 0.5  # the end-of-run window the standing checks look at
# Standing quality: the COP counts as well inside when this far inside the loaded feet's polygon,
# over the stance from the simulated seat-off plus the IK's (default) seat release to the end.
COP_INSIDE_MARGIN_M = 0.01
STANCE_AFTER_SEAT_OFF_S = IKSettings().seat_release_s
MARGIN_SAMPLE_S = 0.01  # margins are evaluated at 100 Hz (a Python loop per sample)


def foot_cops(force_site: np.ndarray, torque_site: np.ndarray, site_pos: np.ndarray,
              site_quat: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-foot COP (N,3) on the sole plane and normal force (N,) from a sole F/T sensor.

    The sensor sits at the sole surface centre, so the contact's centre of pressure in the site
    frame is (-tau_y/f_z, tau_x/f_z, 0); the ratio is independent of the sensor's sign convention.
    """
    fz = force_site[:, 2]
    safe = np.where(np.abs(fz) > 1e-6, fz, np.nan)
    p_local = np.stack([-torque_site[:, 1] / safe, torque_site[:, 0] / safe, np.zeros_like(fz)], -1)
    rot = quat_wxyz_to_matrix(site_quat)
    cop = site_pos + np.einsum("nij,nj->ni", rot, p_local)
    # MuJoCo reports the force the parent exerts on the sole's side with the child-to-parent sign,
    # so the floor's push shows up as negative site-z; the world normal force is its magnitude.
    f_world = np.einsum("nij,nj->ni", rot, force_site)
    return cop, np.abs(f_world[:, 2])


def support_margins(desc: RobotDescription, point_xy: np.ndarray, sole_pos: np.ndarray,
                    sole_quat: np.ndarray, loaded: np.ndarray) -> np.ndarray:
    """(N,) signed distance of ``point_xy`` (N,2) inside the polygon of the loaded feet.

    ``sole_pos`` (N,2,3), ``sole_quat`` (N,2,4) wxyz, ``loaded`` (N,2) bool. NaN where no foot is
    loaded or the point is NaN.
    """
    n = point_xy.shape[0]
    out = np.full(n, np.nan)
    hl, hw = desc.foot_length_m / 2, desc.foot_width_m / 2
    corners = np.array([[hl, hw], [hl, -hw], [-hl, -hw], [-hl, hw]])
    yaw = np.arctan2(2 * (sole_quat[..., 0] * sole_quat[..., 3] + sole_quat[..., 1] * sole_quat[..., 2]),
                     1 - 2 * (sole_quat[..., 2] ** 2 + sole_quat[..., 3] ** 2))  # (N,2)
    for i in range(n):
        if not np.all(np.isfinite(point_xy[i])) or not loaded[i].any():
            continue
        feet = np.flatnonzero(loaded[i])
        if len(feet) == 2:
            poly = desc.support_polygon(sole_pos[i], yaw[i])
        else:
            f = feet[0]
            c, s = np.cos(yaw[i, f]), np.sin(yaw[i, f])
            poly = sole_pos[i, f, :2] + corners @ np.array([[c, s], [-s, c]])
        out[i] = signed_distance_inside(poly, point_xy[i])
    return out


def _fk_com(urdf_path, mj_model: mujoco.MjModel, qpos: np.ndarray, every: int = 1) -> np.ndarray:
    """COM (N,3) by pinocchio forward kinematics of MuJoCo qpos samples (N,nq) with a URDF's masses.

    Evaluated on every ``every``-th sample (and the last) and linearly interpolated in between:
    the estimate is smooth at the trajectory rate, and pinocchio per 2 ms step is wasted time.
    """
    model = pin_model_from_urdf_string(urdf_path.read_text())
    data = model.createData()
    jmap = JointMap.build(model, mj_model)
    n = qpos.shape[0]
    idx = np.unique(np.concatenate([np.arange(0, n, max(1, every)), [n - 1]]))
    q = np.tile(pin.neutral(model), (idx.size, 1))
    r = jmap.mj_root_qpos
    q[:, 0:3] = qpos[idx, r:r + 3]
    q[:, 3:7] = wxyz_to_xyzw(qpos[idx, r + 3:r + 7])
    q[:, jmap.pin_q_idx] = qpos[idx][:, jmap.mj_qpos_idx]
    sampled = np.array([pin.centerOfMass(model, data, qi, False) for qi in q])
    if idx.size == n:
        return sampled
    return np.stack([np.interp(np.arange(n), idx, sampled[:, k]) for k in range(3)], 1)


def _identified_urdf(desc: RobotDescription):
    path = desc.identified_urdf_path
    if path.exists():
        return path, "identified"
    log.warning("no identified model at %s yet; the 'identified' FK COM uses the CAD model", path)
    return desc.urdf_path, "cad"


def _seat_off(time_s: np.ndarray, chair_force: np.ndarray, dt: float) -> float | None:
    """First time the chair force drops below SEAT_OFF_FORCE_N and stays there SEAT_OFF_HOLD_S."""
    unloaded = chair_force < SEAT_OFF_FORCE_N
    need = max(1, int(round(SEAT_OFF_HOLD_S / dt)))
    if unloaded.size < need:
        return None
    # A run of `need` unloaded samples starting at i <=> window sum equals need.
    csum = np.concatenate([[0], np.cumsum(unloaded.astype(int))])
    window = csum[need:] - csum[:-need]
    starts = np.flatnonzero(window == need)
    if starts.size == 0:
        return None
    return float(time_s[starts[0]])


def detect_fall(base_qpos: np.ndarray, floor_contacts: np.ndarray, bodies: tuple[str, ...],
                seat_height_m: float) -> tuple[int | None, str]:
    """First sample (within a chunk) where the base is out of bounds or a non-foot body is on the floor.

    ``base_qpos`` (n,7) root position and wxyz quaternion; the tilt bound is absolute. A base below
    the top of the seat has left the chair and gone down (seated, it rides above the seat by the
    buttock's depth, whatever the chair's height).
    """
    tilt = tilt_from_vertical_rad(base_qpos[:, 3:7])
    bad_tilt = tilt > FALL_TILT_RAD
    bad_height = base_qpos[:, 2] < seat_height_m
    on_floor = floor_contacts > 0.5 if floor_contacts.size else np.zeros((len(tilt), 0), bool)
    bad = bad_tilt | bad_height | on_floor.any(axis=1)
    if not bad.any():
        return None, ""
    i = int(np.argmax(bad))
    if on_floor.shape[1] and on_floor[i].any():
        return i, f"{bodies[int(np.argmax(on_floor[i]))]} touched the floor"
    if bad_tilt[i]:
        return i, f"base tilted {np.degrees(tilt[i]):.0f} deg"
    return i, f"base dropped to {base_qpos[i, 2]:.2f} m"


def analyse(desc: RobotDescription, traj: RobotTrajectory, settings: SimSettings, scene: SimScene,
            tg: JointTargets, states: np.ndarray, sens: np.ndarray, initial_qpos: np.ndarray,
            qpos_off: int, fall_idx: int | None, fall_reason: str, cancelled: bool, wall: float
            ) -> SimResult:
    """The ``SimResult`` of one run from its per-step ``states`` (after each step) and ``sens``
    (sensors at each step's start), the first fall found while stepping and the wall time (s)."""
    model = scene.model
    dt = float(model.opt.timestep)
    n = states.shape[0]
    # Sensors of step k are evaluated at time k*dt, before integration; states are after it.
    # Align both on t_k = k*dt: the qpos at t_k is the previous step's post-state.
    time_s = np.arange(n) * dt
    qpos_post = states[:, qpos_off:qpos_off + model.nq]
    qpos = np.vstack([initial_qpos[None], qpos_post[:-1]]) if n else qpos_post
    s = scene.sensor
    com_true = sens[:, s["com"]]
    chair_force = sens[:, s["seat_touch"]][:, 0]
    l, rr = desc.sole_sites
    cops, forces, sole_pos, sole_quat = [], [], [], []
    for site in (l, rr):
        cop, fz = foot_cops(sens[:, s[f"{site}_force"]], sens[:, s[f"{site}_torque"]],
                            sens[:, s[f"{site}_pos"]], sens[:, s[f"{site}_quat"]])
        cops.append(cop)
        forces.append(fz)
        sole_pos.append(sens[:, s[f"{site}_pos"]])
        sole_quat.append(sens[:, s[f"{site}_quat"]])
    foot_force = np.stack(forces, 1)
    weight = scene.robot_mass_kg * GRAVITY_M_S2
    loaded = foot_force > FOOT_LOADED_FRACTION * weight
    wsum = np.where(loaded, foot_force, 0.0)
    tot = wsum.sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cop = (np.nan_to_num(cops[0]) * wsum[:, :1] + np.nan_to_num(cops[1]) * wsum[:, 1:]) / tot[:, None]
    cop[tot <= 0] = np.nan

    # Planned COM and human COM on the sim clock.
    t_traj = (traj.time_s - traj.time_s[0]) * settings.playback_time_scale
    com_planned = np.stack([np.interp(time_s, t_traj, traj.com_planned_m[:, i]) for i in range(3)], 1)
    com_human = None
    if traj.com_human_m is not None:
        com_human = np.stack([np.interp(time_s, t_traj, traj.com_human_m[:, i]) for i in range(3)], 1)

    joint_err = qpos[:, tg.joint_qpos_idx] - np.where(tg.joint_act_idx >= 0,
                                                      tg.qref[:n][:, np.maximum(tg.joint_act_idx, 0)],
                                                      qpos[:, tg.joint_qpos_idx])

    # FK COM estimates after the run, from the recorded joint angles and base pose.
    id_path, id_name = _identified_urdf(desc)
    every = max(1, int(round(FK_SAMPLE_S / dt)))
    com_fk_cad = _fk_com(desc.urdf_path, model, qpos, every) if n else np.zeros((0, 3))
    com_fk_id = ((com_fk_cad.copy() if id_name == "cad" else _fk_com(id_path, model, qpos, every))
                 if n else np.zeros((0, 3)))

    seat_off = _seat_off(time_s, chair_force, dt) if n else None
    fell = fall_idx is not None
    end = fall_idx if fell else n
    # Margin of the COP inside the support polygon, sampled at ~100 Hz after seat-off.
    margin = np.full(n, np.nan)
    min_margin = None
    idx = np.zeros(0, int)
    if seat_off is not None:
        i0 = int(round(seat_off / dt))
        idx = np.arange(i0, end, max(1, int(round(MARGIN_SAMPLE_S / dt))))
        if idx.size:
            margin[idx] = support_margins(desc, cop[idx, :2], np.stack(sole_pos, 1)[idx],
                                          np.stack(sole_quat, 1)[idx], loaded[idx])
            finite = margin[idx][np.isfinite(margin[idx])]
            # A fall after seat-off with no loaded foot is as bad as it gets: report it as -inf -> None.
            min_margin = float(finite.min()) if finite.size else None

    chair_touch = sens[:, s["chair_touch_any"]][:, 0]
    cop_inside = None
    if seat_off is not None and not fell and not cancelled:
        stance_s = seat_off + STANCE_AFTER_SEAT_OFF_S * float(settings.playback_time_scale)
        cop_inside = _cop_inside_fraction(time_s, idx, margin, chair_force, chair_touch, stance_s)

    clip_n = min(end, int(round(tg.clip_s / dt)) + 1)
    err = np.linalg.norm(com_true[:clip_n] - com_planned[:clip_n], axis=1)
    com_track_rms = float(np.sqrt(np.mean(err ** 2))) if err.size else float("nan")
    cop_com_rms = None
    if seat_off is not None:
        i0 = int(round(seat_off / dt))
        d = cop[i0:end, :2] - com_true[i0:end, :2]
        d = d[np.all(np.isfinite(d), axis=1)]
        cop_com_rms = float(np.sqrt(np.mean(np.sum(d ** 2, 1)))) if d.size else None

    not_standing = "fell" if fell else "cancelled" if cancelled else (
        _standing_at_end(desc, scene, traj, time_s, qpos, com_true, chair_force,
                         chair_touch, sole_pos, sole_quat,
                         foot_force, weight, dt) if n == tg.ctrl.shape[0] else "run incomplete")
    stood = not_standing == ""
    end_com = end_of_run_com(desc, com_true, np.stack(sole_pos, 1), np.stack(sole_quat, 1), dt) \
        if not stood and not fell and not cancelled else None

    # Ghost replay at the trajectory rate, continued through the hold.
    rate_dt = float(np.median(np.diff(t_traj)))
    rep_t = np.arange(0.0, n * dt - 1e-9, rate_dt) if n else np.zeros(0)
    rep_i = np.clip(np.round(rep_t / dt).astype(int), 0, max(n - 1, 0))
    rr_ = scene.root_qpos
    duration = n * dt
    return SimResult(
        joint_names=list(traj.joint_names), time_s=time_s, com_true_m=com_true,
        com_fk_identified_m=com_fk_id, com_fk_cad_m=com_fk_cad, com_planned_m=com_planned, cop_m=cop,
        chair_force_n=chair_force, foot_force_n=foot_force, joint_error_rad=joint_err, margin_m=margin,
        replay_time_s=rep_t, replay_joints_rad=qpos[rep_i][:, tg.joint_qpos_idx] if n else np.zeros((0, len(traj.joint_names))),
        replay_base_pos_m=qpos[rep_i, rr_:rr_ + 3] if n else np.zeros((0, 3)),
        replay_base_quat_wxyz=qpos[rep_i, rr_ + 3:rr_ + 7] if n else np.zeros((0, 4)),
        stood_up=bool(stood), fell=fell, fall_reason=fall_reason,
        fall_s=float(fall_idx * dt) if fell else None, seat_off_s=seat_off,
        planned_seat_off_s=float(traj.seat_off_s) * settings.playback_time_scale, min_margin_m=min_margin,
        com_track_rms_m=com_track_rms, cop_com_rms_m=cop_com_rms,
        realtime_factor=float(duration / wall) if wall > 0 else float("inf"), duration_s=duration,
        wall_s=wall, identified_model=id_name, cancelled=cancelled, com_human_m=com_human,
        cop_inside_1cm_fraction=cop_inside, end_com=end_com,
        extra={"not_standing_reason": not_standing, "delay_ms": float(settings.delay_ms),
               # Share of the last STAND_WINDOW_S with both feet loaded (below 1: the soles chatter).
               "both_feet_down_share_end": both_feet_down_share(loaded, dt),
               "noise": float(settings.noise), "seed": int(settings.seed)},
    )


def _cop_inside_fraction(time_s: np.ndarray, idx: np.ndarray, margin: np.ndarray, chair_force: np.ndarray,
                         chair_touch: np.ndarray, start_s: float) -> float | None:
    """Share of the margin samples ``idx`` from ``start_s`` on, while the chair carries nothing, with
    the COP at least COP_INSIDE_MARGIN_M inside the loaded feet (no loaded foot counts as outside)."""
    feet_carry = (chair_force[idx] < SEAT_OFF_FORCE_N) & (chair_touch[idx] < 0.5)
    sel = idx[(time_s[idx] >= start_s - 1e-9) & feet_carry]
    if sel.size == 0:
        return None
    m = margin[sel]
    return float(np.mean(np.isfinite(m) & (m >= COP_INSIDE_MARGIN_M)))


def _standing_at_end(desc: RobotDescription, scene: SimScene, traj: RobotTrajectory, time_s: np.ndarray,
                     qpos: np.ndarray, com: np.ndarray, chair_force: np.ndarray, chair_touch: np.ndarray,
                     sole_pos: list, sole_quat: list, foot_force: np.ndarray, weight_n: float,
                     dt: float) -> str:
    """Which standing checks fail over the last STAND_WINDOW_S ("" = standing and balanced): off the
    seat, upright, COM high and still, both feet loaded, the COM's ground projection inside the feet.

    A foot counts as loaded when it carries FOOT_LOADED_FRACTION of the weight on average over the
    window (``feet_loaded_at_end``), not at the last step alone: under a PD loop near its delay limit
    (gain 1.5, 5 ms on the CB) a standing robot's soles chatter, both down on 46-100 % of the last
    0.5 s, and the last 2 ms step alone made its verdict a coin toss of the chatter's phase."""
    w = end_window_steps(dt)
    if len(time_s) < w:
        return "run too short"
    sl = slice(-w, None)
    r = scene.root_qpos
    off_seat = bool(np.all(chair_force[sl] < SEAT_OFF_FORCE_N)) and not bool(np.any(chair_touch[sl] > 0.5))
    plan_tilt = float(tilt_from_vertical_rad(traj.base_quat_wxyz[-1:])[0])
    upright = bool(np.all(np.abs(tilt_from_vertical_rad(qpos[sl, r + 3:r + 7]) - plan_tilt) < STAND_TILT_TOL_RAD))
    high = bool(abs(com[-1, 2] - traj.com_planned_m[-1, 2]) < STAND_COM_HEIGHT_TOL_M)
    speed = np.linalg.norm(com[-1, :2] - com[-w, :2]) / (w * dt)
    still = bool(speed < STAND_COM_SPEED_MPS)
    loaded_end = feet_loaded_at_end(foot_force, weight_n, w)
    feet = bool(np.all(loaded_end))
    m = support_margins(desc, com[-1:, :2], np.stack(sole_pos, 1)[-1:], np.stack(sole_quat, 1)[-1:],
                        loaded_end[None])
    inside = bool(np.isfinite(m[0]) and m[0] > 0)
    failed = [name for name, ok in (("still on or leaning on the chair", off_seat), ("pelvis not upright", upright),
                                    ("COM too low", high), ("COM still moving", still),
                                    ("a foot unloaded", feet), ("COM outside the feet", inside)) if not ok]
    return ", ".join(failed)


def end_window_steps(dt: float) -> int:
    """The steps of the last STAND_WINDOW_S of a run at step ``dt``, at least 2."""
    return max(2, int(round(STAND_WINDOW_S / dt)))


def both_feet_down_share(loaded: np.ndarray, dt: float) -> float | None:
    """Share of the last STAND_WINDOW_S steps with both feet loaded (None: a run too short)."""
    w = end_window_steps(dt)
    return float(np.mean(np.all(loaded[-w:], axis=1))) if loaded.shape[0] >= w else None


def feet_loaded_at_end(foot_force_n: np.ndarray, weight_n: float, window: int) -> np.ndarray:
    """(2,) bool: each foot carries at least FOOT_LOADED_FRACTION of ``weight_n`` on average over the
    last ``window`` steps of ``foot_force_n`` (N, 2)."""
    return np.nanmean(foot_force_n[-window:], axis=0) > FOOT_LOADED_FRACTION * weight_n


def end_of_run_com(desc: RobotDescription, com: np.ndarray, sole_pos: np.ndarray, sole_quat: np.ndarray,
                   dt: float) -> EndOfRunCom | None:
    """``com`` (N,3), ``sole_pos`` (N,2,3), ``sole_quat`` (N,2,4) wxyz over the run; both feet are
    taken as support (the polygon a standing robot has). None for a run shorter than the window."""
    w = end_window_steps(dt)
    if com.shape[0] < w:
        return None
    ends = [-w, -1]
    m = support_margins(desc, com[ends, :2], sole_pos[ends], sole_quat[ends], np.ones((2, 2), bool))
    if not np.all(np.isfinite(m)):
        return None
    side = ""
    if m[1] < 0:
        # The feet's mean heading: forward along the soles' x axis.
        fwd = quat_wxyz_to_matrix(sole_quat[-1])[:, :2, 0].mean(axis=0)
        fwd /= max(float(np.linalg.norm(fwd)), 1e-9)
        along = float(np.dot(com[-1, :2] - sole_pos[-1, :, :2].mean(axis=0), fwd))
        half = desc.foot_length_m / 2
        side = "behind the heels" if along < -half else "in front of the toes" if along > half else \
            "beside the feet"
    return EndOfRunCom(float(m[1]), float((m[0] - m[1]) / ((w - 1) * dt)), side)
