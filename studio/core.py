"""The parts one studio session is made of, and what a job puts back when it fails or is cancelled.

- ``pipeline`` (``solvers.pipeline.Pipeline``): the document's settings and every cached step (rise,
  human, chair, alignment, and the solve, the simulation and the compare arms, each under the key
  of its inputs);
- ``document`` (``studio.document.Document``): which clip and which session file it is bound to;
- ``results`` (``studio.results.Results``): what the studio keeps beside the steps (the live IK, an
  identification run, batch rows), keyed the same way;
- ``view`` (``studio.view_state.ViewState``): the frame on screen, the live IK pose, the busy flag;
- ``messages`` (``studio.messages.Messages``): what the page says about them;
- ``uploads``: the files the browser sent.

The concept modules (``clip_edits``, ``ik_edits``, ``document``, ``session_jobs``, ``readouts``) act on
a ``StudioCore``; ``studio.state.StudioState`` is the face the panels call.
"""
from __future__ import annotations

import threading
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from solvers.errors import InputError
from solvers.kept_results import ArmResult, current
from solvers.settings import AlignmentSettings, IKSettings, SimSettings
from studio import results as shown
from studio.document import Document
from studio.messages import Messages
from studio.results import Results
from studio.uploads import Uploads
from studio.view_state import ViewState

if TYPE_CHECKING:
    from solvers.human.clip import Clip
    from solvers.human.segment_model import HumanEstimate
    from solvers.pipeline import Pipeline, Placement, Rise
    from solvers.retarget.alignment import Alignment
    from solvers.retarget.retargeter import Retargeter
    from solvers.robot.description import RobotDescription
    from solvers.robot.spec import SittingPosture
    from solvers.sim.outcome import SimResult
    from solvers.trajectory import RobotTrajectory

Snapshot = dict[str, dict[str, Any]]  # part name -> its attributes as they were
_PARTS = ("document", "results", "view", "messages")


