"""Command-line flags made from settings fields (``solvers.settings``).

A flag's type, choices, default and bounds are its field's, so the CLI writes none of them again:
the help says the field's default and what its rule allows, and a value is checked by the field's
rule under the flag's name ("--delay-ms: must be a finite number in [0, 50], got 1e+08"). A flag
left out is None in the namespace, so a command can lay the given flags over a session's settings
(``settings_from_args``) as well as over the defaults.
"""
from __future__ import annotations

import argparse
from typing import Any, TypeVar

from solvers import field_rules as fr
from solvers.errors import InputError
from solvers.settings import AlignmentSettings, IKSettings, SimSettings

S = TypeVar("S")

# (section, field) -> the flag that sets it; a field has one flag in every command.
_FLAGS: dict[tuple[str, str], str] = {}


def add_setting_flag(parser: argparse.ArgumentParser, cls: Any, name: str, *flags: str, help: str,
                     metavar: str | None = None, const: bool = True, sweep: bool = False,
                     default_words: str | None = None) -> None:
    """``flags`` (the first is the one messages name) for field ``name`` of the settings class
    ``cls``: its value goes to ``args.<name>``, None when not given.

    A boolean field's flag stores ``const``. With ``sweep`` a number flag takes a comma list (a
    list in ``args``). ``default_words`` says the default where the value alone would not
    ("automatic", "the session's, else pd").
    """
    rule, default = cls.rule(name), cls.default(name)
    known = _FLAGS.setdefault((cls.SECTION, name), flags[0])
    assert known == flags[0], f"{cls.SECTION}.{name} is {known}, not {flags[0]}"
    kwargs: dict[str, Any] = {"dest": name, "default": None}
    said = default_words if default_words is not None else _words(default)
    if isinstance(rule, fr.Boolean):
        kwargs.update(action="store_const", const=const)
        suffix = ""
    elif isinstance(rule, fr.Choice):
        kwargs.update(choices=rule.choices, metavar=metavar)
        suffix = f"default: {said}"
    elif isinstance(rule, fr.Number):
        kind = int if rule.integer else float
        kwargs.update(type=_number_list(flags[0], kind) if sweep else kind, metavar=metavar)
        suffix = f"default: {said}; {rule.allowed()}" + ("; a comma list sweeps them" if sweep else "")
    else:
        raise TypeError(f"{cls.SECTION}.{name}: no flag for {type(rule).__name__} rules")
    text = help + (f" ({suffix})" if suffix else "")
    action = parser.add_argument(*flags, help=text.replace("%", "%%"), **kwargs)
    action.setting = (cls, name)  # type: ignore[attr-defined] - which field the flag sets, for tests


def flag_of(cls: Any, name: str) -> str:
    """The flag that sets field ``name`` of ``cls`` (its dotted field name if none does)."""
    return _FLAGS.get((cls.SECTION, name), f"{cls.SECTION}.{name}")


def check_flag(cls: Any, name: str, value: Any) -> Any:
    """``value`` as field ``name`` may hold it; SessionError (an InputError) naming the flag."""
    return cls.rule(name)(value, flag_of(cls, name))


def given_flags(args: argparse.Namespace, cls: Any) -> dict[str, Any]:
    """The fields of ``cls`` whose flags were given, each checked under its flag's name. A sweep
    flag's list is left to ``swept`` (no settings field holds a list)."""
    return {name: check_flag(cls, name, value) for name in cls.RULES
            if (cls.SECTION, name) in _FLAGS and (value := getattr(args, name, None)) is not None
            and not isinstance(value, list)}


def swept(args: argparse.Namespace, cls: Any, name: str) -> list:
    """The values a sweep flag lists, each checked; ``[default]`` when it was not given."""
    values = getattr(args, name, None)
    return [cls.default(name)] if values is None else [check_flag(cls, name, v) for v in values]


def settings_from_args(args: argparse.Namespace, cls: type[S], base: S | None = None) -> S:
    """``base`` (default: the defaults) with every flag of ``cls`` that was given."""
    start = cls() if base is None else base
    return start.with_changes(**given_flags(args, cls))  # type: ignore[attr-defined]


# ----------------------------------------------------------------------------------------------
# The flags of the settings, shared by the commands


def add_ik_flags(p: argparse.ArgumentParser, default_words: str = "{}") -> None:
    """--mass-model and --com-mode (see IKSettings); ``default_words`` says the default, with
    ``{}`` for the field's."""
    add_setting_flag(p, IKSettings, "mass_model", "--mass-model", help="mass model the IK plans the COM with",
                     default_words=default_words.format(IKSettings.default("mass_model")))
    add_setting_flag(p, IKSettings, "com_mode", "--com-mode",
                     help="COM task of the IK: 3d/sagittal hard, or off (markers only)",
                     default_words=default_words.format(IKSettings.default("com_mode")))


