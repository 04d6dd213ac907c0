"""Where a session's files may be, which clip it names, and what the files hash to.

Path security in one place: :func:`is_allowed_path` for files a browser names, :func:`resolve_clip_path`
for the clip a session file names (no leaving the project by ``..``, clip types only). The hashes
are how a session knows that its clip, its sidecar or its robot model changed since it was saved.
Both :mod:`.validation` (which resolves and hashes the clip while it checks a document) and
:mod:`.files` (which loads documents through validation) need these, so they sit below both;
inside files.py, validation and files would import each other.
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Iterable

from solvers.errors import InputError, SessionError
from solvers.field_rules import show as _show
from solvers.paths import ASSETS_DIR, CLIP_SUFFIXES, MOT_SUFFIXES, PROJECT_ROOT, SESSIONS_DIR

DEFAULT_ALLOWED_ROOTS: tuple[Path, ...] = (SESSIONS_DIR, ASSETS_DIR)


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


def robot_model_sha256(robot_id: str, mass_model: str) -> str:
    """sha256 of the URDF carrying ``mass_model``, or "" if it does not exist (yet)."""
    from solvers.robot.registry import load_robot

    try:
        return sha256_file(load_robot(robot_id).urdf_for(mass_model))
    except (InputError, OSError):
        return ""
