"""IK speed on the default robot and the natural built-in clip, with the studio's settings.

Prints frames solved per second (target >= 1000) and the latency of re-solving one frame after a
weight change (target <= 5 ms).

    python benchmarks/ik_speed.py [--clip assets/clips/sts_natural.c3d] [--repeats 3]
"""
from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    from solvers.retarget.alignment import align
    from solvers.human.clip import load_clip
    from solvers.human.segment_model import estimate_human
    from solvers.retarget.retargeter import Retargeter
    from solvers.robot.description import load_robot
    from solvers.settings import IKSettings

    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--clip", default=str(ROOT / "assets/clips/sts_natural.c3d"))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    desc = load_robot()
    clip = load_clip(args.clip)
    human = estimate_human(clip)
    alignment = align(clip, human, desc)
    t0 = time.perf_counter()
    r = Retargeter(clip, human, desc, alignment, IKSettings())
    build_s = time.perf_counter() - t0
    fps = []
    for _ in range(args.repeats):
        fps.append(r.solve_clip().fps)
    latencies = []
    frame = r.seat_off_frame + 20
    for k in range(50):
        t = time.perf_counter()
        r.set_weight("arms", 0.5 + 0.01 * k)
        r.solve_frame(frame)
        latencies.append(time.perf_counter() - t)
    print(f"clip: {Path(args.clip).name}, {clip.n_frames} frames, {len(r.marker_tasks)} marker tasks, "
          f"{r.settings.iterations} iterations/frame")
    print(f"build (augmented model + two seat passes): {build_s * 1000:.0f} ms")
    print(f"fps (median of {args.repeats}): {statistics.median(fps):.0f}  (all: {', '.join(f'{f:.0f}' for f in fps)})")
    print(f"weight change -> frame re-solved: median {statistics.median(latencies) * 1000:.2f} ms, "
          f"max {max(latencies) * 1000:.2f} ms")


if __name__ == "__main__":
    main()
