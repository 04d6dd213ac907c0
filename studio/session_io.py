"""The document to a session file and back: its settings, its clip and the results derived from
them (``solvers.session``), bound to the file it went to or came from (``studio.document``).

A Save and a Load are each one transaction under ``document_lock``: a Load that starts during a
Save waits for it, and a Save that starts during a Load waits and is then judged against the
document the Load left. A Load that fails or is cancelled at any step puts the studio back as it
was, robot, clip and results included.
"""
from __future__ import annotations

import json
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from solvers.errors import InputError
from solvers.paths import ASSETS_DIR, SESSIONS_DIR
from solvers.robot.registry import load_robot
from studio.clip_edits import load_clip, rebuild_with_notes, use_robot
from studio import results as shown
from studio.autosave_files import describe as describe_autosave
from studio.autosave_files import is_autosave
from studio.autosave_files import remove as remove_autosave
from studio.core import StudioCore
from studio.jobs import ProgressFn
from studio.path_policy import check_save_target as refuse_unless_writable
from studio.path_policy import is_example, save_failure
from studio.readouts import robot_label

if TYPE_CHECKING:
    from solvers.session.model import Session
    from solvers.settings import IKSettings, SimSettings


def to_session(core: StudioCore, name: str = "") -> Session:
    """The document as a ``Session``: its settings, its clip (an upload copied next to the
    sessions) by reference and hash, and its results."""
    from solvers.jsonable import to_jsonable
    from solvers.session.model import Session
    from solvers.session.paths import clip_ref, sha256_file

    with core.lock:
        doc = core.document
        if doc.clip_path is None:
            raise InputError("there is nothing to save: no clip is loaded")
        clip_file = core.uploads.persistent(doc.clip_path)
        mot = core.uploads.persistent(doc.mot_path) if doc.mot_path else None
        try:
            model_sha = sha256_file(core.desc.urdf_for(core.ik_settings.mass_model))
        except (InputError, OSError):
            model_sha = ""
        solved_with, simulated_with = _computed_with(core)
        return Session(
            clip_path=clip_ref(clip_file), clip_sha256=sha256_file(clip_file),
            rise_index=core.rise_index, mot_path=clip_ref(mot) if mot else None,
            mot_sha256=sha256_file(mot) if mot else "",
            robot_id=core.desc.robot_id, robot_model_sha256=model_sha,
            alignment_settings=core.alignment_settings,
            alignment=None if core.alignment is None else to_jsonable(core.alignment.to_json()),
            ik_settings=core.ik_settings, sim_settings=core.sim_settings,
            name=name, trajectory=core.trajectory, diagnostics=dict(core.diagnostics),
            sim_traces=dict(core.sim_traces), sim_summary=core.sim_summary,
            retarget_summary=core.retarget_summary, solved_with=solved_with, simulated_with=simulated_with)


def _computed_with(core: StudioCore) -> tuple[tuple[IKSettings, SimSettings] | None, SimSettings | None]:
    """The settings the solve and the run on screen were computed with, where they are stale (None:
    they are the current settings, which the session saves anyway). Read from their keys."""
    from solvers.settings import IKSettings, SimSettings

    solve = shown.shown_solve(core.pipeline)
    solved_with = None
    if solve is not None and core.solve_stale:
        ik_json, sim_json = solve.key.settings[:2]
        solved_with = (IKSettings.from_json(json.loads(ik_json)), SimSettings.from_json(json.loads(sim_json)))
    run = shown.shown_simulation(core.pipeline)
    simulated_with = None
    if run is not None and (core.simulation_stale or solved_with is not None):
        simulated_with = SimSettings.from_json(json.loads(run.key.settings[0]))
    return solved_with, simulated_with


def check_save_target(core: StudioCore, path: str | Path) -> Path:
    """``path`` if Save may write it; InputError asking for a name if it is an example, or a
    session file that is not this document's (another session, or this one before another
    clip was opened or another session loaded)."""
    path = core.uploads.check_path(path)

    def own(p: Path) -> bool:
        with core.lock:
            return core.document.is_own_file(p)

    clip = core.document.clip_path
    return refuse_unless_writable(path, own, clip.name if clip is not None else "no clip")


def save(core: StudioCore, path: str | Path) -> Path:
    """Write the document to ``path`` (see ``check_save_target``), keeping the replaced file's
    older generations in ``sessions/.backup/``."""
    from solvers.session.files import keep_generations, save_session

    with core.document_lock:
        path = check_save_target(core, path)
        with core.lock:
            revision_saved = revision(core)
            identity = core.document.clip_identity()
        try:
            session = to_session(core, name=path.stem)  # copies an upload next to the sessions
            keep_generations(path)
            out = save_session(session, path)
        except OSError as exc:  # read-only, full disk, permissions, a name too long
            raise InputError(save_failure(path, exc)) from None
        with core.lock:
            core.document.bound_to(out, identity)
            core.document.read_only = False
            # Only clear the dirty marker if nothing changed while the file was being written.
            if revision_saved == revision(core):
                core.document.dirty = False
        return out


