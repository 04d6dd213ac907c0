"""The long jobs on a session: solve the clip, simulate it, compare the arms, run a batch, identify
the robot's masses, switch the robot. (Opening a clip and loading a session are jobs too: see
``studio.clip_edits.load_clip`` and ``studio.session_io.load``.)

Each runs on the job thread (``studio.jobs``) with a progress callback and a cancel event, and does
not hold the lock while it computes: under the lock it reads its inputs and the pipeline's key of
them (``solvers.kept_results``), and returns the kept result if that key is current (nothing to
compute); it works on those objects, and keeps its result in the pipeline under that key only if
it was not cancelled (``may_commit``). If the inputs changed meanwhile the result is simply not the
current one: shown stale when it is still of the placement on screen, else not shown, and the job
says so. A cancelled job leaves the session as it was.
"""
from __future__ import annotations

import threading
from pathlib import Path
from typing import Any, Callable

from solvers.errors import InputError
from solvers.kept_results import ArmResult, Kept, Simulation, SolvedClip, current
from solvers.pipeline import ARMS, RetargetOutput
from solvers.robot.registry import load_robot
from solvers.settings import AlignmentSettings
from studio.clip_edits import rebuild_with_notes, use_robot
from studio.core import StudioCore
from studio.ik_edits import apply_settings_to, mass_model_changed, ready_retargeter
from studio.jobs import ProgressFn, is_cancelled, may_commit
from studio.path_policy import user_robot_dir
from studio.results import robot_model_key, shown_solve


def solve_clip(core: StudioCore, progress: ProgressFn, cancel: threading.Event) -> SolvedClip | None:
    """Solve every frame, and the verdict for the Sim tab's settings: the kept solve if it was
    made from the current inputs, else solved now on the live IK. None when cancelled."""
    with core.lock:
        r = ready_retargeter(core)
        key = core.pipeline.solve_key()
        kept = current(core.pipeline.kept_solve, key)
        if kept is not None:
            core.view.last_report = None  # the solved clip on screen, not the live pose
            return kept
        rise, placement = core.rise, core.placement
        r.sim_settings = core.sim_settings  # what the verdict is for
        core.view.retargeter_busy = True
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
        output = RetargetOutput(rise.clip, rise.human, placement.alignment, result, r, rise.notes)
        kept = core.pipeline.keep_solve(key, SolvedClip.of(output))
        core.messages.results_refused = None
        core.view.last_report = None
        core.messages.solve_notes = list(notes)
        core.document.dirty = True
        if not kept.is_placed_on(core.pipeline.placement_key()):
            raise InputError("the alignment changed while solving; solve the clip again")
    return kept.value


def simulate(core: StudioCore, progress: ProgressFn, cancel: threading.Event) -> Simulation | None:
    """Play the solved clip on screen in MuJoCo on the true robot, under the Sim tab's settings:
    the kept run if it played this clip under these settings, else played now."""
    from solvers.sim.playback import simulate as play

    with core.lock:
        solve = shown_solve(core.pipeline)
        if solve is None:
            raise InputError("solve the clip first: there is no trajectory to send to MuJoCo")
        key = core.pipeline.simulation_key(solve.key)
        kept = current(core.pipeline.kept_simulation, key)
        if kept is not None:
            return kept
        settings, desc = core.sim_settings, core.desc
    # The session's chair (fixed or free) at the height the plan sat on, as `sts-studio
    # simulate` plays the same session.
    result = play(desc, solve.value.trajectory, settings, progress=progress, cancel=cancel)
    if cancel.is_set():
        return None
    simulation = Simulation.of(result, settings)
    with core.lock:
        if not may_commit(cancel):
            return None
        core.pipeline.keep_simulation(key, simulation)
        core.document.dirty = True
        if shown_solve(core.pipeline) is not solve:
            raise InputError("the trajectory changed while simulating; send it again")
    return simulation


def compare(core: StudioCore, progress: ProgressFn, cancel: threading.Event) -> dict[str, ArmResult]:
    """Identified, CAD and markers-only, each planned and simulated on this rise: the kept arms
    if they were made from the current inputs, else run now.

    As ``sts-studio batch`` runs them (``solvers.pipeline.run_arms``): on this rise, chair and
    alignment, the identified arm first and the others at its time scale, so the arms differ
    only in the mass model or the COM task and share the timeline.
    """
    from solvers.pipeline import run_arms

    with core.lock:
        rise, placement = core.rise, core.placement
        if rise is None or placement is None:
            raise InputError("open a clip first: there is nothing to compare")
        key = core.pipeline.compare_key()
        kept = current(core.pipeline.kept_compare, key)
        if kept is not None:
            return kept
        desc, sim_settings = core.desc, core.sim_settings
    outcomes = run_arms(rise, placement, desc, sim_settings, tuple(ARMS), progress, cancel)
    if cancel.is_set():
        return {}
    arms = {name: ArmResult.of(arm, sim_settings) for name, arm in outcomes.items()}
    with core.lock:
        if not may_commit(cancel):
            return {}
        kept_arms = core.pipeline.keep_compare(key, arms)
        if not kept_arms.is_placed_on(core.pipeline.placement_key()):
            raise InputError("the clip or alignment changed while comparing; compare again")
    return kept_arms.value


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
        core.results.identification = Kept(robot_model_key(core.pipeline), result)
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
