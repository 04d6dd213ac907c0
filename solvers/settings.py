"""User-editable settings of each pipeline step: plain data that a session file saves.

Each dataclass is frozen and holds the one source of its fields' defaults and bounds: every field
is declared with :func:`setting`, whose rule (:mod:`solvers.field_rules`) checks it and says what
it allows. ``validate()`` applies the rules and runs on every construction, so no settings object
holds a value a session file may not; ``with_changes`` makes a checked copy. The session loader,
the studio's setters and inputs (``bounds``, ``slider``) and the CLI's flags
(``studio.commands.settings_flags``) all read these, so a bound or a default is written once.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import MISSING, asdict, dataclass
from types import MappingProxyType
from typing import Any, Callable, ClassVar, Literal, Mapping

from solvers import field_rules as fr
from solvers.errors import SessionError
from solvers.field_rules import MAX_FRAME_INDEX, MAX_WEIGHT, FieldRule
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


def setting(rule: FieldRule, default: Any = MISSING, *, factory: Callable[[], Any] | None = None,
            slider: tuple[float, float] | None = None) -> Any:
    """A settings field: its default (or ``factory`` for a dict) and the ``rule`` that checks it.

    ``slider`` is the range a slider in the studio spans, where the rule's bounds are too wide to
    drag through (weights up to 1e4); it must lie inside the rule's bounds.
    """
    metadata = MappingProxyType({"rule": rule, "slider": slider})
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


class _FieldRules:
    """``cls.RULES``: each field's rule, read from the field's metadata (built once per class)."""

    def __get__(self, obj: Any, owner: type) -> Mapping[str, FieldRule]:
        rules = owner.__dict__.get("_rules")
        if rules is None:
            rules = MappingProxyType({f.name: f.metadata["rule"] for f in dataclasses.fields(owner)})
            owner._rules = rules  # type: ignore[attr-defined]
        return rules


class _JsonDataclass:
    """``to_json`` / ``from_json`` for a settings dataclass of plain JSON fields, the checks of
    those fields and what they allow. ``SECTION`` is the section's name in a session file, which
    messages name."""

    SECTION: ClassVar[str]
    RULES = _FieldRules()
    RENAMED: ClassVar[dict[str, str]] = {}  # a field's former name -> its name

    def __post_init__(self) -> None:
        self.validate()

    def validate(self):
        """``self``, every field checked by its rule (and normalised: a whole float given for an
        integer is that integer, a dict is a copy of its own); SessionError (an InputError) naming
        ``SECTION.field``, what is allowed and the value, at the first field that breaks it."""
        for name, rule in self.RULES.items():
            object.__setattr__(self, name, rule(getattr(self, name), f"{self.SECTION}.{name}"))
        return self

    def to_json(self) -> dict:
        return asdict(self)  # type: ignore[call-overload]

    @classmethod
    def from_json(cls, d: dict):
        return cls(**cls.renamed(d))

    @classmethod
    def renamed(cls, d: dict) -> dict:
        """``d`` (a section read from a file) with fields under their former names moved to their
        names; SessionError if it holds both."""
        out = dict(d)
        for old, new in cls.RENAMED.items():
            if old in out:
                if new in out:
                    raise SessionError(f"{cls.SECTION}.{old}: is the former name of {new}; give only {new}")
                out[new] = out.pop(old)
        return out

    @classmethod
    def rule(cls, name: str) -> FieldRule:
        if name not in cls.RULES:
            raise SessionError(f"{cls.SECTION}.{name}: unknown field")
        return cls.RULES[name]

    @classmethod
    def check(cls, name: str, value: Any) -> Any:
        """``value`` as field ``name`` may hold it; SessionError (an InputError) naming
        ``SECTION.name``, what is allowed and the value otherwise."""
        return cls.rule(name)(value, f"{cls.SECTION}.{name}")

    @classmethod
    def bounds(cls, name: str) -> tuple[float, float]:
        """``(lo, hi)`` of a number field (of each value of a map of numbers)."""
        rule = cls.rule(name)
        if not isinstance(rule, (fr.Number, fr.NumberMap)):
            raise TypeError(f"{cls.SECTION}.{name} is not a number")
        return rule.bounds

    @classmethod
    def slider(cls, name: str) -> tuple[float, float]:
        """The range a studio slider for ``name`` spans: its field's ``slider``, else its bounds."""
        field = next(f for f in dataclasses.fields(cls) if f.name == name)  # type: ignore[arg-type]
        return field.metadata["slider"] or cls.bounds(name)

    @classmethod
    def default(cls, name: str) -> Any:
        field = next((f for f in dataclasses.fields(cls) if f.name == name), None)  # type: ignore[arg-type]
        if field is None:
            raise SessionError(f"{cls.SECTION}.{name}: unknown field")
        return field.default_factory() if field.default is MISSING else field.default  # type: ignore[misc]

    def with_changes(self, **changes: Any):
        """A copy with ``changes``, each checked; ``self`` is never modified."""
        for name in changes:
            self.rule(name)  # an unknown field is a SessionError, not replace()'s TypeError
        return dataclasses.replace(self, **changes)  # type: ignore[type-var]


