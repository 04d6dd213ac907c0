"""Write docs/results.md: the measured tables, each from a command this script runs, with the date,
the machine and the commit they were measured on.

    python benchmarks/write_results.py                         # batch, CB and G1, identified arm
    python benchmarks/write_results.py --human --identify --ablation   # and the human model, the
                                                                       # identification and the ablation
    python benchmarks/write_results.py --models identified,cad,markers --data "$(sts-studio data path)"

Every figure in the file comes from the JSON line of an ``sts-studio`` command run here; nothing
is typed in. The commands run one after another in fresh interpreters, as a user runs them. On a
shared machine the wall times follow its load (the load average is printed beside them); the
outcomes do not (every batch rise runs BLAS on one thread).
"""
from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SHARED_REAL = ROOT.parent / "shared" / "data" / "real"


def sh(*args: str) -> str:
    return subprocess.run(args, cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def machine() -> dict[str, str]:
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    dirty = bool(sh("git", "status", "--porcelain", "--untracked-files=no"))
    return {"date": dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z"),
            "commit": sh("git", "rev-parse", "--short=12", "HEAD") + (" (with uncommitted changes)" if dirty else ""),
            "platform": platform.platform(), "python": platform.python_version(),
            "cpu": f"{cpu}, {os.cpu_count()} logical CPUs",
            "load": ", ".join(f"{v:.2f}" for v in os.getloadavg())}


def studio(args: list[str]) -> tuple[dict[str, Any], float, str]:
    """An ``sts-studio`` command in a fresh interpreter: its JSON, wall time (s) and load after it."""
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "studio", *args], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "PYTHONPATH": str(ROOT)})
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        sys.exit(f"sts-studio {' '.join(args)} failed ({proc.returncode}):\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.splitlines()[-1]), wall, f"{os.getloadavg()[0]:.2f}"


def cell(value: Any, fmt: str = "") -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    text = format(value, fmt) if fmt else str(value)
    return text.replace("|", "\\|").replace("\n", " ")


def rel(path: Path) -> str:
    try:
        return os.path.relpath(path, ROOT)
    except ValueError:
        return str(path)


def batch_section(data: Path, robot: str, models: str) -> list[str]:
    args = ["batch", rel(data), "assets/clips", "--robot", robot, "--models", models, "--json", "--no-progress"]
    result, wall, load = studio(args)
    rows = result["rises"]
    out = [f"### Every rise, {robot.upper()}", "",
           f"`sts-studio {' '.join(a for a in args if a != '--no-progress')}` "
           f"({wall:.0f} s wall, load {load} after it)", "",
           "| arm | stood | feasible | rises |", "| --- | --- | --- | --- |"]
    for model, s in result["summary"].items():
        out.append(f"| {model} | {s['stood']} | {s['feasible']} | {s['total']} |")
    out += ["", "| recording | rise | arm | feasible | time scale | planned margin (cm) | seat-off (s) | stood "
            "| COP ≥ 1 cm inside | outcome |", "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    ran = sorted((r for r in rows if r["error"] is None),
                 key=lambda r: (Path(r["clip"]).name, r["rise"] or 0, r["mass_model"] or ""))
    for r in ran:
        margin = None if r["planned_margin_min_m"] is None else 100 * r["planned_margin_min_m"]
        out.append(f"| {Path(r['clip']).name} | {cell(r['rise'])} | {r['mass_model']} | {cell(r['feasible'])} "
                   f"| {cell(r['time_scale'], '.2f')} | {cell(margin, '+.1f')} | {cell(r['seat_off_s'], '.2f')} "
                   f"| {cell(r['stood_up'])} | {cell(r['cop_inside_1cm_fraction'], '.2f')} | {cell(r['outcome'])} |")
    refused = {(Path(r["clip"]).name, r["error"]) for r in rows if r["error"] is not None}
    if refused:
        out += ["", "Refused:", ""] + [f"- `{name}`: {cell(error)}" for name, error in sorted(refused)]
    if result.get("pd_warning"):
        out += ["", f"Joint PD caveat for every rise: {cell(result['pd_warning'])}"]
    return out + [""]


def scalars(summary: dict[str, Any]) -> list[tuple[str, Any]]:
    return [(k, v) for k, v in summary.items() if isinstance(v, (int, float, bool, str)) or v is None]


def identify_section(robot: str) -> list[str]:
    args = ["identify", "--robot", robot, "--no-write", "--json"]
    result, wall, load = studio(args)
    out = [f"### Mass-model identification, {robot.upper()}", "",
           f"`sts-studio {' '.join(args)}` ({wall:.0f} s wall, load {load} after it)", "",
           "| figure | value |", "| --- | --- |"]
    out += [f"| `{k}` | {cell(v, '.6g' if isinstance(v, float) else '')} |" for k, v in scalars(result)]
    return out + [""]


def human_section(data: Path) -> list[str]:
    clips = [["assets/clips/sts_natural.c3d"], ["assets/clips/sts_elderly.c3d"],
             ["assets/clips/sts_natural_skin.c3d"], ["assets/clips/sts_elderly_skin.c3d"]]
    if (data / "s4_STS1.trc").is_file() and (data / "s4_STS1.mot").is_file():
        clips.append([rel(data / "s4_STS1.trc"), "--mot", rel(data / "s4_STS1.mot")])
    out = ["| command | COP RMS (mm) | before scaling (mm) | Newton residual (% body weight) | mass (kg) "
           "| mass from | segment scaling | wall (s) |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for clip in clips:
        args = ["human", *clip, "--json"]
        r, wall, _ = studio(args)

        def mm(key: str) -> str:
            return cell(None if r.get(key) is None else 1e3 * r[key], ".1f")

        out.append(f"| `sts-studio {' '.join(args)}` | {mm('cop_rms_m')} | {mm('cop_rms_before_scaling_m')} "
                   f"| {cell(r.get('residual_force_rms_pct_bw'), '.2f')} | {cell(r.get('mass_kg'), '.1f')} "
                   f"| {cell(r.get('mass_source'))} "
                   f"| {'kept' if r.get('scaling_trusted') else cell(r.get('scaling_untrusted_reason'))} "
                   f"| {wall:.0f} |")
    return ["### The human COM model", "",
            "The simulated COP (the marker model's whole-body ZMP) against the plates' measured COP.", ""] + out + [""]


def ablation_section() -> list[str]:
    args = ["ablation", "--json", "--no-progress"]
    result, wall, load = studio(args)
    out = ["### Ablation on the built-in clips, CB", "",
           f"`sts-studio ablation --json` ({wall:.0f} s wall, load {load} after it)", "",
           "| clip | setting | variant | stood | fell | seat-off (s) | COM tracking RMS (mm) | min margin (cm) |",
           "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for r in result["rows"]:
        com = None if r.get("com_track_rms_m") is None else 1e3 * r["com_track_rms_m"]
        margin = None if r.get("min_margin_m") is None else 100 * r["min_margin_m"]
        out.append(f"| {r['clip']} | {r['setting']} | {r['variant']} | {cell(r['stood_up'])} | {cell(r['fell'])} "
                   f"| {cell(r.get('seat_off_s'), '.2f')} | {cell(com, '.1f')} | {cell(margin, '+.1f')} |")
    return out + [""]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, default=SHARED_REAL,
                        help="folder of real recordings (default: ../shared/data/real; "
                             "`sts-studio data fetch all` fills one)")
    parser.add_argument("--robots", default="cb,g1", help="comma list of robots (default: %(default)s)")
    parser.add_argument("--models", default="identified", help="batch arms (default: %(default)s)")
    parser.add_argument("--identify", action="store_true", help="also each robot's identification")
    parser.add_argument("--ablation", action="store_true", help="also `sts-studio ablation` (CB)")
    parser.add_argument("--human", action="store_true", help="also `sts-studio human` on the clips with plates")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results.md")
    args = parser.parse_args()
    if not args.data.is_dir():
        sys.exit(f"no recordings at {args.data}: run `sts-studio data fetch all` and pass "
                 "--data \"$(sts-studio data path)\"")
    robots = [r.strip() for r in args.robots.split(",") if r.strip()]
    m = machine()
    lines = ["# Measured results", "",
             "Written by `python benchmarks/write_results.py"
             + "".join(f" {f}" for f, on in (("--human", args.human), ("--identify", args.identify),
                                                        ("--ablation", args.ablation)) if on)
             + "`; do not edit by hand. Run it again to measure the tree you have.", "",
             "| | |", "| --- | --- |"]
    lines += [f"| {k} | {cell(v)} |" for k, v in m.items()] + [""]
    lines += ["Outcomes are MuJoCo's on the simulated true robot, planned on its identified mass model "
              "unless the arm says otherwise. \"COP ≥ 1 cm inside\" is the share of the stance in which "
              "the feet's centre of pressure stays at least 1 cm inside the soles "
              "(`cop_inside_1cm_fraction`). The real recordings are those of `sts-studio data list`.", "",
              "## Batches on the real recordings and the built-in clips", ""]
    for robot in robots:
        print(f"batch, {robot} ...", file=sys.stderr)
        lines += batch_section(args.data, robot, args.models)
    if args.human:
        print("human ...", file=sys.stderr)
        lines += ["## Human", ""] + human_section(args.data)
    if args.identify:
        lines += ["## Identification", ""]
        for robot in robots:
            print(f"identify, {robot} ...", file=sys.stderr)
            lines += identify_section(robot)
    if args.ablation:
        print("ablation ...", file=sys.stderr)
        lines += ["## Ablation", ""] + ablation_section()
    args.out.write_text("\n".join(lines).rstrip() + "\n")
    print(f"wrote {rel(args.out)}", file=sys.stderr)


if __name__ == "__main__":
    main()