def add_gain_flags(p: argparse.ArgumentParser, sweep: bool = False, default_words: str = "{}") -> None:
    """--gain-scale and --playback-time-scale (see SimSettings); with ``sweep``, --gain-scale takes
    a comma list (and there is no --playback-time-scale)."""
    add_setting_flag(p, SimSettings, "gain_scale", "--gain-scale", metavar="G", sweep=sweep,
                     default_words=default_words.format(_words(SimSettings.default("gain_scale"))),
                     help="multiplies every joint's kp and kv")
    if not sweep:
        default = _words(SimSettings.default("playback_time_scale"))
        add_setting_flag(p, SimSettings, "playback_time_scale", "--playback-time-scale", "--time-scale",
                         metavar="X", default_words=default_words.format(f"{default}: the plan's timing"),
                         help="plays the plan X times slower (< 1 faster) than it was planned; "
                              "--time-scale is its former name")


def add_hold_and_chair_flags(p: argparse.ArgumentParser, default_words: str = "{}") -> None:
    """--hold and --chair-free (see SimSettings)."""
    add_setting_flag(p, SimSettings, "hold_s", "--hold", metavar="S",
                     default_words=default_words.format(_words(SimSettings.default("hold_s"))),
                     help="standing hold after the clip, s")
    add_setting_flag(p, SimSettings, "chair_fixed", "--chair-free", const=False,
                     help="free-standing chair instead of a fixed one")


def add_real_robot_flags(p: argparse.ArgumentParser, sweep: bool = False, default_words: str = "{}") -> None:
    """--delay-ms, --noise and --seed (see SimSettings), for every command that simulates; with
    ``sweep``, --delay-ms and --noise take comma lists and the one --seed seeds every run."""
    add_setting_flag(p, SimSettings, "delay_ms", "--delay-ms", metavar="MS", sweep=sweep,
                     default_words=default_words.format(_words(SimSettings.default("delay_ms"))),
                     help="actuation delay: the PD torque applied now was computed MS ms ago")
    add_setting_flag(p, SimSettings, "noise", "--noise", metavar="S", sweep=sweep,
                     default_words=default_words.format(_words(SimSettings.default("noise"))),
                     help="joint measurement noise seen by the PD: S x (1e-3 rad angle, 2e-2 rad/s "
                          "velocity) std, white, every step")
    add_setting_flag(p, SimSettings, "seed", "--seed",
                     default_words=default_words.format(_words(SimSettings.default("seed"))),
                     help="seed of the noise" + (" (one seed for every run of the sweep)" if sweep else ""))


def add_controller_flags(p: argparse.ArgumentParser, default_words: str = "the session's, else {}") -> None:
    """--controller, --perfect-state and --plain-ankles (see SimSettings), for every command that
    simulates."""
    add_setting_flag(p, SimSettings, "controller", "--controller",
                     default_words=default_words.format(SimSettings.default("controller")),
                     help="pd: joint PD on the plan's joints; id: whole-body inverse dynamics on the "
                          "planner's model")
    add_setting_flag(p, SimSettings, "perfect_state", "--perfect-state",
                     help="id: read the base pose and velocity from the simulator instead of estimating "
                          "them from leg kinematics and the IMU")
    add_setting_flag(p, SimSettings, "sole_limited_ankles", "--plain-ankles", const=False,
                     default_words="off: the ankle drives saturate at what the loaded sole carries",
                     help="pd: the paper's plain joint PD, the ankle drives not limited by the soles")


def add_chair_flag(parser: argparse.ArgumentParser) -> None:
    """--chair-height: the human's chair, the robot's, or AlignmentSettings.chair_height_m."""
    lo, hi = AlignmentSettings.bounds("chair_height_m")
    parser.add_argument(
        "--chair-height", default="human", metavar="H",
        help="seat height of the robot's chair: 'human' (default: the human's seat, scaled to the "
        f"robot), 'robot' (the robot's own chair) or a height in m, {lo:g} to {hi:g}")


def chair_height_from_arg(text: str, robot_id: str) -> float | None:
    """The AlignmentSettings.chair_height_m a --chair-height value means (None: the human's)."""
    if text == "human":
        return None
    if text == "robot":
        from solvers.robot.registry import load_robot

        return load_robot(robot_id).sitting_posture().seat_height_m
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"--chair-height must be 'human', 'robot' or a height in m, got {text!r}") from None
    return AlignmentSettings.rule("chair_height_m")(value, "--chair-height")


def _words(value: Any) -> str:
    if value is None:
        return "automatic"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def _number_list(flag: str, kind: type):
    def parse(text: str) -> list:
        try:
            values = [kind(v) for v in text.split(",") if v.strip()]
        except ValueError:
            raise argparse.ArgumentTypeError(f"{flag} takes numbers separated by commas, not {text!r}") from None
        if not values:
            raise argparse.ArgumentTypeError(f"{flag} needs at least one number")
        return values
    return parse
