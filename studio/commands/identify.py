"""`sts-studio identify`: identify the robot's COM from static postures (paper section II)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from solvers.errors import InputError
from solvers.robot.registry import DEFAULT_ROBOT, load_robot
from studio.cli import add_json_flag

EPILOG = """\
The simulated true robot (MuJoCo) is settled in N statically stable standing postures; joint
torques, sole force/torque and joint angles (with sensor noise) feed the weighted least squares of
eq. (8) on a 5-link sagittal model. 10 % of the postures are held out: the predicted COM x is
compared with the measured COP x there, for identified and CAD parameters.

Writes assets/robots/<id>/cb_identified.urdf (the IK's default mass model) and identification.json
unless --no-write.

examples:
  sts-studio identify
  sts-studio identify --json
  sts-studio identify --n-postures 40 --seed 3 --noise-scale 2 --no-write --json
  sts-studio identify --plot /tmp/com_identification.png
  sts-studio identify --full-model --no-write --json   # also the 10-parameter-per-body variant
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "identify",
        help="identify the robot's mass model from simulated static postures (writes the IK model)",
        description="Robot COM identification by least squares on static postures (paper II).",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default: %(default)s)")
    p.add_argument("--n-postures", type=int, default=88,
                   help="static postures to record (default: %(default)s, as the paper)")
    p.add_argument("--seed", type=int, default=0, help="seed of postures, noise and split (default: 0)")
    p.add_argument("--noise-scale", type=float, default=1.0,
                   help="multiplies the default sensor noise; 0 = noise-free (default: %(default)s)")
    p.add_argument("--plot", type=Path, default=None, metavar="FILE",
                   help="save a PNG comparing CAD and identified COM over the postures (.png, .pdf or "
                   ".svg); an existing file is kept as FILE.bak unless --force")
    p.add_argument("--force", action="store_true", help="replace an existing --plot without a .bak")
    p.add_argument("--full-model", action="store_true",
                   help="also fit every body's 10 parameters (pinocchio regressor) and check them")
    p.add_argument("--no-write", action="store_true",
                   help="do not write the identified URDF and identification.json")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from tqdm import tqdm

    from solvers.robot.identification import (
        SensorNoise,
        identify_full_model,
        plot_com_over_postures,
        run_identification,
        write_identification_json,
        write_identified_urdf,
    )

    if args.n_postures < 10:
        raise InputError(f"--n-postures must be at least 10, got {args.n_postures}")
    if args.noise_scale < 0:
        raise InputError(f"--noise-scale must be >= 0, got {args.noise_scale}")
    desc = load_robot(args.robot)
    if args.plot is not None:
        from solvers.session.outputs import PLOT_SUFFIXES, check_output_path

        args.plot = check_output_path(args.plot, what="--plot", suffixes=PLOT_SUFFIXES,
                                      inputs=(desc.urdf_path, desc.mjcf_path, desc.identified_urdf_path))
    bar = tqdm(total=args.n_postures, desc="settling postures", unit="posture", file=sys.stderr,
               leave=False)

    def progress(done: int, total: int) -> None:
        bar.total = total
        bar.n = done
        bar.refresh()

    try:
        result = run_identification(desc, n_postures=args.n_postures, seed=args.seed,
                                    noise=SensorNoise(scale=args.noise_scale), progress=progress)
    finally:
        bar.close()
    summary = result.summary()
    if args.full_model:
        summary.update(identify_full_model(desc, result).summary())
    if not args.no_write:
        write_identified_urdf(desc, result)
        write_identification_json(desc, result)
        print(f"wrote {desc.identified_urdf_path}", file=sys.stderr)
    if args.plot is not None:
        from solvers.session.outputs import keep_backup

        keep_backup(args.plot, force=args.force)
        plot_com_over_postures(result, args.plot)
        print(f"wrote {args.plot}", file=sys.stderr)
    return summary
