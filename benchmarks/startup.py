"""Wall time of the commands a user types, against the bare import of the numerics they need.

    python benchmarks/startup.py [--repeats 5]

Prints the median of each (s) and the time beyond `python -c "import numpy, placo, mujoco"` in the
same run. The commands take turns within each repeat, so a load that comes and goes on a shared
machine lands on all of them alike rather than on whichever ran then. Goals: `--help` <= 0.3 s;
`retarget` <= 0.8 s and `simulate SESSION` <= 0.5 s beyond the bare import.
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CLIP = ROOT / "assets" / "clips" / "sts_natural.c3d"


def wall(cmd: list[str]) -> float:
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    elapsed = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"{' '.join(cmd)} failed:\n{proc.stderr[-2000:]}")
    return elapsed


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args(argv)
    py = sys.executable
    cli = [py, "-m", "studio"]
    with tempfile.TemporaryDirectory() as tmp:
        session = Path(tmp) / "natural.json"
        wall(cli + ["retarget", str(CLIP), "--session", str(session)])
        rows = [
            ("python -c 'import numpy, placo, mujoco'", [py, "-c", "import numpy, placo, mujoco"]),
            ("sts-studio --help", cli + ["--help"]),
            ("sts-studio retarget natural", cli + ["retarget", str(CLIP), "--json"]),
            ("sts-studio simulate SESSION", cli + ["simulate", str(session), "--json", "--no-progress"]),
        ]
        runs: dict[str, list[float]] = {label: [] for label, _ in rows}
        for _ in range(args.repeats):
            for label, cmd in rows:
                runs[label].append(wall(cmd))
        times = {label: statistics.median(r) for label, r in runs.items()}
    bare = times[rows[0][0]]
    print(f"{'command':40s} {'median s':>9s} {'beyond import s':>16s}")
    for label, _ in rows:
        beyond = "" if label == rows[0][0] else f"{times[label] - bare:16.3f}"
        print(f"{label:40s} {times[label]:9.3f} {beyond}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
