"""Is each joint's PD loop stable under the actuation delay? A linear check on the robot model alone.

An actuation delay (``SimSettings.delay_ms``) puts dead time in every joint's PD loop. A loop whose
link is light for its gains oscillates, and past some delay the oscillation grows instead of dying
out. Neither the balance checks nor the held-feet replay can see it: they do not play the delay on
a foot free to move.

The check is the loop as the simulation steps it, one joint at a time, on the joint's own link:
- the inertia is the diagonal of the joint-space inertia matrix (armature included), that of the
  joint's whole subtree about its axis with the other joints held, as their own PDs hold them;
- each step applies the PD torque computed ``delay`` earlier (a delay between two steps blends
  the two torques, as ``delayed_pd.FeedbackPD`` does), and MuJoCo's implicit integration adds
  ``kv * dt`` to the inertia, which is what keeps a light link stable at small delays;
- the closed loop is linear in (angle, velocity, the buffered torques); its largest eigenvalue
  says whether a disturbance grows, by how much each oscillation cycle, and at what period.

That is exact for a link that moves freely: an arm, a hand. For a leg joint it is the case of a foot
that carries no load. A loaded foot is pressed flat and the contact steadies it, so an unstable leg
loop is a risk, not a certainty, and how big a risk depends on the feet and the loads, which a
linear model of one joint does not have. ``tests/test_pd_stability.py`` compares the per-joint
model with MuJoCo's own linearization of the whole robot standing on both feet
(``mjd_transitionFD``, contacts included). Because no growth figure separates falls from stands,
the check does not refuse a plan: it names every unstable loop in the verdict, before the
simulation, as a warning. How often the robots stand at each delay is measured by
``sts-studio batch --delay-ms`` and ``benchmarks/feasibility_sweep.py --delays``
(docs/results.md holds the figures of a run).

The verdict's check runs on the planner's own model of the robot, the MJCF with the plan's mass
model (``pd_check(..., mass_model)``, ``solvers.robot.planner_model``); with the default 'true'
it describes the simulated robot, as the simulation's own caveat does.
"""
from __future__ import annotations

import math
import threading
from dataclasses import dataclass, replace

import mujoco
import numpy as np

from solvers.robot.description import RobotDescription
from solvers.settings import SimSettings
from solvers.sim.scene import robot_model

# Delays are searched up to this (s) for the margin; beyond it a loop is called stable "past 50 ms".
MAX_DELAY_S = 0.05


@dataclass(frozen=True)
class JointLoop:
    """One joint's PD loop on its own link, as MuJoCo steps it."""

    joint: str
    actuator: str  # the position actuator driving it (``SimSettings.kp_scale`` names these)
    inertia_kgm2: float  # subtree inertia about the axis, armature included
    kp: float  # N m / rad, after the gain scales
    kv: float  # N m s / rad
    damping: float  # N m s / rad, the joint's own (implicit in MuJoCo too)
    timestep_s: float
    carries_sole: bool  # a sole hangs below it: a leg joint, free only when its foot is unloaded


@dataclass(frozen=True)
class LoopMode:
    """The loop's slowest-decaying (or fastest-growing) closed-loop mode at one delay."""

    radius: float  # largest |eigenvalue| per step: > 1 grows
    period_s: float  # oscillation period (inf: no oscillation)
    growth_per_cycle: float  # amplitude ratio over one period (radius ** steps per period)

    @property
    def unstable(self) -> bool:
        return self.radius > 1.0 + 1e-12


def closed_loop_matrix(loop: JointLoop, delay_s: float) -> np.ndarray:
    """The step map of (q, v, the PD offsets of the last steps) for a perturbation about the target.

    The buffered offset is ``o = -(q + (kv/kp) v)`` (the PD torque over kp); step k applies
    ``a = (1-f) o[k-n] + f o[k-n-1]`` for a delay of ``n + f`` steps, and with the implicit damping
    ``(I + (kv + b) dt) (v' - v) = dt (kp a - b v)``, ``q' = q + dt v'``."""
    dt = loop.timestep_s
    steps = delay_s / dt
    n = int(math.floor(steps + 1e-9))
    f = max(0.0, steps - n)
    hist = n + 1  # buffered offsets o[k-1] .. o[k-n-1]
    size = 2 + hist
    eye = np.eye(size)
    ratio = loop.kv / loop.kp
    offsets = [-eye[0] - ratio * eye[1]] + [eye[2 + j] for j in range(hist)]  # o[k], o[k-1], ...
    applied = (1.0 - f) * offsets[n] + f * offsets[n + 1]
    inertia = loop.inertia_kgm2 + (loop.kv + loop.damping) * dt
    v_next = eye[1] + dt * (loop.kp * applied - loop.damping * eye[1]) / inertia
    a = np.zeros((size, size))
    a[0] = eye[0] + dt * v_next
    a[1] = v_next
    for j in range(hist):
        a[2 + j] = offsets[j]  # the buffer shifts: o[k] becomes o[(k+1)-1]
    return a


