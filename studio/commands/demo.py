"""`sts-studio demo`: (re)generate the built-in demonstration clips and their truth files."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from studio.cli import add_json_flag

REPO_ROOT = Path(__file__).resolve().parents[2]


EPILOG = """\
Simulates the built-in demonstrator (1.70 m, 68 kg, non-de-Leva mass distribution) standing up from a
0.45 m chair in two styles, and writes sts_natural.c3d / sts_elderly.c3d (Plug-in-Gait markers at
100 Hz, chair and feet TYPE-2 plates at 1 kHz) with sts_<style>_truth.npz (true COM). Deterministic.

examples:
  sts-studio demo
  sts-studio demo --out /tmp/clips --json
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo", help="write the built-in sit-to-stand clips (natural, elderly) as C3D files",
        description="Generate the built-in demonstration clips.",
        epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--out", default=str(REPO_ROOT / "assets" / "clips"),
                   help="output folder (default: assets/clips)")
    add_json_flag(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> dict[str, Any]:
    from solvers.demonstrator import write_demo_clips

    paths = write_demo_clips(args.out)
    return {
        "clips": [str(p) for p in paths],
        "truth": [str(p.with_name(p.stem + "_truth.npz")) for p in paths],
    }
