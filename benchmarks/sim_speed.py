"""Simulation speed: PD playback with full trace recording vs bare ``mj_step`` on the same model.

    python benchmarks/sim_speed.py                      # natural clip if retargetable, else a seated hold
    python benchmarks/sim_speed.py --trajectory t.npz   # a saved RobotTrajectory (traj_* arrays)

Prints realtime factors (simulated seconds per wall second) and the ratio playback / bare. The
playback figure is what ``simulate`` reports as ``realtime_factor`` (stepping with recording of
every sensor at every step); the post-run analysis (COP, margins, FK COM estimates) is timed apart.
The PD on delayed or noisy measurements steps in Python (one ``mj_step`` per step); its figure is
measured with ``--noise`` (default 1) so that the run does not stop early at a fall.
The id controller (whole-body inverse dynamics, one placo QP per 2 ms step, estimated base state)
is timed in the same run, interleaved with the PD: its realtime factor and its cost as a ratio to
the PD playback's (wall time per simulated second), the issue's target being <= 40x.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import mujoco
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from solvers.robot.description import PROJECT_ROOT  # noqa: E402
from solvers.robot.registry import load_robot  # noqa: E402
from solvers.settings import SimSettings  # noqa: E402
from solvers.sim.controller import joint_targets, seated_qpos, settle  # noqa: E402
from solvers.sim.playback import simulate  # noqa: E402
from solvers.sim.scene import apply_gains, build_sim_scene, chair_from_posture  # noqa: E402
from solvers.trajectory import RobotTrajectory  # noqa: E402

NATURAL = PROJECT_ROOT / "assets" / "clips" / "sts_natural.c3d"


def seated_hold(desc, seconds: float = 4.0, rate_hz: float = 100.0) -> RobotTrajectory:
    sit = desc.sitting_posture()
    names = list(sit.joints_rad)
    t = np.arange(0.0, seconds, 1.0 / rate_hz)
    n = t.size
    com = np.tile([-0.19, 0.0, 0.58], (n, 1))
    return RobotTrajectory(t, names, np.tile([sit.joints_rad[k] for k in names], (n, 1)),
                           np.tile(sit.base_pos_m, (n, 1)), np.tile(sit.base_quat_wxyz, (n, 1)),
                           com, com, float("nan"))


def pick_trajectory(desc, path: Path | None) -> tuple[RobotTrajectory, str]:
    if path is not None:
        return RobotTrajectory.from_arrays(dict(np.load(path))), str(path)
    if NATURAL.exists() and desc.identified_urdf_path.exists():
        try:
            from solvers.pipeline import retarget_clip

            return retarget_clip(NATURAL).result.trajectory, str(NATURAL.relative_to(PROJECT_ROOT))
        except ImportError:
            pass
    return seated_hold(desc), "seated hold (built-in clip or identified model not available)"


def bare_step_rtf(desc, traj: RobotTrajectory, sim_s: float, python_loop: bool) -> float:
    """mj_step on the same scene, gains, timestep, seated start and control sequence, recording nothing.

    ``python_loop``: one ``mj_step`` call per step with the step's controls (the usual baseline).
    Otherwise ``mj_step(nstep=...)`` in 0.1 s blocks with the block's first controls held.
    """
    scene = build_sim_scene(desc, chair_from_posture(desc.sitting_posture()))
    model = scene.model
    apply_gains(model, SimSettings())
    data = mujoco.MjData(model)
    q0 = seated_qpos(model, scene, traj)
    tg = joint_targets(model, traj, q0, 1.0, 1.0)
    settle(model, data, scene, q0, tg.ctrl[0])
    n = min(int(round(sim_s / model.opt.timestep)), tg.ctrl.shape[0])
    ctrl = tg.ctrl
    t0 = time.perf_counter()
    if python_loop:
        step = mujoco.mj_step
        for k in range(n):
            data.ctrl[:] = ctrl[k]
            step(model, data)
    else:
        block = 50
        for k in range(0, n, block):
            data.ctrl[:] = ctrl[k]
            mujoco.mj_step(model, data, nstep=min(block, n - k))
    return n * model.opt.timestep / (time.perf_counter() - t0)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trajectory", type=Path, default=None)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--noise", type=float, default=1.0, help="noise of the delayed/noisy-PD run")
    ap.add_argument("--delay-ms", type=float, default=0.0, help="delay of the delayed/noisy-PD run")
    ap.add_argument("--id-repeats", type=int, default=2, help="runs of the id controller (each ~real time)")
    args = ap.parse_args()
    if args.repeats < 1 or args.id_repeats < 0:
        ap.error("--repeats must be at least 1 and --id-repeats at least 0")
    desc = load_robot("cb")
    traj, source = pick_trajectory(desc, args.trajectory)
    runs, totals, bare_py_runs, bare_c_runs, fb_runs = [], [], [], [], []
    result = None
    fb_settings = SimSettings(noise=args.noise, delay_ms=args.delay_ms)
    fb_result = None
    id_runs, id_result = [], None
    id_settings = SimSettings(controller="id")
    # Interleaved, so load from other processes on this 2-core machine hits both sides alike.
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        result = simulate(desc, traj, SimSettings())
        totals.append(result.duration_s / (time.perf_counter() - t0))
        runs.append(result.realtime_factor)
        bare_py_runs.append(bare_step_rtf(desc, traj, result.duration_s, True))
        bare_c_runs.append(bare_step_rtf(desc, traj, result.duration_s, False))
        fb_result = simulate(desc, traj, fb_settings)
        fb_runs.append(fb_result.realtime_factor)
        if args.id_repeats > len(id_runs):
            id_result = simulate(desc, traj, id_settings)
            id_runs.append(id_result.realtime_factor)
    sim_s = result.duration_s
    bare_py = statistics.median(bare_py_runs)
    bare_c = statistics.median(bare_c_runs)
    rtf = statistics.median(runs)
    out = {
        "trajectory": source,
        "timestep_s": 0.002,
        "simulated_s": round(sim_s, 3),
        "outcome": result.summary(),
        "realtime_factor": round(rtf, 1),
        "realtime_factor_incl_analysis": round(statistics.median(totals), 1),
        "bare_mj_step_python_loop_rtf": round(bare_py, 1),
        "bare_mj_step_nstep_rtf": round(bare_c, 1),
        "ratio_vs_python_loop": round(rtf / bare_py, 2),
        "ratio_vs_nstep": round(rtf / bare_c, 2),
        "delayed_noisy_pd": {"noise": args.noise, "delay_ms": args.delay_ms,
                             "realtime_factor": round(statistics.median(fb_runs), 1),
                             "simulated_s": round(fb_result.duration_s, 3),
                             "outcome": fb_result.summary()},
        "id_controller": None if not id_runs else {
            "realtime_factor": round(statistics.median(id_runs), 2),
            "cost_ratio_vs_pd_playback": round(rtf / statistics.median(id_runs), 1),
            "simulated_s": round(id_result.duration_s, 3), "outcome": id_result.summary()},
        "target": "realtime_factor >= 20, ratio >= 0.8; id cost ratio <= 40",
    }
    print(f"trajectory: {source}")
    print(f"simulated {sim_s:.2f} s at dt 2 ms, {args.repeats} runs (median)")
    print(f"playback with recording: {rtf:6.1f}x real time  (incl. post-run analysis {out['realtime_factor_incl_analysis']:.1f}x)")
    print(f"bare mj_step (python loop): {bare_py:6.1f}x   ratio {out['ratio_vs_python_loop']:.2f}")
    print(f"bare mj_step (nstep, in C): {bare_c:6.1f}x   ratio {out['ratio_vs_nstep']:.2f}")
    print(f"PD with noise {args.noise:g}, delay {args.delay_ms:g} ms (Python stepping): "
          f"{out['delayed_noisy_pd']['realtime_factor']:6.1f}x")
    if id_runs:
        print(f"id controller (placo QP per step): {out['id_controller']['realtime_factor']:6.2f}x real time, "
              f"{out['id_controller']['cost_ratio_vs_pd_playback']:.1f}x the PD playback's cost")
    else:
        print("id controller: not run (--id-repeats 0)")
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
