"""`sts-studio build-robot`: regenerate a robot's URDF, MJCF, meshes and sitting posture."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any


from solvers.robot.registry import DEFAULT_ROBOT, load_robot
from studio.cli import add_json_flag


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "build-robot",
        help="regenerate the robot's URDF (CAD), MJCF (true), meshes and measured sitting posture",
        description="Writes assets/robots/<id>/ from the robot's Python description, then settles the "
        "true robot onto a chair in MuJoCo to measure its sitting posture.",
        epilog="examples:\n  sts-studio build-robot\n  sts-studio build-robot --out /tmp/cb --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--robot", default=DEFAULT_ROBOT, help="robot id (default: %(default)s)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: the robot's assets folder); its generated files are "
                   "rewritten in place, without a .bak; a system folder or a file is refused")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from solvers.robot.build import build_robot

    import dataclasses
    import json

    from solvers.robot.build import feet_load_share, hold_sitting_scene

    desc = load_robot(args.robot)
    if args.out is not None:
        from solvers.session.outputs import check_output_path

        args.out = check_output_path(args.out, what="--out", folder=True)
    built = build_robot(desc, args.out)
    spec = desc.spec()
    posture = json.loads(built.sitting.read_text())
    # The seated robot held for 2 s in MuJoCo on the posture just written.
    held = dataclasses.replace(desc, directory=built.sitting.parent) if args.out is not None else desc
    drift, model, data = hold_sitting_scene(held, 2.0)
    return {
        "robot": desc.robot_id,
        "urdf": str(built.urdf),
        "mjcf": str(built.mjcf),
        "sitting": str(built.sitting),
        "meshes": len(built.meshes),
        "actuated_joints": len(spec.joints),
        "mass_cad_kg": spec.total_mass("cad"),
        "mass_true_kg": spec.total_mass("true"),
        "seat_height_m": posture["seat_height_m"],
        "hold_2s_base_drift_m": drift.base_translation_m,
        "hold_2s_base_tilt_rad": drift.base_tilt_rad,
        "feet_weight_share": feet_load_share(model, data, held),
        "chair_force_n": drift.chair_force_n,
    }
