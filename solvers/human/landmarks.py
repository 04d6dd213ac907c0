"""The anatomical landmark vocabulary shared by marker sets (labels -> landmarks) and robots
(landmarks -> links).

Marker-set files under ``assets/markersets/`` map a lab's marker labels onto these names; a robot
description maps these names onto its links. Suffix ``_l``/``_r`` is the body side.
"""
from __future__ import annotations

# Marker groups, as the studio's weight sliders show them.
GROUPS: tuple[str, ...] = ("head", "trunk", "pelvis", "arms", "legs", "feet")

_SIDED: dict[str, str] = {
    # head
    "head_front": "head",
    "head_back": "head",
    # trunk
    "shoulder": "trunk",
    # pelvis
    "asis": "pelvis",
    "psis": "pelvis",
    "hip_center": "pelvis",
    # arms
    "upper_arm": "arms",
    "elbow_lat": "arms",
    "elbow_med": "arms",
    "forearm": "arms",
    "wrist_radial": "arms",
    "wrist_ulnar": "arms",
    "finger": "arms",
    # legs
    "thigh": "legs",
    "knee_lat": "legs",
    "knee_med": "legs",
    "tibia": "legs",
    "ankle_lat": "legs",
    "ankle_med": "legs",
    # feet
    "heel": "feet",
    "toe": "feet",
    "metatarsal_1": "feet",
    "metatarsal_5": "feet",
}
_MIDLINE: dict[str, str] = {
    "c7": "trunk",
    "t10": "trunk",
    "clavicle": "trunk",
    "sternum": "trunk",
    "back_offset": "trunk",
    "sacrum": "pelvis",
}

LANDMARK_GROUP: dict[str, str] = {
    **_MIDLINE,
    **{f"{base}_{side}": group for base, group in _SIDED.items() for side in ("l", "r")},
}
LANDMARKS: tuple[str, ...] = tuple(sorted(LANDMARK_GROUP))


def group_of(landmark: str) -> str:
    """The weight group ('head', 'trunk', ...) of a landmark name."""
    return LANDMARK_GROUP[landmark]
