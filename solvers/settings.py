"""User-editable settings of each pipeline step: plain data that a session file saves.

Each dataclass has ``to_json()`` / ``from_json()`` and validates itself: ``RULES`` holds the rule of
every field (:mod:`solvers.field_rules`), and ``check`` / ``with_changes`` apply them. The session
loader and the studio's setters both call these, so a value the studio stores is a value a session
file may hold, and the other way round.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar, Literal

from solvers import field_rules as fr
from solvers.errors import SessionError
from solvers.field_rules import MAX_FRAME_INDEX, MAX_WEIGHT, Rule
from solvers.human.landmarks import GROUPS

ComMode = Literal["3d", "sagittal", "off"]
COM_MODES: tuple[str, ...] = ("3d", "sagittal", "off")
# The mass models the IK may plan with (the simulation's "true" model is never one of them).
MASS_MODELS: tuple[str, ...] = ("identified", "cad")
MassModelName = Literal["identified", "cad"]
# The playback's controllers: joint PD on the plan's joints, or whole-body inverse dynamics (a QP
# on the planner's model, solvers.sim.wbid).
CONTROLLERS: tuple[str, ...] = ("pd", "id")
ControllerName = Literal["pd", "id"]

DEFAULT_GROUP_WEIGHTS: dict[str, float] = {
    "head": 1.0, "trunk": 2.0, "pelvis": 2.0, "arms": 0.5, "legs": 1.0, "feet": 1.0,
}


class _JsonDataclass:
    """``to_json`` / ``from_json`` for a settings dataclass of plain JSON fields, and the checks of
    those fields. ``SECTION`` is the section's name in a session file, which messages name."""

    SECTION: ClassVar[str]
    RULES: ClassVar[dict[str, Rule]]

    def to_json(self) -> dict:
        return asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_json(cls, d: dict):
        return cls(**d)

    @classmethod
    def check(cls, name: str, value: Any) -> Any:
        """``value`` as field ``name`` may hold it; SessionError (an InputError) naming
        ``SECTION.name``, what is allowed and the value otherwise."""
        if name not in cls.RULES:
            raise SessionError(f"{cls.SECTION}.{name}: unknown field")
        return cls.RULES[name](value, f"{cls.SECTION}.{name}")

    def with_changes(self, **changes: Any):
        """A copy with ``changes``, each checked first; ``self`` is never modified."""
        return dataclasses.replace(self, **{k: self.check(k, v) for k, v in changes.items()})  # type: ignore[type-var]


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

    SECTION: ClassVar[str] = "alignment_settings"
    RULES: ClassVar[dict[str, Rule]] = {
        "sitting_frame": lambda v, n: fr.optional(fr.int_in)(v, n, 0, MAX_FRAME_INDEX),
        "scale": lambda v, n: fr.optional(fr.float_in)(v, n, 0.2, 5.0),
        "heading_rad": lambda v, n: fr.float_in(v, n, -2 * math.pi, 2 * math.pi),
        "marker_links": fr.str_map,
        "chair_height_m": lambda v, n: fr.optional(fr.float_in)(v, n, 0.15, 1.2),
    }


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

    SECTION: ClassVar[str] = "ik_settings"
    RULES: ClassVar[dict[str, Rule]] = {
        "com_mode": lambda v, n: fr.choice(v, n, COM_MODES),
        "mass_model": lambda v, n: fr.choice(v, n, MASS_MODELS),
        "group_weights": lambda v, n: fr.float_map(v, n, 0.0, MAX_WEIGHT, keys=GROUPS),
        "marker_weights": lambda v, n: fr.float_map(v, n, 0.0, MAX_WEIGHT),
        "iterations": lambda v, n: fr.int_in(v, n, 1, 50),
        "regularization": lambda v, n: fr.float_in(v, n, 1e-8, 1.0),
        "velocity_limit_scale": lambda v, n: fr.float_in(v, n, 0.01, 10.0),
        "seat_release_s": lambda v, n: fr.float_in(v, n, 0.0, 5.0),
        "com_error_tolerance_m": lambda v, n: fr.float_in(v, n, 1e-7, 0.5),
    }


