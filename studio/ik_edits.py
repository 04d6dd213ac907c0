"""Edits of the IK's and the simulation's settings, and the interactive solve at the current frame.

A setting changes in the document first (``IKSettings`` / ``SimSettings``, the one source of the
weights), then goes to the live solver, which re-solves the frame on screen. While Solve clip runs
the setting is stored and reaches the solver when the solve ends (``apply_settings_to``).
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from solvers.errors import InputError
from solvers.field_rules import text
from solvers.settings import IKSettings, SimSettings
from studio.clip_edits import integral, keep_retargeter
from studio.core import StudioCore

if TYPE_CHECKING:
    from solvers.retarget.retargeter import FrameReport, Retargeter
    from solvers.sim.pd_stability import DelayCheck


def ready_retargeter(core: StudioCore) -> Retargeter:
    """The live IK, or InputError saying why there is none to use now."""
    if core.view.retargeter_busy:
        raise InputError("the clip is being solved; the setting applies when it finishes")
    retargeter = core.retargeter
    if retargeter is None:
        ik_error = core.messages.ik_error
        why = f": {ik_error}" if ik_error else " (no clip, or the solver is still loading)"
        raise InputError(f"the IK is not ready{why}")
    return retargeter


def resolve_here(core: StudioCore, r: Retargeter) -> FrameReport:
    """Solve the frame on screen (warm from the frames before it) and show it live."""
    _warm_up(r, core.ik_frame)
    core.view.last_report = r.solve_frame(core.ik_frame)
    return core.view.last_report


def _warm_up(r: Retargeter, frame: int) -> None:
    """Solve the frames before ``frame`` that are not solved yet: the IK warm-starts from the
    previous frame, and a cold start far into the rise (from the sitting pose) cannot meet the
    hard COM and feet at once. Done once; later changes at this frame are warm."""
    if frame <= 0 or bool(r.solved[frame - 1]):
        return
    done = np.flatnonzero(np.asarray(r.solved[:frame], bool))
    start = int(done[-1]) + 1 if done.size else 0
    for f in range(start, frame):
        r.solve_frame(f)


def set_weight(core: StudioCore, key: str, weight: float) -> FrameReport:
    """Set a group's (or one marker's) weight and re-solve the current frame.

    The weight is stored even while the clip is being solved, and applied after.
    """
    from solvers.human.landmarks import GROUPS

    with core.lock:
        s = core.ik_settings
        field = "group_weights" if key in GROUPS else "marker_weights"
        text(key, f"ik_settings.{field} key")
        weights = IKSettings.check(field, {**getattr(s, field), key: weight})
        weight = weights[key]
        core.pipeline.ik_settings = s.with_changes(**{field: weights})
        core.document.dirty = True
        r = ready_retargeter(core)
        r.set_weight(key, float(weight))
        return resolve_here(core, r)


def clear_marker_weight(core: StudioCore, label: str) -> FrameReport:
    """Drop a marker's own weight: its group's weight applies again."""
    with core.lock:
        s = core.ik_settings
        core.pipeline.ik_settings = s.with_changes(
            marker_weights={k: v for k, v in s.marker_weights.items() if k != label})
        core.document.dirty = True
        r = ready_retargeter(core)
        r.clear_marker_weight(label)
        return resolve_here(core, r)


def set_com_mode(core: StudioCore, mode: str) -> FrameReport:
    mode = IKSettings.check("com_mode", mode)
    with core.lock:
        core.pipeline.ik_settings = core.ik_settings.with_changes(com_mode=mode)
        core.document.dirty = True
        r = ready_retargeter(core)
        r.set_com_mode(mode)
        # Frames solved under the old mode hold a COM far from the new target: warm-starting
        # from them made the hard COM infeasible. Re-solve from the start (once, ~0.1 s).
        r.solved[:] = False
        return resolve_here(core, r)


def set_sim_settings(core: StudioCore, settings: SimSettings) -> None:
    """The simulation's settings. The verdict's held-feet replay plays them too, so they are part
    of the solve's key: a verdict solved for other settings shows stale until the next Solve clip."""
    core.pipeline.sim_settings = settings