@dataclass(eq=False)
class StudioCore:
    """One session's parts. Every mutation happens under ``lock``; ``document_lock`` (taken
    before ``lock``, never while holding it) keeps a Save and a Load from interleaving."""

    pipeline: Pipeline
    uploads: Uploads
    document: Document = field(default_factory=Document)
    results: Results = field(default_factory=Results)
    view: ViewState = field(default_factory=ViewState)
    messages: Messages = field(default_factory=Messages)
    lock: threading.RLock = field(default_factory=threading.RLock)
    document_lock: threading.Lock = field(default_factory=threading.Lock)

    # -- the pipeline's settings and cached steps, read-only (change them through the edits) --

    @property
    def desc(self) -> RobotDescription:
        return self.pipeline.robot

    @property
    def alignment_settings(self) -> AlignmentSettings:
        return self.pipeline.alignment_settings

    @property
    def ik_settings(self) -> IKSettings:
        return self.pipeline.ik_settings

    @property
    def sim_settings(self) -> SimSettings:
        return self.pipeline.sim_settings

    @property
    def rise_index(self) -> int | None:
        return self.pipeline.rise_index

    @property
    def body_mass_kg(self) -> float | None:
        """The human's body mass as the user gave it (kg); None: measured from the force data."""
        return self.pipeline.body_mass_kg

    @property
    def full_clip(self) -> Clip | None:
        rec = self.pipeline.recording
        return None if rec is None else rec.clip

    @property
    def n_rises(self) -> int:
        rec = self.pipeline.recording
        return 0 if rec is None else rec.n_rises

    @property
    def rise(self) -> Rise | None:
        return self.pipeline.cached_rise

    @property
    def clip(self) -> Clip | None:
        """The rise being retargeted, as the plan uses it."""
        return None if self.rise is None else self.rise.clip

    @property
    def human(self) -> HumanEstimate | None:
        return None if self.rise is None else self.rise.human

    @property
    def placement(self) -> Placement | None:
        return self.pipeline.cached_placement

    @property
    def plan_desc(self) -> RobotDescription:
        """The robot on the chair the plan uses (the human's, scaled, unless the settings say)."""
        return self.desc if self.placement is None else self.placement.robot

    @property
    def posture(self) -> SittingPosture:
        return self.plan_desc.sitting_posture()

    @property
    def alignment(self) -> Alignment | None:
        return None if self.placement is None else self.placement.alignment

    @property
    def n_frames(self) -> int:
        return int(self.clip.n_frames) if self.clip is not None else 1

    @property
    def rate_hz(self) -> float:
        return float(self.clip.rate_hz) if self.clip is not None else 100.0

    @property
    def ik_frame(self) -> int:
        """The clip frame the IK acts on: past the clip's end the timeline holds the last frame."""
        return min(self.view.frame, self.n_frames - 1)

    # -- the results on screen, read from the pipeline (``studio.results`` says which) --

    @property
    def retargeter(self) -> Retargeter | None:
        """The live IK on the current placement."""
        return shown.live_retargeter(self.results, self.pipeline)

    @property
    def identification(self) -> Any:
        return current(self.results.identification, shown.robot_model_key(self.pipeline))

    @property
    def trajectory(self) -> RobotTrajectory | None:
        kept = shown.shown_solve(self.pipeline)
        return None if kept is None else kept.value.trajectory

    @property
    def diagnostics(self) -> dict[str, np.ndarray]:
        kept = shown.shown_solve(self.pipeline)
        return {} if kept is None else kept.value.diagnostics

    @property
    def retarget_summary(self) -> dict | None:
        """The solved clip's verdict and figures (``solve_stale`` says whether they are for the
        current settings)."""
        kept = shown.shown_solve(self.pipeline)
        return None if kept is None else kept.value.summary

    @property
    def support_polygon(self) -> np.ndarray | None:
        kept = shown.shown_solve(self.pipeline)
        return None if kept is None else kept.value.support_polygon

    @property
    def solve_stale(self) -> bool:
        return shown.solve_is_stale(self.pipeline)

    @property
    def sim_result(self) -> SimResult | None:
        kept = shown.shown_simulation(self.pipeline)
        return None if kept is None else kept.value.result

    @property
    def sim_traces(self) -> dict[str, np.ndarray]:
        kept = shown.shown_simulation(self.pipeline)
        return {} if kept is None else kept.value.traces

    @property
    def sim_summary(self) -> dict | None:
        kept = shown.shown_simulation(self.pipeline)
        return None if kept is None else kept.value.summary

    @property
    def simulation_stale(self) -> bool:
        return shown.simulation_is_stale(self.pipeline)

    @property
    def compare_arms(self) -> dict[str, ArmResult]:
        return shown.shown_arms(self.pipeline)

    @property
    def compare_stale(self) -> bool:
        return shown.arms_are_stale(self.pipeline)

    def flagged_frames(self) -> np.ndarray:
        """The solved clip's flagged frames (none before a solve)."""
        t = self.trajectory
        if t is None or t.flagged is None:
            return np.zeros(0, dtype=int)
        return np.flatnonzero(np.asarray(t.flagged, bool))

    # -- guards and snapshots --

    def refuse_while_solving(self, what: str) -> None:
        """InputError while Solve clip runs: ``what`` would pull the inputs from under it."""
        if self.view.retargeter_busy:
            raise InputError(f"the clip is being solved; cancel it before {what}")

    def snapshot(self) -> Snapshot:
        """What a job may change, to put back if it fails or is cancelled (under ``lock``)."""
        saved = {name: {k: (list(v) if isinstance(v, list) else dict(v) if isinstance(v, dict) else v)
                        for k, v in vars(getattr(self, name)).items()} for name in _PARTS}
        # The settings are frozen: the objects themselves are the copy.
        saved["pipeline"] = dict(vars(self.pipeline))
        return saved

    def restore(self, saved: Snapshot) -> None:
        """Put back a ``snapshot`` (under ``lock``): the session as it was, messages included. The
        parts are updated in place: whoever holds one sees the restored session."""
        for name, attributes in saved.items():
            vars(getattr(self, name)).update(attributes)