def loop_mode(loop: JointLoop, delay_s: float) -> LoopMode:
    eig = np.linalg.eigvals(closed_loop_matrix(loop, delay_s))
    lam = eig[int(np.argmax(np.abs(eig)))]
    radius = float(abs(lam))
    angle = abs(float(np.angle(lam)))
    if angle < 1e-9:
        return LoopMode(radius, math.inf, math.nan)
    steps_per_cycle = 2.0 * math.pi / angle
    return LoopMode(radius, steps_per_cycle * loop.timestep_s, radius ** steps_per_cycle)


def delay_margin_s(loop: JointLoop, max_s: float = MAX_DELAY_S) -> float:
    """The smallest delay (s) at which the loop is unstable; inf when none up to ``max_s``.

    Scanned at a quarter step, then bisected to 1 us."""
    grid = np.arange(0.0, max_s + 1e-12, loop.timestep_s / 4.0)
    prev = 0.0
    for d in grid:
        if loop_mode(loop, float(d)).unstable:
            lo, hi = prev, float(d)
            while hi - lo > 1e-6:
                mid = 0.5 * (lo + hi)
                lo, hi = (lo, mid) if loop_mode(loop, mid).unstable else (mid, hi)
            return hi
        prev = float(d)
    return math.inf


@dataclass(frozen=True)
class UnstableLoop:
    joint: str
    carries_sole: bool
    margin_s: float
    mode: LoopMode

    def words(self) -> str:
        where = "on an unloaded foot" if self.carries_sole else "on its free link"
        if math.isinf(self.mode.period_s):  # a real eigenvalue: it drifts off without oscillating
            return f"{self.joint} drifts off {where}, {self.mode.radius:.4f}x per step"
        return (f"{self.joint} grows {self.mode.growth_per_cycle:.2f}x per "
                f"{self.mode.period_s * 1e3:.0f} ms cycle {where}")


@dataclass(frozen=True)
class DelayCheck:
    """Every joint loop at one delay: which are unstable, and the robot's delay margin."""

    delay_s: float
    unstable: tuple[UnstableLoop, ...]  # worst growth first
    margin_s: float  # the smallest delay at which any loop is unstable (inf: none up to 50 ms)
    margin_joint: str  # the joint that sets it
    # The largest gain scale (at most the one played) with every loop stable at this delay.
    stable_gain_scale: float = 1.0
    gains: str = ""  # the gain settings in words, when not the MJCF's own

    def margin_words(self) -> str:
        if math.isinf(self.margin_s):
            return f"every joint PD is stable with delays up to {MAX_DELAY_S * 1e3:.0f} ms"
        return (f"the joint PD is stable with delays up to {self.margin_s * 1e3:.1f} ms "
                f"({self.margin_joint} is the first to oscillate)")

    @property
    def unstable_legs(self) -> tuple[UnstableLoop, ...]:
        return tuple(u for u in self.unstable if u.carries_sole)

    def warning(self) -> str:
        """The unstable loops in one line, legs first; "" when there are none."""
        if not self.unstable:
            return ""
        worst = sorted(self.unstable, key=lambda u: not u.carries_sole)[0]
        others = len(self.unstable) - 1
        more = f" (and {others} more joint{'s' if others > 1 else ''})" if others else ""
        risk = ("a shaking foot can throw the robot off its feet" if worst.carries_sole
                else "expect it to shake")
        at = f" at {self.gains}" if self.gains else ""
        return (f"the joint PD is unstable with a {self.delay_s * 1e3:g} ms delay{at}: {worst.words()}"
                f"{more}; {risk}. Stable up to {self.margin_s * 1e3:.1f} ms, or at this delay with "
                f"a gain scale of at most {self.stable_gain_scale:.2f}")


def stable_gain_factor(loops: list[JointLoop], delay_s: float) -> float:
    """The largest factor f <= 1 on every kp and kv with every loop stable at ``delay_s``
    (bisected to 1 %; lower gains lower each loop's crossover, so stability returns)."""
    def stable(f: float) -> bool:
        return all(not loop_mode(replace(loop, kp=loop.kp * f, kv=loop.kv * f), delay_s).unstable
                   for loop in loops)

    if stable(1.0):
        return 1.0
    lo, hi = 0.0, 1.0
    while hi - lo > 0.01:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if stable(mid) else (lo, mid)
    return lo


