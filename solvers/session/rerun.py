"""A saved session, re-run: the pipeline set up from a session's settings, the retarget and the
simulation re-computed into it, and the example sessions written from the built-in clips."""
from __future__ import annotations

from pathlib import Path
from typing import Callable

from solvers.errors import InputError
from solvers.pipeline import Pipeline, Progress, Recording, retarget_clip
from solvers.robot.registry import DEFAULT_ROBOT, load_robot
from solvers.session.model import Session
from solvers.settings import AlignmentSettings, IKSettings, SimSettings
from solvers.sim.outcome import SimResult


def session_pipeline(session: Session) -> Pipeline:
    """A pipeline set up from a session's settings (the JSON alone is enough), its saved alignment
    reused so a re-run reproduces the saved run."""
    from solvers.session.files import load_session_clip, saved_alignment

    clip = load_session_clip(session)
    recording = Recording(clip)
    pipe = Pipeline(load_robot(session.robot_id), ik_settings=session.ik_settings,
                    sim_settings=session.sim_settings)
    # As the run that made it: a rise index cuts that rise (``events.select_rise`` refuses a bad one).
    pipe.recording, pipe.rise_index = recording, session.rise_index
    pipe.set_alignment_settings(session.alignment_settings, saved_alignment(session))
    return pipe


def recompute(session: Session, progress: Progress | None = None) -> Session:
    """Re-run the retarget from the session's settings and fill its arrays.

    The CLI and the studio both call this, so a re-run headless is the same computation as the
    original one.
    """
    from solvers.session.files import refresh_hashes
    from solvers.session.results import fill_from_output
    from solvers.session.validation import check_frames_against_clip

    pipe = session_pipeline(session)
    # Saved frame indices (the sitting frame) count frames of the rise as planned.
    check_frames_against_clip(session, int(pipe.rise().clip.n_frames))
    output = pipe.retarget(progress=progress)
    fill_from_output(session, output)
    refresh_hashes(session)
    return session


def ensure_computed(session: Session, progress: Progress | None = None) -> Session:
    """Recompute only if loading found the arrays missing or stale."""
    if session.needs_recompute or session.trajectory is None:
        recompute(session, progress=progress)
    return session


def simulate_session(session: Session, progress: Progress | None = None) -> SimResult:
    """Play the session's trajectory on the true robot with its sim settings; store the traces.

    Recomputes the trajectory first if it is missing or stale.
    """
    from solvers.session.results import attach_sim_result
    from solvers.sim.playback import simulate as play

    ensure_computed(session)
    result = play(load_robot(session.robot_id), session.trajectory, session.sim_settings,
                  progress=progress)
    attach_sim_result(session, result)
    return result


def write_example_sessions(out_dir: str | Path | None = None,
                           progress_factory: Callable[[str], Progress | None] | None = None,
                           with_simulation: bool = True) -> list[Path]:
    """Retarget (and simulate) each built-in clip with default settings; save
    ``sessions/example_<style>.json``. Clips that are not generated yet are skipped."""
    from solvers.paths import BUILTIN_CLIPS, PROJECT_ROOT, SESSIONS_DIR
    from solvers.session.files import save_session
    from solvers.session.results import session_from_retarget

    # The examples show the paper's method, which plans with the identified mass model.
    identified = load_robot(DEFAULT_ROBOT).identified_urdf_path
    if not identified.exists():
        raise InputError(f"no identified model at {identified}; run 'sts-studio identify' before "
                         "writing the example sessions")
    folder = Path(out_dir) if out_dir is not None else SESSIONS_DIR
    written = []
    for style, ref in BUILTIN_CLIPS.items():
        clip_file = PROJECT_ROOT / ref
        if not clip_file.exists():
            continue
        progress = progress_factory(f"retarget {style}") if progress_factory else None
        align, ik, sim = AlignmentSettings(), IKSettings(), SimSettings()
        output = retarget_clip(clip_file, robot_id=DEFAULT_ROBOT, alignment_settings=align,
                               ik_settings=ik, progress=progress)
        session = session_from_retarget(output, clip_file, DEFAULT_ROBOT, align, ik, sim,
                                        name=f"example_{style}")
        if with_simulation:
            simulate_session(session, progress_factory(f"simulate {style}") if progress_factory else None)
        written.append(save_session(session, folder / f"example_{style}.json"))
    return written


__all__ = ["ensure_computed", "recompute", "session_pipeline", "simulate_session", "write_example_sessions"]
