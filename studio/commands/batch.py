"""`sts-studio batch`: every rise of every recording under some paths, retargeted and simulated."""
from __future__ import annotations

import argparse
import os
import sys
from typing import Any

from solvers.errors import InputError
from solvers.robot.registry import DEFAULT_ROBOT
from studio.cli import add_json_flag
from solvers.settings import SimSettings
from studio.commands._common import Progress, controller_warning
from studio.commands.settings_flags import (add_chair_flag, add_controller_flags, add_gain_flags,
                                            add_hold_and_chair_flags, add_real_robot_flags, chair_height_from_arg,
                                            given_flags, swept)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "batch",
        help="retarget and simulate every rise of every recording under PATHs",
        description="Finds every C3D/TRC under the paths (a .trc takes the .mot of the same stem "
        "beside it), or reads them from --manifest, splits multi-rise recordings, and for every rise "
        "and every simulation setting of the grid runs the COM plan, the IK and the MuJoCo playback "
        "for each arm of --models. Recordings that are not sit-to-stand get an error row and are "
        "not counted. A table goes to stderr; with --json the last stdout line is "
        '{"rises": [...], "summary": {MODEL: {"stood", "total", "feasible"}}}. With --out each '
        "rise's rows are written to a results table (.parquet or .jsonl) as the rise finishes, and "
        "--resume skips the rises the table already holds for the same input and settings.",
        epilog="examples:\n"
        "  sts-studio batch ../shared/data/real assets/clips --json\n"
        "  sts-studio batch assets/clips --models identified,cad,markers --json\n"
        "  sts-studio batch ../shared/data/real --out results.parquet --resume\n"
        "  sts-studio batch assets/clips --gain-scale 0.75,1,1.5 --delay-ms 0,5 --out sweep.jsonl "
        "--plot plots\n"
        "  sts-studio batch --manifest library.csv --engine ray --address auto --out lib.parquet",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("paths", nargs="*", help="recordings or folders of recordings")
    p.add_argument("--manifest", default=None, metavar="FILE.csv",
                   help="a CSV of recordings (columns: path, and optionally mot, mass_kg, rise); "
                        "relative paths are read from the manifest's folder")
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default: %(default)s)")
    p.add_argument("--mass-kg", type=float, default=None,
                   help="body mass of the person in every recording, kg, for one person's recordings "
                        "(default: each recording's own, from its force plates; else 70 kg)")
    p.add_argument("--models", default="identified",
                   help="comma-separated arms: identified, cad, markers (default: %(default)s)")
    p.add_argument("--jobs", type=int, default=min(2, os.cpu_count() or 1),
                   help="worker processes, or CPUs of the local Ray cluster (default: %(default)s)")
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine; ray: one Ray task per rise "
                        "(pip install -e '.[ray]') (default: %(default)s)")
    p.add_argument("--address", default=None,
                   help="with --engine ray: join a running cluster ('auto' or ray://HOST:PORT) "
                        "instead of starting a local one")
    p.add_argument("--out", default=None, metavar="TABLE",
                   help="results table, .parquet or .jsonl: one row per rise, arm and setting, "
                        "durable as each rise finishes")
    p.add_argument("--resume", action="store_true",
                   help="continue --out: skip every rise it holds for the same input and settings")
    p.add_argument("--plot", default=None, metavar="DIR",
                   help="write PNGs of the batch: success rate by clip and setting, and the planned "
                        "margin against the outcome")
    add_gain_flags(p, sweep=True)
    add_real_robot_flags(p, sweep=True)
    add_hold_and_chair_flags(p)
    add_controller_flags(p, default_words="{}")
    add_chair_flag(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    add_json_flag(p)
    p.set_defaults(func=run)


def sim_grid(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Every combination of the swept simulation settings, in the order the flags list them, each
    value checked by its field's rule under its flag's name."""
    fixed = given_flags(args, SimSettings)
    return [{"gain_scale": g, "delay_ms": d, "noise": n, **fixed}
            for g in swept(args, SimSettings, "gain_scale") for d in swept(args, SimSettings, "delay_ms")
            for n in swept(args, SimSettings, "noise")]


def run(args: argparse.Namespace) -> dict[str, Any]:
    from solvers.batch import MODELS, Recording, find_recordings, plan_rises, summarise, table
    from solvers.batch import runner
    from solvers.batch.results import SUFFIXES, journal_path
    from solvers.session.outputs import check_output_path

    models = tuple(m.strip() for m in args.models.split(",") if m.strip())
    unknown = [m for m in models if m not in MODELS]
    if unknown or not models:
        raise InputError(f"unknown model(s) {unknown}; choose from {', '.join(MODELS)}")
    if args.jobs < 1:
        raise InputError("--jobs must be at least 1")
    if args.address is not None and args.engine != "ray":
        raise InputError("--address is for --engine ray")
    if args.resume and args.out is None:
        raise InputError("--resume continues a results table: name it with --out")
    if args.engine == "ray":
        from solvers.batch.engines import import_ray

        import_ray()  # says how to install it before any work
    from solvers.human.body_mass import check_given_mass_kg

    mass_kg = check_given_mass_kg(args.mass_kg)
    sims = sim_grid(args)
    if args.manifest is not None:
        from solvers.batch.manifest import read_manifest

        if args.paths:
            raise InputError("give recordings as PATHs or as --manifest, not both")
        recordings = read_manifest(args.manifest)
    else:
        if not args.paths:
            raise InputError("name recordings: PATHs or --manifest FILE.csv")
        recordings = [Recording(path, mot) for path, mot in find_recordings(args.paths)]
    if not recordings:
        raise InputError("no .c3d or .trc recordings under the given paths")
    inputs = [r.path for r in recordings] + [r.mot for r in recordings if r.mot is not None]
    out = None
    if args.out is not None:
        out = check_output_path(args.out, inputs=inputs, suffixes=SUFFIXES)
        if not args.resume and (out.exists() or journal_path(out).exists()):
            raise InputError(f"--out {args.out} exists: add --resume to continue it, or remove it "
                             "to start afresh")
    plot_dir = check_output_path(args.plot, what="--plot", folder=True) if args.plot else None
    chair = chair_height_from_arg(args.chair_height, args.robot)
    jobs = plan_rises(recordings, models, args.robot, sims, chair_height_m=chair, mass_kg=mass_kg)
    with Progress("batch", unit="rise", enabled=not args.no_progress) as progress:
        rows = runner.run(jobs, engine=args.engine, n_jobs=args.jobs, address=args.address, out=out,
                          resume=args.resume, progress=progress)
    print(table(rows), file=sys.stderr)
    summary = summarise(rows, models)
    print("summary: " + ", ".join(f"{m} stood {s['stood']}/{s['total']}" for m, s in summary.items()),
          file=sys.stderr)
    plots: list[str] = []
    if plot_dir is not None:
        from solvers.batch.plots import write_plots

        plots = [str(p) for p in write_plots(rows, plot_dir)]
        print(f"plots: {', '.join(plots)}", file=sys.stderr)
    # The joint PD's delay check holds for every rise alike (the robot and the settings): once
    # per setting of the grid.
    from solvers.batch.jobs import sim_settings
    from solvers.robot.registry import load_robot

    desc = load_robot(args.robot)
    warnings = []
    for sim in sims:
        settings = sim_settings(sim)
        text = controller_warning(desc, settings)
        if text:
            where = f" ({settings.in_words()})" if len(sims) > 1 else ""
            warnings.append(text)
            print(f"joint PD, every rise{where}: {text}", file=sys.stderr)
    pd_warning = "; ".join(dict.fromkeys(warnings)) or None
    result: dict[str, Any] = {"rises": rows, "summary": summary, "pd_warning": pd_warning}
    if out is not None:
        result["out"] = str(out)
    if plots:
        result["plots"] = plots
    return result
