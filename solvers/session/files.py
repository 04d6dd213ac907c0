"""Session files on disk: atomic saves, validated loads, and the sidecar of computed arrays.

Layout on disk, for a session called ``NAME``::

    NAME.json   settings (schema_version, clip reference + sha256, robot, alignment, IK, simulation)
    NAME.npz    computed arrays: trajectory (``traj_*``), IK diagnostics (``diag_*``), simulation
                traces (``sim_*``). The JSON records the sidecar's sha256, so a stale or foreign
                sidecar is detected and recomputed instead of trusted.
    NAME.bak    the previous NAME.json, kept by every save (only the JSON: it alone is enough to
                recompute, and its recorded sidecar hash no longer matches, so loading it recomputes).
    .backup/NAME.1.json, NAME.1.npz ... NAME.3.*
                older generations, newest first, kept by :func:`keep_generations` (the studio calls it
                before a Save replaces a session): each pair loads as it was saved. A hidden folder,
                so no session list shows them.

Saves are atomic: each file is written to a temporary file in the same folder, fsynced and moved over
the old one with ``os.replace``; a save that dies half-way leaves the previous session loadable.

Loading validates every field (:mod:`.validation`) and raises :class:`SessionError` naming it.
Problems the user may go on with (a clip whose hash changed, a missing or inconsistent sidecar)
become ``Session.warnings`` and set ``Session.needs_recompute``. This module is the only one of the
package that writes files; what a session is lives in :mod:`.model`, where its files may be and what
they hash to in :mod:`.paths`.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterable

import numpy as np

from solvers.errors import InputError, SessionError
from solvers.paths import MOT_SUFFIXES
from solvers.session.model import DIAG_PREFIX, MAX_SESSION_BYTES, SIM_PREFIX, TRAJ_PREFIX, Session
from solvers.session.paths import backup_path, is_allowed_path, resolve_clip_path, sha256_file, sidecar_path
from solvers.session.validation import (
    _check_trajectory, _checked_sim_traces, _clean_errors, _one_line, _type_name, session_from_json,
)
from solvers.trajectory import RobotTrajectory, read_npz


# ----------------------------------------------------------------------------------------------
# Sidecar


def _read_sidecar(path: Path, expected_sha: str | None, session: Session) -> None:
    """Fill the session's arrays from the .npz, or record why not and ask for a recompute."""
    def give_up(reason: str) -> None:
        session.sidecar_refused = _one_line(f"sidecar {path.name}: {reason}")
        session.warnings.append(f"{session.sidecar_refused}; results will be recomputed")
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


def atomic_write(path: Path, write: Callable[[Any], None]) -> None:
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
        atomic_write(side, lambda f: np.savez(f, **arrays))
        sidecar_sha = sha256_file(side)
    text = dumps_readable(session.to_json(sidecar_sha)) + "\n"
    if p.exists():
        old = p.read_bytes()
        atomic_write(backup_path(p), lambda f: f.write(old))
    atomic_write(p, lambda f: f.write(text.encode("utf-8")))
    if not arrays and side.exists():
        # An old sidecar would not match the new JSON anyway; remove it so nothing stale lingers.
        side.unlink()
    session.path = p
    return p


BACKUP_DIR_NAME = ".backup"
BACKUP_GENERATIONS = 3


def generation_paths(path: str | Path, generation: int) -> tuple[Path, Path]:
    """The JSON and sidecar of backup ``generation`` (1 = newest) of the session at ``path``."""
    p = Path(path)
    folder = p.parent / BACKUP_DIR_NAME
    return folder / f"{p.stem}.{generation}.json", folder / f"{p.stem}.{generation}.npz"


def keep_generations(path: str | Path, generations: int = BACKUP_GENERATIONS) -> list[Path]:
    """Before ``path`` is replaced: shift its older copies one generation back (dropping the
    oldest) and copy the current JSON and sidecar in as generation 1. Returns the files kept.

    Copied, not moved, so the session stays whole if the save that follows fails; the copies are
    written like any save (temporary file, fsync, rename), so a failure leaves the older ones.
    """
    p = Path(path)
    if not p.is_file():
        return []
    folder = p.parent / BACKUP_DIR_NAME
    folder.mkdir(exist_ok=True)
    for f in generation_paths(p, generations):
        f.unlink(missing_ok=True)
    for g in range(generations - 1, 0, -1):
        for older, newer in zip(generation_paths(p, g), generation_paths(p, g + 1)):
            if older.exists():
                os.replace(older, newer)
    kept = []
    for source, target in zip((p, sidecar_path(p)), generation_paths(p, 1)):
        if source.is_file():
            data = source.read_bytes()
            atomic_write(target, lambda f, data=data: f.write(data))
            kept.append(target)
    return kept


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
# The inputs a session names, and its saved alignment


def refresh_hashes(session: Session) -> None:
    """Record the hashes of the files the session's results were just computed from."""
    session.clip_sha256 = sha256_file(resolve_clip_path(session.clip_path))
    if session.mot_path:
        session.mot_sha256 = sha256_file(resolve_clip_path(session.mot_path, "clip.mot_path", MOT_SUFFIXES))


def load_session_clip(session: Session) -> Any:
    """The session's clip as :func:`solvers.human.loading.load_clip` reads it."""
    from solvers.human.loading import load_clip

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

