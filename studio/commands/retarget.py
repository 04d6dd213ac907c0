"""`sts-studio retarget`: align a clip to the robot and solve the IK headless."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from solvers.robot.registry import DEFAULT_ROBOT
from solvers.settings import AlignmentSettings, IKSettings, SimSettings
from studio.cli import add_json_flag
from studio.commands._common import Progress, resolve_input_path
from studio.commands.settings_flags import (add_chair_flag, add_controller_flags, add_ik_flags, add_setting_flag,
                                            chair_height_from_arg, settings_from_args)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "retarget",
        help="align a clip to the robot's sitting posture and solve the IK (COM hard, markers soft)",
        description="Reads a clip, estimates the human COM, aligns the sitting frame onto the robot and "
        "solves placo IK frame by frame. Prints frames, fps, COM error, marker RMS, flagged frames, "
        "the planned ZMP margin after seat-off and the verdict: the solved motion is also checked "
        "for tipping the robot over its sole edges (then planned slower) and for going into the floor.",
        epilog="examples:\n"
        "  sts-studio retarget assets/clips/sts_natural.c3d --json\n"
        "  sts-studio retarget assets/clips/sts_natural.c3d --session sessions/tmp.json --json\n"
        "  sts-studio retarget ../shared/data/real/labval_sts_5cycles.trc --rise 0 --com-mode sagittal",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("clip", help="C3D or TRC clip")
    p.add_argument("--mot", default=None, help="OpenSim GRF .mot file for a TRC clip")
    p.add_argument("--rise", type=int, default=None, help="which rise of a multi-rise recording (0-based)")
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default: %(default)s)")
    p.add_argument("--mass-kg", type=float, default=None,
                   help="body mass of the person in the clip, kg (default: from the force plates; "
                        "70 kg, with a warning saying why, where they measure nothing)")
    add_ik_flags(p)
    add_setting_flag(p, IKSettings, "iterations", "--iterations", metavar="N", help="solver iterations per frame")
    add_setting_flag(p, AlignmentSettings, "sitting_frame", "--sitting-frame", metavar="FRAME",
                     help="alignment frame", default_words="automatic: the last quiet seated frame")
    add_setting_flag(p, AlignmentSettings, "scale", "--scale", metavar="X", help="alignment scale",
                     default_words="the robot-to-human leg-length ratio")
    add_chair_flag(p)
    # The verdict judges the plan for the controller it will be played with (its rehearsal plays it).
    add_controller_flags(p, default_words="{}")
    p.add_argument("--session", type=Path, default=None,
                   help="write the session (JSON + .npz) here; an existing one is kept as NAME.bak, as every "
                   "session save does. Refused: an example session, the clip, a device, FIFO or folder")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from solvers.human.body_mass import check_given_mass_kg
    from solvers.pipeline import retarget_clip
    from solvers.retarget.solved_frames import seat_penetration_max_m
    from solvers.session.files import save_session
    from solvers.session.outputs import check_output_path, writing
    from solvers.session.paths import sidecar_path
    from solvers.session.results import session_from_retarget

    # The flags are checked before any file is read.
    align_settings = settings_from_args(args, AlignmentSettings).with_changes(
        chair_height_m=chair_height_from_arg(args.chair_height, args.robot))
    ik_settings = settings_from_args(args, IKSettings)
    sim_settings = settings_from_args(args, SimSettings)
    mass_kg = check_given_mass_kg(args.mass_kg)
    clip_path = resolve_input_path(args.clip, "clip")
    mot = None if args.mot is None else resolve_input_path(args.mot, "force file")
    session_out = None
    if args.session is not None:
        inputs = (clip_path,) if mot is None else (clip_path, mot)
        session_out = check_output_path(args.session, what="--session", inputs=inputs, suffixes=(".json",))
        check_output_path(sidecar_path(session_out), what="--session's sidecar", inputs=inputs)
    from solvers.human.loading import load_clip

    clip = load_clip(clip_path, mot_path=mot)
    with Progress("retarget") as progress:
        out = retarget_clip(clip, robot_id=args.robot, alignment_settings=align_settings,
                            ik_settings=ik_settings, rise_index=args.rise, progress=progress,
                            mass_kg=mass_kg, sim_settings=sim_settings)
    summary = out.result.summary()
    for note in out.notes:
        print(f"note: {note}", file=sys.stderr)
    summary["recording_notes"] = list(out.notes)
    # The verdict comes before any simulation: a plan that cannot work says so here.
    print(("" if out.result.feasible else "warning: ") + out.result.verdict(), file=sys.stderr)
    summary["seat_penetration_max_m"] = seat_penetration_max_m(out.retargeter)
    summary["session"] = None
    if session_out is not None:
        if mass_kg is not None:
            print("warning: the session does not keep --mass-kg; re-running it measures the body mass "
                  "from the force data again", file=sys.stderr)
        session = session_from_retarget(out, clip_path, robot_id=args.robot,
                                        alignment_settings=align_settings, ik_settings=ik_settings,
                                        sim_settings=sim_settings, rise_index=args.rise, mot_path=mot,
                                        name=session_out.stem)
        with writing(session_out):
            summary["session"] = str(save_session(session, session_out))
    return summary
