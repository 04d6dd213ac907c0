"""Loading a recording: a C3D or TRC (+ OpenSim GRF .mot) file read into a normalised ``Clip``.

The reader is chosen by the file's suffix; the marker set, the world frame, short gaps, the
plates' roles and the events follow (``load_clip``). The ``Clip`` and its checks live in
``solvers.human.clip``, below the readers, which build one.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from solvers.errors import InputError
from solvers.human import events, frames, markerset
from solvers.human.clip import (MAX_MARKER_COORD_M, Clip, check_input_file, check_rate, fill_marker_gaps,
                                honour_applied_to, invalidate_absurd, merge_feet_plates)
from solvers.human.readers import c3d as c3d_io
from solvers.human.readers import trc as trc_io

log = logging.getLogger(__name__)


def load_clip(path: str | Path, mot_path: str | Path | None = None, marker_set: str | None = None,
              fill_gaps: bool = True) -> Clip:
    """Read a C3D or TRC (+ optional OpenSim GRF .mot) file into a normalised :class:`Clip`.

    Steps: read (SI units), resolve the marker set (best match unless ``marker_set`` names one),
    normalise to the world frame, fill short gaps, assign plate roles, detect events.
    """
    p = check_input_file(path, "clip file")
    suffix = p.suffix.lower()
    if suffix == ".c3d":
        if mot_path is not None:
            raise InputError(f"--mot only applies to a TRC: {p.name} is a C3D, whose force plates "
                             f"are in the file itself")
        raw = c3d_io.read_c3d(p)
    elif suffix == ".trc":
        raw = trc_io.read_trc(p, mot_path=mot_path)
    else:
        raise InputError(f"unsupported file type {p.suffix!r} for {p.name}: expected .c3d or .trc")
    rate = check_rate(raw.rate_hz, f"{p.name}: marker rate")
    invalidate_absurd(raw.markers_m, raw.valid)
    mset = markerset.resolve(raw.labels, marker_set)
    landmarks = _usable_landmarks(p.name, raw.labels, raw.valid, mset.landmark_columns,
                                  markerset.known_marker_sets()[mset.name].required)
    clip = Clip(
        markers=raw.markers_m,
        labels=list(raw.labels),
        valid=raw.valid,
        rate_hz=rate,
        plates=raw.plates,
        events={},
        source=str(p),
        landmarks=landmarks,
        marker_set=mset.name,
    )
    if fill_gaps:
        fill_marker_gaps(clip)
    clip = frames.normalise(clip, force_file=None if mot_path is None else Path(mot_path).name)
    events.assign_plate_roles(clip)
    honour_applied_to(clip)
    merge_feet_plates(clip)
    clip.events = events.detect_events(clip)
    return clip


# A marker needs at least this many valid frames to say anything about the motion.
MIN_VALID_FRAMES = 2


def _usable_landmarks(name: str, labels: list[str], valid: np.ndarray, columns: dict[str, int],
                      required: tuple[str, ...]) -> dict[str, int]:
    """Landmark columns, without optional markers that have no valid sample (the model then falls
    back as if they were absent). A required marker without valid samples is refused by name."""
    out: dict[str, int] = {}
    for landmark, j in columns.items():
        n_ok = int(np.count_nonzero(valid[:, j]))
        if n_ok >= MIN_VALID_FRAMES:
            out[landmark] = j
        elif landmark in required:
            raise InputError(f"{name}: marker {labels[j]!r} ({landmark}) has {n_ok} valid samples in "
                             f"{valid.shape[0]} frames (empty, NaN, infinite or beyond "
                             f"{MAX_MARKER_COORD_M:g} m); the model needs it")
        else:
            log.warning("%s: marker %r (%s) has no valid samples; it is ignored", name, labels[j], landmark)
    return out


__all__ = ["load_clip", "MIN_VALID_FRAMES"]
