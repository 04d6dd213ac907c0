"""Rules for one JSON value each: the value and its dotted field name in, the value out or a
:class:`SessionError` that names the field, what is allowed and what was given.

Below both the settings (each field of which carries one of the rule objects at the end of this
module) and the session loader, so that a value a client sends and a value a session file holds are
checked by the same function. The rule objects also say what they allow (``bounds``, ``choices``,
``allowed``), which is what the CLI's flags and the studio's inputs are built from.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from solvers.errors import SessionError

# Bounds that no sane setting reaches; past them a number is a typo or an attack, not a choice.
MAX_WEIGHT = 1e4
MAX_FRAME_INDEX = 10_000_000
MAX_NAME_CHARS = 200

Rule = Callable[[Any, str], Any]


def show(value: Any) -> str:
    """A value read from a file or a client, quoted short enough for a one-line message."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def type_name(value: Any) -> str:
    return {dict: "object", list: "array", str: "string", bool: "boolean",
            type(None): "null"}.get(type(value), type(value).__name__)


def require_dict(value: Any, name: str) -> dict:
    if not isinstance(value, dict):
        raise SessionError(f"{name}: must be an object, got {type_name(value)}")
    return value


def int_in(value: Any, name: str, lo: int, hi: int) -> int:
    # bool is an int subclass in Python; true/false in a count field is a mistake.
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise SessionError(f"{name}: must be an integer in {lo}..{hi}, got {show(value)}")
    return int(value)


def float_in(value: Any, name: str, lo: float, hi: float, lo_open: bool = False) -> float:
    # numpy scalars are numbers too; strings, bools and None are not.
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if not ok and type(value).__module__ == "numpy" and hasattr(value, "dtype"):
        ok = value.dtype.kind in "iuf"
    x = math.nan
    if ok:
        try:
            x = float(value)
        except OverflowError:  # a 400-digit integer
            ok = False
        else:
            ok = math.isfinite(x) and (lo < x if lo_open else lo <= x) and x <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        raise SessionError(f"{name}: must be a finite number in {bracket}{lo:g}, {hi:g}], got {show(value)}")
    return x


def text(value: Any, name: str, max_len: int = MAX_NAME_CHARS, allow_empty: bool = False) -> str:
    if not isinstance(value, str) or len(value) > max_len or (not allow_empty and not value):
        raise SessionError(f"{name}: must be a {'' if allow_empty else 'non-empty '}string of at most "
                           f"{max_len} characters, got {show(value)}")
    if "\x00" in value:
        raise SessionError(f"{name}: must not contain NUL characters")
    return value


def choice(value: Any, name: str, choices: Iterable[str]) -> str:
    options = tuple(choices)
    if not isinstance(value, str) or value not in options:
        raise SessionError(f"{name}: must be one of {', '.join(options)}, got {show(value)}")
    return value


def boolean(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise SessionError(f"{name}: must be true or false, got {show(value)}")
    return value


def float_map(value: Any, name: str, lo: float, hi: float, lo_open: bool = False,
              keys: Iterable[str] | None = None) -> dict[str, float]:
    d = require_dict(value, name)
    allowed = set(keys) if keys is not None else None
    out: dict[str, float] = {}
    for k, v in d.items():
        text(k, f"{name} key")
        if allowed is not None and k not in allowed:
            raise SessionError(f"{name}.{k}: unknown key; expected one of {', '.join(sorted(allowed))}")
        out[k] = float_in(v, f"{name}.{k}", lo, hi, lo_open)
    return out


def str_map(value: Any, name: str) -> dict[str, str]:
    d = require_dict(value, name)
    for k, v in d.items():
        text(k, f"{name} key")
        text(v, f"{name}.{k}")
    return dict(d)


def optional(fn: Callable[..., Any]) -> Callable[..., Any]:
    """``fn``, letting None through (a setting whose None means "automatic")."""
    def check(value: Any, name: str, *args: Any, **kw: Any) -> Any:
        return None if value is None else fn(value, name, *args, **kw)

    return check


# ----------------------------------------------------------------------------------------------
# The rule of one settings field, as an object that also says what it allows.


@dataclass(frozen=True)
class Number:
    """A finite number in ``[lo, hi]`` (``(lo, hi]`` with ``lo_open``); with ``integer``, an
    integer in ``lo..hi``; with ``optional``, None too (a setting whose None means "automatic")."""

    lo: float
    hi: float
    lo_open: bool = False
    integer: bool = False
    optional: bool = False

    def __call__(self, value: Any, name: str) -> Any:
        if value is None and self.optional:
            return None
        if self.integer:
            return int_in(value, name, int(self.lo), int(self.hi))
        return float_in(value, name, self.lo, self.hi, self.lo_open)

    @property
    def bounds(self) -> tuple[float, float]:
        """``(lo, hi)``; whether ``lo`` itself is allowed is ``lo_open``."""
        return self.lo, self.hi

    def allowed(self) -> str:
        """What the rule allows, in the words of its refusal: "in [0, 50]", "in 1..50"."""
        if self.integer:
            return f"an integer in {int(self.lo)}..{int(self.hi)}"
        return f"a number in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}]"


@dataclass(frozen=True)
class Choice:
    """One of ``options`` (strings)."""

    options: tuple[str, ...]

    def __call__(self, value: Any, name: str) -> str:
        return choice(value, name, self.options)

    @property
    def choices(self) -> tuple[str, ...]:
        return self.options

    def allowed(self) -> str:
        return f"one of {', '.join(self.options)}"


@dataclass(frozen=True)
class Boolean:
    """true or false."""

    def __call__(self, value: Any, name: str) -> bool:
        return boolean(value, name)

    def allowed(self) -> str:
        return "true or false"


@dataclass(frozen=True)
class NumberMap:
    """An object of names to finite numbers, each in ``[lo, hi]`` (``(lo, hi]`` with
    ``lo_open``); with ``keys``, only those names."""

    lo: float
    hi: float
    lo_open: bool = False
    keys: tuple[str, ...] | None = None

    def __call__(self, value: Any, name: str) -> dict[str, float]:
        return float_map(value, name, self.lo, self.hi, self.lo_open, self.keys)

    @property
    def bounds(self) -> tuple[float, float]:
        """The bounds of each value."""
        return self.lo, self.hi

    def allowed(self) -> str:
        return f"numbers in {'(' if self.lo_open else '['}{self.lo:g}, {self.hi:g}] by name"


@dataclass(frozen=True)
class TextMap:
    """An object of names to non-empty strings."""

    def __call__(self, value: Any, name: str) -> dict[str, str]:
        return str_map(value, name)

    def allowed(self) -> str:
        return "strings by name"


FieldRule = Number | Choice | Boolean | NumberMap | TextMap
