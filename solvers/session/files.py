"""Session files: the settings of one retargeting job as human-readable JSON, plus a sidecar .npz.

Layout on disk, for a session called ``NAME``::

    NAME.json   settings (schema_version, clip reference + sha256, robot, alignment, IK, simulation)
    NAME.npz    computed arrays: trajectory (``traj_*``), IK diagnostics (``diag_*``), simulation
                traces (``sim_*``). The JSON records the sidecar's sha256, so a stale or foreign
                sidecar is detected and recomputed instead of trusted.
    NAME.bak    the previous NAME.json, kept by every save (only the JSON: it alone is enough to
                recompute, and its recorded sidecar hash no longer matches, so loading it recomputes).

Saves are atomic: each file is written to a temporary file in the same folder, fsynced and moved over
the old one with ``os.replace``; a save that dies half-way leaves the previous session loadable.

Loading validates every field and raises :class:`SessionError` naming it. Problems the user may go
on with (a clip whose hash changed, a missing or inconsistent sidecar) become ``Session.warnings``
and set ``Session.needs_recompute``.
"""
from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import math
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from solvers.jsonable import to_jsonable
from solvers.errors import InputError, SessionError
from solvers.paths import ASSETS_DIR, CLIP_SUFFIXES, MOT_SUFFIXES, PROJECT_ROOT, SESSIONS_DIR
from solvers.robot.description import DEFAULT_ROBOT, ROBOTS
from solvers.settings import COM_MODES, MASS_MODELS, AlignmentSettings, IKSettings, SimSettings
from solvers.trajectory import RobotTrajectory, read_npz, validate_trajectory

SCHEMA_VERSION = 1
DEFAULT_ALLOWED_ROOTS: tuple[Path, ...] = (SESSIONS_DIR, ASSETS_DIR)

# A session JSON is a few kB; refusing big files keeps a hostile file from eating memory.
MAX_SESSION_BYTES = 4_000_000
# Bounds that no sane setting reaches; past them a number is a typo or an attack, not a choice.
MAX_WEIGHT = 1e4
MAX_FRAME_INDEX = 10_000_000
MAX_NAME_CHARS = 200
MAX_OFFSET_M = 10.0
MAX_ORIGIN_M = 1e3
TRAJ_PREFIX, DIAG_PREFIX, SIM_PREFIX = "traj_", "diag_", "sim_"


# ----------------------------------------------------------------------------------------------
# The session object


@dataclass
class Session:
    """Settings (saved as JSON) plus the arrays computed from them (saved in the .npz sidecar).

    ``clip_path`` is relative to the project root (posix separators) or absolute. The mass model is
    ``ik_settings.mass_model`` (one source of truth). ``alignment`` is the computed
    ``Alignment.to_json()`` of the last retarget (sitting frame, scale, heading, origins, marker
    links and offsets in link frames, m), validated as a plain dict; ``None`` before the first run.
    """

    clip_path: str
    clip_sha256: str = ""
    rise_index: int | None = None
    mot_path: str | None = None
    # sha256 of the .mot (forces) file; a changed .mot changes the human COM fit like a changed clip.
    mot_sha256: str = ""
    robot_id: str = DEFAULT_ROBOT
    # sha256 of the URDF of the mass model the trajectory was planned with ("" = not recorded):
    # re-identifying the robot changes the IK's COM, so saved results become stale.
    robot_model_sha256: str = ""
    alignment_settings: AlignmentSettings = field(default_factory=AlignmentSettings)
    alignment: dict | None = None
    ik_settings: IKSettings = field(default_factory=IKSettings)
    sim_settings: SimSettings = field(default_factory=SimSettings)
    name: str = ""
    # Computed; not in the JSON.
    trajectory: RobotTrajectory | None = None
    diagnostics: dict[str, np.ndarray] = field(default_factory=dict)
    sim_traces: dict[str, np.ndarray] = field(default_factory=dict)
    sim_summary: dict | None = None
    retarget_summary: dict | None = None
    # Filled by load_session.
    warnings: list[str] = field(default_factory=list)
    needs_recompute: bool = False
    path: Path | None = None

    @property
    def mass_model(self) -> str:
        return self.ik_settings.mass_model

    def to_json(self, sidecar_sha256: str | None = None) -> dict[str, Any]:
        """The JSON document (plain types only) of the settings and small results."""
        return {
            "schema_version": SCHEMA_VERSION,
            "name": self.name,
            "clip": {
                "path": self.clip_path,
                "sha256": self.clip_sha256,
                "rise_index": self.rise_index,
                "mot_path": self.mot_path,
                "mot_sha256": self.mot_sha256,
            },
            "robot": {"id": self.robot_id, "model_sha256": self.robot_model_sha256},
            "alignment_settings": self.alignment_settings.to_json(),
            "alignment": self.alignment,
            "ik_settings": self.ik_settings.to_json(),
            "sim_settings": self.sim_settings.to_json(),
            "results": {
                "sidecar_sha256": sidecar_sha256,
                "retarget_summary": to_jsonable(self.retarget_summary),
                "sim_summary": to_jsonable(self.sim_summary),
            },
        }

    def sidecar_arrays(self) -> dict[str, np.ndarray]:
        """Everything computed, as flat arrays for the .npz."""
        out: dict[str, np.ndarray] = {}
        if self.trajectory is not None:
            out.update(self.trajectory.arrays(TRAJ_PREFIX))
        out.update({DIAG_PREFIX + k: np.asarray(v) for k, v in self.diagnostics.items()})
        out.update({SIM_PREFIX + k: np.asarray(v) for k, v in self.sim_traces.items()})
        return out


