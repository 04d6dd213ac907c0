"""Retarget and simulate every rise of every recording under some paths (``sts-studio batch``).

Each rise runs the three arms of the paper's ablation: the COM plan on the identified mass model,
the same on the CAD model, and markers only. The identified arm goes first; its time scale is then
used by the other two, so the arms differ only in what they say they differ in.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

from solvers.errors import InputError
from solvers.robot.description import DEFAULT_ROBOT

from solvers.paths import CLIP_SUFFIXES
from solvers.pipeline import ARMS as MODELS


@dataclass(frozen=True)
class RiseJob:
    clip: str
    mot: str | None
    rise: int | None  # None: the whole clip holds one rise
    models: tuple[str, ...]
    robot: str = DEFAULT_ROBOT
    sim: dict[str, Any] = field(default_factory=dict)
    chair_height_m: float | None = None  # None: the human's chair, scaled
    mass_kg: float | None = None  # the human's body mass; None: from the recording's force data


def find_recordings(paths: Iterable[str | Path]) -> list[tuple[Path, Path | None]]:
    """Every C3D/TRC under ``paths`` (files or folders), each TRC with a same-stem .mot beside it."""
    found: list[tuple[Path, Path | None]] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise InputError(f"not found: {p}")
        files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
        for f in files:
            if f.suffix.lower() not in CLIP_SUFFIXES:
                continue
            mot = f.with_suffix(".mot")
            found.append((f, mot if f.suffix.lower() == ".trc" and mot.is_file() else None))
    return found


def plan_jobs(recordings: list[tuple[Path, Path | None]], models: tuple[str, ...], robot: str,
              sim: dict[str, Any], chair_height_m: float | None = None, mass_kg: float | None = None
              ) -> tuple[list[RiseJob], list[dict[str, Any]]]:
    """One job per rise; recordings that hold no sit-to-stand become error rows instead."""
    from solvers.human.clip import load_clip
    from solvers.human.events import require_rise, split_rises

    jobs: list[RiseJob] = []
    errors: list[dict[str, Any]] = []
    for path, mot in recordings:
        try:
            clip = load_clip(path, mot_path=mot)
            rises = split_rises(clip)
            if len(rises) <= 1:
                require_rise(clip)  # says what was found instead: a sit-down, a static trial, ...
        except InputError as exc:
            errors.append(_row(str(path), None, None, error=str(exc)))
            continue
        indices: list[int | None] = [None] if len(rises) == 1 else list(range(len(rises)))
        jobs += [RiseJob(str(path), None if mot is None else str(mot), i, models, robot, dict(sim),
                         chair_height_m, mass_kg) for i in indices]
    return jobs, errors


def _row(clip: str, rise: int | None, model: str | None, **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"clip": clip, "rise": rise, "mass_model": model, "feasible": None,
                           "time_scale": None, "planned_margin_min_m": None, "lead_in_s": None,
                           "seat_off_s": None, "stood_up": None, "fell": None,
                           "cop_inside_1cm_fraction": None, "chair_height_m": None,
                           "verdict": None, "outcome": None, "error": None}
    row.update(values)
    return row


def run_job(job: RiseJob) -> list[dict[str, Any]]:
    """Retarget and simulate one rise under each arm. Errors become rows, never exceptions."""
    from solvers.pipeline import place_robot, prepare_rise, run_arms
    from solvers.human.clip import load_clip
    from solvers.robot.description import load_robot
    from solvers.settings import AlignmentSettings, SimSettings
    from solvers.sim.outcome import sim_outcome

    order = sorted(job.models, key=lambda m: m != "identified")
    names = {f.name for f in dataclasses.fields(SimSettings)}
    sim_settings = SimSettings(**{k: v for k, v in job.sim.items() if k in names})
    try:
        desc = load_robot(job.robot)
        # One rise and one placement serve every arm: they depend on neither the mass model nor
        # the COM task.
        rise = prepare_rise(load_clip(job.clip, mot_path=job.mot), job.rise, mass_kg=job.mass_kg)
        placement = place_robot(rise, desc, AlignmentSettings(chair_height_m=job.chair_height_m))
    except InputError as exc:
        return [_row(job.clip, job.rise, m, error=str(exc)) for m in order]
    rows: list[dict[str, Any]] = []
    for model, arm in run_arms(rise, placement, desc, sim_settings, tuple(order)).items():
        if arm.error is not None or arm.output is None or arm.sim is None:
            rows.append(_row(job.clip, job.rise, model, error=arm.error))
            continue
        result, sim = arm.output.result, arm.sim.summary()
        rows.append(_row(
            job.clip, job.rise, model, feasible=result.feasible if result.plan_feasible is not None
            else None, time_scale=result.time_scale,
            planned_margin_min_m=result.planned_margin_min_m, lead_in_s=result.lead_in_s,
            seat_off_s=sim.get("seat_off_s"), stood_up=sim.get("stood_up"), fell=sim.get("fell"),
            cop_inside_1cm_fraction=sim.get("cop_inside_1cm_fraction"),
            chair_height_m=result.chair_height_m, verdict=result.verdict(),
            outcome=sim_outcome(sim).headline))
    return rows


def run_batch(jobs: list[RiseJob], n_jobs: int = 1,
              progress: Callable[[int, int], None] | None = None) -> list[dict[str, Any]]:
    """Run the jobs over ``n_jobs`` processes; rows come back in job order."""
    results: list[list[dict[str, Any]] | None] = [None] * len(jobs)
    if n_jobs <= 1 or len(jobs) <= 1:
        for k, job in enumerate(jobs):
            results[k] = run_job(job)
            if progress is not None:
                progress(k + 1, len(jobs))
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # Spawned workers: a forked placo/MuJoCo process is not safe to reuse.
        with ProcessPoolExecutor(max_workers=n_jobs, mp_context=mp.get_context("spawn")) as pool:
            futures = {pool.submit(run_job, job): k for k, job in enumerate(jobs)}
            for done, fut in enumerate(as_completed(futures), start=1):
                k = futures[fut]
                try:
                    results[k] = fut.result()
                except Exception as exc:  # noqa: BLE001 - a crashed worker is one failed row
                    results[k] = [_row(jobs[k].clip, jobs[k].rise, m, error=f"internal error: {exc}")
                                  for m in jobs[k].models]
                if progress is not None:
                    progress(done, len(jobs))
    return [row for rows in results for row in (rows or [])]


def summarise(rows: list[dict[str, Any]], models: tuple[str, ...]) -> dict[str, dict[str, int]]:
    """Per arm: how many rises stood, out of the rises that ran (error rows do not count)."""
    out: dict[str, dict[str, int]] = {}
    for model in models:
        ran = [r for r in rows if r["mass_model"] == model and r["error"] is None]
        out[model] = {"stood": sum(bool(r["stood_up"]) for r in ran), "total": len(ran),
                      "feasible": sum(bool(r["feasible"]) for r in ran)}
    return out


def table(rows: list[dict[str, Any]]) -> str:
    """A fixed-width table of the rows, for stderr."""
    head = f"{'clip':34s} {'rise':>4s} {'model':10s} {'feasible':8s} {'scale':>5s} {'margin':>7s} " \
           f"{'lead-in':>7s} {'chair':>5s} {'stood':5s} {'fell':5s} {'cop>1cm':>7s}"
    lines = [head, "-" * len(head)]
    for r in rows:
        name = Path(r["clip"]).name[:34]
        rise = "" if r["rise"] is None else str(r["rise"])
        if r["error"] is not None:
            lines.append(f"{name:34s} {rise:>4s} {str(r['mass_model'] or '-'):10s} error: {r['error']}")
            continue

        def num(v: Any, fmt: str) -> str:
            return "-" if v is None else format(v, fmt)

        lines.append(
            f"{name:34s} {rise:>4s} {r['mass_model']:10s} {str(r['feasible']):8s} "
            f"{num(r['time_scale'], '5.2f')} {num(r['planned_margin_min_m'], '+7.3f')} "
            f"{num(r['lead_in_s'], '7.2f')} {num(r['chair_height_m'], '5.3f')} {str(r['stood_up']):5s} "
            f"{str(r['fell']):5s} "
            f"{num(r['cop_inside_1cm_fraction'], '7.2f')}")
    return "\n".join(lines)


__all__ = ["MODELS", "RiseJob", "find_recordings", "plan_jobs", "run_job", "run_batch", "summarise",
           "table"]