@dataclass
class SimSettings(_JsonDataclass):
    """MuJoCo PD playback settings. ``kp_scale`` multiplies the MJCF's default kp (and kv) per
    joint name; ``time_scale`` > 1 slows playback; ``hold_s`` is the standing hold after the clip.

    Real-robot effects (both 0 by default, which plays exactly the ideal PD):
    ``delay_ms`` is the actuation delay: the PD torque applied at time t is the one computed from
    the measurement and reference at t - delay. ``noise`` scales Gaussian white noise on the joint
    angles and velocities the PD measures: 1.0 means an encoder std of 1e-3 rad and a velocity std
    of 2e-2 rad/s, drawn afresh every simulation step from a generator seeded with ``seed``.

    ``controller`` "pd" (the default) plays under the joint PD; "id" under whole-body inverse
    dynamics on the planner's model of ``controller_mass_model`` (never the true robot's), which
    by default sees its base state as a robot would (leg kinematics and an IMU, with ``noise``);
    ``perfect_state`` gives it the simulator's base state instead. With "id", ``gain_scale``
    scales the QP's task gains; the PD's ``kp_scale`` does not apply.

    ``sole_limited_ankles`` (PD only): the ankle drives saturate at the torque the loaded sole under
    them can carry with its COP 2 cm inside (``solvers.sim.sole_limit``), as read by the foot force
    sensors; False plays the plain PD of the paper.
    """

    kp_scale: dict[str, float] = field(default_factory=dict)
    gain_scale: float = 1.0
    time_scale: float = 1.0
    hold_s: float = 1.0
    chair_fixed: bool = True
    delay_ms: float = 0.0
    noise: float = 0.0
    seed: int = 0
    controller: ControllerName = "pd"
    controller_mass_model: MassModelName = "identified"
    perfect_state: bool = False
    sole_limited_ankles: bool = True

    def in_words(self) -> str:
        """What changes how the PD follows a motion, where it is not the default: "gain scale
        0.75, 5 ms delay"; "" for the defaults."""
        default = SimSettings()
        words = []
        if self.controller != default.controller:
            words.append(f"{self.controller} controller" + (", perfect base state" if self.perfect_state else ""))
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
        if self.sole_limited_ankles != default.sole_limited_ankles and self.controller == "pd":
            words.append("ankles not limited by the soles")
        return ", ".join(words)

    SECTION: ClassVar[str] = "sim_settings"
    RULES: ClassVar[dict[str, Rule]] = {
        "kp_scale": lambda v, n: fr.float_map(v, n, 0.0, 100.0, lo_open=True),
        "gain_scale": lambda v, n: fr.float_in(v, n, 0.0, 100.0, lo_open=True),
        "time_scale": lambda v, n: fr.float_in(v, n, 0.1, 10.0),
        "hold_s": lambda v, n: fr.float_in(v, n, 0.0, 60.0),
        "chair_fixed": fr.boolean,
        # Ten times the delay at which the CB's first PD loop turns unstable (about 5 ms).
        "delay_ms": lambda v, n: fr.float_in(v, n, 0.0, 50.0),
        "noise": lambda v, n: fr.float_in(v, n, 0.0, 100.0),
        # numpy's generators take a non-negative seed below 2**32 here.
        "seed": lambda v, n: fr.int_in(v, n, 0, 2**32 - 1),
        "controller": lambda v, n: fr.choice(v, n, CONTROLLERS),
        "controller_mass_model": lambda v, n: fr.choice(v, n, MASS_MODELS),
        "perfect_state": fr.boolean,
        "sole_limited_ankles": fr.boolean,
    }


assert set(DEFAULT_GROUP_WEIGHTS) == set(GROUPS)
for _cls in (AlignmentSettings, IKSettings, SimSettings):
    # Every field has its rule: a new field without one would be saved unchecked.
    assert set(_cls.RULES) == {f.name for f in dataclasses.fields(_cls)}, _cls.__name__
