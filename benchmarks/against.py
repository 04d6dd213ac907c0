"""``--against REV`` for the benchmarks: one measurement on git revision REV and on this checkout,
in alternating fresh interpreters, with each figure's ratio new / old.

REV's tree is a ``git archive`` snapshot in a temporary folder, with this checkout's benchmark
scripts copied in, so both trees run the same measuring code (which imports what each tree has)
and only the code under test differs. Each round runs both, the order swapping every round (old,
new, then new, old), so the load of a shared machine falls on both alike; the figures are the
medians over the rounds.
"""
from __future__ import annotations

import io
import json
import os
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

ROOT = Path(__file__).resolve().parents[1]
NEW = "working tree"
# A ratio within this of 1 is not called slower: runs of one tree on this shared machine spread
# by about as much.
TOLERANCE = 0.05


@dataclass(frozen=True)
class Figure:
    """One figure of a measurement's JSON: ``read(json) -> value``, and which way is better."""

    name: str
    read: Callable[[dict], float]
    higher_is_better: bool
    unit: str = ""


def snapshot(rev: str, into: Path) -> Path:
    """The tree of ``rev`` under ``into``, with this checkout's ``benchmarks/`` in it."""
    tar = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    with tarfile.open(fileobj=io.BytesIO(tar)) as archive:
        archive.extractall(into, filter="data")
    shutil.rmtree(into / "benchmarks", ignore_errors=True)
    shutil.copytree(ROOT / "benchmarks", into / "benchmarks",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    return into


def run_in(tree: Path, script: str, args: list[str], timeout_s: float) -> dict:
    """``benchmarks/<script> ARGS --json`` in a fresh interpreter that imports from ``tree``; the
    last line of its stdout, as JSON."""
    env = {**os.environ, "PYTHONPATH": str(tree), "PYTHONDONTWRITEBYTECODE": "1"}
    proc = subprocess.run([sys.executable, str(tree / "benchmarks" / script), *args, "--json"], cwd=tree,
                          env=env, capture_output=True, text=True, timeout=timeout_s)
    if proc.returncode != 0:
        raise RuntimeError(f"{script} in {tree} exited {proc.returncode}:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def interleaved(rev: str, script: str, args: list[str], rounds: int,
                timeout_s: float = 1800.0) -> dict[str, list[dict]]:
    """``rounds`` runs of ``script`` on ``rev`` and on this checkout, alternating which goes first."""
    with tempfile.TemporaryDirectory(prefix="sts-against-") as tmp:
        trees = {rev: snapshot(rev, Path(tmp) / "old"), NEW: ROOT}
        runs: dict[str, list[dict]] = {rev: [], NEW: []}
        for k in range(rounds):
            order = (rev, NEW) if k % 2 == 0 else (NEW, rev)
            for name in order:
                print(f"round {k + 1}/{rounds}: {name}", file=sys.stderr, flush=True)
                run = run_in(trees[name], script, args, timeout_s)
                where = run.get("solvers")
                if where is not None and Path(where).resolve() != (trees[name] / "solvers").resolve():
                    raise RuntimeError(f"the {name} run imported solvers from {where}, not its own tree")
                runs[name].append(run)
    return runs


def ratios(rev: str, runs: dict[str, list[dict]], figures: list[Figure]) -> dict[str, Any]:
    """Per figure: each tree's runs and median, the ratio new / old of the medians, and whether
    the new tree is not slower, beyond ``TOLERANCE`` (``higher_is_better`` says which way)."""
    commit = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", rev], capture_output=True,
                            text=True).stdout.strip() or rev
    out: dict[str, Any] = {"against": rev, "against_commit": commit, "rounds": len(runs[NEW]), "figures": {}}
    for f in figures:
        old = [f.read(m) for m in runs[rev]]
        new = [f.read(m) for m in runs[NEW]]
        ratio = statistics.median(new) / statistics.median(old)
        out["figures"][f.name] = {"old": old, "new": new, "old_median": statistics.median(old),
                                  "new_median": statistics.median(new), "ratio_new_over_old": ratio,
                                  "higher_is_better": f.higher_is_better, "unit": f.unit,
                                  "not_slower": (ratio >= 1.0 - TOLERANCE if f.higher_is_better
                                                 else ratio <= 1.0 + TOLERANCE)}
    return out


def print_ratios(result: dict[str, Any]) -> None:
    print(f"against {result['against']} ({result['against_commit']}), {result['rounds']} rounds, "
          f"alternating; medians, then every run; SLOWER: past {TOLERANCE:.0%} the wrong way")
    for name, f in result["figures"].items():
        def show(xs: list[float]) -> str:
            return ", ".join(f"{x:.4g}" for x in xs)

        better = "higher" if f["higher_is_better"] else "lower"
        print(f"{name} ({f['unit']}, {better} is better): old {f['old_median']:.4g} [{show(f['old'])}], "
              f"new {f['new_median']:.4g} [{show(f['new'])}], new/old {f['ratio_new_over_old']:.3f}"
              f"{'' if f['not_slower'] else '  SLOWER'}")
