"""A seated lead-in for recordings that start at, or just before, seat-off.

Crops of real recordings often begin when the person is already leaving the seat, and multi-cycle
recordings split close to seat-off. A person arrives there with momentum; the robot starts at rest
in its sitting posture and needs seated time to lean its COM over its feet before the seat can
release. The lead-in holds the first recorded frame (markers and plates) for the missing time and
shifts the events by it, so the whole pipeline sees a clip that starts seated.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from solvers.human.events import SEATED_LEAD_S

# Seated time before seat-off that a plan gets at least: the seated stretch that rise splitting
# keeps too (about the trunk-flexion phase of an unhurried rise, in which the COM travels from over
# the seat to over the feet).
MIN_SEATED_PHASE_S = SEATED_LEAD_S


def lead_in_needed_s(clip, min_seated_s: float = MIN_SEATED_PHASE_S) -> float:
    """Seconds of seated lead-in to add in front of ``clip`` (0 when it has enough seated time)."""
    seat_off = clip.events.get("seat_off")
    if seat_off is None:
        return 0.0
    return max(0.0, float(min_seated_s) - float(seat_off))


def prepared_rise(clip, lead_in: bool = True):
    """The clip as the pipeline plans it: refused unless it holds a rise, with a seated lead-in
    in front when it has too little seated time before seat-off."""
    from solvers.human.events import require_rise

    require_rise(clip)
    return with_seated_lead_in(clip, lead_in_needed_s(clip)) if lead_in else clip


def with_seated_lead_in(clip, lead_in_s: float):
    """A copy of ``clip`` with its first frame held for ``lead_in_s`` seconds in front.

    Events move by the lead-in; ``events["lead_in_s"]`` records it, and ``time_offset_s`` moves
    back so that times in the original recording stay where they were.
    """
    n = int(round(lead_in_s * clip.rate_hz))
    if n <= 0:
        return clip
    markers = np.concatenate([np.repeat(clip.markers[:1], n, axis=0), clip.markers], axis=0)
    valid = np.concatenate([np.repeat(clip.valid[:1], n, axis=0), clip.valid], axis=0)
    shift = n / clip.rate_hz
    plates = [_padded_plate(p, shift) for p in clip.plates]
    events = {k: v + shift for k, v in clip.events.items()}
    events["lead_in_s"] = shift
    return dataclasses.replace(clip, markers=markers, valid=valid, plates=plates, events=events,
                               time_offset_s=clip.time_offset_s - shift)


def _padded_plate(plate, shift_s: float):
    k = int(round(shift_s * plate.rate_hz))
    if k <= 0 or plate.n_samples == 0:
        return plate
    fields = {}
    for f in dataclasses.fields(plate):
        value = getattr(plate, f.name)
        if isinstance(value, np.ndarray) and value.ndim >= 1 and value.shape[0] == plate.n_samples:
            fields[f.name] = np.concatenate([np.repeat(value[:1], k, axis=0), value], axis=0)
    return dataclasses.replace(plate, **fields)


__all__ = ["MIN_SEATED_PHASE_S", "lead_in_needed_s", "prepared_rise", "with_seated_lead_in"]
