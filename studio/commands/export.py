"""`sts-studio export`: write a session's robot motion as the project's CSV/NPZ or a tracker's format."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from solvers.errors import InputError
from studio.cli import add_json_flag

FORMAT_HELP = """formats (quaternion order in brackets; 'for' names the reader):
  csv          named columns: time_s, base x y z (m, world), base qw qx qy qz [wxyz], one column per
               joint named <joint>_rad; clip frames unless --fps is given
  npz          the same columns as named arrays, plus 'table', 'columns' and 'joint_names' [wxyz]
  gmr          for GMR: motion pickle (a dict, numpy arrays only): fps, root_pos (T,3) m, root_rot
               (T,4) [xyzw], dof_pos (T,n) rad, local_body_pos (T,B,3) m (FK with the root at the
               origin, identity rotation), link_body_list (B body names)
  beyondmimic  for BeyondMimic's csv_to_npz.py: CSV, no header, no time column: x,y,z,qx,qy,qz,qw
               [xyzw] then the n joint angles (rad), 7 + n columns per row; it assumes 30 fps, so
               pass it the --input_fps this command prints
  mjlab        for mjlab's tracking MotionLoader: npz in MuJoCo order (the robot MJCF's hinge joints
               and bodies, no fixed links), world frame: fps (1,), joint_pos (T,n), joint_vel (T,n),
               body_pos_w (T,B,3), body_quat_w (T,B,4) [wxyz], body_lin_vel_w (T,B,3),
               body_ang_vel_w (T,B,3), joint_names (n,), body_names (B,)
  qpos         for holosoma and plain MuJoCo: npz with qpos (T,7+n) = x,y,z, qw,qx,qy,qz [wxyz],
               the joints in the robot MJCF's qpos order; fps (), joint_names (n,)
Joints and bodies follow the reader's robot model, matched by name: the robot's MJCF (mjlab, qpos;
the CB's cb.xml for every format), GMR's and BeyondMimic's G1 joint list. Tracker formats are
resampled to --fps (default 50) on the trajectory's own clock: joints linearly, the root orientation
by slerp; velocities are finite differences. Every export also writes <out stem>_chair.xml, the
chair the motion starts on (world frame), and --scene writes <out stem>_scene.xml, the robot's MJCF
with that chair."""


def register(sub: argparse._SubParsersAction) -> None:
    from solvers.session.export import DEFAULT_TRACKER_FPS, FORMATS
    from solvers.session.export.motion import MAX_FPS

    p = sub.add_parser(
        "export",
        help="write a session's robot motion (csv, npz, or gmr / beyondmimic / mjlab / qpos for RL trackers)",
        description="Write the session's retargeted robot motion. If the session's results are missing "
        "or stale they are recomputed first; the session file is never changed.\n\n" + FORMAT_HELP,
        epilog="examples:\n"
        "  sts-studio export sessions/example_natural.json --format csv --out natural.csv\n"
        "  sts-studio export sessions/example_natural.json --format gmr --fps 30 --out natural.pkl\n"
        "  sts-studio export sessions/example_natural.json --format beyondmimic --fps 30 --out natural_30fps.csv\n"
        "  sts-studio export sessions/example_natural.json --format qpos --scene --out natural_qpos.npz\n"
        "  sts-studio export sessions/tmp.json --format mjlab --fps 50 --out /tmp/motion.npz --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("session", help="session file (.json)")
    # Checked in run(), not by argparse, so a bad value is one error line and exit 2.
    p.add_argument("--format", default=None, metavar="F",
                   help=f"one of {', '.join(FORMATS)} (default: from the --out suffix: .csv, .npz, .pkl = gmr)")
    p.add_argument("--fps", default=None, metavar="N",
                   help=f"output rate in frames/s, 0 < N <= {MAX_FPS:g} (default: {DEFAULT_TRACKER_FPS:g} "
                   "for gmr/beyondmimic/mjlab/qpos, the clip's own frames for csv/npz)")
    p.add_argument("--out", required=True, type=Path,
                   help="output file (its chair goes beside it as <out stem>_chair.xml); refused if it is "
                   "one of the session's own files, its clip, a device, FIFO or folder, or an example "
                   "session's file. An existing file is kept as FILE.bak")
    p.add_argument("--force", action="store_true",
                   help="replace existing outputs without keeping FILE.bak")
    p.add_argument("--scene", action="store_true",
                   help="also write <out stem>_scene.xml: the robot's MJCF with the motion's chair")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from solvers.session.export import FORMATS, SUFFIX_FORMATS, export_trajectory
    from solvers.session.export.chair import companion_path
    from solvers.session.export.motion import check_fps
    from solvers.session.outputs import check_output_path, keep_backup, session_inputs, writing
    from studio.commands._common import load_computed_session, resolve_input_path

    out: Path = args.out.expanduser()
    fmt = args.format.lower() if args.format is not None else SUFFIX_FORMATS.get(out.suffix.lower(), "")
    if fmt not in FORMATS:
        given = repr(args.format) if args.format is not None else f"nothing, and the suffix of {out.name!r}"
        raise InputError(f"--format: choose one of {', '.join(FORMATS)} (got {given})")
    fps = None if args.fps is None else check_fps(args.fps)
    session_file = resolve_input_path(args.session, "session")
    inputs = session_inputs(session_file)
    out = check_output_path(out, inputs=inputs)
    # The chair (and the scene) beside the motion are outputs too: the same rules, checked first.
    companions = [check_output_path(companion_path(out, what), inputs=inputs)
                  for what in ("chair", "scene")[: 2 if args.scene else 1]]
    session, recomputed = load_computed_session(session_file)
    traj = session.trajectory
    if traj is None or traj.n_frames == 0:
        raise InputError(f"session {session.name} has no trajectory to export")
    backup = keep_backup(out, force=args.force)
    for companion in companions:
        keep_backup(companion, force=args.force)
    with writing(out):
        result = export_trajectory(traj, session.robot_id, fmt, out, fps, what=f"session {session.name}",
                                   scene=args.scene)
    return {
        "session": str(session.path),
        "out": str(out.resolve()),
        "backup": None if backup is None else str(backup),
        "format": fmt,
        "robot": session.robot_id,
        "frames": result.frames,
        "fps": result.fps,
        "rate_hz": result.fps,
        "source_frames": traj.n_frames,
        "source_rate_hz": traj.rate_hz,
        "columns": result.columns,
        "joints": result.joints,
        "bodies": result.bodies,
        "reader": result.reader,
        "chair": str(result.chair_file) if result.chair_file is not None else None,
        "scene": str(result.scene_file) if result.scene_file is not None else None,
        **({"input_fps": f"pass --input_fps {result.fps:g} to BeyondMimic's csv_to_npz.py (it assumes 30)"}
           if fmt == "beyondmimic" else {}),
        # holosoma-retargeting 0.1.0's convert_data_format_mj reads a file's fps as a time step
        # (round(1 / fps) is 0: ZeroDivisionError); its viser player reads the file as it is.
        **({"holosoma": f"holosoma's viser player reads this file as it is; for its "
                        f"convert_data_format_mj, drop the 'fps' key and pass --input-fps {result.fps:g}"}
           if fmt == "qpos" else {}),
        "recomputed": recomputed,
        "warnings": list(session.warnings),
    }
