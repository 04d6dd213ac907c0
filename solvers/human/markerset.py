"""Marker sets: JSON files under ``assets/markersets/`` mapping lab labels to shared landmarks.

File format::

    {"name": "plug_in_gait_full", "description": "...",
     "markers": {"LASI": "asis_l", ...},       # lab label -> solvers.human.landmarks name
     "required": ["asis_l", ...],              # landmarks a recording must have to use this set
     "label_suffixes": ["_study"]}             # optional: suffixes a recording may add to each label

Labels are matched after dropping a ``Subject:`` prefix, first exactly, then case-insensitively, then
with each of the set's ``label_suffixes`` (OpenCap and AddBiomechanics write ``r_knee_study``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from solvers.errors import InputError
from solvers.human.landmarks import LANDMARKS

MARKERSET_DIR = Path(__file__).resolve().parents[2] / "assets" / "markersets"


@dataclass(frozen=True)
class MarkerSet:
    name: str
    description: str
    markers: dict[str, str]  # label -> landmark
    required: tuple[str, ...]
    label_suffixes: tuple[str, ...] = ()


@dataclass
class ResolvedMarkerSet:
    """A marker set matched to one recording's labels."""

    name: str
    landmark_columns: dict[str, int]  # landmark -> column in the recording
    missing: list[str]  # required landmarks the recording lacks
    n_matched: int


def _load(path: Path) -> MarkerSet:
    try:
        d = json.loads(path.read_text())
        ms = MarkerSet(name=d["name"], description=d.get("description", ""),
                       markers=dict(d["markers"]), required=tuple(d.get("required", ())),
                       label_suffixes=tuple(str(x) for x in d.get("label_suffixes", ())))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise InputError(f"bad marker-set file {path.name}: {exc}") from None
    unknown = sorted(set(ms.markers.values()) - set(LANDMARKS))
    if unknown:
        raise InputError(f"marker set {ms.name!r} uses unknown landmark names: {', '.join(unknown)}")
    return ms


@lru_cache(maxsize=1)
def known_marker_sets() -> dict[str, MarkerSet]:
    """All marker sets shipped in ``assets/markersets``, by name."""
    sets = {}
    for f in sorted(MARKERSET_DIR.glob("*.json")):
        ms = _load(f)
        sets[ms.name] = ms
    return sets


def _bare(label: str) -> str:
    return label.split(":")[-1].strip()


def match(labels: list[str], ms: MarkerSet) -> ResolvedMarkerSet:
    """Columns of each landmark of ``ms`` present among ``labels``."""
    bare = [_bare(s) for s in labels]
    exact = {s: i for i, s in enumerate(bare)}
    lower = {s.lower(): i for i, s in enumerate(bare)}
    cols: dict[str, int] = {}
    for label, landmark in ms.markers.items():
        for name in (label, *(label + sfx for sfx in ms.label_suffixes)):
            i = exact.get(name, lower.get(name.lower()))
            if i is not None:
                break
        if i is not None and landmark not in cols:
            cols[landmark] = i
    missing = [lm for lm in ms.required if lm not in cols]
    return ResolvedMarkerSet(name=ms.name, landmark_columns=cols, missing=missing, n_matched=len(cols))


def resolve(labels: list[str], name: str | None = None) -> ResolvedMarkerSet:
    """The named marker set, or the best-matching known one, resolved against ``labels``.

    Raises InputError naming the missing landmarks when no set has all its required landmarks.
    """
    sets = known_marker_sets()
    if name is not None:
        if name not in sets:
            raise InputError(f"unknown marker set {name!r}: known sets are {', '.join(sorted(sets))}")
        r = match(labels, sets[name])
        if r.missing:
            raise InputError(f"labels do not fit marker set {name!r}: missing landmarks {', '.join(r.missing)}")
        return r
    results = [match(labels, ms) for ms in sets.values()]
    # Most landmarks wins; on a tie the smaller set (the better fit) wins.
    results.sort(key=lambda r: (len(r.missing) == 0, r.n_matched, -len(sets[r.name].markers)), reverse=True)
    best = results[0]
    if best.missing:
        raise InputError(
            f"no known marker set fits these {len(labels)} labels; closest is {best.name!r} "
            f"({best.n_matched} landmarks matched), missing landmarks: {', '.join(best.missing)}")
    return best
