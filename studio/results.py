"""What the page shows of the pipeline's kept results, and what the studio keeps beside them.

The solve, the simulation and the compare arms live in the pipeline (``solvers.pipeline.Pipeline``),
each under the key of the inputs it was made from (``solvers.kept_results``); a result is current
iff its key is the current inputs' key. The page shows:

- the kept solve while it is of the current rise, robot, alignment and mass model
  (``Kept.is_placed_on``), marked stale when it is not current (a weight, the COM mode, the
  iteration budget or the simulation its verdict judged for changed since);
- the kept simulation while it played the solve on screen, marked stale when the simulation's
  settings (or the true robot's model) changed since;
- the compare arms while they are of the current placement, marked stale when the simulation
  they played changed since.

Beside them the studio keeps the live IK (``Results.retargeter``: built on one placement, valid
while that placement is the current one, its weights following the settings in place), an
identification run (valid on the robot model it was made for), the batch rows (a table the user
opened or ran, which depends on no input here) and the phases of the rise on screen.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from solvers.kept_results import ArmResult, Kept, Simulation, SolvedClip, StepKey, current

if TYPE_CHECKING:
    from solvers.human.clip import Clip
    from solvers.human.phases import MotionPhases
    from solvers.pipeline import Pipeline
    from solvers.retarget.retargeter import Retargeter


@dataclass
class Results:
    """What the studio keeps that is no step of the pipeline; each keyed result is read through
    ``current`` against the pipeline's key of now."""

    retargeter: Kept[Retargeter | None] | None = None  # the live IK, under the placement key it was built on
    identification: Kept[Any] | None = None  # an IdentificationResult of a run here, under its robot model
    batch_rows: list[dict] = field(default_factory=list)
    batch_table: Path | None = None  # the results table batch_rows were read from or written to
    phases_of: tuple[Clip, MotionPhases] | None = None  # a rise and its phases, labelled once


def robot_model_key(pipeline: Pipeline) -> StepKey:
    """The robot and the mass model file an identification run is for."""
    return StepKey((pipeline.robot.robot_id, pipeline.robot.identified_urdf_file))


def live_retargeter(results: Results, pipeline: Pipeline) -> Retargeter | None:
    return current(results.retargeter, StepKey(pipeline.placement_key()))


def shown_solve(pipeline: Pipeline) -> Kept[SolvedClip] | None:
    """The solved clip on screen: the kept solve while it is of the current placement."""
    kept = pipeline.kept_solve
    return kept if kept is not None and kept.is_placed_on(pipeline.placement_key()) else None


def solve_is_stale(pipeline: Pipeline) -> bool:
    """The solved clip on screen was solved for other settings than the current ones."""
    kept = shown_solve(pipeline)
    return kept is not None and not kept.is_current(pipeline.solve_key())


def shown_simulation(pipeline: Pipeline) -> Kept[Simulation] | None:
    """The simulation on screen: the kept run while it played the solved clip on screen."""
    solve, kept = shown_solve(pipeline), pipeline.kept_simulation
    if solve is None or kept is None or kept.key.played != solve.key:
        return None
    return kept


def simulation_is_stale(pipeline: Pipeline) -> bool:
    """The simulation on screen ran under other simulation settings (or robot model) than now."""
    kept = shown_simulation(pipeline)
    return kept is not None and kept.key.played is not None and \
        not kept.is_current(pipeline.simulation_key(kept.key.played))


def shown_arms(pipeline: Pipeline) -> dict[str, ArmResult]:
    """The compare arms on screen: the kept arms while they are of the current placement."""
    kept = pipeline.kept_compare
    return kept.value if kept is not None and kept.is_placed_on(pipeline.placement_key()) else {}


def arms_are_stale(pipeline: Pipeline) -> bool:
    """The compare arms on screen played other simulation settings than now."""
    kept = pipeline.kept_compare
    return bool(shown_arms(pipeline)) and kept is not None and not kept.is_current(pipeline.compare_key())
