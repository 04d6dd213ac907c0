"""Filling a session from what the pipeline computed: a retarget's output, a simulation's result.

These run after a computation, never while loading: they record the hashes of the inputs the
results came from, and clear what a new trajectory makes stale. Kept out of :mod:`.model` so the
model stays plain data that hashes no file.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np

from solvers.jsonable import to_jsonable
from solvers.robot.registry import DEFAULT_ROBOT
from solvers.session.model import SIM_PREFIX, Session
from solvers.session.paths import clip_ref, robot_model_sha256, sha256_file
from solvers.settings import AlignmentSettings, IKSettings, SimSettings


def session_from_retarget(output: Any, clip_path: str | Path, robot_id: str = DEFAULT_ROBOT,
                          alignment_settings: AlignmentSettings | None = None,
                          ik_settings: IKSettings | None = None, sim_settings: SimSettings | None = None,
                          rise_index: int | None = None, mot_path: str | Path | None = None,
                          name: str = "") -> Session:
    """A session holding a ``RetargetOutput`` and the settings that produced it."""
    real = Path(clip_path).resolve()
    session = Session(
        clip_path=clip_ref(real),
        clip_sha256=sha256_file(real),
        rise_index=rise_index,
        mot_path=None if mot_path is None else clip_ref(mot_path),
        mot_sha256="" if mot_path is None else sha256_file(mot_path),
        robot_id=robot_id,
        alignment_settings=alignment_settings or AlignmentSettings(),
        ik_settings=ik_settings or IKSettings(),
        sim_settings=sim_settings or SimSettings(),
        name=name,
    )
    fill_from_output(session, output)
    return session


def fill_from_output(session: Session, output: Any) -> None:
    result = output.result
    session.trajectory = result.trajectory
    session.diagnostics = {k: np.asarray(v) for k, v in (result.diagnostics() or {}).items()
                           if isinstance(v, (np.ndarray, list, tuple, float, int))}
    session.retarget_summary = to_jsonable(result.summary()) if hasattr(result, "summary") else None
    session.robot_model_sha256 = robot_model_sha256(session.robot_id, session.mass_model)
    alignment = getattr(output, "alignment", None)
    session.alignment = to_jsonable(alignment.to_json()) if alignment is not None else None
    # A new trajectory makes any earlier simulation stale.
    session.sim_traces, session.sim_summary = {}, None
    session.needs_recompute = False


def sim_arrays(sim_result: Any) -> tuple[dict[str, np.ndarray], dict | None]:
    """A ``SimResult``'s numpy arrays (names without the sidecar's ``sim_`` prefix) and its summary,
    as a session stores them."""
    traces: dict[str, np.ndarray] = {}
    for f in dataclasses.fields(sim_result):
        value = getattr(sim_result, f.name)
        # Arrays, plus name lists (joint_names) that say what an array's columns are.
        if isinstance(value, np.ndarray):
            traces[f.name] = value
        elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
            traces[f.name] = np.asarray(value)
    traces = {k[len(SIM_PREFIX):] if k.startswith(SIM_PREFIX) else k: np.asarray(v) for k, v in traces.items()}
    summary = sim_result.summary() if hasattr(sim_result, "summary") else None
    return traces, (to_jsonable(summary) if summary is not None else None)


def attach_sim_result(session: Session, sim_result: Any) -> Session:
    """Store a ``SimResult``'s numpy arrays (``sim_*`` in the sidecar) and its summary."""
    session.sim_traces, session.sim_summary = sim_arrays(sim_result)
    return session

