"""The markers: one SOFT position task per marker on its link point, weighted from the IK settings.

The weight of a marker is ``IKSettings.weight_of`` (its own override, else its group's): the
settings are the one source. This module remembers only what it last configured on each placo
task (placo does not expose a task's weight), so that a frame reconfigures only what changed.
A marker missing at a frame pulls nowhere (weight 0).
"""
from __future__ import annotations

import numpy as np
import placo

from solvers.filters import butter_lowpass, filtfilt
from solvers.settings import IKSettings

MARKER_LOWPASS_HZ = 6.0  # the usual cut-off for sit-to-stand kinematics


class MarkerTasks:
    """``frames`` maps each marker label to its IK frame; ``groups`` each label to its group."""

    def __init__(self, solver: placo.KinematicsSolver, robot: placo.RobotWrapper,
                 frames: dict[str, str], groups: dict[str, str]):
        self.labels = list(frames)
        self.groups = [groups[label] for label in self.labels]
        self.tasks: dict[str, placo.PositionTask] = {
            label: solver.add_position_task(frame, robot.get_T_world_frame(frame)[:3, 3])
            for label, frame in frames.items()}
        self._task_list = list(self.tasks.values())
        self._configured: list[float | None] = [None] * len(self.labels)

    def weights(self, settings: IKSettings) -> dict[str, float]:
        """Each marker's weight as the settings give it, by label."""
        return {label: settings.weight_of(label, group) for label, group in zip(self.labels, self.groups)}

    def configured_weight(self, label: str) -> float | None:
        """The weight last configured on the marker's placo task (None before any)."""
        return self._configured[self.labels.index(label)]

    def configure(self, settings: IKSettings) -> None:
        """Every task at its settings weight, whether or not the marker is seen at a frame."""
        for k, w in enumerate(self.weights(settings).values()):
            self._configure(k, w)

    def _configure(self, k: int, weight: float) -> None:
        if self._configured[k] != weight:
            self._task_list[k].configure(self.labels[k], "soft", weight)
            self._configured[k] = weight

    def set_targets(self, targets: np.ndarray, valid: np.ndarray, settings: IKSettings) -> None:
        """One frame: ``targets`` (M,3) world points, ``valid`` (M,) which markers are seen."""
        configured, tasks, weight_of = self._configured, self._task_list, settings.weight_of
        for k, (label, group, seen) in enumerate(zip(self.labels, self.groups, valid.tolist())):
            weight = weight_of(label, group) if seen else 0.0
            if weight:
                tasks[k].target_world = targets[k]
            if configured[k] != weight:  # inline: this loop runs for every marker of every frame
                tasks[k].configure(label, "soft", weight)
                configured[k] = weight


def marker_validity(valid: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(T,M) samples a marker task may follow: flagged valid by the reader and finite."""
    return np.asarray(valid, bool) & np.all(np.isfinite(points), axis=2)


def lowpass_markers(points: np.ndarray, valid: np.ndarray, rate_hz: float,
                    cutoff_hz: float = MARKER_LOWPASS_HZ) -> np.ndarray:
    """Zero-lag 4th-order Butterworth on each marker (T,M,3); invalid samples are bridged by linear
    interpolation for the filter only and stay flagged invalid."""
    out = points.copy()
    # filtfilt needs more samples than its padding, 3 * (order + 1).
    if points.shape[0] < 16 or cutoff_hz >= 0.45 * rate_hz:
        return out
    b, a = butter_lowpass(4, cutoff_hz / (0.5 * rate_hz))
    t = np.arange(points.shape[0])
    kept = [m for m in range(points.shape[1]) if valid[:, m].sum() >= 2]
    if not kept:
        return out
    filled = np.stack([np.stack([np.interp(t, t[valid[:, m]], points[valid[:, m], m, k]) for k in range(3)],
                                axis=1) for m in kept], axis=1)
    # One pass over all markers at once: the numpy filter loops over samples, not channels.
    out[:, kept] = filtfilt(b, a, filled, axis=0)
    return out
