"""Edits of what the plan is placed on: the clip and its rise, the body mass, the robot and the
sitting alignment. Each one changes a setting (checked by the session loader's rules) and rebuilds
the placement and the IK on it; what was derived from the old placement is no longer current,
because its key is no longer the pipeline's (``solvers.kept_results``), so nothing here drops it.

The slow part of opening a clip (reading it, fitting the human) runs before the lock is taken; what
changes the session happens under one hold of it and is put back if it fails or is cancelled.
"""
from __future__ import annotations

import logging
import threading
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from solvers.errors import InputError
from solvers.field_rules import text
from solvers.pipeline import CHAIR_MISMATCH_TOLERANCE_M
from solvers.settings import AlignmentSettings, IKSettings
from studio.core import StudioCore
from studio.jobs import JobCancelled, ProgressFn, may_commit, stop_if_cancelled
from studio.messages import alignment_notes
from studio.path_policy import size_mb
from solvers.kept_results import Kept, StepKey
from studio.readouts import robot_links

if TYPE_CHECKING:
    from solvers.pipeline import Recording
    from solvers.retarget.retargeter import Retargeter
    from solvers.robot.description import RobotDescription

log = logging.getLogger(__name__)


def load_clip(core: StudioCore, path: Path, mot_path: Path | None = None, rise_index: int | None = None,
              progress: ProgressFn | None = None, from_session: bool = False,
              cancel: threading.Event | None = None) -> None:
    """Load a recording, pick a rise, fit the human, align and build the retargeter.

    Everything up to the human is computed into locals; the alignment and the IK are built on
    the state under one hold of the lock and put back as they were if that fails or ``cancel``
    is set, so a bad file or a cancel leaves the current session as it was. A cancel raises
    ``JobCancelled`` (a session load must not go on with its settings on the old clip). A clip
    opened on its own starts from the default settings (a session's are applied by its loader).
    """
    from solvers.pipeline import load_recording, prepare_rise
    from studio.log_capture import captured_warnings

    report = progress or (lambda d, t: None)
    say = _note_fn(progress)
    # Reading a long recording takes seconds with nothing to count: say what is being read
    # rather than sit at 0 %.
    say(f"reading {Path(path).name} ({size_mb(path)})", 0.0)
    report(0, 4)
    with captured_warnings() as notes:
        recording = load_recording(path, mot_path)
        stop_if_cancelled(cancel)
        say(f"finding the rise and fitting the human on {recording.clip.n_frames} frames", 0.25)
        report(1, 4)
        rise_index = recording.check_rise(rise_index)
        rise = prepare_rise(recording.clip, rise_index)
    say("", 0.5)
    report(2, 4)
    stop_if_cancelled(cancel)
    with core.lock:
        before = core.snapshot()
        try:
            reset = not from_session and (core.ik_settings.to_json() != IKSettings().to_json())
            core.pipeline.open(recording, rise_index, rise)
            core.document.clip_path, core.document.mot_path = Path(path), mot_path
            core.pipeline.set_alignment_settings(AlignmentSettings())
            if not from_session:
                core.pipeline.ik_settings = IKSettings()
            new_rise(core, list(notes) + list(rise.notes))
            report(3, 4)
            rebuild_with_notes(core)
            core.document.fresh(Path(path), mot_path)
            core.messages.results_refused = None
            if reset:
                core.messages.warnings.append(
                    f"{Path(path).name} opened with the default weights, COM mode "
                    "and mass model (the previous clip's settings were not carried over)")
            report(4, 4)
            if not may_commit(cancel):
                raise JobCancelled("cancelled")
        except BaseException:
            core.restore(before)
            raise


def select_rise(core: StudioCore, rise_index: int) -> None:
    """Retarget another rise of the open recording, from the default alignment."""
    from solvers.pipeline import prepare_rise
    from studio.log_capture import captured_warnings

    recording: Recording | None = core.pipeline.recording
    if recording is None or recording.n_rises <= 1:
        raise InputError("this recording holds a single rise")
    rise_index = recording.check_rise(rise_index)
    with captured_warnings() as notes:
        rise = prepare_rise(recording.clip, rise_index, mass_kg=core.pipeline.body_mass_kg)
    with core.lock:
        core.pipeline.set_rise(rise_index, rise)
        core.pipeline.set_alignment_settings(AlignmentSettings())
        new_rise(core, list(notes) + list(rise.notes))
    rebuild_with_notes(core)


def set_body_mass(core: StudioCore, mass_kg: float | None) -> bool:
    """The human's body mass (kg) as the user gives it; None or 0 measures it from the force
    data. The human is estimated again on the same rise; False if nothing changed."""
    from solvers.human.body_mass import check_given_mass_kg
    from solvers.pipeline import prepare_rise
    from studio.log_capture import captured_warnings

    if mass_kg is not None and (isinstance(mass_kg, bool) or not isinstance(mass_kg, (int, float))):
        raise InputError(f"the body mass must be a number of kg, got {mass_kg!r}")
    mass_kg = None if not mass_kg else check_given_mass_kg(mass_kg, "the body mass")
    recording: Recording | None = core.pipeline.recording
    if recording is None:
        raise InputError("open a clip first")
    with core.lock:
        if mass_kg == core.pipeline.body_mass_kg:
            return False
        core.refuse_while_solving("changing the body mass")
    with captured_warnings() as notes:
        rise = prepare_rise(recording.clip, core.pipeline.rise_index, mass_kg=mass_kg)
    with core.lock:
        core.pipeline.set_body_mass(mass_kg, rise)
        new_rise(core, list(notes) + list(rise.notes))
    rebuild_with_notes(core)
    return True


