"""What the panels read off a session: the clip in figures, the marker groups and links, the
timeline (which runs on past the clip to the simulation's end), the phases, the robot and its
identification, and the snapshot the scene draws one frame from (``studio.frame_view``)."""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from studio.core import StudioCore
from studio.frame_view import FrameView, ViewSources, frame_view
from studio.view_state import Clock, sim_clock, sim_end_s, sim_time_at, timeline_frames

if TYPE_CHECKING:
    from solvers.human.phases import MotionPhases
    from solvers.robot.description import RobotDescription


@dataclass
class ClipSummary:
    name: str
    rate_hz: float
    duration_s: float
    n_markers: int
    n_plates: int
    events: dict[str, float]
    n_rises: int
    rise_index: int | None
    lead_in_s: float = 0.0


def robot_label(robot_id: str) -> str:
    """How the page names a robot: its id as people write it (G1, CB). Derived, never listed, so a
    new robot needs nothing here."""
    return robot_id.upper()


def clip_summary(core: StudioCore) -> ClipSummary | None:
    c = core.clip
    if c is None:
        return None
    return ClipSummary(
        name=Path(c.source).name if c.source else "?", rate_hz=float(c.rate_hz),
        duration_s=float(c.duration_s), n_markers=len(c.labels), n_plates=len(c.plates),
        events={k: float(v) for k, v in c.events.items() if k != "lead_in_s"}, n_rises=core.n_rises,
        rise_index=core.rise_index, lead_in_s=float(c.events.get("lead_in_s", 0.0)))


def seat_off_frame(core: StudioCore) -> int | None:
    clip = core.clip
    if clip is None or "seat_off" not in clip.events:
        return None
    return int(np.clip(round(clip.events["seat_off"] * clip.rate_hz), 0, core.n_frames - 1))


def phases(core: StudioCore) -> MotionPhases | None:
    """The motion phases of the rise being retargeted (solvers.human.phases), labelled once
    per clip; None without a clip."""
    from solvers.human.phases import label_phases

    clip = core.clip
    if clip is None:
        return None
    kept = core.results.phases_of
    if kept is None or kept[0] is not clip:
        kept = core.results.phases_of = (clip, label_phases(clip))
    return kept[1]


def marker_groups(core: StudioCore) -> list[str]:
    """The weight group of each marker column ('' for markers no landmark names)."""
    from solvers.human.landmarks import LANDMARK_GROUP

    if core.clip is None:
        return []
    by_col = {col: LANDMARK_GROUP.get(lm, "") for lm, col in core.clip.landmarks.items()}
    return [by_col.get(i, "") for i in range(len(core.clip.labels))]


def marker_links(core: StudioCore) -> dict[str, str]:
    """Marker label -> robot link, as the alignment uses it (defaults plus user overrides)."""
    if core.alignment is not None and core.alignment.marker_links:
        return dict(core.alignment.marker_links)
    if core.clip is None:
        return {}
    out = {}
    for lm, col in core.clip.landmarks.items():
        link = core.desc.landmark_to_link.get(lm)
        if link:
            out[core.clip.labels[col]] = link
    out.update(core.alignment_settings.marker_links)
    return out


def robot_links(desc: RobotDescription) -> list[str]:
    """The links a marker may be mapped to."""
    return sorted(set(desc.landmark_to_link.values()) | {desc.root_link})


def robot_summary(core: StudioCore) -> str:
    """The robot in words: its id and joint count, for the page."""
    r = core.retargeter
    n = len(r.joint_names) if r is not None else len(core.posture.joints_rad)
    return f"{robot_label(core.desc.robot_id)}: {n} joints"


def identification_summary(core: StudioCore) -> dict | None:
    """The last run's figures, or the shipped identification's report."""
    if core.identification is not None:
        return dict(core.identification.summary())
    shipped = core.desc.directory / "identification.json"
    if shipped.is_file():
        try:
            return dict(json.loads(shipped.read_text()).get("report") or {}) or None
        except (OSError, ValueError):
            return None
    return None


# -- the timeline ---------------------------------------------------------------------------------

def _clock(core: StudioCore) -> Clock | None:
    t = core.trajectory
    # Without a solved clip, the compare arms' clock (they share the identified arm's time scale).
    bases = [t.time_s] if t is not None else \
        [a.trajectory_time_s for a in core.compare_arms.values() if len(a.trajectory_time_s) > 1]
    return sim_clock(bases, core.sim_settings.playback_time_scale)


def sim_time_at_frame(core: StudioCore, frame: int) -> float | None:
    """Where the simulation is at timeline position ``frame`` (None before any trajectory)."""
    return sim_time_at(_clock(core), frame)


def simulated_until_s(core: StudioCore) -> float | None:
    """The last simulated instant of the simulation or of any compare arm."""
    return sim_end_s([core.sim_traces] + [a.sim_traces for a in core.compare_arms.values()])


def n_timeline_frames(core: StudioCore) -> int:
    """Timeline positions: the clip's frames, then on at the same step to the simulation's end,
    so the standing hold or a fall after the clip can be watched."""
    return timeline_frames(core.n_frames, simulated_until_s(core), _clock(core))


def view_at(core: StudioCore, frame: int | None = None) -> FrameView:
    """What to draw at ``frame`` (default: the current frame)."""
    with core.lock:
        f = core.view.frame if frame is None else int(frame)
        p, view = core.posture, core.view
        src = ViewSources(
            clip=core.clip, human=core.human, alignment=core.alignment,
            retargeter=None if view.retargeter_busy else core.retargeter,
            live_frame=None if view.last_report is None else view.last_report.frame,
            trajectory=core.trajectory,
            sitting_pose=(np.asarray(p.base_pos_m), np.asarray(p.base_quat_wxyz), dict(p.joints_rad)),
            marker_groups=marker_groups(core), sim_traces=core.sim_traces,
            compare={n: (a.sim_traces, a.joint_names) for n, a in core.compare_arms.items()})
        return frame_view(src, f, core.n_frames, core.rate_hz, sim_time_at_frame(core, f))
