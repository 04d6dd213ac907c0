"""The de Leva (1996) segment table the human model is built of, and its scaling groups.

Segments (15): head, thorax (de Leva upper + middle trunk), pelvis (lower trunk), and per side upper
arm, forearm, hand, thigh, shank, foot. Each runs from a proximal to a distal point; its COM lies at
``com_fraction`` of the way, and its transverse inertia is ``m (r L)^2`` with ``r`` the mean of de
Leva's sagittal and transverse radii of gyration (spin about the long axis is ignored). Symmetric
segments share one scaling group.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Segment:
    """One row of the table; ``proximal`` and ``distal`` name its end points (joint centres)."""

    name: str
    proximal: str
    distal: str
    mass_fraction: float
    com_fraction: float  # from proximal to distal
    gyration: float  # transverse radius of gyration / length
    group: str  # scaling group: symmetric segments share one factor


def _seg(name, prox, dist, mf, cf, r_sag, r_tr, group=None) -> Segment:
    return Segment(name, prox, dist, mf, cf, 0.5 * (r_sag + r_tr), group or name)


# de Leva (1996), male table. Thorax = upper + middle trunk combined (CERV -> OMPH).
DE_LEVA: tuple[Segment, ...] = (
    _seg("head", "head_top", "neck", 0.0694, 0.5976, 0.362, 0.376),
    _seg("thorax", "neck", "lumbar", 0.3229, 0.507, 0.391, 0.33),
    _seg("pelvis", "lumbar", "mid_hip", 0.1117, 0.6115, 0.615, 0.551),
    *(s for side in "lr" for s in (
        _seg(f"upper_arm_{side}", f"shoulder_{side}", f"elbow_{side}", 0.0271, 0.5772, 0.285, 0.269, "upper_arm"),
        _seg(f"forearm_{side}", f"elbow_{side}", f"wrist_{side}", 0.0162, 0.4574, 0.276, 0.265, "forearm"),
        _seg(f"hand_{side}", f"wrist_{side}", f"hand_{side}", 0.0061, 0.7900, 0.628, 0.513, "hand"),
        _seg(f"thigh_{side}", f"hip_{side}", f"knee_{side}", 0.1416, 0.4095, 0.329, 0.329, "thigh"),
        _seg(f"shank_{side}", f"knee_{side}", f"ankle_{side}", 0.0433, 0.4459, 0.255, 0.249, "shank"),
        _seg(f"foot_{side}", f"heel_{side}", f"toe_{side}", 0.0137, 0.4415, 0.257, 0.245, "foot"),
    )),
)


def group_index(segments: tuple[Segment, ...]) -> tuple[list[str], np.ndarray]:
    """The scaling groups in order of first use, and each segment's group index (S,)."""
    groups: list[str] = []
    for s in segments:
        if s.group not in groups:
            groups.append(s.group)
    return groups, np.array([groups.index(s.group) for s in segments])


def segment_masses(mass_kg: float, scale: np.ndarray, segments: tuple[Segment, ...] = DE_LEVA) -> np.ndarray:
    """Segment masses (S,) kg: fractions times per-group scale, renormalised to the body mass."""
    _, gi = group_index(segments)
    f = np.array([s.mass_fraction for s in segments]) * scale[gi]
    return mass_kg * f / f.sum()