def use_robot(core: StudioCore, desc: RobotDescription) -> None:
    """Swap the robot (under ``lock``): what was computed on the old one is not of this one."""
    core.pipeline.set_robot(desc)
    core.view.last_report = None
    core.document.dirty = True


def new_rise(core: StudioCore, notes: list[str]) -> None:
    """A new rise is on screen (under ``lock``): back to its first frame, with its notes."""
    core.view.new_rise()
    core.messages.new_recording(notes)


def rebuild_with_notes(core: StudioCore) -> None:
    """Rebuild the alignment, keeping what it logs (e.g. the chair-height clamp) with the clip."""
    from studio.log_capture import captured_warnings

    with captured_warnings() as notes:
        rebuild_alignment(core)
    with core.lock:
        core.messages.with_alignment(list(notes) + _alignment_notes(core))


def _alignment_notes(core: StudioCore) -> list[str]:
    scale = None if core.alignment is None else core.alignment.scale
    return alignment_notes(scale, core.posture.seat_height_m, core.desc.sitting_posture().seat_height_m,
                           placed=core.placement is not None,
                           chair_given=core.alignment_settings.chair_height_m is not None,
                           chair_tolerance_m=CHAIR_MISMATCH_TOLERANCE_M)


def rebuild_alignment(core: StudioCore) -> None:
    """Seat the robot on the plan's chair, align the human to it and rebuild the retargeter."""
    with core.lock:
        if core.clip is None:
            return
        core.refuse_while_solving("changing the alignment")
        core.pipeline.placement()
        keep_retargeter(core)
        core.document.dirty = True


def keep_retargeter(core: StudioCore) -> None:
    """Build the live IK on the current placement and keep it under that placement's key
    (under ``lock``); a failure keeps None, with ``ik_error`` saying why."""
    retargeter = make_retargeter(core)
    # After the build: it may have fallen back to the CAD model, which is part of the key.
    core.results.retargeter = Kept(StepKey(core.pipeline.placement_key()), retargeter)


def make_retargeter(core: StudioCore) -> Retargeter | None:
    """Build the IK on the current alignment; a failure is an error the user sees, and leaves
    the studio usable without the IK (``ik_error`` says why)."""
    if core.ik_settings.mass_model == "identified" and not core.desc.identified_urdf_path.exists():
        # The studio must open on a fresh checkout; plan with CAD until an identification runs.
        core.messages.warnings.append("no identified mass model yet: the IK plans with the CAD model; "
                                      "run the identification in the Robot tab")
        core.pipeline.ik_settings = replace(core.ik_settings, mass_model="cad")
    try:
        retargeter = core.pipeline.new_retargeter()
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - e.g. placo's QPError on an impossible alignment
        log.exception("building the IK failed")
        from solvers.errors import user_words

        core.messages.ik_error = user_words(exc)
        core.messages.errors.append(f"the IK could not be set up on this alignment "
                                    f"({core.messages.ik_error}); try another sitting frame or scale")
        return None
    core.messages.ik_error = None
    return retargeter


def change_alignment(core: StudioCore, **changes: Any) -> None:
    """New alignment settings (checked by the rules a session file is loaded with, before anything
    is stored), and the placement rebuilt on them."""
    with core.lock:
        core.refuse_while_solving("changing the alignment")
        core.pipeline.set_alignment_settings(core.alignment_settings.with_changes(**changes))
    rebuild_with_notes(core)


def set_sitting_frame(core: StudioCore, frame: int | None) -> None:
    frame = AlignmentSettings.check("sitting_frame", integral(frame))
    with core.lock:
        core.view.sitting_frame_checked = True
        frame = None if frame is None else min(frame, core.n_frames - 1)
    change_alignment(core, sitting_frame=frame)


def set_scale(core: StudioCore, scale: float | None) -> None:
    """The robot-to-human scale; None: from the leg lengths."""
    change_alignment(core, scale=AlignmentSettings.check("scale", scale))


def set_heading(core: StudioCore, heading_rad: float) -> None:
    change_alignment(core, heading_rad=AlignmentSettings.check("heading_rad", heading_rad))


def set_chair_height(core: StudioCore, seat_height_m: float | None) -> None:
    """The seat the robot sits on (m); None: the human's, scaled to the robot."""
    change_alignment(core, chair_height_m=AlignmentSettings.check("chair_height_m", seat_height_m))


def set_marker_link(core: StudioCore, label: str, link: str) -> None:
    """Map the marker ``label`` to the robot's ``link``."""
    AlignmentSettings.check("marker_links", {text(label, "alignment_settings.marker_links key"): link})
    if link not in robot_links(core.desc):
        raise InputError(f"{link!r} is not a link of robot {core.desc.robot_id}")
    change_alignment(core, marker_links={**core.alignment_settings.marker_links, label: link})


def integral(value: Any) -> Any:
    """A whole float (3.0, as a number widget may send it) as an int; anything else unchanged, for
    the setting's rule to judge."""
    if isinstance(value, (float, np.floating)) and float(value).is_integer():
        return int(value)
    return value


def _note_fn(progress: ProgressFn | None) -> Callable[[str, float], None]:
    """The job's ``set_note(text, fraction)`` if the progress has one (``studio.jobs``), else nothing."""
    note = getattr(progress, "set_note", None)
    return note if note is not None else (lambda text, fraction: None)