# ----------------------------------------------------------------------------------------------
# Paths


def sha256_file(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _is_within(path: Path, root: Path) -> bool:
    try:
        path.relative_to(root)
        return True
    except ValueError:
        return False


def is_allowed_path(path: str | Path, roots: Iterable[str | Path] | None = None) -> bool:
    """True if ``path``, with symlinks and '..' resolved, lies inside one of ``roots``.

    Roots default to the project's ``sessions/`` and ``assets/``. The studio uses this before it
    opens any file a browser names; a relative path is taken relative to the project root.
    """
    try:
        p = Path(path)
        if not p.is_absolute():
            p = PROJECT_ROOT / p
        real = p.resolve()
        root_list = DEFAULT_ALLOWED_ROOTS if roots is None else tuple(roots)
        return any(_is_within(real, Path(r).resolve()) for r in root_list)
    except (OSError, ValueError, RuntimeError):  # NUL bytes, loops, over-long names
        return False


def clip_ref(path: str | Path) -> str:
    """How a session names a clip: relative to the project (posix) if inside it, else absolute."""
    real = Path(path).resolve()
    root = PROJECT_ROOT.resolve()
    if _is_within(real, root):
        return real.relative_to(root).as_posix()
    return str(real)




def resolve_clip_path(ref: str, field_name: str = "clip.path",
                      suffixes: tuple[str, ...] | None = None) -> Path:
    """The file a session's clip reference points at.

    A relative reference is taken from the project root and must stay inside it (``../../etc/passwd``
    is refused); an absolute one must exist. Only clip file types are accepted, so a session cannot
    point the studio at an arbitrary file. Raises :class:`SessionError` with the path looked for.
    """
    if not isinstance(ref, str) or not ref.strip():
        raise SessionError(f"{field_name}: must be a non-empty path string, got {_show(ref)}")
    if "\x00" in ref or len(ref) > 4096:
        raise SessionError(f"{field_name}: not a valid path")
    if suffixes is None:
        suffixes = MOT_SUFFIXES if field_name.endswith("mot_path") else CLIP_SUFFIXES
    if not ref.lower().endswith(suffixes):
        raise SessionError(f"{field_name}: {_show(ref)} is not a {' or '.join(suffixes)} file; refused")
    try:
        p = Path(ref).expanduser() if ref.startswith("~") else Path(ref)
        if p.is_absolute():
            real = p.resolve()
        else:
            real = (PROJECT_ROOT / p).resolve()
            if not _is_within(real, PROJECT_ROOT.resolve()):
                raise SessionError(
                    f"{field_name}: relative path {ref!r} leaves the project folder; refused "
                    "(use a path inside the project or an absolute path)")
        exists = real.is_file()
    except (OSError, RuntimeError, ValueError) as exc:
        raise SessionError(f"{field_name}: cannot resolve {ref!r}: {exc}") from None
    if not exists:
        raise SessionError(f"{field_name}: clip not found; looked for {real}")
    return real


def sidecar_path(json_path: str | Path) -> Path:
    return Path(json_path).with_suffix(".npz")


def backup_path(json_path: str | Path) -> Path:
    return Path(json_path).with_suffix(".bak")


# ----------------------------------------------------------------------------------------------
# Validation helpers. Each takes the dotted field name so the message can name it.


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _type_name(value: Any) -> str:
    return {dict: "object", list: "array", str: "string", bool: "boolean",
            type(None): "null"}.get(type(value), type(value).__name__)


def _require_dict(value: Any, name: str) -> dict:
    if not isinstance(value, dict):
        raise SessionError(f"{name}: must be an object, got {_type_name(value)}")
    return value


def _int(value: Any, name: str, lo: int, hi: int) -> int:
    # bool is an int subclass in Python; true/false in a count field is a mistake.
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise SessionError(f"{name}: must be an integer in {lo}..{hi}, got {_show(value)}")
    return int(value)


def _float(value: Any, name: str, lo: float, hi: float, lo_open: bool = False) -> float:
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    if ok:
        try:
            x = float(value)
        except OverflowError:  # a 400-digit integer
            ok = False
        else:
            ok = math.isfinite(x) and (lo < x if lo_open else lo <= x) and x <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        raise SessionError(f"{name}: must be a finite number in {bracket}{lo:g}, {hi:g}], got {_show(value)}")
    return x


def _str(value: Any, name: str, max_len: int = MAX_NAME_CHARS, allow_empty: bool = False) -> str:
    if not isinstance(value, str) or len(value) > max_len or (not allow_empty and not value):
        raise SessionError(f"{name}: must be a {'' if allow_empty else 'non-empty '}string of at most "
                           f"{max_len} characters, got {_show(value)}")
    if "\x00" in value:
        raise SessionError(f"{name}: must not contain NUL characters")
    return value


def _choice(value: Any, name: str, choices: Iterable[str]) -> str:
    options = tuple(choices)
    if not isinstance(value, str) or value not in options:
        raise SessionError(f"{name}: must be one of {', '.join(options)}, got {_show(value)}")
    return value


def _bool(value: Any, name: str) -> bool:
    if not isinstance(value, bool):
        raise SessionError(f"{name}: must be true or false, got {_show(value)}")
    return value


def _sha(value: Any, name: str, allow_empty: bool = True) -> str:
    if value is None and allow_empty:
        return ""
    if not isinstance(value, str) or (value and (len(value) != 64 or
                                                 any(c not in "0123456789abcdef" for c in value))):
        raise SessionError(f"{name}: must be a 64-digit lowercase hex sha256, got {_show(value)}")
    return value


def _float_map(value: Any, name: str, lo: float, hi: float, lo_open: bool = False,
               keys: Iterable[str] | None = None) -> dict[str, float]:
    d = _require_dict(value, name)
    allowed = set(keys) if keys is not None else None
    out: dict[str, float] = {}
    for k, v in d.items():
        _str(k, f"{name} key")
        if allowed is not None and k not in allowed:
            raise SessionError(f"{name}.{k}: unknown key; expected one of {', '.join(sorted(allowed))}")
        out[k] = _float(v, f"{name}.{k}", lo, hi, lo_open)
    return out


def _vec(value: Any, name: str, n: int, bound: float) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise SessionError(f"{name}: must be an array of {n} numbers, got {_show(value)}")
    return [_float(v, f"{name}[{i}]", -bound, bound) for i, v in enumerate(value)]


def _optional(fn: Callable[..., Any]) -> Callable[..., Any]:
    def check(value: Any, name: str, *args: Any, **kw: Any) -> Any:
        return None if value is None else fn(value, name, *args, **kw)

    return check


def _no_unknown(d: dict, name: str, known: Iterable[str]) -> None:
    extra = sorted(str(k) for k in d if k not in set(known))
    if extra:
        prefix = f"{name}." if name else ""
        label = extra[0] if len(extra[0]) <= 60 else extra[0][:57] + "..."
        raise SessionError(f"{prefix}{label}: unknown field (known: {', '.join(sorted(known))})")


def _str_map(value: Any, name: str) -> dict[str, str]:
    d = _require_dict(value, name)
    for k, v in d.items():
        _str(k, f"{name} key")
        _str(v, f"{name}.{k}")
    return dict(d)


# Per-field rules of the settings dataclasses: name -> (value, dotted name) -> validated value.
Rule = Callable[[Any, str], Any]

ALIGNMENT_SETTINGS_RULES: dict[str, Rule] = {
    "sitting_frame": lambda v, n: _optional(_int)(v, n, 0, MAX_FRAME_INDEX),
    "scale": lambda v, n: _optional(_float)(v, n, 0.2, 5.0),
    "heading_rad": lambda v, n: _float(v, n, -2 * math.pi, 2 * math.pi),
    "marker_links": _str_map,
    "chair_height_m": lambda v, n: _optional(_float)(v, n, 0.15, 1.2),
}

def _group_weights(v: Any, n: str) -> dict[str, float]:
    from solvers.human.landmarks import GROUPS

    return _float_map(v, n, 0.0, MAX_WEIGHT, keys=GROUPS)


IK_SETTINGS_RULES: dict[str, Rule] = {
    "com_mode": lambda v, n: _choice(v, n, COM_MODES),
    "mass_model": lambda v, n: _choice(v, n, MASS_MODELS),
    "group_weights": _group_weights,
    "marker_weights": lambda v, n: _float_map(v, n, 0.0, MAX_WEIGHT),
    "iterations": lambda v, n: _int(v, n, 1, 50),
    "regularization": lambda v, n: _float(v, n, 1e-8, 1.0),
    "velocity_limit_scale": lambda v, n: _float(v, n, 0.01, 10.0),
    "seat_release_s": lambda v, n: _float(v, n, 0.0, 5.0),
    "com_error_tolerance_m": lambda v, n: _float(v, n, 1e-7, 0.5),
}

SIM_SETTINGS_RULES: dict[str, Rule] = {
    "kp_scale": lambda v, n: _float_map(v, n, 0.0, 100.0, lo_open=True),
    "gain_scale": lambda v, n: _float(v, n, 0.0, 100.0, lo_open=True),
    "time_scale": lambda v, n: _float(v, n, 0.1, 10.0),
    "hold_s": lambda v, n: _float(v, n, 0.0, 60.0),
    "chair_fixed": _bool,
}


def _rule_from_default(default: Any) -> Rule:
    """The rule of a settings field without its own entry above: its JSON type, from its default."""
    if isinstance(default, bool):
        return _bool
    if isinstance(default, int):
        return lambda v, n: _int(v, n, -MAX_FRAME_INDEX, MAX_FRAME_INDEX)
    if isinstance(default, float):
        return lambda v, n: _float(v, n, -1e9, 1e9)
    if isinstance(default, str):
        return lambda v, n: _str(v, n, allow_empty=True)
    if isinstance(default, dict):
        return lambda v, n: _float_map(v, n, -1e9, 1e9)
    return lambda v, n: _optional(_float)(v, n, -1e9, 1e9)


def _settings(value: Any, name: str, cls: type, rules: dict[str, Rule], warnings: list[str]) -> Any:
    """Validate one settings section against its dataclass; missing fields take the default."""
    d = _require_dict(value, name)
    defaults = cls()
    names = [f.name for f in dataclasses.fields(cls)]
    _no_unknown(d, name, names)
    kwargs: dict[str, Any] = {}
    missing = []
    for fname in names:
        if fname not in d:
            missing.append(fname)
            continue
        rule = rules.get(fname) or _rule_from_default(getattr(defaults, fname))
        kwargs[fname] = rule(d[fname], f"{name}.{fname}")
    if missing:
        warnings.append(f"{name}: missing {', '.join(missing)}; using the defaults")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:  # a dataclass __post_init__ of someone else's
        raise SessionError(f"{name}: {exc}") from None


ALIGNMENT_FIELDS = ("sitting_frame", "scale", "heading_rad", "human_origin_m", "robot_origin_m",
                    "marker_links", "marker_offsets")


def _alignment(value: Any, name: str = "alignment") -> dict | None:
    """The computed alignment (``Alignment.to_json()``), checked field by field."""
    if value is None:
        return None
    d = _require_dict(value, name)
    rules: dict[str, Rule] = {
        "sitting_frame": lambda v, n: _int(v, n, 0, MAX_FRAME_INDEX),
        "scale": lambda v, n: _float(v, n, 0.2, 5.0),
        "heading_rad": lambda v, n: _float(v, n, -2 * math.pi, 2 * math.pi),
        "human_origin_m": lambda v, n: _vec(v, n, 3, MAX_ORIGIN_M),
        "robot_origin_m": lambda v, n: _vec(v, n, 3, MAX_ORIGIN_M),
        "marker_links": _str_map,
        "marker_offsets": lambda v, n: {
            _str(k, f"{n} key"): _vec(x, f"{n}.{k}", 3, MAX_OFFSET_M) for k, x in _require_dict(v, n).items()
        },
    }
    out: dict[str, Any] = {}
    for k, v in d.items():
        _str(k, f"{name} key")
        if k in rules:
            out[k] = rules[k](v, f"{name}.{k}")
        else:
            # Alignment may grow fields; keep them if they are plain, bounded JSON.
            out[k] = _plain_json(v, f"{name}.{k}")
    for k in ("sitting_frame", "scale", "heading_rad"):
        if k not in out:
            raise SessionError(f"{name}.{k}: missing")
    offsets, links = out.get("marker_offsets", {}), out.get("marker_links", {})
    if set(offsets) - set(links):
        label = sorted(set(offsets) - set(links))[0]
        raise SessionError(f"{name}.marker_offsets.{label}: marker has an offset but no link in marker_links")
    return out


def _plain_json(value: Any, name: str, depth: int = 0) -> Any:
    if depth > 8:
        raise SessionError(f"{name}: nested too deeply")
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)):
        return _float(value, name, -1e9, 1e9) if isinstance(value, float) else _int(value, name, -10**12, 10**12)
    if isinstance(value, list):
        return [_plain_json(v, f"{name}[{i}]", depth + 1) for i, v in enumerate(value)]
    if isinstance(value, dict):
        return {_str(k, f"{name} key"): _plain_json(v, f"{name}.{k}", depth + 1) for k, v in value.items()}
    raise SessionError(f"{name}: unsupported value {_show(value)}")


