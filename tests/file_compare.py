"""Compare regenerated model files with the committed ones: structure exactly, numbers with tolerances.

Floats differ in the last digits between machines and library versions (an inertia in the 12th
digit, -0.0 against 0.0), so text equality fails for no physical reason. Everything that is not a
number (tags, attribute names, names, file paths, key order of XML children) must still match exactly.
"""
from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from typing import Any

REL_TOL = 1e-9
ABS_TOL = 1e-12


def _numbers(text: str) -> list[float] | None:
    """The whitespace-separated numbers of an attribute or text, or None if any token is not one."""
    tokens = text.split()
    if not tokens:
        return None
    try:
        return [float(t) for t in tokens]
    except ValueError:
        return None


def _close(a: float, b: float, rel: float, abs_: float) -> bool:
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return math.isclose(a, b, rel_tol=rel, abs_tol=abs_)


def _compare_text(a: str | None, b: str | None, where: str, rel: float, abs_: float) -> None:
    a, b = (a or "").strip(), (b or "").strip()
    na, nb = _numbers(a), _numbers(b)
    if na is not None and nb is not None:
        assert len(na) == len(nb), f"{where}: {len(na)} numbers against {len(nb)}"
        for i, (x, y) in enumerate(zip(na, nb)):
            assert _close(x, y, rel, abs_), f"{where}[{i}]: {x!r} != {y!r}"
        return
    assert a == b, f"{where}: {a!r} != {b!r}"


def _compare_element(a: ET.Element, b: ET.Element, where: str, rel: float, abs_: float) -> None:
    here = f"{where}/{a.tag}" + (f"[@name={a.get('name')}]" if a.get("name") else "")
    assert a.tag == b.tag, f"{where}: element {a.tag!r} != {b.tag!r}"
    assert sorted(a.attrib) == sorted(b.attrib), f"{here}: attributes {sorted(a.attrib)} != {sorted(b.attrib)}"
    for key in a.attrib:
        _compare_text(a.attrib[key], b.attrib[key], f"{here}@{key}", rel, abs_)
    _compare_text(a.text, b.text, f"{here} text", rel, abs_)
    ca, cb = list(a), list(b)
    assert [c.tag for c in ca] == [c.tag for c in cb], f"{here}: children differ"
    for x, y in zip(ca, cb):
        _compare_element(x, y, here, rel, abs_)


def assert_xml_close(fresh: str, committed: str, rel: float = REL_TOL, abs_: float = ABS_TOL) -> None:
    """URDF/MJCF text: same elements, attributes and strings; numbers within ``rel``/``abs_``."""
    _compare_element(ET.fromstring(fresh), ET.fromstring(committed), "", rel, abs_)


def _compare_json(a: Any, b: Any, where: str, rel: float, abs_: float) -> None:
    number = (int, float)
    if isinstance(a, bool) or isinstance(b, bool):
        assert a is b, f"{where}: {a!r} != {b!r}"
    elif isinstance(a, number) and isinstance(b, number):
        assert _close(float(a), float(b), rel, abs_), f"{where}: {a!r} != {b!r}"
    elif isinstance(a, dict) and isinstance(b, dict):
        assert list(a) == list(b), f"{where}: keys {list(a)} != {list(b)}"
        for k in a:
            _compare_json(a[k], b[k], f"{where}.{k}", rel, abs_)
    elif isinstance(a, list) and isinstance(b, list):
        assert len(a) == len(b), f"{where}: {len(a)} items != {len(b)}"
        for i, (x, y) in enumerate(zip(a, b)):
            _compare_json(x, y, f"{where}[{i}]", rel, abs_)
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} != {b!r}"


def assert_json_close(fresh: str, committed: str, rel: float = REL_TOL, abs_: float = ABS_TOL) -> None:
    """JSON text: same keys (in order), strings and booleans; numbers within ``rel``/``abs_``."""
    _compare_json(json.loads(fresh), json.loads(committed), "$", rel, abs_)
