"""`sts-studio ablation`: the paper's thesis as a table.

Each rise (of the built-in clips, or of every recording under the paths given, split as
``sts-studio batch`` splits them: ``solvers.batch.jobs.plan_rises``) is retargeted and simulated
under three IK settings: identified (identified COM, COM hard), cad (CAD COM, COM hard) and
markers-only (COM task off). Each controller of ``--controllers`` gets its own plan, judged for it
(its rehearsal plays that controller), as ``batch --controller`` plans. A harder variant (the same
plans played faster, i.e. a quicker rise) and a heavier robot (more backpack that the CAD model
does not know, rebuilt and re-identified) are added so that a difference shows even where all three
stand up on the default robot at the clip's own speed.
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from solvers.errors import InputError
from solvers.paths import BUILTIN_CLIPS, PROJECT_ROOT
from solvers.robot.registry import DEFAULT_ROBOT, load_robot
from solvers.settings import CONTROLLERS, MASS_MODELS, IKSettings, SimSettings
from studio.cli import add_json_flag
from studio.commands.settings_flags import add_setting_flag, settings_from_args

SETTINGS: tuple[tuple[str, IKSettings], ...] = (
    ("identified", IKSettings(mass_model="identified", com_mode="3d")),
    ("cad", IKSettings(mass_model="cad", com_mode="3d")),
    ("markers-only", IKSettings(mass_model="identified", com_mode="off")),
)
FIGURES = ("stood_up", "fell", "seat_off_s", "com_track_rms_m", "cop_com_rms_m", "min_margin_m",
           "realtime_factor", "duration_s")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ablation",
        help="identified vs CAD COM vs markers-only on the built-in clips (stood up / fell table)",
        description="Retargets each rise under three IK settings and simulates each plan on the true "
        "robot: identified (identified COM, COM hard), cad (CAD COM, COM hard) and markers-only "
        "(COM task off). The rises are the built-in clips', or every rise of every recording under "
        "PATHs (a .trc takes the .mot of the same stem beside it; multi-rise recordings are split, "
        "as in batch). Adds a harder variant, the same plans played faster. Prints a table on "
        "stderr and, with --json, {\"rows\": [...], \"controller_by_mass_model\": {...}} as the "
        "last stdout line.",
        epilog="examples:\n  sts-studio ablation --json\n"
        "  sts-studio ablation --fast-time-scale 0.7 --json\n"
        "  sts-studio ablation assets/clips/sts_natural.c3d --no-harder\n"
        "  sts-studio ablation ../shared/data/real assets/clips --controllers pd,id --no-harder --json\n"
        "  sts-studio ablation --plot /tmp/ablation   # figs. 6 and 7 for every row",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("paths", nargs="*", type=Path,
                   help="recordings or folders of recordings instead of the built-in clips")
    p.add_argument("--clip", type=Path, action="append", default=None,
                   help="a recording to use instead of the built-in ones (repeatable; as PATHs)")
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default: %(default)s)")
    lo, hi = SimSettings.bounds("playback_time_scale")
    p.add_argument("--fast-time-scale", type=float, default=0.8,
                   help="playback time scale of the harder variant (< 1 is a faster rise; default "
                        f"%(default)s; {lo:g} to {hi:g})")
    p.add_argument("--no-harder", action="store_true", help="skip the harder variants")
    p.add_argument("--backpack-kg", type=float, default=10.0,
                   help="extra backpack mass of the heavier-robot variant, which CAD does not know; "
                   "the variant is rebuilt and re-identified (default %(default)s; 0 skips it)")
    add_setting_flag(p, SimSettings, "chair_fixed", "--chair-free", const=False, help="free-standing chair")
    p.add_argument("--controllers", default=SimSettings.default("controller"),
                   help=f"comma-separated playback controllers, each a table axis: {', '.join(CONTROLLERS)} "
                        "(default: %(default)s); id plans on the setting's own mass model")
    p.add_argument("--plot", type=Path, default=None, metavar="PREFIX",
                   help="save figs. 6 and 7 per row as PREFIX_<clip>_<setting>_<variant>_fig6/7.png; "
                   "existing ones are kept as .png.bak unless --force")
    p.add_argument("--force", action="store_true", help="replace existing --plot figures without a .bak")
    p.add_argument("--no-progress", action="store_true", help="no progress bars on stderr")
    add_json_flag(p)
    p.set_defaults(func=run)


def _format_table(rows: list[dict[str, Any]]) -> str:
    head = f"{'clip':<28}{'rise':>5} {'setting':<14}{'variant':<13}{'stood':>6}{'fell':>6}{'seat-off':>9}" \
           f"{'COM rms':>9}{'COP-COM':>9}{'margin':>8}{'ZMPplan':>8}{'RTF':>6}  why not standing"
    lines = [head, "-" * len(head)]

    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    for r in rows:
        rise = "-" if r.get("rise") is None else str(r["rise"])
        if r.get("error"):
            lines.append(f"{r['clip'][:27]:<28}{rise:>5} {r['setting']:<14}{r['variant']:<13}  error: {r['error']}")
            continue
        lines.append(f"{r['clip'][:27]:<28}{rise:>5} {r['setting']:<14}{r['variant']:<13}"
                     f"{'yes' if r['stood_up'] else 'no':>6}{'yes' if r['fell'] else 'no':>6}"
                     f"{f(r['seat_off_s'], '.2f'):>9}{f(r['com_track_rms_m'], '.3f'):>9}"
                     f"{f(r['cop_com_rms_m'], '.3f'):>9}{f(r['min_margin_m'], '.3f'):>8}"
                     f"{f(r.get('planned_zmp_margin_min_m'), '.3f'):>8}"
                     f"{f(r['realtime_factor'], '.0f'):>6}  "
                     f"{r.get('fall_reason') or r.get('not_standing_reason', '')}")
    return "\n".join(lines)


def _format_controller_table(table: dict[str, dict[str, Any]]) -> str:
    head = f"{'controller/setting':<26}{'stood':>7}{'runs':>6}{'COM rms median':>16}{'COM rms mean':>14}"
    lines = [head, "-" * len(head)]

    def mm(v):
        return "-" if v is None else f"{1000 * v:.1f} mm"

    for key, cell in table.items():
        lines.append(f"{key:<26}{cell['stood']:>7}{cell['total']:>6}{mm(cell['com_track_rms_median_m']):>16}"
                     f"{mm(cell['com_track_rms_mean_m']):>14}")
    return "\n".join(lines)


def rise_jobs(paths: list[Path], robot: str) -> list[Any]:
    """One job per rise of the recordings under ``paths`` (the batch's own job planning: a .trc
    takes the .mot beside it, multi-rise recordings are split, a recording that holds no
    sit-to-stand is one refusal job)."""
    from solvers.batch.jobs import Recording, find_recordings, plan_rises  # noqa: PLC0415

    recordings = [Recording(path, mot) for path, mot in find_recordings(paths)]
    if not recordings:
        raise InputError("no .c3d or .trc recordings under the given paths")
    return plan_rises(recordings, ("identified",), robot, [{}], hash_inputs=False)


def run(args: argparse.Namespace) -> dict[str, Any]:

    paths = list(args.paths) + list(args.clip or [])
    if not paths:
        paths = [PROJECT_ROOT / ref for ref in BUILTIN_CLIPS.values()]
    missing = [str(c) for c in paths if not c.exists()]
    if missing:
        raise InputError(f"clip(s) not found: {', '.join(missing)}")
    SimSettings.rule("playback_time_scale")(args.fast_time_scale, "--fast-time-scale")
    desc = load_robot(args.robot)
    base = settings_from_args(args, SimSettings)
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    if not controllers or any(c not in CONTROLLERS for c in controllers):
        raise InputError(f"--controllers: choose from {', '.join(CONTROLLERS)}, got {args.controllers!r}")
    variants = [("clip", base)]
    if not args.no_harder:
        variants.append((f"fast{args.fast_time_scale:g}", replace(base, playback_time_scale=args.fast_time_scale)))
    # The controller axis: every variant under each controller ("pd" keeps the variant's own name).
    variants = [(v if c == "pd" else f"{v}+{c}", replace(s, controller=c)) for c in controllers for v, s in variants]
    robots = [(desc, variants)]
    labels = [v for v, _ in variants]
    if not args.no_harder and args.backpack_kg > 0:
        labels += [_backpack_label(args.backpack_kg) + ("" if c == "pd" else f"+{c}") for c in controllers]
    jobs = rise_jobs(paths, args.robot)
    refused = [{"clip": Path(j.clip).name, "error": j.refusal} for j in jobs if j.refusal is not None]
    for r in refused:
        print(f"{r['clip']}: not run: {r['error']}", file=sys.stderr)
    jobs = [j for j in jobs if j.refusal is None]
    _check_plot_paths(args, jobs, labels)
    import tempfile  # noqa: PLC0415

    # The heavier robot's generated files are scratch: gone when the ablation ends, however it ends.
    with tempfile.TemporaryDirectory(prefix="sts-backpack-") as scratch:
        if not args.no_harder and args.backpack_kg > 0:
            from solvers.robot.variants import with_heavier_backpack  # noqa: PLC0415

            print(f"building and identifying the robot with {args.backpack_kg:g} kg more backpack",
                  file=sys.stderr)
            heavy = with_heavier_backpack(desc, args.backpack_kg, Path(scratch))
            robots.append((heavy, [(_backpack_label(args.backpack_kg) + ("" if c == "pd" else f"+{c}"),
                                    replace(base, controller=c)) for c in controllers]))
        rows: list[dict[str, Any]] = []
        for job in jobs:
            for robot, robot_variants in robots:
                rows.extend(_run_settings(job, robot, robot_variants, args))
    print(_format_table(rows), file=sys.stderr)
    table = controller_table(rows)
    print(_format_controller_table(table), file=sys.stderr)
    return {"rows": rows, "controller_by_mass_model": table, "refused": refused}


def controller_table(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Runs that stood, and the COM tracking RMS (m, median and mean over the runs), by
    "controller/setting" (identified, cad, markers-only): the controller x mass model table (the
    paper's question: with force control, does a wrong COM model matter more or less?). Rows
    that failed before a run (``error``) are not counted."""
    table: dict[str, dict[str, Any]] = {}
    rms: dict[str, list[float]] = {}
    for row in rows:
        if row.get("error"):
            continue
        key = f"{row.get('controller', 'pd')}/{row['setting']}"
        cell = table.setdefault(key, {"stood": 0, "total": 0})
        cell["total"] += 1
        cell["stood"] += int(bool(row.get("stood_up")))
        value = row.get("com_track_rms_m")
        if isinstance(value, (int, float)) and np.isfinite(value):
            rms.setdefault(key, []).append(float(value))
    for key, cell in table.items():
        values = rms.get(key, [])
        cell["com_track_rms_median_m"] = float(np.median(values)) if values else None
        cell["com_track_rms_mean_m"] = float(np.mean(values)) if values else None
    return table


