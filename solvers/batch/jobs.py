"""The jobs of a batch: one per rise and setting, and what one job returns (``sts-studio batch``).

Each rise runs the arms of the paper's ablation: the COM plan on the identified mass model, the
same on the CAD model, and markers only. The identified arm goes first; its time scale is then
used by the other two, so the arms differ only in what they say they differ in.

A job carries what identifies its rows in a results table (``solvers.batch.results``): the
recording's content hash, its settings (canonical JSON and their hash), the robot and the rise.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from solvers.errors import InputError
from solvers.robot.registry import DEFAULT_ROBOT

from solvers.paths import CLIP_SUFFIXES
from solvers.pipeline import ARMS as MODELS

# Read in blocks: a recording of a long session is tens of MB.
HASH_BLOCK_BYTES = 1 << 20


@dataclass(frozen=True)
class Recording:
    """One recording of a library: its clip, the .mot beside it (TRC), the person's mass and the
    rise to run (None: every rise it holds)."""

    path: Path
    mot: Path | None = None
    mass_kg: float | None = None  # None: the batch's --mass-kg, else from the force data
    rise: int | None = None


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
    input_sha256: str = ""  # of the clip's bytes, then the .mot's; "" when not hashed
    refusal: str | None = None  # why the recording holds no rise to run: the job is one error row

    def settings(self) -> dict[str, Any]:
        """Everything besides the input that decides this job's rows, with defaults spelled out
        (so a default that changes is another setting). The arms are in: the CAD and markers
        arms take the identified arm's time scale only when it runs beside them."""
        return {"sim": dataclasses.asdict(sim_settings(self.sim)), "chair_height_m": self.chair_height_m,
                "mass_kg": self.mass_kg, "models": sorted(self.models)}

    def settings_json(self) -> str:
        return json.dumps(self.settings(), sort_keys=True, separators=(",", ":"))

    def settings_sha256(self) -> str:
        return hashlib.sha256(self.settings_json().encode()).hexdigest()

    def arms(self) -> tuple[str | None, ...]:
        """The mass_model of each row this job writes: one error row (None) for a refusal."""
        return (None,) if self.refusal is not None else tuple(sorted(self.models, key=lambda m: m != "identified"))


def sim_settings(sim: dict[str, Any]) -> Any:
    """The SimSettings a job's ``sim`` dict names (keys it does not know are ignored)."""
    from solvers.settings import SimSettings

    names = {f.name for f in dataclasses.fields(SimSettings)}
    return SimSettings(**{k: v for k, v in sim.items() if k in names})


def input_sha256(clip: str | Path, mot: str | Path | None = None) -> str:
    """sha256 of the clip's bytes followed by the .mot's: the input as content, not as a name."""
    digest = hashlib.sha256()
    for path in (clip, mot):
        if path is None:
            continue
        with open(path, "rb") as f:
            while block := f.read(HASH_BLOCK_BYTES):
                digest.update(block)
    return digest.hexdigest()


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
    planned = plan_rises([Recording(p, m) for p, m in recordings], models, robot, [sim],
                         chair_height_m=chair_height_m, mass_kg=mass_kg, hash_inputs=False)
    jobs = [j for j in planned if j.refusal is None]
    errors = [_row(j.clip, None, None, error=j.refusal) for j in planned if j.refusal is not None]
    return jobs, errors


def plan_rises(recordings: list[Recording], models: tuple[str, ...], robot: str,
               sims: list[dict[str, Any]], chair_height_m: float | None = None,
               mass_kg: float | None = None, hash_inputs: bool = True) -> list[RiseJob]:
    """One job per rise and simulation setting, in recording, rise, setting order. A recording
    that holds no sit-to-stand (or not the rise asked for) gives one refusal job per setting.
    Each recording is read once, whatever the number of settings."""
    from solvers.human.loading import load_clip
    from solvers.human.events import require_rise, split_rises

    jobs: list[RiseJob] = []
    for rec in recordings:
        clip, mot = str(rec.path), None if rec.mot is None else str(rec.mot)
        digest = input_sha256(clip, mot) if hash_inputs else ""
        mass = rec.mass_kg if rec.mass_kg is not None else mass_kg

        def job(rise: int | None, sim: dict[str, Any], refusal: str | None = None) -> RiseJob:
            return RiseJob(clip, mot, rise, tuple(models), robot, dict(sim), chair_height_m, mass,
                           digest, refusal)

        try:
            loaded = load_clip(rec.path, mot_path=rec.mot)
            rises = split_rises(loaded)
            if len(rises) <= 1:
                require_rise(loaded)  # says what was found instead: a sit-down, a static trial, ...
            indices: list[int | None] = [None] if len(rises) == 1 else list(range(len(rises)))
            if rec.rise is not None:
                if rec.rise >= len(rises):
                    raise InputError(f"{rec.path.name}: rise {rec.rise} asked for, but the recording "
                                     f"holds {len(rises)} (0-{len(rises) - 1})")
                indices = [None] if len(rises) == 1 else [rec.rise]
        except InputError as exc:
            jobs += [job(rec.rise, sim, refusal=str(exc)) for sim in sims]
            continue
        jobs += [job(i, sim) for i in indices for sim in sims]
    return jobs


