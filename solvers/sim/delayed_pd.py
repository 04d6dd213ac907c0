"""The joint PD on delayed, noisy measurements, with the ankle drives limited to what the soles
carry (``solvers.sim.sole_limit``): the position actuators' law evaluated in Python, one
``mj_step`` at a time. With no delay, no noise and no sole limit (``SimSettings.delay_ms``,
``noise``, ``sole_limited_ankles``), MuJoCo's position actuators do the PD inside ``rollout``.

Units: SI (rad, rad/s, s); torques are buffered in angle units (torque / kp).
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from solvers.errors import InputError
from solvers.settings import SimSettings
from solvers.sim.mujoco_log import route_mujoco_log
from solvers.sim.sole_limit import FOOT_FORCE_NOISE_STD_N, SoleClamp, SoleLimit

route_mujoco_log()  # wherever MuJoCo is loaded: its warnings to logging, no MUJOCO_LOG.TXT

# Measurement noise at SimSettings.noise = 1: a good encoder behind a gearbox, and a filtered
# velocity estimate (raw differences of that encoder at 500 Hz would be ~35x noisier).
ENCODER_NOISE_STD_RAD = 1e-3
VELOCITY_NOISE_STD_RADPS = 2e-2


@dataclass
class FeedbackPD:
    """The position actuators' PD law evaluated in Python on delayed, noisy measurements.

    Step k applies the torque ``kp (u - q~) - kv q~'`` computed ``delay`` earlier, where ``u`` is the
    ideal path's (clamped) command and ``q~``, ``q~'`` the measured angle and velocity plus noise.
    A delay that is not a whole number of steps blends the two neighbouring buffered torques
    linearly, each within the actuator's force range first, so that a saturated history blends like
    the torque itself.

    The torque is delivered through the position actuators themselves, with the control chosen so
    that their force ``kp (ctrl - q) - kv q'`` equals it. Driving torque motors instead is unstable
    at the 2 ms step: kv dt / I is about 8 on a foot barely loaded while seated. This way MuJoCo's
    implicit integration of the actuator damping still acts, as on the ideal path, adding
    ``-kv (q'_next - q')``, a term that vanishes with the step. With no delay and no noise this is the
    ideal path up to rounding.
    """

    ratio: np.ndarray  # (nu,) kv / kp, s
    qpos_adr: np.ndarray  # (nu,) qpos address of each actuator's joint
    dof_adr: np.ndarray  # (nu,) qvel address of each actuator's joint
    ctrl: np.ndarray  # (N, nu) command angle per step, clamped to the actuator's ctrlrange
    q_noise: np.ndarray  # (N, nu) rad
    v_noise: np.ndarray  # (N, nu) rad/s
    delay_steps: int
    delay_frac: float
    # Ring buffer of computed torques in angle units, torque / kp = u - q~ - (kv/kp) q~', before
    # the force limit (MuJoCo applies it, and then also drops the implicit damping, as it does on
    # the ideal path).
    offsets: np.ndarray  # (delay_steps + 2, nu) rad
    offset_lo: np.ndarray  # (nu,) force range / kp, rad (-inf: unlimited)
    offset_hi: np.ndarray  # (nu,)
    kp: np.ndarray  # (nu,) N m/rad
    sole: SoleLimit | None = None  # the drives the soles limit (None: none)
    force_noise: np.ndarray | None = None  # (N, drives) N, on the sole forces the limit reads
    noisy: bool = True  # False: q_noise and v_noise are all 0

    def offset(self, k: int, q: np.ndarray, v: np.ndarray, damping: np.ndarray, out: np.ndarray,
               sole: SoleClamp | None) -> None:
        """Into ``out`` (nu,): the torque (angle units) computed at step ``k`` from the joints' angles
        ``q`` and velocities ``v`` (nu,) as measured (``damping``: ``ratio * v``), within what the
        soles carry as measured then (``sole``: the limit bound to the data ``q`` and ``v`` are of)."""
        if self.noisy:
            np.subtract(self.ctrl[k], q + self.q_noise[k], out=out)
            out -= self.ratio * (v + self.v_noise[k])
        else:
            # Noise 0: the same sums without adding the zeros, which changes no value (a zero's sign).
            np.subtract(self.ctrl[k], q, out=out)
            out -= damping
        if sole is not None:
            sole.clamp(out, None if self.force_noise is None else
                       self.force_noise[min(k, self.force_noise.shape[0] - 1)])

    def blend(self, newer: np.ndarray, older: np.ndarray) -> np.ndarray:
        f = self.delay_frac
        lo, hi = self.offset_lo, self.offset_hi
        limited = (1.0 - f) * np.clip(newer, lo, hi) + f * np.clip(older, lo, hi)
        # Saturated on both: pass the unlimited blend so MuJoCo sees (and treats) a saturated torque.
        at_limit = (limited <= lo) | (limited >= hi)
        return np.where(at_limit, (1.0 - f) * newer + f * older, limited)


def feedback_pd(model: mujoco.MjModel, data: mujoco.MjData, settings: SimSettings,
                ctrl: np.ndarray, sole: SoleLimit | None = None) -> FeedbackPD | None:
    """The PD on delayed, noisy measurements for ``settings``, its ankles limited by ``sole``; None
    when delay and noise are both 0 and there is no sole limit: MuJoCo's position actuators then do
    the PD inside ``rollout``, exactly and fast.

    Call after ``apply_gains`` (it reads the scaled kp and kv) with ``data`` settled at t = 0.
    """
    if settings.delay_ms == 0 and settings.noise == 0 and sole is None:
        return None
    trn = model.actuator_trnid[:, 0]
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    limited = model.actuator_ctrllimited.astype(bool)
    kp = -model.actuator_biasprm[:, 1]
    kv = -model.actuator_biasprm[:, 2]
    if np.any(kp <= 0):
        raise InputError("the PD with delay or noise needs kp > 0 on every actuator")
    force_limited = model.actuator_forcelimited.astype(bool)
    rng = np.random.default_rng(int(settings.seed))
    n, nu = ctrl.shape
    delay = settings.delay_ms * 1e-3 / float(model.opt.timestep)
    steps = int(np.floor(delay + 1e-9))
    fb = FeedbackPD(
        ratio=kv / kp, qpos_adr=model.jnt_qposadr[trn].copy(),
        dof_adr=model.jnt_dofadr[trn].copy(), ctrl=np.where(limited, np.clip(ctrl, lo, hi), ctrl),
        q_noise=rng.standard_normal((n, nu)) * (settings.noise * ENCODER_NOISE_STD_RAD),
        v_noise=rng.standard_normal((n, nu)) * (settings.noise * VELOCITY_NOISE_STD_RADPS),
        delay_steps=steps, delay_frac=float(max(0.0, delay - steps)), offsets=np.empty((steps + 2, nu)),
        offset_lo=np.where(force_limited, model.actuator_forcerange[:, 0] / kp, -np.inf),
        offset_hi=np.where(force_limited, model.actuator_forcerange[:, 1] / kp, np.inf), kp=kp, sole=sole,
        force_noise=None if sole is None or settings.noise == 0 else
        rng.standard_normal((n, len(sole.drives))) * (settings.noise * FOOT_FORCE_NOISE_STD_N),
        noisy=settings.noise != 0)
    # Torques "computed" before t = 0 are those of the settled state, without noise.
    q, v = data.qpos[fb.qpos_adr], data.qvel[fb.dof_adr]
    first = fb.ctrl[0] - q - fb.ratio * v
    if sole is not None:
        sole.clamp(data, first, kp)
    fb.offsets[:] = first
    return fb


def step_feedback(model: mujoco.MjModel, data: mujoco.MjData, fb: FeedbackPD, k0: int, k1: int,
                   states: np.ndarray, sens: np.ndarray, state_spec: int) -> None:
    """Steps k0..k1-1 one ``mj_step`` at a time, recording what ``rollout`` records: the state
    after each step and the sensors evaluated at its start. The model's ctrl limits must be off
    (the control carries the measured state's offset; the command itself is clamped already).

    Python runs every step, so its work per step is kept to a few numpy calls on views made once."""
    ring = fb.offsets
    size = ring.shape[0]
    d, f = fb.delay_steps, fb.delay_frac
    qpos, qvel, ctrl, sensordata = data.qpos, data.qvel, data.ctrl, data.sensordata
    q_at, v_at = _contiguous(fb.qpos_adr), _contiguous(fb.dof_adr)
    # Consecutive addresses (the actuated joints in order): q and v are views, read before each step.
    views = isinstance(q_at, slice) and isinstance(v_at, slice)
    q, v = qpos[q_at], qvel[v_at]
    ratio = fb.ratio
    sole = None if fb.sole is None else fb.sole.bind(data, fb.kp)
    damping = np.empty(ctrl.shape)
    step, get_state = mujoco.mj_step, mujoco.mj_getState
    for k in range(k0, k1):
        if not views:
            q, v = qpos[q_at], qvel[v_at]
        np.multiply(ratio, v, out=damping)
        fb.offset(k, q, v, damping, ring[k % size], sole)
        applied = ring[(k - d) % size] if f == 0.0 else fb.blend(ring[(k - d) % size], ring[(k - d - 1) % size])
        # kp (ctrl - q) - kv q' = kp * applied
        np.add(q, damping, out=ctrl)
        ctrl += applied
        step(model, data)
        get_state(model, data, states[k], state_spec)
        sens[k] = sensordata


def _contiguous(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice when it is a run of consecutive addresses (a view, no gather), else itself."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index