def _backpack_label(backpack_kg: float) -> str:
    return f"pack+{backpack_kg:g}kg"


def _rise_name(job: Any) -> str:
    """The clip's stem, with the rise of a multi-rise recording: natural, labval_sts_5cycles_rise2."""
    stem = Path(job.clip).stem
    return stem if job.rise is None else f"{stem}_rise{job.rise}"


def _plot_prefix(plot: Path, name: str, setting: str, variant: str) -> Path:
    return plot.with_name(f"{plot.name}_{name}_{setting}_{variant}")


def _check_plot_paths(args: argparse.Namespace, jobs: list[Any], variants: list[str]) -> None:
    """Every figure --plot will write, checked before the first retarget."""
    if args.plot is None:
        return
    from solvers.session.outputs import PLOT_SUFFIXES, check_output_path  # noqa: PLC0415
    from solvers.sim.plots import figure_paths  # noqa: PLC0415

    inputs = [Path(j.clip) for j in jobs] + [Path(j.mot) for j in jobs if j.mot is not None]
    for job in jobs:
        for setting, _ in SETTINGS:
            for variant in variants:
                for figure in figure_paths(_plot_prefix(args.plot, _rise_name(job), setting, variant)):
                    check_output_path(figure, what="--plot", inputs=inputs, suffixes=PLOT_SUFFIXES)


