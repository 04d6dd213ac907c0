"""User-editable settings of each pipeline step: plain data that a session file saves.

Each dataclass has ``to_json()`` / ``from_json()``; validation of ranges lives in ``solvers.session.validation``.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

from solvers.human.landmarks import GROUPS

ComMode = Literal["3d", "sagittal", "off"]
COM_MODES: tuple[str, ...] = ("3d", "sagittal", "off")
# The mass models the IK may plan with (the simulation's "true" model is never one of them).
MASS_MODELS: tuple[str, ...] = ("identified", "cad")
MassModelName = Literal["identified", "cad"]

DEFAULT_GROUP_WEIGHTS: dict[str, float] = {
    "head": 1.0, "trunk": 2.0, "pelvis": 2.0, "arms": 0.5, "legs": 1.0, "feet": 1.0,
}


class _JsonDataclass:
    """``to_json`` / ``from_json`` for a settings dataclass of plain JSON fields."""

    def to_json(self) -> dict:
        return asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_json(cls, d: dict):
        return cls(**d)


@dataclass
class AlignmentSettings(_JsonDataclass):
    """How the human frame is put over the robot's sitting posture.

    ``sitting_frame`` None means automatic (the last quiet seated frame before onset); ``scale``
    None means the ratio of robot to human leg length. ``marker_links`` overrides the marker set's
    landmark-to-link table, by marker label. ``chair_height_m`` None puts the robot on the
    human's chair scaled by the alignment; a number overrides it.
    """

    sitting_frame: int | None = None
    scale: float | None = None
    heading_rad: float = 0.0
    marker_links: dict[str, str] = field(default_factory=dict)
    # Seat height of the robot's chair (m). None: the human's seat, scaled to the robot.
    chair_height_m: float | None = None



@dataclass
class IKSettings(_JsonDataclass):
    """placo IK settings. Weights are dimensionless task weights of the SOFT marker tasks."""

    com_mode: ComMode = "3d"
    mass_model: MassModelName = "identified"
    group_weights: dict[str, float] = field(default_factory=lambda: dict(DEFAULT_GROUP_WEIGHTS))
    marker_weights: dict[str, float] = field(default_factory=dict)  # per-marker overrides, by label
    iterations: int = 3
    regularization: float = 1e-3
    velocity_limit_scale: float = 1.0  # multiplies the URDF joint velocity limits
    seat_release_s: float = 0.15  # seat contact released smoothly over this time at seat-off
    com_error_tolerance_m: float = 1e-3  # a frame whose hard COM error exceeds this is retried/flagged

    def weight_of(self, label: str, group: str) -> float:
        if label in self.marker_weights:
            return float(self.marker_weights[label])
        return float(self.group_weights.get(group, 1.0))



@dataclass
class SimSettings(_JsonDataclass):
    """MuJoCo PD playback settings. ``kp_scale`` multiplies the MJCF's default kp (and kv) per
    joint name; ``time_scale`` > 1 slows playback; ``hold_s`` is the standing hold after the clip.

    Real-robot effects (both 0 by default, which plays exactly the ideal PD):
    ``delay_ms`` is the actuation delay: the PD torque applied at time t is the one computed from
    the measurement and reference at t - delay. ``noise`` scales Gaussian white noise on the joint
    angles and velocities the PD measures: 1.0 means an encoder std of 1e-3 rad and a velocity std
    of 2e-2 rad/s, drawn afresh every simulation step from a generator seeded with ``seed``.
    """

    kp_scale: dict[str, float] = field(default_factory=dict)
    gain_scale: float = 1.0
    time_scale: float = 1.0
    hold_s: float = 1.0
    chair_fixed: bool = True
    delay_ms: float = 0.0
    noise: float = 0.0
    seed: int = 0

    def in_words(self) -> str:
        """What changes how the PD follows a motion, where it is not the default: "gain scale
        0.75, 5 ms delay"; "" for the defaults."""
        default = SimSettings()
        words = []
        if self.gain_scale != default.gain_scale:
            words.append(f"gain scale {self.gain_scale:g}")
        if self.kp_scale:
            words.append(f"kp scaled on {len(self.kp_scale)} joint(s)")
        if self.delay_ms != default.delay_ms:
            words.append(f"{self.delay_ms:g} ms delay")
        if self.noise != default.noise:
            words.append(f"sensor noise {self.noise:g}")
        if self.time_scale != default.time_scale:
            words.append(f"played {self.time_scale:g}x slower")
        if self.chair_fixed != default.chair_fixed:
            words.append("free chair")
        return ", ".join(words)



assert set(DEFAULT_GROUP_WEIGHTS) == set(GROUPS)
