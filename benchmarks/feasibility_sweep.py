"""Does the plan's verdict predict the simulation? A sweep of rises x timing x gain x delay.

Each rise is planned at fixed time scales (faster than the demonstration too), with and without
the seated lead-in (without it, crops that start near seat-off give plans the verdict should
refuse), then every plan is simulated under each gain and delay, and judged for it (the
held-feet replay plays with that gain and delay, as the product's verdict does for the
simulation settings it is given; the joint PD's delay check adds its caveat). Prints, per
condition, how many feasible plans stood and how many infeasible ones fell; the headline figure
is the share of feasible plans that stood (goal >= 90 %). The feasible plans that did not stand
are split into those that fell, those still tipping over as the run ended (the COM outside the
feet and moving out), and the rest.

    python benchmarks/feasibility_sweep.py [PATH ...] [--time-scales 0.7,0.85,1.0]
        [--gains 0.75,1.0,1.5] [--delays 0,5] [--jobs 2] [--robot ID] [--chair-height H] [--json]
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_PATHS = (str(ROOT.parent / "shared" / "data" / "real"), str(ROOT / "assets" / "clips"))


def _floats(text: str) -> list[float]:
    return [float(x) for x in text.split(",") if x.strip()]


def run_rise(args: tuple[str, str | None, int | None, list[float], list[float], list[float], float | None, str]
             ) -> list[dict]:
    clip_path, mot, rise, scales, gains, delays, chair_height_m, robot_id = args
    from solvers.human.loading import load_clip
    from solvers.errors import InputError
    from solvers.pipeline import retarget_clip
    from solvers.retarget.held_feet import held_feet_replay
    from solvers.retarget.rehearsal import rehearse
    from solvers.robot.registry import load_robot
    from solvers.settings import AlignmentSettings, SimSettings
    from solvers.sim.outcome import end_of_run_tipping
    from solvers.sim.pd_stability import pd_check
    from solvers.sim.playback import simulate

    desc = load_robot(robot_id)
    clip = load_clip(clip_path, mot_path=mot)
    rows = []
    for scale in scales:
        for lead_in in (True, False):
            try:
                out = retarget_clip(clip, robot=desc, rise_index=rise, time_scale=scale, lead_in=lead_in,
                                    alignment_settings=AlignmentSettings(chair_height_m=chair_height_m))
            except InputError as exc:
                rows.append({"clip": clip_path, "rise": rise, "time_scale": scale, "error": str(exc)})
                continue
            res = out.result
            for gain in gains:
                for delay in delays:
                    settings = SimSettings(gain_scale=gain, delay_ms=delay)
                    # The verdict for the simulation it is played in: the held-feet replay with
                    # these gains and this delay (what retarget_clip(..., sim_settings=settings)
                    # says with the time scale fixed, without solving the IK again; res already
                    # holds the replay at the default settings).
                    replay_again = res.statically_feasible and settings.to_json() != SimSettings().to_json()
                    judged = res if not replay_again else \
                        dataclasses.replace(res, held=held_feet_replay(desc, res.trajectory, settings),
                                            rehearsal=None)
                    if replay_again and not judged.falls_held:
                        # The rehearsal on the planner's robot, under these settings too.
                        judged = dataclasses.replace(judged, rehearsal=rehearse(
                            desc, res.trajectory, settings, "identified"))
                    feasible = judged.feasible
                    # The same verdict with the pivot model's answer left out.
                    but_for_tipping = dataclasses.replace(judged, tip=None).feasible
                    s = simulate(desc, out.result.trajectory, settings).summary()
                    # The caveat the verdict carries for this controller (it never refuses).
                    pd = pd_check(desc, settings, "identified")  # the plans' own mass model
                    rows.append({"clip": Path(clip_path).name, "rise": rise, "time_scale": scale,
                                 "lead_in": lead_in, "gain_scale": gain, "delay_ms": delay, "feasible": feasible,
                                 "pd_caveat": bool(pd.unstable), "pd_leg_caveat": bool(pd.unstable_legs),
                                 "tips_over": res.tips_over, "feasible_but_for_tipping": but_for_tipping,
                                 "rehearsal_stood": None if judged.rehearsal is None else judged.rehearsal.stood_up,
                                 "stood_up": bool(s["stood_up"]), "fell": bool(s["fell"]),
                                 "tipping_at_end": bool(end_of_run_tipping(s)),
                                 "refused_by": None if judged.refusal() is None else judged.refusal().name,
                                 "reason": "" if judged.refusal() is None else judged.refusal().reason(),
                                 "sim_fall_reason": s.get("fall_reason", ""),
                                 "sim_not_standing": s.get("not_standing_reason", "")})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("paths", nargs="*", default=list(DEFAULT_PATHS))
    ap.add_argument("--time-scales", default="0.7,0.85,1.0")
    ap.add_argument("--gains", default="0.75,1.0,1.5")
    ap.add_argument("--delays", default="0,5")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--robot", default="cb", help="robot id (default: cb)")
    ap.add_argument("--chair-height", type=float, default=None,
                    help="seat height of the robot's chair, m (default: the human's, scaled)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    from solvers.batch import find_recordings, plan_jobs

    jobs, refused = plan_jobs(find_recordings(args.paths), ("identified",), args.robot, {})
    scales, gains, delays = _floats(args.time_scales), _floats(args.gains), _floats(args.delays)
    work = [(j.clip, j.mot, j.rise, scales, gains, delays, args.chair_height, args.robot) for j in jobs]
    rows: list[dict] = []
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        for k, part in enumerate(pool.map(run_rise, work), start=1):
            rows += part
            print(f"\r{k}/{len(work)} rises", end="", file=sys.stderr)
    print(file=sys.stderr)
    ran = [r for r in rows if "error" not in r]
    print(f"{'time scale':>10s} {'gain':>5s} {'delay ms':>8s} {'feasible: stood':>16s} "
          f"{'infeasible: fell or not standing':>33s}")
    for scale in scales:
        for gain in gains:
            for delay in delays:
                cell = [r for r in ran if (r["time_scale"], r["gain_scale"], r["delay_ms"]) == (scale, gain, delay)]
                f = [r for r in cell if r["feasible"]]
                nf = [r for r in cell if not r["feasible"]]
                print(f"{scale:10.2f} {gain:5.2f} {delay:8.1f} "
                      f"{sum(r['stood_up'] for r in f):>9d}/{len(f):<6d} "
                      f"{sum(not r['stood_up'] for r in nf):>26d}/{len(nf):<6d}")
    feasible = [r for r in ran if r["feasible"]]
    infeasible = [r for r in ran if not r["feasible"]]
    stood = sum(r["stood_up"] for r in feasible)
    tipped = [r for r in infeasible if r["tips_over"] and r["feasible_but_for_tipping"]]
    summary = {
        "runs": len(ran),
        "feasible_runs": len(feasible),
        "feasible_stood": stood,
        "feasible_stood_fraction": stood / len(feasible) if feasible else None,
        "infeasible_runs": len(infeasible),
        "infeasible_not_standing": sum(not r["stood_up"] for r in infeasible),
        # Plans only the pivot model refuses (the verdict said feasible before it existed).
        "tipping_refused_runs": len(tipped),
        "tipping_refused_stood": sum(r["stood_up"] for r in tipped),
        "refused_recordings": [e["clip"] for e in refused],
    }
    missed = [r for r in feasible if not r["stood_up"]]
    summary["feasible_fell"] = sum(r["fell"] for r in missed)
    summary["feasible_tipping_at_end"] = sum(r["tipping_at_end"] for r in missed)
    for key in ("pd_caveat", "pd_leg_caveat"):
        warned = [r for r in feasible if r[key]]
        summary[f"{key}_feasible_runs"] = len(warned)
        summary[f"{key}_feasible_stood"] = sum(r["stood_up"] for r in warned)
        summary[f"{key}_feasible_fell"] = sum(r["fell"] for r in warned)
    print(f"feasible plans stood in {stood}/{len(feasible)} runs"
          + (f" ({100 * stood / len(feasible):.0f} %)" if feasible else ""))
    print(f"feasible plans that did not stand: {len(missed)}; fell {summary['feasible_fell']}, tipping over as "
          f"the run ended {summary['feasible_tipping_at_end']}, otherwise not standing "
          f"{len(missed) - summary['feasible_fell'] - summary['feasible_tipping_at_end']}")
    print(f"infeasible plans did not stand in {summary['infeasible_not_standing']}/{len(infeasible)} runs")
    print(f"infeasible only because the robot would tip over its sole edges: {len(tipped)} runs, "
          f"{summary['tipping_refused_stood']} of which stood")
    clean = [r for r in feasible if not r["pd_caveat"]]
    print(f"feasible with the caveat of an unstable joint PD loop: stood {summary['pd_caveat_feasible_stood']}"
          f"/{summary['pd_caveat_feasible_runs']} (fell {summary['pd_caveat_feasible_fell']}; a leg loop: stood "
          f"{summary['pd_leg_caveat_feasible_stood']}/{summary['pd_leg_caveat_feasible_runs']}); without it: "
          f"stood {sum(r['stood_up'] for r in clean)}/{len(clean)}")
    agree = [r for r in ran if r["feasible"] == r["stood_up"]]
    summary["agreement"] = len(agree) / len(ran) if ran else None
    summary["agreeing_runs"] = len(agree)
    print(f"the verdict matches the simulation in {len(agree)}/{len(ran)} runs"
          + (f" ({100 * len(agree) / len(ran):.1f} %)" if ran else ""))
    print_disagreements([r for r in ran if r["feasible"] != r["stood_up"]])
    if args.json:
        print(json.dumps({"summary": summary, "runs": rows}))
    return 0


def print_disagreements(rows: list[dict]) -> None:
    """One line per clip, rise and verdict: how many runs disagree, and under which settings."""
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        key = (r["clip"], r["rise"], "feasible, did not stand" if r["feasible"] else "infeasible, stood")
        groups.setdefault(key, []).append(r)
    if not groups:
        return
    print(f"{'disagreement':<26s} {'clip':<32s} {'rise':>4s} {'runs':>4s}  time scale / gain / delay ms")
    for (clip, rise, kind), rs in sorted(groups.items(), key=lambda kv: -len(kv[1])):
        where = sorted({(r["time_scale"], r["gain_scale"], r["delay_ms"]) for r in rs})
        shown = ", ".join(f"{t:g}/{g:g}/{d:g}" for t, g, d in where[:6]) + (" ..." if len(where) > 6 else "")
        print(f"{kind:<26s} {clip:<32s} {str(rise):>4s} {len(rs):>4d}  {shown}")


if __name__ == "__main__":
    raise SystemExit(main())
