"""`sts-studio simulate`: play a retargeted trajectory on the true robot in MuJoCo."""
from __future__ import annotations

import argparse
import sys
import threading
from pathlib import Path
from typing import Any, Callable

from solvers.errors import InputError
from solvers.paths import CLIP_SUFFIXES
from solvers.robot.registry import DEFAULT_ROBOT, load_robot
from solvers.settings import IKSettings, SimSettings
from solvers.sim.outcome import sim_outcome
from solvers.trajectory import RobotTrajectory
from studio.cli import add_json_flag
from studio.commands._common import Progress, controller_warning, resolve_input_path
from studio.commands.settings_flags import (add_controller_flags, add_gain_flags, add_hold_and_chair_flags,
                                            add_ik_flags, add_real_robot_flags, given_flags,
                                            settings_from_args)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "simulate",
        help="play a retargeted sit-to-stand on the true robot in MuJoCo (joint PD, no balance control)",
        description="Retargets a clip (or loads a session) and plays the trajectory on the true robot "
        "under joint PD at the clip's own timing, starting seated on a chair. Reports whether it stood "
        "up or fell, seat-off time, COM tracking, COP-COM distance, the minimum stability margin and "
        "the simulation speed.",
        epilog="examples:\n"
        "  sts-studio simulate assets/clips/sts_natural.c3d --json\n"
        "  sts-studio simulate assets/clips/sts_elderly.c3d --plot /tmp/elderly.png\n"
        "  sts-studio simulate assets/clips/sts_natural.c3d --mass-model cad --json\n"
        "  sts-studio simulate sessions/example_natural.json --playback-time-scale 2 --chair-free --json\n"
        "  sts-studio simulate assets/clips/sts_natural.c3d --delay-ms 5 --noise 1 --seed 3 --json\n"
        "  sts-studio simulate sessions/example_natural.json --controller id --delay-ms 10 --json\n"
        "  sts-studio simulate /tmp/trajectory.npz --json   # a saved RobotTrajectory (traj_* arrays)",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("path", type=Path, help="clip (.c3d/.trc), session (.json) or trajectory (.npz)")
    p.add_argument("--robot", default=None, help=f"robot id (default: the session's, else {DEFAULT_ROBOT})")
    p.add_argument("--rise", type=int, default=None, help="which rise of a multi-rise recording (0-based)")
    p.add_argument("--mot", default=None, help="OpenSim GRF .mot file for a TRC clip")
    p.add_argument("--mass-kg", type=float, default=None,
                   help="body mass of the person in the clip, kg (default: from the force plates; "
                        "70 kg, with a warning saying why, where they measure nothing)")
    over_session = "the session's, else {}"
    add_ik_flags(p, default_words=over_session)
    add_gain_flags(p, default_words=over_session)
    add_hold_and_chair_flags(p, default_words=over_session)
    add_real_robot_flags(p, default_words=over_session)
    add_controller_flags(p, default_words=over_session)
    p.add_argument("--plot", type=Path, default=None, metavar="FILE",
                   help="save figs. 6 and 7 as FILE_fig6.png and FILE_fig7.png; existing ones are kept "
                   "as .png.bak unless --force")
    p.add_argument("--force", action="store_true", help="replace existing --plot figures without a .bak")
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_json_flag(p)
    p.set_defaults(func=run)


def load_trajectory(path: Path, ik_changes: dict[str, Any] | None, robot_id: str | None,
                    progress: bool = True, rise_index: int | None = None, mot_path: Path | None = None,
                    sim_for: Callable[[SimSettings | None], SimSettings] | None = None,
                    mass_kg: float | None = None
                    ) -> tuple[RobotTrajectory, str, SimSettings | None, dict]:
    """Trajectory to simulate from a clip (retargeted now), a session or a saved trajectory .npz.

    ``ik_changes`` (IKSettings fields, from the flags) are laid over a session's IK settings, or
    the defaults for a clip; given any, a session is retargeted again. ``mass_kg`` is the human's
    body mass for a clip (None: from the force data).

    ``sim_for(session settings or None)`` gives the simulation a retarget done here is judged for
    (its verdict's held-feet replay); the defaults when None.
    Returns (trajectory, robot id, the session's sim settings or None, retarget summary).
    """
    if not path.exists():
        raise InputError(f"no such file: {path}")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        from solvers.trajectory import read_npz

        arrays = read_npz(path)
        if not any(k.startswith("traj_") for k in arrays):
            raise InputError(f"{path} is not a saved trajectory (no traj_* arrays)")
        return RobotTrajectory.from_arrays(arrays), robot_id or DEFAULT_ROBOT, None, {}
    if suffix == ".json":
        from solvers.session import files as session_mod  # noqa: PLC0415 - only sessions need it
        sess = session_mod.load_session(path)
        ik = sess.ik_settings.with_changes(**(ik_changes or {}))
        rid = robot_id or sess.robot_id
        traj = getattr(sess, "trajectory", None)
        if traj is not None and not ik_changes and not getattr(sess, "needs_recompute", False):
            return traj, rid, sess.sim_settings, {}
        for warning in sess.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        if not ik_changes:
            # Recompute with the session's own saved alignment, as the studio would.
            from solvers.session.rerun import ensure_computed  # noqa: PLC0415

            with Progress(f"retarget {sess.name}", enabled=progress) as bar:
                ensure_computed(sess, progress=bar)
            return sess.trajectory, rid, sess.sim_settings, dict(sess.retarget_summary or {})
        clip = session_mod.load_session_clip(sess)
        out = _retarget(clip, rid, sess.alignment_settings, ik, progress,
                        rise_index=getattr(sess, "rise_index", None),
                        sim_settings=None if sim_for is None else sim_for(sess.sim_settings))
        return out.result.trajectory, rid, sess.sim_settings, _summary(out)
    if suffix in CLIP_SUFFIXES:
        rid = robot_id or DEFAULT_ROBOT
        clip = path
        if mot_path is not None:
            from solvers.human.loading import load_clip  # noqa: PLC0415

            clip = load_clip(path, mot_path=mot_path)
        out = _retarget(clip, rid, None, IKSettings().with_changes(**(ik_changes or {})), progress,
                        rise_index=rise_index,
                        sim_settings=None if sim_for is None else sim_for(None), mass_kg=mass_kg)
        return out.result.trajectory, rid, None, _summary(out)
    raise InputError(f"cannot simulate {path}: expected a clip (.c3d/.trc), a session (.json) or .npz")


