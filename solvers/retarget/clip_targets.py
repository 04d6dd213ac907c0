"""What a clip asks of the IK at each frame, in the robot's world frame: the markers the IK follows
(aligned onto the seated robot, low-passed, with their validity), the human COM scaled onto the
robot (the COM plan's reference), and the events that time the seat and the pelvis as frames.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from solvers.errors import InputError
from solvers.human.landmarks import LANDMARK_GROUP
from solvers.retarget.tasks.markers import lowpass_markers, marker_validity

if TYPE_CHECKING:
    from solvers.human.clip import Clip
    from solvers.human.segment_model import HumanEstimate
    from solvers.retarget.alignment import Alignment


@dataclass(frozen=True)
class ClipTargets:
    """A clip's IK targets over its T frames (world, m)."""

    labels: list[str]  # the M markers the IK follows, in the order of its marker tasks
    markers_m: np.ndarray  # (T,M,3) low-passed marker targets
    valid: np.ndarray  # (T,M) which markers a frame may follow
    com_human_m: np.ndarray  # (T,3) the human COM mapped onto the robot
    seat_off_frame: int
    end_of_rise_frame: int


def clip_targets(clip: Clip, human: HumanEstimate, alignment: Alignment, labels: list[str]) -> ClipTargets:
    """The targets of ``clip`` for the markers ``labels``; InputError if it has no seat-off."""
    cols = [clip.labels.index(lb) for lb in labels]
    points = clip.markers[:, cols, :]
    valid = marker_validity(clip.valid[:, cols], points)
    markers = lowpass_markers(alignment.human_to_robot(points), valid, float(clip.rate_hz))
    seat_off = _seat_off_frame(clip)
    return ClipTargets(labels=list(labels), markers_m=markers, valid=valid,
                       com_human_m=alignment.human_to_robot(human.com_m), seat_off_frame=seat_off,
                       end_of_rise_frame=_end_of_rise_frame(clip, seat_off))


def marker_group(clip: Clip, label: str) -> str:
    """The weight group (head, trunk, arms, ...) of a marker, from the landmark it stands for."""
    column = clip.labels.index(label)
    for landmark, c in clip.landmarks.items():
        if c == column:
            return LANDMARK_GROUP.get(landmark, "trunk")
    return "trunk"


def _seat_off_frame(clip: Clip) -> int:
    t = clip.events.get("seat_off")
    if t is None:
        raise InputError("the clip has no seat-off event; cannot plan the seated phase")
    return int(np.clip(round(t * float(clip.rate_hz)), 1, int(clip.n_frames) - 1))


def _end_of_rise_frame(clip: Clip, seat_off_frame: int) -> int:
    n_frames = int(clip.n_frames)
    t = clip.events.get("end_of_rise")
    if t is None:
        return n_frames - 1
    return int(np.clip(round(t * float(clip.rate_hz)), seat_off_frame + 1, n_frames - 1))


__all__ = ["ClipTargets", "clip_targets", "marker_group"]