def _row(clip: str, rise: int | None, model: str | None, **values: Any) -> dict[str, Any]:
    row: dict[str, Any] = {"clip": clip, "rise": rise, "mass_model": model, "feasible": None,
                           "time_scale": None, "planned_margin_min_m": None, "lead_in_s": None,
                           "seat_off_s": None, "stood_up": None, "fell": None,
                           "cop_inside_1cm_fraction": None, "chair_height_m": None,
                           "verdict": None, "outcome": None, "error": None, "notes": None}
    row.update(values)
    return row


def run_job(job: RiseJob, desc: Any = None) -> list[dict[str, Any]]:
    """Retarget and simulate one rise under each arm. Errors become rows, never exceptions.

    ``desc``: the robot's description when the caller has it (an engine that ships it once);
    None reads it by ``job.robot``."""
    if job.refusal is not None:
        return [_row(job.clip, job.rise, None, error=job.refusal)]
    import scipy.linalg  # noqa: F401 - its BLAS loaded first, so that the limit reaches it
    from threadpoolctl import threadpool_limits

    # OpenBLAS splits a product differently on 1 and on N threads, and a rise's outcome is
    # sensitive to the last bits (a margin of 2.3 or 2.4 cm): one thread, as a Ray worker has and
    # as one rise per core wants anyway, makes the rows independent of the engine and the machine's
    # core count.
    with threadpool_limits(limits=1, user_api="blas"):
        return _run_arms(job, desc)


def _run_arms(job: RiseJob, desc: Any) -> list[dict[str, Any]]:
    from solvers.pipeline import place_robot, prepare_rise, run_arms
    from solvers.human.loading import load_clip
    from solvers.robot.registry import load_robot
    from solvers.settings import AlignmentSettings
    from solvers.sim.outcome import sim_outcome

    order = list(job.arms())
    settings = sim_settings(job.sim)
    try:
        desc = desc if desc is not None else load_robot(job.robot)
        # One rise and one placement serve every arm: they depend on neither the mass model nor
        # the COM task.
        rise = prepare_rise(load_clip(job.clip, mot_path=job.mot), job.rise, mass_kg=job.mass_kg)
        placement = place_robot(rise, desc, AlignmentSettings(chair_height_m=job.chair_height_m))
    except InputError as exc:
        return [_row(job.clip, job.rise, m, error=str(exc)) for m in order]
    rows: list[dict[str, Any]] = []
    # What the rise's cut left out of the recording (a sit-down before it, a walk after it), a lead-in.
    notes = "; ".join(rise.notes) or None
    for model, arm in run_arms(rise, placement, desc, settings, tuple(order)).items():
        if arm.error is not None or arm.output is None or arm.sim is None:
            rows.append(_row(job.clip, job.rise, model, error=arm.error, notes=notes))
            continue
        result, sim = arm.output.result, arm.sim.summary()
        rows.append(_row(
            job.clip, job.rise, model, feasible=result.feasible if result.plan_feasible is not None
            else None, time_scale=result.time_scale,
            planned_margin_min_m=result.planned_margin_min_m, lead_in_s=result.lead_in_s,
            seat_off_s=sim.get("seat_off_s"), stood_up=sim.get("stood_up"), fell=sim.get("fell"),
            cop_inside_1cm_fraction=sim.get("cop_inside_1cm_fraction"),
            chair_height_m=result.chair_height_m, verdict=result.verdict(),
            outcome=sim_outcome(sim).headline, notes=notes))
    return rows


def timed_run_job(job: RiseJob, desc: Any = None) -> tuple[list[dict[str, Any]], float]:
    """``run_job`` and its wall time in s, measured where it ran (an engine's worker)."""
    start = time.perf_counter()
    rows = run_job(job, desc)
    return rows, time.perf_counter() - start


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


__all__ = ["MODELS", "Recording", "RiseJob", "find_recordings", "input_sha256", "plan_jobs", "plan_rises",
           "run_job", "sim_settings", "summarise", "table", "timed_run_job"]
