"""The ranges of the panels' number boxes and sliders, and their checkboxes' hints, read from the
settings' fields.

A number box spans what the field's rule allows (``cls.bounds``), so the page offers exactly what a
session may hold; a slider spans the field's ``slider`` range where its bounds are too wide to drag
through (weights up to 1e4); a checkbox's hint ends with the field's default. None is written in a
panel.
"""
from __future__ import annotations

from typing import Any

from solvers import field_rules as fr


def number_box(cls: Any, name: str, step: float) -> dict[str, float]:
    """``min``, ``max`` and ``step`` of a number box for field ``name`` of ``cls``. An open lower
    bound ((0, 100]) starts a step above it, the smallest value the box offers."""
    rule = cls.rule(name)
    lo, hi = cls.bounds(name)
    open_lo = isinstance(rule, (fr.Number, fr.NumberMap)) and rule.lo_open
    return {"min": lo + step if open_lo else lo, "max": hi, "step": step}


def slider(cls: Any, name: str, step: float, unit: float = 1.0) -> dict[str, float]:
    """``min``, ``max`` and ``step`` of a slider for field ``name``, the field's values times
    ``unit`` (180 / pi shows radians in degrees)."""
    lo, hi = cls.slider(name)
    return {"min": lo * unit, "max": hi * unit, "step": step}


def checkbox(cls: Any, name: str, hint: str) -> dict[str, str]:
    """``hint`` of a checkbox for the true/false field ``name`` of ``cls``, ending with the field's
    default; TypeError for a field of another rule."""
    if not isinstance(cls.rule(name), fr.Boolean):
        raise TypeError(f"{cls.SECTION}.{name} is not true or false")
    return {"hint": f"{hint} (default: {'on' if cls.default(name) else 'off'})"}