def joint_loops(model: mujoco.MjModel, sole_bodies: tuple[str, ...]) -> list[JointLoop]:
    """One loop per position actuator on a hinge or slide joint, at the model's qpos0, with the
    gains the model holds (apply ``scene.apply_gains`` first for scaled ones)."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    soles = {model.body(name).id for name in sole_bodies}
    loops = []
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            continue
        j = int(model.actuator_trnid[a, 0])
        if int(model.jnt_type[j]) not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
            continue
        kp, kv = -float(model.actuator_biasprm[a, 1]), -float(model.actuator_biasprm[a, 2])
        if kp <= 0:
            continue
        dof = int(model.jnt_dofadr[j])
        loops.append(JointLoop(
            joint=mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_JOINT, j) or f"joint {j}",
            actuator=mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"actuator {a}",
            inertia_kgm2=float(mass[dof, dof]), kp=kp, kv=kv, damping=float(model.dof_damping[dof]),
            timestep_s=float(model.opt.timestep),
            carries_sole=any(_is_below(model, s, int(model.jnt_bodyid[j])) for s in soles)))
    return loops


def _is_below(model: mujoco.MjModel, body: int, ancestor: int) -> bool:
    while body > 0:
        if body == ancestor:
            return True
        body = int(model.body_parentid[body])
    return False


def delay_check(loops: list[JointLoop], delay_s: float, gain_scale: float = 1.0,
                gains: str = "") -> DelayCheck:
    """Judge every loop at ``delay_s`` (see the module docstring). ``gain_scale``: the scale the
    loops' gains already carry, ``gains`` the same in words, both for the advice."""
    margins = [(delay_margin_s(loop), loop) for loop in loops]
    margin_s, first = min(margins, key=lambda m: m[0]) if margins else (math.inf, None)
    unstable = []
    if delay_s > 0:
        for margin, loop in margins:
            mode = loop_mode(loop, delay_s)
            if mode.unstable:
                unstable.append(UnstableLoop(loop.joint, loop.carries_sole, margin, mode))
    unstable.sort(key=lambda u: -np.nan_to_num(u.mode.growth_per_cycle, nan=0.0))
    factor = stable_gain_factor(loops, delay_s) if unstable else 1.0
    return DelayCheck(float(delay_s), tuple(unstable), float(margin_s),
                      "" if first is None else first.joint, factor * float(gain_scale), gains)


_LOOPS: dict[tuple, list[JointLoop]] = {}
_CHECKS: dict[tuple, DelayCheck] = {}
_LOOPS_LOCK = threading.Lock()


def robot_loops(desc: RobotDescription, mass_model: str = "true") -> list[JointLoop]:
    """The loops of the robot of ``mass_model`` (``scene.robot_model``: 'true' the simulated
    robot, 'identified' / 'cad' the planner's) at the MJCF's own gains, once per robot and model."""
    key = (*desc.mjcf_key(mass_model), tuple(desc.sole_sites), mass_model)
    with _LOOPS_LOCK:
        if key not in _LOOPS:
            model = robot_model(desc, mass_model)
            soles = tuple(model.body(int(model.site_bodyid[model.site(s).id])).name
                          for s in desc.sole_sites)
            _LOOPS[key] = joint_loops(model, soles)
        return _LOOPS[key]


def pd_check(desc: RobotDescription, settings: SimSettings, mass_model: str = "true") -> DelayCheck:
    """Every joint loop of the robot of ``mass_model`` under ``settings``' gains and delay: the
    gains scale kp and kv together, as ``scene.apply_gains`` does. The verdict passes the plan's
    mass model (the planner's robot); the default 'true' is the simulated robot, the simulation's
    caveat. Kept per robot, model and settings (a solve asks for it after every pass, the studio
    after every step)."""
    key = (*desc.mjcf_key(mass_model), tuple(desc.sole_sites), mass_model, float(settings.gain_scale),
           tuple(sorted(settings.kp_scale.items())), float(settings.delay_ms))
    with _LOOPS_LOCK:
        cached = _CHECKS.get(key)
    if cached is None:
        cached = _pd_check(desc, settings, mass_model)
        with _LOOPS_LOCK:
            if len(_CHECKS) > 256:  # one per gain and delay tried: a studio session's worth
                _CHECKS.clear()
            _CHECKS[key] = cached
    return cached


def _pd_check(desc: RobotDescription, settings: SimSettings, mass_model: str) -> DelayCheck:
    loops = []
    for loop in robot_loops(desc, mass_model):
        scale = float(settings.gain_scale) * float(settings.kp_scale.get(loop.actuator, 1.0))
        loops.append(replace(loop, kp=loop.kp * scale, kv=loop.kv * scale))
    gains = replace(settings, delay_ms=0.0, noise=0.0, playback_time_scale=1.0, chair_fixed=True).in_words()
    return delay_check(loops, float(settings.delay_ms) * 1e-3, float(settings.gain_scale), gains)


__all__ = ["DelayCheck", "JointLoop", "LoopMode", "UnstableLoop",
           "closed_loop_matrix", "delay_check", "delay_margin_s", "joint_loops", "loop_mode", "pd_check", "robot_loops", "stable_gain_factor"]
