"""What a session is: the :class:`Session` dataclass, its schema version and the bounds of its values.

A session is the settings of one retargeting job plus the arrays computed from them. This module is
only the data: it reads no file and checks nothing, so :mod:`.validation` (which builds a Session
from untrusted JSON), :mod:`.results` (which fills one from a run) and :mod:`.files` (which saves and
loads one) can all depend on it without depending on each other.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from solvers.field_rules import MAX_FRAME_INDEX, MAX_NAME_CHARS, MAX_WEIGHT  # noqa: F401 - re-exported
from solvers.jsonable import to_jsonable
from solvers.robot.registry import DEFAULT_ROBOT
from solvers.settings import AlignmentSettings, IKSettings, SimSettings
from solvers.trajectory import RobotTrajectory

SCHEMA_VERSION = 2  # 2: sim_settings.time_scale is playback_time_scale (1 is read too)

# A session JSON is a few kB; refusing big files keeps a hostile file from eating memory.
MAX_SESSION_BYTES = 4_000_000
# Bounds that no sane setting reaches; past them a number is a typo or an attack, not a choice.
# (The settings' own bounds live with their fields, in solvers.settings.)
MAX_OFFSET_M = 10.0
MAX_ORIGIN_M = 1e3
TRAJ_PREFIX, DIAG_PREFIX, SIM_PREFIX = "traj_", "diag_", "sim_"


@dataclass
class Session:
    """Settings (saved as JSON) plus the arrays computed from them (saved in the .npz sidecar).

    ``clip_path`` is relative to the project root (posix separators) or absolute. The mass model is
    ``ik_settings.mass_model`` (one source of truth). ``alignment`` is the computed
    ``Alignment.to_json()`` of the last retarget (sitting frame, scale, heading, origins, marker
    links and offsets in link frames, m), validated as a plain dict; ``None`` before the first run.
    """

    clip_path: str
    clip_sha256: str = ""
    rise_index: int | None = None
    mot_path: str | None = None
    # sha256 of the .mot (forces) file; a changed .mot changes the human COM fit like a changed clip.
    mot_sha256: str = ""
    robot_id: str = DEFAULT_ROBOT
    # sha256 of the URDF of the mass model the trajectory was planned with ("" = not recorded):
    # re-identifying the robot changes the IK's COM, so saved results become stale.
    robot_model_sha256: str = ""
    alignment_settings: AlignmentSettings = field(default_factory=AlignmentSettings)
    alignment: dict | None = None
    ik_settings: IKSettings = field(default_factory=IKSettings)
    sim_settings: SimSettings = field(default_factory=SimSettings)
    name: str = ""
    # Computed; not in the JSON.
    trajectory: RobotTrajectory | None = None
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    sim_traces: dict[str, np.ndarray] = field(default_factory=dict)
    sim_summary: dict | None = None
    retarget_summary: dict | None = None
    # The settings the saved solve and run were computed with, where they differ from the saved
    # settings (a solve kept on screen, marked stale, after a weight or the controller changed):
    # None means "the saved settings". A load keeps the results under these, so a stale solve
    # opens stale, never as current.
    solved_with: tuple[IKSettings, SimSettings] | None = None
    simulated_with: SimSettings | None = None
    # Filled by load_session.
    warnings: list[str] = field(default_factory=list)
    needs_recompute: bool = False
    # Why the sidecar's arrays were not used ("sidecar NAME.npz: REASON"), if they were refused.
    sidecar_refused: str | None = None
    path: Path | None = None

    @property
    def mass_model(self) -> str:
        return self.ik_settings.mass_model

    def to_json(self, sidecar_sha256: str | None = None) -> dict[str, Any]:
        """The JSON document (plain types only) of the settings and small results."""
        return {
            "schema_version": SCHEMA_VERSION,
            "name": self.name,
            "clip": {
                "path": self.clip_path,
                "sha256": self.clip_sha256,
                "rise_index": self.rise_index,
                "mot_path": self.mot_path,
                "mot_sha256": self.mot_sha256,
            },
            "robot": {"id": self.robot_id, "model_sha256": self.robot_model_sha256},
            "alignment_settings": self.alignment_settings.to_json(),
            "alignment": self.alignment,
            "ik_settings": self.ik_settings.to_json(),
            "sim_settings": self.sim_settings.to_json(),
            "results": {
                "sidecar_sha256": sidecar_sha256,
                "retarget_summary": to_jsonable(self.retarget_summary),
                "sim_summary": to_jsonable(self.sim_summary),
                **({} if self.solved_with is None else {"solved_with": {
                    "ik_settings": self.solved_with[0].to_json(),
                    "sim_settings": self.solved_with[1].to_json()}}),
                **({} if self.simulated_with is None else {"simulated_with": {
                    "sim_settings": self.simulated_with.to_json()}}),
            },
        }

    def sidecar_arrays(self) -> dict[str, np.ndarray]:
        """Everything computed, as flat arrays for the .npz."""
        out: dict[str, np.ndarray] = {}
        if self.trajectory is not None:
            out.update(self.trajectory.arrays(TRAJ_PREFIX))
        out.update({DIAG_PREFIX + k: np.asarray(v) for k, v in self.diagnostics.items()})
        out.update({SIM_PREFIX + k: np.asarray(v) for k, v in self.sim_traces.items()})
        return out