def revision(core: StudioCore) -> tuple:
    """What a change of the document moves (under ``lock``): the inputs' key, the solved clip, the
    run and the clip. A Save compares it before and after writing; the autosave, with what it wrote."""
    pipe = core.pipeline
    return pipe.solve_key(), pipe.kept_solve, pipe.kept_simulation, core.document.clip_identity()


def load(core: StudioCore, path: str | Path, progress: ProgressFn | None = None,
         cancel: threading.Event | None = None) -> list[str]:
    """Load a session file: settings first, then the clip, then the saved results if valid.
    Returns what the user should know about it."""
    with core.document_lock:
        with core.lock:
            before = core.snapshot()
        try:
            return _load(core, path, progress, cancel)
        except BaseException:
            with core.lock:
                core.restore(before)
            raise


def _load(core: StudioCore, path: str | Path, progress: ProgressFn | None,
          cancel: threading.Event | None) -> list[str]:
    from solvers.session.files import load_session, saved_alignment
    from solvers.session.paths import resolve_clip_path
    from solvers.session.validation import check_frames_against_clip

    path = core.uploads.check_path(path)
    session = load_session(path, allowed_roots=(SESSIONS_DIR, ASSETS_DIR))
    clip_file = resolve_clip_path(session.clip_path)
    mot = resolve_clip_path(session.mot_path, "clip.mot_path") if session.mot_path else None
    switched_from = None
    if session.robot_id != core.desc.robot_id:
        desc = load_robot(session.robot_id)
        with core.lock:
            if core.view.retargeter_busy:
                raise InputError("the clip is being solved; cancel it before loading a session")
            switched_from = core.desc
            use_robot(core, desc)
    # A failure from here on is undone by load's snapshot, the robot switch included.
    load_clip(core, clip_file, mot, session.rise_index, progress=progress, from_session=True, cancel=cancel)
    check_frames_against_clip(session, core.n_frames)
    with core.lock:
        core.pipeline.set_alignment_settings(session.alignment_settings, saved_alignment(session))
        core.pipeline.ik_settings = session.ik_settings
        core.pipeline.sim_settings = session.sim_settings
    rebuild_with_notes(core)
    warnings = list(session.warnings)
    with core.lock:
        if session.trajectory is not None and not session.needs_recompute:
            _keep_saved(core, session)
            core.view.sitting_frame_checked = True
            if core.solve_stale or core.simulation_stale:
                what = "solve" if core.solve_stale else "simulation"
                warnings.append(f"the saved {what} was computed with other settings than the saved ones "
                                f"(it was stale when saved) and shows stale: press Solve clip to recompute")
        elif session.needs_recompute:
            warnings.append("saved results are stale or missing: press Solve clip to recompute")
            core.messages.results_refused = session.sidecar_refused or "the saved results are stale or missing"
        core.document.bound_to(path)
        core.document.read_only = is_example(path)
        if core.document.read_only:
            warnings.append(f"{path.name} ships with the project and opens read-only: "
                            "Save writes a copy under the name you give (Save as)")
        core.document.dirty = False
        if is_autosave(path):
            # Recovered work: unsaved again, bound to no file (Save asks for a name). Its own
            # autosave holds it from the next look, so the recovered file can go.
            core.document.session_path, core.document.identity, core.document.dirty = None, None, True
            warnings.append(f"recovered {describe_autosave(path)}: it is not saved yet; Save it under a name")
            remove_autosave(path)
        if switched_from is not None:
            warnings.append(f"the session was made on {robot_label(core.desc.robot_id)}: the studio "
                            f"switched from {robot_label(switched_from.robot_id)}")
    return warnings


def _keep_saved(core: StudioCore, session: Session) -> None:
    """A loaded session's saved results, which its loader found valid for its inputs: kept in
    the pipeline under the key of the inputs the session set (under ``lock``)."""
    from solvers.kept_results import Simulation, SolvedClip

    from solvers.kept_results import StepKey, settings_json

    pipe = core.pipeline
    key = pipe.solve_key()
    if session.solved_with is not None:  # saved stale: kept under the settings it was solved with
        ik, sim = session.solved_with
        key = StepKey(key.placement, (settings_json(ik), settings_json(sim), *key.settings[2:]))
    solve = pipe.keep_solve(key, SolvedClip.saved(session.trajectory, session.diagnostics,
                                                  session.retarget_summary))
    if session.sim_traces or session.sim_summary:
        run_key = pipe.simulation_key(solve.key)
        if session.simulated_with is not None:
            run_key = StepKey(run_key.placement, (settings_json(session.simulated_with), *run_key.settings[1:]),
                              run_key.played)
        pipe.keep_simulation(run_key, Simulation(dict(session.sim_traces), session.sim_summary))
