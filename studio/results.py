"""What the studio derived from the document's inputs, and the one rule for when it goes.

The results are the IK built on the placement, the solved clip with its verdict, the simulation,
the compare arms and an identification run (the batch rows are a table the user opened or ran, and
depend on no input here). ``Results.changed(input)`` is the only place a result is dropped or
marked stale: ``DERIVED_FROM`` says which inputs each result is derived from, ``STALE_AFTER`` which
changes leave the solved clip on screen marked stale instead.

``generation`` counts the changes that drop the solved clip. A long job reads it when it starts and
commits only onto the same generation, so a result never lands on inputs it was not derived from.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from solvers.human.clip import Clip
    from solvers.human.phases import MotionPhases
    from solvers.retarget.retargeter import Retargeter, RetargetResult
    from solvers.session.model import Session
    from solvers.sim.playback import SimResult
    from solvers.trajectory import RobotTrajectory


class Input(Enum):
    """An input the results are derived from."""

    ROBOT = "robot"  # the robot the session is on
    PLACEMENT = "placement"  # the clip, its rise, the body mass, the chair and the alignment
    MASS_MODEL = "mass_model"  # the mass model the IK plans with (the setting, or a new identification)
    IK_WEIGHTS = "ik_weights"  # a group's or a marker's weight, the COM mode
    SIM_SETTINGS = "sim_settings"  # the controller, which the verdict's held-feet replay plays too
    SOLVE = "solve"  # the solved clip, which the simulation plays


_DROPS_ALL = frozenset({Input.ROBOT, Input.PLACEMENT, Input.MASS_MODEL})
# Each result and the inputs it is derived from: a change of any of them drops it.
DERIVED_FROM: dict[str, frozenset[Input]] = {
    "identification": frozenset({Input.ROBOT}),
    "retargeter": _DROPS_ALL,
    "solve": _DROPS_ALL,
    "sim": _DROPS_ALL | {Input.SOLVE},
    "compare": _DROPS_ALL,
}
# A solved clip stays on screen after these change: it still shows what was solved, but no longer
# what the settings say, and its verdict says so until the next Solve clip. The IK's iteration
# budget is not here: it changes how hard a frame is worked, not what the verdict judged.
STALE_AFTER: dict[str, frozenset[Input]] = {"solve": frozenset({Input.IK_WEIGHTS, Input.SIM_SETTINGS})}


@dataclass
class CompareArm:
    """One arm of the compare view: how it was planned and what the simulation did."""

    name: str
    label: str
    retarget_summary: dict
    sim_summary: dict
    sim_traces: dict[str, np.ndarray]
    trajectory_time_s: np.ndarray
    joint_names: list[str]
    error: str | None = None


@dataclass
class Results:
    """The session's derived results; change them through ``changed`` and the ``commit_*`` methods."""

    retargeter: Retargeter | None = None  # the live IK on the current placement
    trajectory: RobotTrajectory | None = None
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    retarget_summary: dict | None = None  # the solved clip's verdict and figures
    support_polygon: np.ndarray | None = None
    sim_result: SimResult | None = None
    sim_traces: dict[str, np.ndarray] = field(default_factory=dict)
    sim_summary: dict | None = None
    identification: Any = None  # IdentificationResult of a run in this session
    compare_arms: dict[str, CompareArm] = field(default_factory=dict)
    compare_generation: int = -1  # the generation the arms were planned on
    batch_rows: list[dict] = field(default_factory=list)
    batch_table: Path | None = None  # the results table batch_rows were read from or written to
    generation: int = 0
    phases_of: tuple[Clip, MotionPhases] | None = None  # a rise and its phases, labelled once

    def changed(self, *inputs: Input) -> None:
        """The one invalidation rule: drop what ``inputs`` derive, mark stale what they leave."""
        hit = frozenset(inputs)
        if hit & DERIVED_FROM["solve"]:
            self.generation += 1
        for result, sources in DERIVED_FROM.items():
            if hit & sources:
                self._drop(result)
            elif hit & STALE_AFTER.get(result, frozenset()):
                self._mark_stale(result)

    def _drop(self, result: str) -> None:
        if result == "identification":
            self.identification = None
        elif result == "retargeter":
            self.retargeter = None
        elif result == "solve":
            self.trajectory, self.diagnostics, self.retarget_summary = None, {}, None
            self.support_polygon = None
        elif result == "sim":
            self.sim_result, self.sim_traces, self.sim_summary = None, {}, None
        elif result == "compare":
            self.compare_arms, self.compare_generation = {}, -1

    def _mark_stale(self, result: str) -> None:
        if result == "solve" and self.retarget_summary is not None:
            self.retarget_summary = {**self.retarget_summary, "stale": True}

    def live_compare(self) -> dict[str, CompareArm]:
        """The compare arms if they were planned on the current inputs, else none."""
        return self.compare_arms if self.compare_generation == self.generation else {}

    def commit_solve(self, result: RetargetResult) -> None:
        """A solved clip replaces the last one; the old clip's simulation goes with it."""
        self.changed(Input.SOLVE)
        self.trajectory = result.trajectory
        self.diagnostics = {k: np.asarray(v) for k, v in result.diagnostics().items()}
        self.retarget_summary = dict(result.summary())
        self.support_polygon = result.support_polygon

    def commit_saved(self, session: Session) -> None:
        """A loaded session's saved results, which its loader found valid for its inputs."""
        self.trajectory = session.trajectory
        self.diagnostics = dict(session.diagnostics)
        self.retarget_summary = session.retarget_summary
        poly = self.diagnostics.get("support_polygon")
        self.support_polygon = np.asarray(poly, float) if poly is not None else None
        self.sim_traces, self.sim_summary = dict(session.sim_traces), session.sim_summary

    def commit_compare(self, arms: dict[str, CompareArm]) -> None:
        self.compare_arms = arms
        self.compare_generation = self.generation

    def flagged_frames(self) -> np.ndarray:
        """The solved clip's flagged frames (none before a solve)."""
        if self.trajectory is None or self.trajectory.flagged is None:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(np.asarray(self.trajectory.flagged, bool))
