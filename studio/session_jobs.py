"""The long jobs on a session: solve the clip, simulate it, compare the arms, run a batch, identify
the robot's masses, switch the robot. (Opening a clip and loading a session are jobs too: see
``studio.clip_edits.load_clip`` and ``studio.session_io.load``.)

Each runs on the job thread (``studio.jobs``) with a progress callback and a cancel event, and does
not hold the lock while it computes: it reads its inputs and the results' ``generation`` under the
lock, works on those objects, and commits under the lock only if it was not cancelled
(``may_commit``) and nothing upstream changed meanwhile. A cancelled job leaves the session as it
was.
"""
from __future__ import annotations

import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from solvers.errors import InputError
from solvers.pipeline import ARMS
from solvers.robot.registry import load_robot
from solvers.settings import AlignmentSettings, SimSettings
from studio.clip_edits import rebuild_with_notes, use_robot
from studio.core import StudioCore
from studio.ik_edits import apply_settings_to, mass_model_changed, ready_retargeter
from studio.jobs import ProgressFn, is_cancelled, may_commit
from studio.path_policy import user_robot_dir
from studio.results import CompareArm

if TYPE_CHECKING:
    from solvers.retarget.retargeter import RetargetResult
    from solvers.sim.playback import SimResult

ARM_LABELS = {"identified": "identified COM", "cad": "CAD COM", "markers": "markers only (COM off)"}


def solve_clip(core: StudioCore, progress: ProgressFn, cancel: threading.Event) -> RetargetResult | None:
    """Solve every frame, and the verdict for the Sim tab's settings."""
    with core.lock:
        r = ready_retargeter(core)
        r.sim_settings = core.sim_settings  # what the verdict is for
        core.view.retargeter_busy = True
        generation = core.results.generation
    from solvers.retarget.planner import solve_clip as solve_every_frame
    from studio.log_capture import captured_warnings

    try:
        with captured_warnings() as notes:
            # A re-planning pass restarts the bar; the job's note says why.
            result = solve_every_frame(r, progress=progress, cancel=cancel,
                                       on_replan=getattr(progress, "set_note", None))
    finally:
        with core.lock:
            core.view.retargeter_busy = False
            # Weights set while solving were stored but not sent to the busy solver.
            apply_settings_to(core, r)
    if cancel.is_set() or result.cancelled:
        return None
    with core.lock:
        if not may_commit(cancel):
            return None
        if generation != core.results.generation:
            raise InputError("the alignment changed while solving; solve the clip again")
        core.results.commit_solve(result)
        core.messages.results_refused = None
        core.view.last_report = None
        core.messages.solve_notes = list(notes)
        core.document.dirty = True
    return result


def simulate(core: StudioCore, progress: ProgressFn, cancel: threading.Event) -> SimResult | None:
    """Play the solved clip in MuJoCo on the true robot, under the Sim tab's settings."""
    from solvers.session.results import sim_arrays
    from solvers.sim.playback import simulate as play

    with core.lock:
        trajectory = core.results.trajectory
        if trajectory is None:
            raise InputError("solve the clip first: there is no trajectory to send to MuJoCo")
        settings, generation, desc = core.sim_settings, core.results.generation, core.desc
    # The session's chair (fixed or free) at the height the plan sat on, as `sts-studio
    # simulate` plays the same session.
    result = play(desc, trajectory, settings, progress=progress, cancel=cancel)
    if cancel.is_set():
        return None
    traces, summary = sim_arrays(result)
    summary = {**summary, "controller": settings.in_words()}  # what this run played
    with core.lock:
        if generation != core.results.generation or trajectory is not core.results.trajectory:
            raise InputError("the trajectory changed while simulating; send it again")
        core.results.sim_result = result
        core.results.sim_traces, core.results.sim_summary = traces, summary
        core.document.dirty = True
    return result


def compare(core: StudioCore, progress: ProgressFn, cancel: threading.Event) -> dict[str, CompareArm]:
    """Identified, CAD and markers-only, each planned and simulated on this rise.

    As ``sts-studio batch`` runs them (``solvers.pipeline.run_arms``): on this rise, chair and
    alignment, the identified arm first and the others at its time scale, so the arms differ
    only in the mass model or the COM task and share the timeline.
    """
    from solvers.pipeline import run_arms

    with core.lock:
        rise, placement = core.rise, core.placement
        if rise is None or placement is None:
            raise InputError("open a clip first: there is nothing to compare")
        desc, sim_settings, generation = core.desc, core.sim_settings, core.results.generation
    outcomes = run_arms(rise, placement, desc, sim_settings, tuple(ARMS), progress, cancel)
    if cancel.is_set():
        return {}
    arms = {name: _compare_arm(name, arm, sim_settings) for name, arm in outcomes.items()}
    with core.lock:
        if not may_commit(cancel):
            return {}
        if generation != core.results.generation:
            raise InputError("the clip or alignment changed while comparing; compare again")
        core.results.commit_compare(arms)
    return arms


def _compare_arm(name: str, arm: Any, sim_settings: SimSettings) -> CompareArm:
    """One arm's outcome (``solvers.pipeline.ArmOutcome``) as the compare view shows it."""
    from solvers.session.results import sim_arrays

    if arm.output is None or arm.sim is None:
        return CompareArm(name, ARM_LABELS[name], {}, {}, {}, np.zeros(0), [], error=arm.error or "not run")
    result = arm.output.result
    traces, summary = sim_arrays(arm.sim)
    summary = {**(summary or {}), "controller": sim_settings.in_words()}  # what it played
    return CompareArm(
        name=name, label=ARM_LABELS[name], retarget_summary=dict(result.summary()),
        sim_summary=dict(summary or {}), sim_traces=traces,
        trajectory_time_s=np.asarray(result.trajectory.time_s, float),
        joint_names=list(result.trajectory.joint_names))