def set_sim_controller(core: StudioCore, gain_scale: float | None = None, delay_ms: float | None = None,
                       hold_s: float | None = None, controller: str | None = None,
                       perfect_state: bool | None = None, sole_limited_ankles: bool | None = None,
                       chair_fixed: bool | None = None, noise: float | None = None, seed: int | None = None
                       ) -> SimSettings:
    """The simulated robot's controller ("pd" or "id", checked by ``SimSettings.RULES``), its
    gain scale and actuation delay, its sensor noise and the noise's seed, the standing hold after
    the clip, and the switches: the inverse dynamics' perfect base state, the PD's sole-limited
    ankles and a chair fixed to the floor (the Sim tab). None leaves a setting as it is. Returns
    the settings now in force."""
    given = {"hold_s": hold_s, "gain_scale": gain_scale, "delay_ms": delay_ms, "controller": controller,
             "perfect_state": perfect_state, "sole_limited_ankles": sole_limited_ankles,
             "chair_fixed": chair_fixed, "noise": noise, "seed": seed}
    changes = {k: v for k, v in given.items() if v is not None}
    with core.lock:
        new = core.sim_settings.with_changes(**changes)
        if new.to_json() != core.sim_settings.to_json():
            set_sim_settings(core, new)
            core.document.dirty = True
        return core.sim_settings


def pd_check(core: StudioCore) -> DelayCheck:
    """The joint PD loops under the Sim tab's gain and delay, judged before the run on the
    planner's model (the IK's mass model), as the verdict's own check is."""
    from solvers.sim.pd_stability import pd_check as check

    with core.lock:
        desc, settings = core.desc, core.sim_settings
        mass_model = core.ik_settings.mass_model
    return check(desc, settings, mass_model)


def set_iterations(core: StudioCore, n: int) -> None:
    n = IKSettings.check("iterations", integral(n))
    with core.lock:
        core.pipeline.ik_settings = core.ik_settings.with_changes(iterations=n)
        core.document.dirty = True
        r = core.retargeter
        if r is not None:
            r.settings = r.settings.with_changes(iterations=n)


def set_mass_model(core: StudioCore, model: str) -> None:
    """The mass model the IK plans with. 'true' is for display only: the IK never knows it."""
    model = IKSettings.check("mass_model", model)
    with core.lock:
        core.refuse_while_solving("changing the mass model")
        core.pipeline.ik_settings = core.ik_settings.with_changes(mass_model=model)
        core.document.dirty = True
        if core.alignment is not None:
            mass_model_changed(core)


def mass_model_changed(core: StudioCore) -> None:
    """The IK plans with another mass model (under ``lock``): the chair and the alignment stay,
    and the IK is built on the new one. The model is part of the placement key, so what the old
    one solved is no longer on screen."""
    keep_retargeter(core)


def step(core: StudioCore) -> FrameReport:
    """One IK iteration at the current frame."""
    with core.lock:
        core.view.last_report = ready_retargeter(core).step(core.ik_frame)
        return core.view.last_report


def solve_frame(core: StudioCore) -> FrameReport:
    with core.lock:
        return resolve_here(core, ready_retargeter(core))


def apply_settings_to(core: StudioCore, r: Retargeter) -> None:
    """Bring the live solver to the settings (the settings are the one source of the weights)."""
    s = core.ik_settings
    for group, w in s.group_weights.items():
        r.set_weight(group, float(w))
    for label in list(r.settings.marker_weights):
        if label not in s.marker_weights:
            r.clear_marker_weight(label)
    for label, w in s.marker_weights.items():
        r.set_weight(label, float(w))
    r.set_com_mode(s.com_mode)
    r.settings = r.settings.with_changes(iterations=s.iterations)
