"""IK speed on the default robot and the natural built-in clip, with the studio's settings.

Prints frames solved per second (target >= 1000) and the latency of re-solving one frame after a
weight change (target <= 5 ms). ``--against REV`` also times the solver of git revision REV (same
clip, robot and assets), alternating runs of the two so that load on a shared machine hits both
alike, and prints the medians side by side.

    python benchmarks/ik_speed.py [--clip assets/clips/sts_natural.c3d] [--repeats 3]
    python benchmarks/ik_speed.py --against HEAD~1 [--rounds 3]
"""
from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def measure(clip_path: str, repeats: int) -> dict:
    from solvers.retarget.alignment import align
    from solvers.human.loading import load_clip
    from solvers.human.segment_model import estimate_human
    from solvers.retarget.planner import solve_clip
    from solvers.retarget.retargeter import Retargeter
    from solvers.robot.registry import load_robot
    from solvers.settings import IKSettings

    desc = load_robot()
    clip = load_clip(clip_path)
    human = estimate_human(clip)
    alignment = align(clip, human, desc)
    t0 = time.perf_counter()
    r = Retargeter(clip, human, desc, alignment, IKSettings())
    build_s = time.perf_counter() - t0
    fps = [solve_clip(r).fps for _ in range(repeats)]
    latencies = []
    frame = r.seat_off_frame + 20
    for k in range(50):
        t = time.perf_counter()
        r.set_weight("arms", 0.5 + 0.01 * k)
        r.solve_frame(frame)
        latencies.append(time.perf_counter() - t)
    return {"clip": Path(clip_path).name, "frames": int(clip.n_frames), "markers": len(r.marker_tasks),
            "iterations": int(r.settings.iterations), "build_s": build_s, "fps": fps,
            "latency_median_s": statistics.median(latencies), "latency_max_s": max(latencies)}


def report(m: dict) -> None:
    print(f"clip: {m['clip']}, {m['frames']} frames, {m['markers']} marker tasks, "
          f"{m['iterations']} iterations/frame")
    print(f"build (augmented model + two seat passes): {m['build_s'] * 1000:.0f} ms")
    print(f"fps (median of {len(m['fps'])}): {statistics.median(m['fps']):.0f}  "
          f"(all: {', '.join(f'{f:.0f}' for f in m['fps'])})")
    print(f"weight change -> frame re-solved: median {m['latency_median_s'] * 1000:.2f} ms, "
          f"max {m['latency_max_s'] * 1000:.2f} ms")


def tree_at(rev: str, into: Path) -> Path:
    """``solvers/`` of git revision ``rev`` under ``into``, beside this checkout's assets."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev, "solvers"], check=True,
                         capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as archive:
        archive.extractall(into, filter="data")
    (into / "assets").symlink_to(ROOT / "assets")
    return into


def measure_in(tree: Path, clip_path: str, repeats: int) -> dict:
    """One measurement in a fresh interpreter that imports ``solvers`` from ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, __file__, "--clip", clip_path, "--repeats", str(repeats), "--json"],
                         cwd=tree, env=env, check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def compare(rev: str, clip_path: str, repeats: int, rounds: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        trees = {rev: tree_at(rev, Path(tmp)), "working tree": ROOT}
        runs: dict[str, list[dict]] = {name: [] for name in trees}
        for _ in range(rounds):
            for name, tree in trees.items():
                runs[name].append(measure_in(tree, clip_path, repeats))
    for name, ms in runs.items():
        fps = [statistics.median(m["fps"]) for m in ms]
        latency = [m["latency_median_s"] * 1000 for m in ms]
        print(f"{name:>14}: fps median {statistics.median(fps):.0f} (runs: {', '.join(f'{f:.0f}' for f in fps)}), "
              f"weight change -> re-solve median {statistics.median(latency):.2f} ms")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clip", default=str(ROOT / "assets/clips/sts_natural.c3d"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--against", metavar="REV", help="also time git revision REV, alternating runs")
    parser.add_argument("--rounds", type=int, default=3, help="with --against: runs of each")
    parser.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    clip_path = str(Path(args.clip).resolve())
    if args.against:
        compare(args.against, clip_path, args.repeats, args.rounds)
    elif args.json:
        print(json.dumps(measure(clip_path, args.repeats)))
    else:
        report(measure(clip_path, args.repeats))


if __name__ == "__main__":
    main()
