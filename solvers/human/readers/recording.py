"""What every reader returns: a recording in SI units and the file's own axes
(:mod:`solvers.human.frames` then finds the world frame), and the file length units it converts."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from solvers.errors import InputError
from solvers.human.clip import ForcePlate

_LENGTH_SCALE = {"mm": 1e-3, "cm": 1e-2, "dm": 1e-1, "m": 1.0, "in": 0.0254}


@dataclass
class RawRecording:
    """What a reader found, in the file's axes, SI units."""

    markers_m: np.ndarray  # (T,M,3)
    labels: list[str]
    valid: np.ndarray  # (T,M) bool
    rate_hz: float
    plates: list[ForcePlate] = field(default_factory=list)
    file_events: dict[str, float] = field(default_factory=dict)  # label -> s from the first frame
    dropped_labels: list[str] = field(default_factory=list)


def length_scale(unit: str) -> float:
    """Metres per file unit, e.g. 'mm' -> 0.001."""
    u = unit.strip().lower()
    if u not in _LENGTH_SCALE:
        raise InputError(f"unknown length unit {unit!r}: expected one of {sorted(_LENGTH_SCALE)}")
    return _LENGTH_SCALE[u]