def run_batch(core: StudioCore, paths: list[Path], progress: ProgressFn, cancel: threading.Event,
              out: Path | None = None, on_rows: Callable[[list[dict]], None] | None = None) -> list[dict]:
    """Every rise of every recording in ``paths`` through the three arms (``sts-studio batch``),
    simulated with the Sim tab's settings (each row's ``setting`` names them).

    With ``out`` each rise's rows land in that results table as it finishes (as ``batch --out``
    writes it), so a cancelled or crashed run keeps what finished on disk; ``on_rows`` sees
    the rows so far after each rise. The session's rows change only when the whole batch is done.
    """
    import solvers.batch
    from solvers.batch.results import ResultsTable, tool_version

    recordings = [solvers.batch.Recording(p, m) for p, m in solvers.batch.find_recordings(paths)]
    if not recordings:
        raise InputError("no .c3d or .trc recordings to run")
    with core.lock:
        # The Sim tab's controller, as Compare and Send to MuJoCo play: the rows are for it.
        robot_id, sim = core.desc.robot_id, core.sim_settings.to_json()
    jobs = solvers.batch.plan_rises(recordings, tuple(ARMS), robot_id, [sim])
    version = tool_version()
    table = ResultsTable(out) if out is not None else None
    if table is not None:
        table.open(fresh=True)
    rows: list[dict] = []
    try:
        runs = [j for j in jobs if j.refusal is None]
        for job in [j for j in jobs if j.refusal is not None]:
            rows += _batch_rows(job, None, version, table)
        for k, job in enumerate(runs):
            progress(k, len(runs))
            if cancel.is_set():
                return []
            rows += _batch_rows(job, solvers.batch.run_job(job), version, table)
            if on_rows is not None:
                on_rows(list(rows))
        progress(len(runs), len(runs))
    finally:
        if table is not None:
            table.close()
    with core.lock:
        if not may_commit(cancel):
            return []
        core.results.batch_rows = rows
        core.results.batch_table = out
    return rows


def _batch_rows(job: Any, rows: list[dict] | None, version: str, table: Any) -> list[dict]:
    from solvers.batch import run_job
    from solvers.batch.runner import with_provenance

    full = with_provenance(job, rows if rows is not None else run_job(job), None, version)
    if table is not None:
        table.append(full)
    return full


def open_results(core: StudioCore, path: str | Path) -> list[dict]:
    """A results table written by ``sts-studio batch --out`` (or by a batch run here), shown
    as this session's batch rows. Refused outside sessions/ and assets/, as every file the
    browser names."""
    from solvers.batch.results import journal_path, read_rows

    p = core.uploads.check_path(path)
    if not (p.is_file() or journal_path(p).is_file()):
        raise InputError(f"{path}: no such results table")
    rows = read_rows(p)
    with core.lock:
        core.results.batch_rows = rows
        core.results.batch_table = p
    return rows


def identify(core: StudioCore, progress: ProgressFn, cancel: threading.Event) -> Any:
    """Re-identify the mass model into the user area and plan with it from now on.

    The shipped ``assets/robots/<id>/`` files are never written here (they are tracked and the
    example sessions record their hash); ``sts-studio identify`` is the explicit way to change them.
    """
    from solvers.robot.identification import (IdentificationCancelled, run_identification,
                                              write_identification_json, write_identified_urdf)

    desc = core.desc
    try:
        result = run_identification(desc, progress=progress, cancel=cancel)
    except IdentificationCancelled:
        return None
    with core.lock:
        # Before the files are written: a cancel must not change the model a later IK loads.
        if not may_commit(cancel):
            return None
    folder = user_robot_dir(desc.robot_id)
    urdf = write_identified_urdf(desc, result, folder / desc.identified_urdf_path.name)
    write_identification_json(desc, result, folder / "identification.json")
    with core.lock:
        # The chair and the alignment stay; the IK plans with the new model.
        core.pipeline.set_identified_model(urdf)
        core.results.identification = result
        if core.ik_settings.mass_model == "identified" and core.alignment is not None:
            mass_model_changed(core)
    return result


def set_robot(core: StudioCore, robot_id: str, progress: ProgressFn | None = None,
              cancel: threading.Event | None = None) -> bool:
    """Put the session on another robot: the clip and human stay, everything the robot shapes
    (posture, chair, alignment, IK, results) is rebuilt. False if it already is that robot, or
    if ``cancel`` stopped it.

    A failure or a cancel leaves the session as it was, on the robot it was on.
    """
    report = progress or (lambda d, t: None)
    with core.lock:
        if robot_id == core.desc.robot_id:
            return False
        core.refuse_while_solving("changing the robot")
    report(0, 3)
    if is_cancelled(cancel):
        return False
    desc = load_robot(robot_id)
    report(1, 3)
    if is_cancelled(cancel):
        return False
    with core.lock:
        # One hold of the lock from the snapshot to the commit: no one sees a half-switched
        # session, and putting the snapshot back restores exactly what was there.
        if robot_id == core.desc.robot_id:
            return False
        core.refuse_while_solving("changing the robot")
        before = core.snapshot()
        try:
            use_robot(core, desc)
            if core.clip is not None:
                core.messages.back_to_recording()
                # Links, scale and chair height of one robot mean nothing on another.
                core.pipeline.set_alignment_settings(AlignmentSettings(
                    sitting_frame=core.alignment_settings.sitting_frame,
                    heading_rad=core.alignment_settings.heading_rad))
                rebuild_with_notes(core)
            report(3, 3)
            if not may_commit(cancel):
                core.restore(before)
                return False
        except BaseException:
            core.restore(before)
            raise
    return True