TOP_LEVEL_FIELDS = ("schema_version", "name", "clip", "robot", "alignment_settings", "alignment",
                    "ik_settings", "sim_settings", "results")


def _one_line(message: str, max_chars: int = 500) -> str:
    """Field names come from the file, so they may hold newlines or control characters: escape them."""
    text = "".join(c if c.isprintable() else repr(c)[1:-1] for c in message)
    return text if len(text) <= max_chars else text[: max_chars - 3] + "..."


def _clean_errors(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Re-raise any SessionError of ``fn`` with a one-line, printable message."""
    import functools

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except SessionError as exc:
            clean = _one_line(str(exc))
            if clean == str(exc):
                raise
            raise SessionError(clean) from None

    return wrapper


@_clean_errors
def session_from_json(doc: Any, check_clip: bool = True) -> tuple[Session, str | None]:
    """Validate a parsed session document. Returns the session (no arrays) and the sidecar sha256.

    Raises :class:`SessionError` naming the first bad field. ``check_clip`` also resolves the clip
    path and compares its sha256 (a mismatch is a warning).
    """
    d = _require_dict(doc, "session")
    if "schema_version" not in d:
        raise SessionError("schema_version: missing; this is not an sts-studio session file")
    version = d["schema_version"]
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise SessionError(f"schema_version: must be a positive integer, got {_show(version)}")
    if version > SCHEMA_VERSION:
        raise SessionError(f"schema_version: {version} was written by a newer sts-studio "
                           f"(this one reads up to {SCHEMA_VERSION}); please upgrade")
    _no_unknown(d, "", TOP_LEVEL_FIELDS)
    warnings: list[str] = []

    if "clip" not in d:
        raise SessionError("clip: missing")
    clip = _require_dict(d["clip"], "clip")
    _no_unknown(clip, "clip", ("path", "sha256", "rise_index", "mot_path", "mot_sha256"))
    if "path" not in clip:
        raise SessionError("clip.path: missing")
    clip_path = _str(clip["path"], "clip.path", max_len=4096)
    clip_sha = _sha(clip.get("sha256", ""), "clip.sha256")
    rise_index = _optional(_int)(clip.get("rise_index"), "clip.rise_index", 0, 1000)
    mot_path = _optional(_str)(clip.get("mot_path"), "clip.mot_path", 4096)
    mot_sha = _sha(clip.get("mot_sha256", ""), "clip.mot_sha256")

    robot = _require_dict(d.get("robot", {"id": DEFAULT_ROBOT}), "robot")
    _no_unknown(robot, "robot", ("id", "model_sha256"))
    robot_id = _choice(robot.get("id", DEFAULT_ROBOT), "robot.id", ROBOTS)
    model_sha = _sha(robot.get("model_sha256", ""), "robot.model_sha256")

    session = Session(
        clip_path=clip_path,
        clip_sha256=clip_sha,
        rise_index=rise_index,
        mot_path=mot_path,
        mot_sha256=mot_sha,
        robot_id=robot_id,
        robot_model_sha256=model_sha,
        alignment_settings=_settings(d.get("alignment_settings", {}), "alignment_settings",
                                     AlignmentSettings, ALIGNMENT_SETTINGS_RULES, warnings),
        alignment=_alignment(d.get("alignment")),
        ik_settings=_settings(d.get("ik_settings", {}), "ik_settings", IKSettings, IK_SETTINGS_RULES,
                              warnings),
        sim_settings=_settings(d.get("sim_settings", {}), "sim_settings", SimSettings, SIM_SETTINGS_RULES,
                               warnings),
        name=_str(d.get("name", ""), "name", allow_empty=True),
        warnings=warnings,
    )
    results = _require_dict(d.get("results", {}) or {}, "results")
    _no_unknown(results, "results", ("sidecar_sha256", "retarget_summary", "sim_summary"))
    sidecar_sha = _sha(results.get("sidecar_sha256"), "results.sidecar_sha256") or None
    for key in ("retarget_summary", "sim_summary"):
        value = results.get(key)
        if value is not None:
            setattr(session, key, _plain_json(_require_dict(value, f"results.{key}"), f"results.{key}"))

    _check_marker_links(session)
    if check_clip:
        inputs = [("clip", clip_path, resolve_clip_path(clip_path), clip_sha)]
        if mot_path is not None:
            inputs.append(("clip.mot", mot_path, resolve_clip_path(mot_path, "clip.mot_path", MOT_SUFFIXES),
                           mot_sha))
        for label, ref, real, saved in inputs:
            actual = sha256_file(real) if saved else ""
            if saved and actual != saved:
                # The saved alignment (sitting frame, marker offsets) belongs to the recording it was
                # measured on; on another recording it is meaningless, so it is recomputed too.
                session.warnings.append(
                    f"{label}.sha256: {ref} is not the recording the session was saved with "
                    f"(saved {saved[:12]}..., now {actual[:12]}...); the alignment and results will be "
                    "recomputed from the settings")
                session.needs_recompute = True
                session.alignment = None
        _check_robot_model(session)
    return session, sidecar_sha


def robot_link_names(robot_id: str) -> frozenset[str]:
    """The link names of the robot's URDF (empty if the robot is not generated yet)."""
    from solvers.robot.description import load_robot

    return _urdf_links(str(load_robot(robot_id).urdf_path))


@functools.lru_cache(maxsize=8)
def _urdf_links(urdf: str) -> frozenset[str]:
    import xml.etree.ElementTree as ET

    try:
        return frozenset(str(l.get("name")) for l in ET.parse(urdf).getroot().iter("link"))
    except (OSError, ET.ParseError):
        return frozenset()


def _check_marker_links(session: Session) -> None:
    links = robot_link_names(session.robot_id)
    if not links:
        return
    sources = [("alignment_settings.marker_links", session.alignment_settings.marker_links)]
    if session.alignment is not None:
        sources.append(("alignment.marker_links", session.alignment.get("marker_links", {})))
    for name, mapping in sources:
        for marker, link in mapping.items():
            if link not in links:
                raise SessionError(f"{name}.{marker}: {link!r} is not a link of robot {session.robot_id} "
                                   f"(links: {', '.join(sorted(links)[:6])}, ...)")


def check_frames_against_clip(session: Session, n_frames: int) -> None:
    """Refuse sitting frames past the end of the (selected rise of the) clip, naming the field."""
    for name, frame in (("alignment_settings.sitting_frame", session.alignment_settings.sitting_frame),
                        ("alignment.sitting_frame", (session.alignment or {}).get("sitting_frame"))):
        if frame is not None and not 0 <= frame < n_frames:
            where = "" if session.rise_index is None else f" (rise {session.rise_index})"
            raise SessionError(f"{name}: frame {frame} is beyond the clip{where}, which has {n_frames} "
                               f"frames (0..{n_frames - 1})")


def robot_model_sha256(robot_id: str, mass_model: str) -> str:
    """sha256 of the URDF carrying ``mass_model``, or "" if it does not exist (yet)."""
    from solvers.robot.description import load_robot

    try:
        return sha256_file(load_robot(robot_id).urdf_for(mass_model))
    except (InputError, OSError):
        return ""


def _check_robot_model(session: Session) -> None:
    if not session.robot_model_sha256:
        return
    actual = robot_model_sha256(session.robot_id, session.mass_model)
    if actual != session.robot_model_sha256:
        what = "is missing" if not actual else "has changed (re-identified or rebuilt?)"
        session.warnings.append(f"robot.model_sha256: the {session.mass_model} model of {session.robot_id} "
                                f"{what} since the session was saved; results will be recomputed")
        session.needs_recompute = True


# ----------------------------------------------------------------------------------------------
# Sidecar


def _read_sidecar(path: Path, expected_sha: str | None, session: Session) -> None:
    """Fill the session's arrays from the .npz, or record why not and ask for a recompute."""
    def give_up(reason: str) -> None:
        session.warnings.append(f"sidecar {path.name}: {reason}; results will be recomputed")
        session.needs_recompute = True
        session.trajectory, session.diagnostics, session.sim_traces = None, {}, {}

    if expected_sha is None:
        if path.exists():
            give_up("not recorded in the session file")
        else:
            session.needs_recompute = True
        return
    if not path.is_file():
        give_up("missing")
        return
    if sha256_file(path) != expected_sha:
        give_up("does not match the session file (sha256 differs)")
        return
    try:
        arrays = read_npz(path)
        traj_keys = {k for k in arrays if k.startswith(TRAJ_PREFIX)}
        if traj_keys:
            session.trajectory = RobotTrajectory.from_arrays(arrays, TRAJ_PREFIX)
            _check_trajectory(session.trajectory)
        else:
            session.needs_recompute = True
        session.diagnostics = {k[len(DIAG_PREFIX):]: v for k, v in arrays.items() if k.startswith(DIAG_PREFIX)}
        session.sim_traces = _checked_sim_traces(
            {k[len(SIM_PREFIX):]: v for k, v in arrays.items() if k.startswith(SIM_PREFIX)})
    except InputError as exc:
        give_up(f"inconsistent ({exc})")
    except (OSError, ValueError, KeyError, TypeError, IndexError, EOFError) as exc:
        give_up(f"unreadable or inconsistent ({exc})")
    except Exception as exc:  # noqa: BLE001 - zipfile.BadZipFile and friends: never crash on a sidecar
        give_up(f"unreadable ({type(exc).__name__}: {exc})")


def _check_trajectory(t: RobotTrajectory) -> None:
    """Shapes, finiteness and unit quaternions, before the arrays can reach MuJoCo, placo or viser."""
    validate_trajectory(t, "sidecar trajectory")


# The ghost replay is drawn in viser from these; a NaN quaternion there breaks the page's scene.
_REPLAY_SHAPES = {"replay_base_pos_m": 3, "replay_base_quat_wxyz": 4}


def _checked_sim_traces(traces: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    if "replay_time_s" not in traces:
        return traces
    n = int(np.asarray(traces["replay_time_s"]).shape[0]) if np.asarray(traces["replay_time_s"]).ndim == 1 else -1
    for key, width in _REPLAY_SHAPES.items():
        a = np.asarray(traces.get(key, np.zeros((0, 0))))
        if a.shape != (n, width) or a.dtype.kind != "f" or not np.all(np.isfinite(a)):
            raise InputError(f"sim {key} has shape {a.shape} or non-finite values")
    joints = np.asarray(traces.get("replay_joints_rad", np.zeros((0, 0))))
    if joints.ndim != 2 or joints.shape[0] != n or joints.dtype.kind != "f" or not np.all(np.isfinite(joints)):
        raise InputError(f"sim replay_joints_rad has shape {joints.shape} or non-finite values")
    return traces


# ----------------------------------------------------------------------------------------------
# Save and load


# A temporary file untouched this long belongs to a save that was killed (a live write keeps
# touching it, and renames it as soon as it is complete).
STALE_TEMP_S = 60.0


def _temp_prefix(path: Path) -> str:
    return f".{path.name}."


def remove_stale_temps(path: str | Path, older_than_s: float = STALE_TEMP_S) -> list[Path]:
    """Delete the temporary files a killed save of ``path`` left behind; returns what was removed."""
    import glob
    import time

    p = Path(path)
    removed = []
    now = time.time()
    for name in glob.glob(glob.escape(str(p.parent / _temp_prefix(p))) + "*.tmp"):
        tmp = Path(name)
        try:
            if now - tmp.stat().st_mtime >= older_than_s:
                tmp.unlink()
                removed.append(tmp)
        except OSError:
            pass  # another process cleaned it first, or it is not ours to remove
    return removed


def _atomic_write(path: Path, write: Callable[[Any], None]) -> None:
    """Write via ``write(file)`` to a temporary file beside ``path``, fsync, then rename over it."""
    remove_stale_temps(path)
    fd, tmp = tempfile.mkstemp(prefix=_temp_prefix(path), suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            # mkstemp makes the file private (0600); a session file gets the usual umask permissions.
            os.fchmod(f.fileno(), 0o666 & ~_umask())
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


# Read once at import: os.umask can only be read by setting it, which races with other threads.
_UMASK = _read_umask()


def _umask() -> int:
    return _UMASK


def _fsync_dir(folder: Path) -> None:
    # Makes the rename itself durable; not supported on every platform, and then harmless to skip.
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def dumps_readable(doc: Any, indent: int = 2, _level: int = 0) -> str:
    """JSON with one field a line, but short lists of numbers (vectors) kept on one line."""
    pad, inner = " " * (indent * _level), " " * (indent * (_level + 1))
    if isinstance(doc, dict) and doc:
        items = [f"{inner}{json.dumps(str(k))}: {dumps_readable(v, indent, _level + 1)}" for k, v in doc.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if isinstance(doc, list) and doc and any(isinstance(v, (dict, list)) for v in doc):
        items = [inner + dumps_readable(v, indent, _level + 1) for v in doc]
        return "[\n" + ",\n".join(items) + "\n" + pad + "]"
    return json.dumps(doc, allow_nan=False)


def save_session(session: Session, path: str | Path) -> Path:
    """Write ``NAME.json`` and (if there are arrays) ``NAME.npz`` atomically; keep ``NAME.bak``.

    Order: sidecar first, then the backup of the old JSON, then the JSON. A crash at any point
    leaves a JSON that loads: either the old one (whose sidecar hash may no longer match, which
    only triggers a recompute) or the new one with its sidecar.
    """
    p = Path(path)
    if p.suffix != ".json":
        raise InputError(f"session files end in .json, got {p.name}")
    p.parent.mkdir(parents=True, exist_ok=True)
    if not session.name:
        session.name = p.stem
    arrays = session.sidecar_arrays()
    side = sidecar_path(p)
    sidecar_sha: str | None = None
    if arrays:
        _atomic_write(side, lambda f: np.savez(f, **arrays))
        sidecar_sha = sha256_file(side)
    text = dumps_readable(session.to_json(sidecar_sha)) + "\n"
    if p.exists():
        old = p.read_bytes()
        _atomic_write(backup_path(p), lambda f: f.write(old))
    _atomic_write(p, lambda f: f.write(text.encode("utf-8")))
    if not arrays and side.exists():
        # An old sidecar would not match the new JSON anyway; remove it so nothing stale lingers.
        side.unlink()
    session.path = p
    return p


@_clean_errors
def load_session(path: str | Path, allowed_roots: Iterable[str | Path] | None = None,
                 check_clip: bool = True) -> Session:
    """Read and validate a session JSON and its sidecar.

    ``allowed_roots`` (e.g. for paths a browser names) restricts where the JSON may live; ``None``
    means anywhere the caller chose. Raises :class:`SessionError` naming the bad field; warnings and
    ``needs_recompute`` report what the user may go on with.
    """
    if not isinstance(path, (str, Path)):
        raise SessionError(f"session path must be a string, got {_type_name(path)}")
    if isinstance(path, str) and ("\x00" in path or not path.strip()):
        raise SessionError("session path: not a valid path")
    p = Path(path)
    if allowed_roots is not None and not is_allowed_path(p, allowed_roots):
        raise SessionError(f"session path {str(p)!r} is outside the allowed folders; refused")
    try:
        if not p.is_file():
            raise SessionError(f"session file not found: {p}")
        size = p.stat().st_size
        if size > MAX_SESSION_BYTES:
            raise SessionError(f"session file {p.name} is {size} bytes; larger than any session "
                               f"({MAX_SESSION_BYTES} bytes max)")
        raw = p.read_bytes()
    except OSError as exc:
        raise SessionError(f"cannot read session file {p}: {exc.strerror or exc}") from None
    doc = parse_session_text(raw, p.name)
    for target in (p, sidecar_path(p), backup_path(p)):
        remove_stale_temps(target)
    session, sidecar_sha = session_from_json(doc, check_clip=check_clip)
    session.path = p
    if not session.name:
        session.name = p.stem
    # A changed clip leaves the arrays showable but stale: still read them, still recompute.
    stale = session.needs_recompute
    _read_sidecar(sidecar_path(p), sidecar_sha, session)
    session.needs_recompute = session.needs_recompute or stale
    session.warnings = [_one_line(w) for w in session.warnings]
    return session


def parse_session_text(raw: bytes | str, label: str = "session") -> Any:
    """JSON text to Python objects, with every parse failure as a :class:`SessionError`."""
    try:
        text = raw.decode("utf-8") if isinstance(raw, bytes) else raw
        return json.loads(text)
    except UnicodeDecodeError:
        raise SessionError(f"{label}: not UTF-8 text") from None
    except json.JSONDecodeError as exc:
        raise SessionError(f"{label}: not valid JSON ({exc.msg} at line {exc.lineno} column {exc.colno})") from None
    except (ValueError, RecursionError) as exc:  # huge integers (int max str digits), deep nesting
        raise SessionError(f"{label}: not a usable JSON document ({type(exc).__name__})") from None


# ----------------------------------------------------------------------------------------------
# Computing


def session_from_retarget(output: Any, clip_path: str | Path, robot_id: str = DEFAULT_ROBOT,
                          alignment_settings: AlignmentSettings | None = None,
                          ik_settings: IKSettings | None = None, sim_settings: SimSettings | None = None,
                          rise_index: int | None = None, mot_path: str | Path | None = None,
                          name: str = "") -> Session:
    """A session holding a ``RetargetOutput`` and the settings that produced it."""
    real = Path(clip_path).resolve()
    session = Session(
        clip_path=clip_ref(real),
        clip_sha256=sha256_file(real),
        rise_index=rise_index,
        mot_path=None if mot_path is None else clip_ref(mot_path),
        mot_sha256="" if mot_path is None else sha256_file(mot_path),
        robot_id=robot_id,
        alignment_settings=alignment_settings or AlignmentSettings(),
        ik_settings=ik_settings or IKSettings(),
        sim_settings=sim_settings or SimSettings(),
        name=name,
    )
    fill_from_output(session, output)
    return session


def fill_from_output(session: Session, output: Any) -> None:
    result = output.result
    session.trajectory = result.trajectory
    session.diagnostics = {k: np.asarray(v) for k, v in (result.diagnostics() or {}).items()
                           if isinstance(v, (np.ndarray, list, tuple, float, int))}
    session.retarget_summary = to_jsonable(result.summary()) if hasattr(result, "summary") else None
    session.robot_model_sha256 = robot_model_sha256(session.robot_id, session.mass_model)
    alignment = getattr(output, "alignment", None)
    session.alignment = to_jsonable(alignment.to_json()) if alignment is not None else None
    # A new trajectory makes any earlier simulation stale.
    session.sim_traces, session.sim_summary = {}, None
    session.needs_recompute = False


def attach_sim_result(session: Session, sim_result: Any) -> Session:
    """Store a ``SimResult``'s numpy arrays (``sim_*`` in the sidecar) and its summary."""
    if hasattr(sim_result, "arrays"):
        traces = dict(sim_result.arrays())
    else:
        traces = {}
        for f in dataclasses.fields(sim_result):
            value = getattr(sim_result, f.name)
            # Arrays, plus name lists (joint_names) that say what an array's columns are.
            if isinstance(value, np.ndarray):
                traces[f.name] = value
            elif isinstance(value, list) and value and all(isinstance(v, str) for v in value):
                traces[f.name] = np.asarray(value)
    session.sim_traces = {k[len(SIM_PREFIX):] if k.startswith(SIM_PREFIX) else k: np.asarray(v)
                          for k, v in traces.items()}
    summary = sim_result.summary() if hasattr(sim_result, "summary") else None
    session.sim_summary = to_jsonable(summary) if summary is not None else None
    return session


def refresh_hashes(session: Session) -> None:
    """Record the hashes of the files the session's results were just computed from."""
    session.clip_sha256 = sha256_file(resolve_clip_path(session.clip_path))
    if session.mot_path:
        session.mot_sha256 = sha256_file(resolve_clip_path(session.mot_path, "clip.mot_path", MOT_SUFFIXES))


def load_session_clip(session: Session) -> Any:
    """The session's clip as :func:`solvers.human.clip.load_clip` reads it."""
    from solvers.human.clip import load_clip

    mot = resolve_clip_path(session.mot_path, "clip.mot_path", MOT_SUFFIXES) if session.mot_path else None
    return load_clip(resolve_clip_path(session.clip_path), mot_path=mot)


def saved_alignment(session: Session) -> Any:
    """The session's stored ``Alignment`` (offsets included), or None to compute it afresh.

    The stored one is reused so a re-run reproduces the saved run exactly, unless the alignment
    settings were edited to ask for a different sitting frame, scale or heading.
    """
    d = session.alignment
    if d is None or "marker_offsets" not in d or "human_origin_m" not in d or "robot_origin_m" not in d:
        return None
    a = session.alignment_settings
    if ((a.sitting_frame is not None and a.sitting_frame != d["sitting_frame"])
            or (a.scale is not None and a.scale != d["scale"])
            or a.heading_rad != d["heading_rad"]
            or any(d.get("marker_links", {}).get(k) != v for k, v in a.marker_links.items())):
        session.warnings.append("alignment: the alignment settings changed; the alignment is recomputed")
        return None
    from solvers.retarget.alignment import Alignment

    return Alignment.from_json(d)
