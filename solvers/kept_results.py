"""The results the pipeline keeps, each under the key of the inputs it was computed from.

One rule decides whether a kept result is the current one: its key equals the key of the
current inputs (``Kept.is_current``). A key has two parts:

- ``placement``: what the result is of (the rise with its human fit, the robot seated on the
  plan's chair, the alignment, the model the plan's masses come from). A result whose placement
  part differs from the current one shows another clip or another robot.
- ``settings``: whatever else the step read (the IK's weights and COM mode, the simulation's
  settings, the solve a simulation played). A result whose placement part is current but whose
  settings differ still shows this rise on this robot, for the settings it was made with: a caller
  may show it marked stale (``Kept.is_placed_on``).

A long job computes its key when it starts and its result is kept under that key: if the inputs
changed meanwhile, it simply is not the current result. Nothing counts generations.

Computed steps (a rise, a placement) take part in a key by identity (``Same``): the pipeline
replaces them exactly when an input upstream of them changes. Settings take part by value, as
their JSON.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Generic, TypeVar

import numpy as np

if TYPE_CHECKING:
    from solvers.trajectory import RobotTrajectory

T = TypeVar("T")


@dataclass(frozen=True, eq=False)
class Same:
    """A computed input (a rise, an alignment), equal only to itself: the same object, not an equal
    one. Holding it keeps it alive, so its identity is never reused by another object."""

    obj: object

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Same) and other.obj is self.obj

    def __hash__(self) -> int:
        return id(self.obj)


def settings_json(settings: Any) -> str:
    """A frozen settings dataclass as the text of its JSON (sorted keys): equal settings, equal text."""
    return json.dumps(settings.to_json(), sort_keys=True, default=str)


def placement_key(rise: Any, placement: Any, mass_model: str) -> tuple:
    """What a result is of: the rise (``solvers.pipeline.Rise``: the clip as planned and the human
    fit), the alignment, the robot on its chair and the URDF the plan takes its masses from (an
    identification replaces that file; a CAD plan does not read it). Nothing is of no placement."""
    if placement is None:
        return (Same(rise), None)
    robot = placement.robot
    masses = {"cad": robot.urdf_path, "identified": robot.identified_urdf_path}.get(mass_model, mass_model)
    return (Same(rise), Same(placement.alignment), robot.robot_id, mass_model, str(masses))


@dataclass(frozen=True)
class StepKey:
    """The inputs a step's result was computed from (see the module's docstring); ``played`` is
    the key of the solve a simulation played."""

    placement: tuple
    settings: tuple = ()
    played: StepKey | None = None


@dataclass(frozen=True)
class Kept(Generic[T]):
    """A step's result and the key of the inputs it was computed from."""

    key: StepKey
    value: T

    def is_current(self, key: StepKey) -> bool:
        """The one invalidation rule: the result is valid iff it was made from the current inputs."""
        return self.key == key

    def is_placed_on(self, placement: tuple) -> bool:
        """The result is of the current rise, robot and alignment (``placement``, the current key's
        part), possibly for other settings: it may be shown, marked stale when not current."""
        return self.key.placement == placement


def current(kept: Kept[T] | None, key: StepKey) -> T | None:
    """``kept``'s value if it is the result for ``key``, else None."""
    return kept.value if kept is not None and kept.is_current(key) else None


@dataclass(frozen=True, eq=False)
class SolvedClip:
    """A solved clip: the trajectory, its per-frame diagnostics, the verdict and figures, and
    the retarget's output (``output``, a ``solvers.pipeline.RetargetOutput``) when it was solved
    here; a saved session's has only the arrays and the summary."""

    trajectory: RobotTrajectory
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    summary: dict | None = field(default_factory=dict)  # None: a saved session that kept none
    support_polygon: np.ndarray | None = None
    output: Any = None

    @classmethod
    def of(cls, output: Any) -> SolvedClip:
        """A retarget's output (``RetargetOutput``)."""
        result = output.result
        return cls(result.trajectory, {k: np.asarray(v) for k, v in result.diagnostics().items()},
                   dict(result.summary()), result.support_polygon, output)

    @classmethod
    def saved(cls, trajectory: RobotTrajectory, diagnostics: dict, summary: dict | None) -> SolvedClip:
        """A session's saved arrays and summary, which its loader found valid for its inputs."""
        poly = diagnostics.get("support_polygon")
        return cls(trajectory, dict(diagnostics), summary,
                   np.asarray(poly, float) if poly is not None else None)

    @property
    def result(self) -> Any:
        """The ``RetargetResult``; None for a saved session's solve."""
        return None if self.output is None else self.output.result


@dataclass(frozen=True, eq=False)
class Simulation:
    """A simulation's recorded traces and summary (``controller``: the settings it played, in
    words), and the ``SimResult`` when it ran here; a saved session's has only the traces."""

    traces: dict[str, np.ndarray] = field(default_factory=dict)
    summary: dict | None = None
    result: Any = None

    @classmethod
    def of(cls, result: Any, settings: Any) -> Simulation:
        """A ``SimResult`` played under ``settings`` (``SimSettings``)."""
        from solvers.session.results import sim_arrays

        traces, summary = sim_arrays(result)
        return cls(traces, {**(summary or {}), "controller": settings.in_words()}, result)


@dataclass(frozen=True, eq=False)
class ArmResult:
    """One arm of the ablation as kept: its solved clip and simulation, or why it did not run."""

    name: str
    solved: SolvedClip | None = None
    simulation: Simulation | None = None
    error: str | None = None

    @classmethod
    def of(cls, arm: Any, settings: Any) -> ArmResult:
        """A ``solvers.pipeline.ArmOutcome`` whose simulation played ``settings``."""
        if arm.output is None or arm.sim is None:
            return cls(arm.name, error=arm.error or "not run")
        return cls(arm.name, SolvedClip.of(arm.output), Simulation.of(arm.sim, settings))

    @property
    def retarget_summary(self) -> dict:
        return {} if self.solved is None else (self.solved.summary or {})

    @property
    def sim_summary(self) -> dict:
        return {} if self.simulation is None else (self.simulation.summary or {})

    @property
    def sim_traces(self) -> dict[str, np.ndarray]:
        return {} if self.simulation is None else self.simulation.traces

    @property
    def trajectory_time_s(self) -> np.ndarray:
        return np.zeros(0) if self.solved is None else np.asarray(self.solved.trajectory.time_s, float)

    @property
    def joint_names(self) -> list[str]:
        return [] if self.solved is None else list(self.solved.trajectory.joint_names)
