"""Print the COM identification figures (paper II) and how long each stage takes.

    python benchmarks/identify.py [--n-postures 88] [--seeds 0 1 2] [--noise-scale 1]
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solvers.robot.identification import SensorNoise, run_identification  # noqa: E402
from solvers.robot.registry import load_robot  # noqa: E402


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--n-postures", type=int, default=88)
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--noise-scale", type=float, default=1.0)
    args = p.parse_args()
    desc = load_robot("cb")
    for seed in args.seeds:
        t0 = time.perf_counter()
        result = run_identification(desc, args.n_postures, seed, SensorNoise(scale=args.noise_scale))
        wall = time.perf_counter() - t0
        s = result.summary()
        keep = ("n_postures", "n_eval", "rms_identified_m", "rms_cad_m", "total_mass_identified_kg",
                "total_mass_true_kg", "com_error_vs_truth_m", "com_x_error_vs_truth_m")
        print(json.dumps({"seed": seed, "wall_s": round(wall, 2), **{k: s[k] for k in keep}}))


if __name__ == "__main__":
    main()