def _summary(out) -> dict:
    try:
        return dict(out.result.summary())
    except Exception:  # noqa: BLE001 - a summary is informative only
        return {}


def _retarget(clip, robot_id: str, alignment_settings, ik_settings: IKSettings, progress: bool,
              rise_index: int | None = None, sim_settings: SimSettings | None = None,
              mass_kg: float | None = None):
    from solvers.pipeline import retarget_clip  # noqa: PLC0415 - heavy import, only when needed

    with Progress("retarget", enabled=progress) as bar:
        return retarget_clip(clip, robot_id=robot_id, alignment_settings=alignment_settings,
                             ik_settings=ik_settings, rise_index=rise_index, progress=bar,
                             sim_settings=sim_settings, mass_kg=mass_kg)


def sim_settings_from_args(args: argparse.Namespace, base: SimSettings | None) -> SimSettings:
    """``base`` (a session's; None: the defaults) with the simulation flags that were given, each
    checked by its field's rule under the flag's name."""
    return settings_from_args(args, SimSettings, base)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from solvers.sim.playback import simulate  # noqa: PLC0415

    given_flags(args, SimSettings)  # a bad flag is refused before anything is loaded
    ik_changes = given_flags(args, IKSettings)
    if ((args.rise is not None or args.mot is not None or args.mass_kg is not None)
            and args.path.suffix.lower() not in CLIP_SUFFIXES):
        raise InputError("--rise, --mot and --mass-kg apply to a clip (.c3d/.trc), not to a session or "
                         "trajectory")
    from solvers.human.body_mass import check_given_mass_kg  # noqa: PLC0415

    mass_kg = check_given_mass_kg(args.mass_kg)
    mot = None if args.mot is None else resolve_input_path(args.mot, "force file")
    figures = check_plot_paths(args, mot)
    traj, robot_id, session_sim, plan = load_trajectory(
        args.path, ik_changes, args.robot, not args.no_progress, rise_index=args.rise, mot_path=mot,
        sim_for=lambda base: sim_settings_from_args(args, base), mass_kg=mass_kg)
    settings = sim_settings_from_args(args, session_sim)
    desc = load_robot(robot_id)
    with Progress("simulate", unit="sim s", enabled=not args.no_progress) as bar:
        result = simulate(desc, traj, settings, progress=bar, cancel=threading.Event())
    out: dict[str, Any] = result.summary()
    # The controller played, and per actuator its peak torque against the force range and the
    # share of steps at it; for id also its base state and the estimate's errors.
    out.update({k: result.extra[k] for k in ("controller", "base_state", "base_position_error_rms_m",
                                              "base_velocity_error_rms_mps", "qp_failures",
                                              "controller_mass_model", "torques") if k in result.extra})
    # What happened, in the words the Sim tab uses (the flags above are for scripts).
    outcome = sim_outcome(out, {"replay_time_s": result.replay_time_s,
                                "replay_base_quat_wxyz": result.replay_base_quat_wxyz})
    out["outcome"], out["outcome_details"] = outcome.headline, outcome.details
    # The delay check for the PD just played: a session's verdict was solved for its own settings.
    out["pd_warning"] = controller_warning(desc, settings, ik_changes.get("mass_model")) or None
    if plan.get("verdict"):
        # What the plan promised, next to what the simulation found.
        out["plan"] = {k: plan.get(k) for k in ("feasible", "verdict", "time_scale", "lead_in_s",
                                                "planned_margin_min_m")}
    if figures:
        from solvers.session.outputs import keep_backup  # noqa: PLC0415
        from solvers.sim.plots import save_figures  # noqa: PLC0415

        for figure in figures:
            keep_backup(figure, force=args.force)
        out["plots"] = [str(p) for p in save_figures(result, args.plot, title=args.path.name)]
    return out


def check_plot_paths(args: argparse.Namespace, mot: Path | None) -> tuple[Path, ...]:
    """The two figure files --plot names, checked before the run; () without --plot."""
    if args.plot is None:
        return ()
    from solvers.session.outputs import PLOT_SUFFIXES, check_output_path, session_inputs  # noqa: PLC0415
    from solvers.sim.plots import figure_paths  # noqa: PLC0415

    inputs = [args.path, *([] if mot is None else [mot])]
    if args.path.suffix.lower() == ".json" and args.path.is_file():
        inputs += session_inputs(args.path)
    return tuple(check_output_path(f, what="--plot", inputs=inputs, suffixes=PLOT_SUFFIXES)
                 for f in figure_paths(args.plot))