def _plan_settings(variants: list[tuple[str, SimSettings]], controller: str, ik: IKSettings) -> SimSettings:
    """The simulation a controller's plan is judged for: its first variant's (the clip's own
    timing), with the id controller on the setting's mass model."""
    settings = next(s for _, s in variants if s.controller == controller)
    settings = replace(settings, playback_time_scale=1.0)
    if controller != "pd" and ik.mass_model in MASS_MODELS:
        settings = replace(settings, controller_mass_model=ik.mass_model)
    return settings


def _run_settings(job: Any, desc, variants: list[tuple[str, SimSettings]],
                  args: argparse.Namespace) -> list[dict[str, Any]]:
    """Retarget one rise (``job``, a ``solvers.batch.jobs.RiseJob``) for ``desc`` under each IK
    setting, once per controller, and simulate every variant of that controller."""
    from solvers.human.loading import load_clip  # noqa: PLC0415
    from solvers.pipeline import place_robot, prepare_rise, retarget  # noqa: PLC0415
    from solvers.settings import AlignmentSettings  # noqa: PLC0415
    from solvers.sim.playback import simulate  # noqa: PLC0415
    from studio.commands._common import Progress  # noqa: PLC0415

    name = _rise_name(job)
    clip_name = Path(job.clip).stem
    try:
        # One rise and one placement serve every setting and controller, as in a batch.
        rise = prepare_rise(load_clip(job.clip, mot_path=job.mot), job.rise)
        placement = place_robot(rise, desc, AlignmentSettings())
    except InputError as exc:
        return [{"clip": clip_name, "rise": job.rise, "setting": setting, "variant": variant,
                 "error": str(exc)} for setting, _ in SETTINGS for variant, _ in variants]
    controllers = list(dict.fromkeys(s.controller for _, s in variants))
    rows: list[dict[str, Any]] = []
    for setting_name, ik in SETTINGS:
        for controller in controllers:
            plan_settings = _plan_settings(variants, controller, ik)
            with Progress(f"retarget {name} {setting_name} ({controller})", enabled=not args.no_progress) as bar:
                out = retarget(rise, placement, replace(ik), progress=bar, sim_settings=plan_settings)
            traj = out.result.trajectory
            try:
                planned_zmp_margin = out.result.summary().get("zmp_margin_min_m")
            except Exception:  # noqa: BLE001 - informative only
                planned_zmp_margin = None
            for variant, sim_settings in variants:
                if sim_settings.controller != controller:
                    continue
                if controller != "pd" and ik.mass_model in MASS_MODELS:
                    # The controller knows the robot as this setting's plan does.
                    sim_settings = replace(sim_settings, controller_mass_model=ik.mass_model)
                with Progress(f"{name} {setting_name} {variant}", unit="sim s",
                              enabled=not args.no_progress) as bar:
                    result = simulate(desc, traj, sim_settings, progress=bar)
                row = {"clip": clip_name, "rise": job.rise, "setting": setting_name, "variant": variant,
                       "mass_model": ik.mass_model, "com_mode": ik.com_mode,
                       "controller": sim_settings.controller, "playback_time_scale": sim_settings.playback_time_scale,
                       "plan_time_scale": float(out.result.time_scale), "verdict": out.result.verdict()}
                row.update(result.summary())
                # The IK's multibody ZMP margin of the plan (clip timing), the outcome's predictor.
                row["planned_zmp_margin_min_m"] = planned_zmp_margin
                if args.plot is not None:
                    from solvers.session.outputs import keep_backup  # noqa: PLC0415
                    from solvers.sim.plots import figure_paths, save_figures  # noqa: PLC0415

                    prefix = _plot_prefix(args.plot, name, setting_name, variant)
                    for figure in figure_paths(prefix):
                        keep_backup(figure, force=args.force)
                    row["plots"] = [str(p) for p in save_figures(
                        result, prefix, title=f"{name}, {setting_name}, {variant}")]
                rows.append(row)
                print(f"{name} {setting_name} {variant}: stood_up={row['stood_up']} "
                      f"fell={row['fell']} {row['fall_reason']}", file=sys.stderr)
    return rows