@dataclass(frozen=True)
class AlignmentSettings(_JsonDataclass):
    """How the human frame is put over the robot's sitting posture.

    ``sitting_frame`` None means automatic (the last quiet seated frame before onset); ``scale``
    None means the ratio of robot to human leg length. ``marker_links`` overrides the marker set's
    landmark-to-link table, by marker label. ``chair_height_m`` None puts the robot on the
    human's chair scaled by the alignment; a number overrides it.
    """

    sitting_frame: int | None = setting(fr.Number(0, MAX_FRAME_INDEX, integer=True, optional=True), None)
    scale: float | None = setting(fr.Number(0.2, 5.0, optional=True), None)
    # The rule allows two turns either way (a session may hold any); the slider spans one.
    heading_rad: float = setting(fr.Number(-2 * math.pi, 2 * math.pi), 0.0, slider=(-math.pi, math.pi))
    marker_links: dict[str, str] = setting(fr.TextMap(), factory=dict)
    # Seat height of the robot's chair (m). None: the human's seat, scaled to the robot.
    chair_height_m: float | None = setting(fr.Number(0.15, 1.2, optional=True), None)

    SECTION: ClassVar[str] = "alignment_settings"


@dataclass(frozen=True)
class IKSettings(_JsonDataclass):
    """placo IK settings. Weights are dimensionless task weights of the SOFT marker tasks."""

    com_mode: ComMode = setting(fr.Choice(COM_MODES), "3d")
    mass_model: MassModelName = setting(fr.Choice(MASS_MODELS), "identified")
    # Weights reach MAX_WEIGHT in a file; a slider drags through the useful 0..10.
    group_weights: dict[str, float] = setting(fr.NumberMap(0.0, MAX_WEIGHT, keys=GROUPS),
                                              factory=lambda: dict(DEFAULT_GROUP_WEIGHTS), slider=(0.0, 10.0))
    # Per-marker overrides, by label.
    marker_weights: dict[str, float] = setting(fr.NumberMap(0.0, MAX_WEIGHT), factory=dict, slider=(0.0, 10.0))
    iterations: int = setting(fr.Number(1, 50, integer=True), 3, slider=(1, 20))
    regularization: float = setting(fr.Number(1e-8, 1.0), 1e-3)
    # Multiplies the URDF joint velocity limits.
    velocity_limit_scale: float = setting(fr.Number(0.01, 10.0), 1.0)
    # Seat contact released smoothly over this time at seat-off (s).
    seat_release_s: float = setting(fr.Number(0.0, 5.0), 0.15)
    # A frame whose hard COM error exceeds this is retried, then flagged (m).
    com_error_tolerance_m: float = setting(fr.Number(1e-7, 0.5), 1e-3)

    def weight_of(self, label: str, group: str) -> float:
        if label in self.marker_weights:
            return float(self.marker_weights[label])
        return float(self.group_weights.get(group, 1.0))

    SECTION: ClassVar[str] = "ik_settings"


@dataclass(frozen=True)
class SimSettings(_JsonDataclass):
    """MuJoCo PD playback settings. ``kp_scale`` multiplies the MJCF's default kp (and kv) per
    joint name; ``playback_time_scale`` > 1 plays the trajectory slower than it was planned (on top
    of the plan's own ``time_scale``, its slow-down from the demonstration); ``hold_s`` is the
    standing hold after the clip.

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

    kp_scale: dict[str, float] = setting(fr.NumberMap(0.0, 100.0, lo_open=True), factory=dict)
    gain_scale: float = setting(fr.Number(0.0, 100.0, lo_open=True), 1.0)
    playback_time_scale: float = setting(fr.Number(0.1, 10.0), 1.0)
    hold_s: float = setting(fr.Number(0.0, 60.0), 1.0)
    chair_fixed: bool = setting(fr.Boolean(), True)
    # Ten times the delay at which the CB's first PD loop turns unstable (about 5 ms); playback
    # sizes a buffer from it.
    delay_ms: float = setting(fr.Number(0.0, 50.0), 0.0)
    noise: float = setting(fr.Number(0.0, 100.0), 0.0)
    # numpy's generators take a non-negative seed below 2**32 here.
    seed: int = setting(fr.Number(0, 2**32 - 1, integer=True), 0)
    controller: ControllerName = setting(fr.Choice(CONTROLLERS), "pd")
    controller_mass_model: MassModelName = setting(fr.Choice(MASS_MODELS), "identified")
    perfect_state: bool = setting(fr.Boolean(), False)
    sole_limited_ankles: bool = setting(fr.Boolean(), True)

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
        if self.playback_time_scale != default.playback_time_scale:
            words.append(f"played {self.playback_time_scale:g}x slower")
        if self.chair_fixed != default.chair_fixed:
            words.append("free chair")
        if self.sole_limited_ankles != default.sole_limited_ankles and self.controller == "pd":
            words.append("ankles not limited by the soles")
        return ", ".join(words)

    SECTION: ClassVar[str] = "sim_settings"
    # Sessions of schema 1 named the playback's time scale as the plan's is named.
    RENAMED: ClassVar[dict[str, str]] = {"time_scale": "playback_time_scale"}


assert set(DEFAULT_GROUP_WEIGHTS) == set(GROUPS)
for _cls in (AlignmentSettings, IKSettings, SimSettings):
    for _f in dataclasses.fields(_cls):
        # Every field has its rule (a field without one would be saved unchecked), and a slider
        # spans only values the rule allows.
        assert "rule" in _f.metadata, f"{_cls.__name__}.{_f.name} is not declared with setting()"
        if _f.metadata["slider"] is not None:
            _lo, _hi = _cls.bounds(_f.name)
            assert _lo <= _f.metadata["slider"][0] < _f.metadata["slider"][1] <= _hi, _f.name
    _cls()  # the defaults pass their own rules
