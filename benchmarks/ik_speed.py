"""IK speed on the default robot and the natural built-in clip, with the studio's settings.

Prints frames solved per second (target >= 1000) and the latency of re-solving one frame after a
weight change (target <= 5 ms). ``--against REV`` times git revision REV's solver the same way
(same clip, robot and assets, this script's measuring code; see ``benchmarks/against.py``), in
alternating fresh interpreters so that load on a shared machine hits both alike, and prints each
figure's medians and the ratio new / old.

    python benchmarks/ik_speed.py [--clip assets/clips/sts_natural.c3d] [--repeats 3]
    python benchmarks/ik_speed.py --against 714c16a [--rounds 4] [--json]
"""
from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _solver_api():
    """The functions the measurement calls, where the tree under test keeps them (the loaders moved
    to human/loading.py and robot/registry.py in the issue 27 splits)."""
    try:
        from solvers.human.loading import load_clip
    except ImportError:
        from solvers.human.clip import load_clip  # type: ignore[no-redef]
    try:
        from solvers.robot.registry import load_robot
    except ImportError:
        from solvers.robot.description import load_robot  # type: ignore[no-redef]
    try:
        from solvers.retarget.planner import solve_clip
    except ImportError:  # before the planner split, the retargeter solved its own clip

        def solve_clip(r):  # type: ignore[misc]
            return r.solve_clip()
    return load_clip, load_robot, solve_clip


def measure(clip_path: str, repeats: int) -> dict:
    from solvers.human.segment_model import estimate_human
    from solvers.retarget.alignment import align
    from solvers.retarget.retargeter import Retargeter
    from solvers.settings import IKSettings

    load_clip, load_robot, solve_clip = _solver_api()
    desc = load_robot()
    clip = load_clip(clip_path)
    human = estimate_human(clip)
    alignment = align(clip, human, desc)
    t0 = time.perf_counter()
    r = Retargeter(clip, human, desc, alignment, IKSettings())
    build_s = time.perf_counter() - t0
    fps, wall_fps, cpu_fps = [], [], []
    for _ in range(repeats):
        t, c = time.perf_counter(), time.process_time()
        fps.append(solve_clip(r).fps)
        # The whole Solve clip, checks and re-plans included, whatever the solver counts in fps;
        # by the wall clock, and by this process's CPU time, which other programs on a shared
        # machine disturb far less.
        wall_fps.append(int(clip.n_frames) / (time.perf_counter() - t))
        cpu_fps.append(int(clip.n_frames) / (time.process_time() - c))
    latencies, cpu_latencies = [], []
    frame = r.seat_off_frame + 20
    for k in range(50):
        t, c = time.perf_counter(), time.thread_time()
        r.set_weight("arms", 0.5 + 0.01 * k)
        r.solve_frame(frame)
        latencies.append(time.perf_counter() - t)
        cpu_latencies.append(time.thread_time() - c)
    import solvers

    return {"solvers": str(Path(solvers.__file__).parent), "clip": Path(clip_path).name,
            "frames": int(clip.n_frames), "markers": len(r.marker_tasks),
            "iterations": int(r.settings.iterations), "build_s": build_s, "fps": fps,
            "solve_clip_wall_fps": wall_fps, "solve_clip_cpu_fps": cpu_fps,
            "latency_median_s": statistics.median(latencies), "latency_max_s": max(latencies),
            "latency_cpu_median_s": statistics.median(cpu_latencies)}


def report(m: dict) -> None:
    print(f"clip: {m['clip']}, {m['frames']} frames, {m['markers']} marker tasks, "
          f"{m['iterations']} iterations/frame")
    print(f"build (augmented model + two seat passes): {m['build_s'] * 1000:.0f} ms")
    print(f"fps (median of {len(m['fps'])}): {statistics.median(m['fps']):.0f}  "
          f"(all: {', '.join(f'{f:.0f}' for f in m['fps'])}); whole Solve clip "
          f"{statistics.median(m['solve_clip_wall_fps']):.0f} frames/s")
    print(f"weight change -> frame re-solved: median {m['latency_median_s'] * 1000:.2f} ms, "
          f"max {m['latency_max_s'] * 1000:.2f} ms")



def compare(rev: str, clip_path: str, repeats: int, rounds: int, as_json: bool) -> None:
    from against import Figure, interleaved, print_ratios, ratios

    figures = [
        Figure("fps", lambda m: statistics.median(m["fps"]), True, "frames/s, the solver's own"),
        Figure("solve_clip_wall_fps", lambda m: statistics.median(m["solve_clip_wall_fps"]), True,
               "frames/s, whole Solve clip"),
        Figure("solve_clip_cpu_fps", lambda m: statistics.median(m["solve_clip_cpu_fps"]), True,
               "frames per CPU second, whole Solve clip"),
        Figure("weight_to_resolve_ms", lambda m: 1000 * m["latency_median_s"], False, "ms, median"),
        Figure("weight_to_resolve_cpu_ms", lambda m: 1000 * m["latency_cpu_median_s"], False,
               "CPU ms, median"),
        Figure("build_ms", lambda m: 1000 * m["build_s"], False, "ms"),
    ]
    runs = interleaved(rev, "ik_speed.py", ["--clip", clip_path, "--repeats", str(repeats)], rounds)
    result = ratios(rev, runs, figures)
    if as_json:
        print(json.dumps(result))
    else:
        print_ratios(result)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--clip", default=str(ROOT / "assets/clips/sts_natural.c3d"))
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--against", metavar="REV", help="also time git revision REV, alternating runs")
    parser.add_argument("--rounds", type=int, default=4, help="with --against: runs of each tree")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    args = parser.parse_args()
    clip_path = str(Path(args.clip).resolve())
    if args.against:
        compare(args.against, clip_path, args.repeats, args.rounds, args.json)
    elif args.json:
        print(json.dumps(measure(clip_path, args.repeats)))
    else:
        report(measure(clip_path, args.repeats))


if __name__ == "__main__":
    main()
