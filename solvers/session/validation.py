"""Validation of everything a session reads: the JSON document, and the arrays of its sidecar.

A session file comes from disk or a browser, so every field is untrusted. Each rule takes the value
and its dotted field name, and raises :class:`SessionError` naming that field; the settings
sections are checked against their dataclasses (:data:`IK_SETTINGS_RULES` and friends), and the
sidecar's arrays are checked before they can reach MuJoCo, placo or viser. What validation finds the
user may go on with (a changed clip or robot model) becomes a warning and ``needs_recompute``.
Kept apart from :mod:`.files`, which reads and writes the files: this module only decides whether
what was read may be used, so the rules read (and are tested) on plain dicts.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any, Callable, Iterable

import numpy as np

from solvers import field_rules as fr
from solvers.errors import InputError, SessionError
from solvers.field_rules import Rule
from solvers.paths import MOT_SUFFIXES
from solvers.robot.registry import DEFAULT_ROBOT, robot_ids
from solvers.session.model import MAX_OFFSET_M, MAX_ORIGIN_M, SCHEMA_VERSION, Session
from solvers.session.paths import _show, resolve_clip_path, robot_model_sha256, sha256_file
from solvers.settings import AlignmentSettings, IKSettings, SimSettings
from solvers.trajectory import RobotTrajectory, validate_trajectory

# ----------------------------------------------------------------------------------------------
# Validation helpers. Each takes the dotted field name so the message can name it; the rules of one
# value live in solvers.field_rules, shared with the settings' own checks.

_type_name, _require_dict, _int, _float = fr.type_name, fr.require_dict, fr.int_in, fr.float_in
_str, _choice, _bool, _float_map, _str_map, _optional = (fr.text, fr.choice, fr.boolean, fr.float_map,
                                                        fr.str_map, fr.optional)


def _sha(value: Any, name: str, allow_empty: bool = True) -> str:
    if value is None and allow_empty:
        return ""
    if not isinstance(value, str) or (value and (len(value) != 64 or
                                                 any(c not in "0123456789abcdef" for c in value))):
        raise SessionError(f"{name}: must be a 64-digit lowercase hex sha256, got {_show(value)}")
    return value


def _vec(value: Any, name: str, n: int, bound: float) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise SessionError(f"{name}: must be an array of {n} numbers, got {_show(value)}")
    return [_float(v, f"{name}[{i}]", -bound, bound) for i, v in enumerate(value)]


def _no_unknown(d: dict, name: str, known: Iterable[str]) -> None:
    extra = sorted(str(k) for k in d if k not in set(known))
    if extra:
        prefix = f"{name}." if name else ""
        label = extra[0] if len(extra[0]) <= 60 else extra[0][:57] + "..."
        raise SessionError(f"{prefix}{label}: unknown field (known: {', '.join(sorted(known))})")


# Per-field rules of the settings dataclasses: each dataclass holds its own (``RULES``), which the
# studio's setters apply too.
ALIGNMENT_SETTINGS_RULES: dict[str, Rule] = AlignmentSettings.RULES
IK_SETTINGS_RULES: dict[str, Rule] = IKSettings.RULES
SIM_SETTINGS_RULES: dict[str, Rule] = SimSettings.RULES


def _settings(value: Any, name: str, cls: Any, rules: dict[str, Rule], warnings: list[str]) -> Any:
    """Validate one settings section against its dataclass; missing fields take the default, and
    fields under a former name (``cls.RENAMED``) are read as the field."""
    d = cls.renamed(_require_dict(value, name))
    names = [f.name for f in dataclasses.fields(cls)]
    _no_unknown(d, name, names)
    kwargs: dict[str, Any] = {}
    missing = []
    for fname in names:
        if fname not in d:
            missing.append(fname)
            continue
        kwargs[fname] = rules[fname](d[fname], f"{name}.{fname}")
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
    # The alignment the settings chose: their rules, with "automatic" (None) resolved.
    settings = AlignmentSettings.RULES
    rules: dict[str, Rule] = {
        "sitting_frame": dataclasses.replace(settings["sitting_frame"], optional=False),
        "scale": dataclasses.replace(settings["scale"], optional=False),
        "heading_rad": settings["heading_rad"],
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
    robot_id = _choice(robot.get("id", DEFAULT_ROBOT), "robot.id", robot_ids())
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
    _no_unknown(results, "results", ("sidecar_sha256", "retarget_summary", "sim_summary", "solved_with",
                                     "simulated_with"))
    sidecar_sha = _sha(results.get("sidecar_sha256"), "results.sidecar_sha256") or None
    for key in ("retarget_summary", "sim_summary"):
        value = results.get(key)
        if value is not None:
            setattr(session, key, _plain_json(_require_dict(value, f"results.{key}"), f"results.{key}"))
    if results.get("solved_with") is not None:
        solved = _require_dict(results["solved_with"], "results.solved_with")
        _no_unknown(solved, "results.solved_with", ("ik_settings", "sim_settings"))
        session.solved_with = (
            _settings(solved.get("ik_settings", {}), "results.solved_with.ik_settings", IKSettings,
                      IK_SETTINGS_RULES, []),
            _settings(solved.get("sim_settings", {}), "results.solved_with.sim_settings", SimSettings,
                      SIM_SETTINGS_RULES, []))
    if results.get("simulated_with") is not None:
        simulated = _require_dict(results["simulated_with"], "results.simulated_with")
        _no_unknown(simulated, "results.simulated_with", ("sim_settings",))
        session.simulated_with = _settings(simulated.get("sim_settings", {}),
                                           "results.simulated_with.sim_settings", SimSettings,
                                           SIM_SETTINGS_RULES, [])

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
    from solvers.robot.registry import load_robot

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


def _check_robot_model(session: Session) -> None:
    if not session.robot_model_sha256:
        return
    actual = robot_model_sha256(session.robot_id, session.mass_model)
    if actual != session.robot_model_sha256:
        what = "is missing" if not actual else "has changed (re-identified or rebuilt?)"
        session.warnings.append(f"robot.model_sha256: the {session.mass_model} model of {session.robot_id} "
                                f"{what} since the session was saved; results will be recomputed")
        session.needs_recompute = True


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
