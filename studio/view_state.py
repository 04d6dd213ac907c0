"""What the page is looking at, apart from the document: the timeline position, the live IK pose,
the guide's progress and the busy flag; and the timeline's clock, which runs on past the clip's end
to the simulation's, so the standing hold or a fall after the clip can be watched.

Nothing here is saved with a session; a job's snapshot keeps it (``studio.core``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np

from solvers.errors import InputError

if TYPE_CHECKING:
    from solvers.retarget.retargeter import FrameReport

Clock = tuple[np.ndarray, float]  # the simulation's time at each clip frame (s, from 0), its step (s)


@dataclass
class ViewState:
    """The page's own state: where the timeline is and what the IK shows there."""

    frame: int = 0  # the timeline position on screen
    last_report: FrameReport | None = None  # the last interactive solve, drawn as the live pose
    sitting_frame_checked: bool = False  # the first-run guide's first step is done
    # Solve clip is running: interactive IK calls refuse rather than race the busy solver.
    retargeter_busy: bool = False

    def new_rise(self) -> None:
        """A new rise is on screen: back to its first frame, the guide from its first step."""
        self.frame = 0
        self.last_report = None
        self.sitting_frame_checked = False

    def go_to(self, frame: Any, n_positions: int) -> int:
        """Put the timeline at ``frame`` (a frame number, else InputError), held inside its
        ``n_positions``; returns where it is now."""
        # Python's min and max: np.clip overflows on an int past 64 bits.
        self.frame = int(min(max(checked_frame(frame), 0), n_positions - 1))
        return self.frame


def checked_frame(frame: Any) -> float:
    """``frame`` if it is a finite frame number (as a widget sends it); InputError otherwise."""
    if isinstance(frame, bool) or not isinstance(frame, (int, float, np.integer)):
        raise InputError(f"frame: must be a frame number, got {frame!r}")
    # math.isfinite on floats only: an int is finite, and numpy cannot take one past 64 bits.
    if isinstance(frame, float) and not math.isfinite(frame):
        raise InputError(f"frame: must be a frame number, got {frame!r}")
    return frame


def sim_clock(time_s: Iterable[np.ndarray], time_scale: float) -> Clock | None:
    """The simulation's clock from the first usable time base in ``time_s`` (the trajectory's, or a
    compare arm's: the arms share one clock), played ``time_scale`` times slower."""
    for times in time_s:
        times = np.asarray(times, float)
        if len(times) >= 2:
            clock = (times - float(times[0])) * float(time_scale or 1.0)
            return clock, float(np.median(np.diff(clock)))
        return None
    return None


def sim_time_at(clock: Clock | None, frame: int) -> float | None:
    """Where the simulation is at timeline position ``frame`` (None without a clock)."""
    if clock is None:
        return None
    times, dt = clock
    if frame < len(times):
        return float(times[max(frame, 0)])
    return float(times[-1] + (frame - len(times) + 1) * dt)


def sim_end_s(traces: Iterable[dict[str, np.ndarray]]) -> float | None:
    """The last simulated instant (s) of any of ``traces`` (the simulation's, the compare arms')."""
    ends = []
    for tr in traces:
        rt = tr.get("replay_time_s") if tr else None
        if rt is not None and len(rt):
            ends.append(float(np.asarray(rt)[-1]))
    return max(ends) if ends else None


def timeline_frames(n_frames: int, end_s: float | None, clock: Clock | None) -> int:
    """Timeline positions: the clip's ``n_frames``, then on at the clock's step to ``end_s``."""
    if end_s is None or clock is None:
        return n_frames
    times, dt = clock
    if end_s <= times[-1] or dt <= 0:
        return n_frames
    return n_frames + int(np.ceil((end_s - times[-1]) / dt - 1e-9))
