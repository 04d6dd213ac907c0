"""Files the browser may name: uploads kept in a temp folder of their own, and paths refused unless
they lie inside the project's sessions/ or assets/ folders or are an upload."""
from __future__ import annotations

import hashlib
import shutil
import tempfile
import weakref
from pathlib import Path

from solvers.errors import InputError
from solvers.paths import ASSETS_DIR, CLIP_SUFFIXES, MOT_SUFFIXES, PROJECT_ROOT, SESSIONS_DIR

# Uploads kept for saved sessions, one file per content (name-<sha256 prefix>.ext).
SAVED_CLIPS_DIR = SESSIONS_DIR / "clips"
# A motion-capture file of a single rise is a few MB; 50 MB leaves room for long multi-rise sessions.
MAX_UPLOAD_BYTES = 50 * 1024 * 1024
UPLOAD_SUFFIXES = CLIP_SUFFIXES + MOT_SUFFIXES


class Uploads:
    """The upload folder of one studio process, and the files received into it."""

    def __init__(self, folder: Path | None = None) -> None:
        if folder is None:
            folder = Path(tempfile.mkdtemp(prefix="sts-studio-uploads-"))
            # Our own temp folder goes with us: on close(), or at exit if nobody closed us.
            self._remove = weakref.finalize(self, shutil.rmtree, folder, True)
        else:
            self._remove = None
        self.folder = folder
        self.files: set[Path] = set()

    def accept(self, name: str, content: bytes) -> Path:
        """Store an uploaded file and return its path (validates name and size)."""
        safe = Path(name).name  # drop any folders the browser sent
        if not safe or safe.startswith("."):
            raise InputError(f"upload {name!r}: not a usable file name")
        if Path(safe).suffix.lower() not in UPLOAD_SUFFIXES:
            raise InputError(f"upload {safe}: expected a .c3d, .trc or .mot file")
        if len(content) > MAX_UPLOAD_BYTES:
            raise InputError(f"upload {safe}: {len(content) / 1e6:.1f} MB is over the "
                             f"{MAX_UPLOAD_BYTES / 1e6:.0f} MB limit")
        if not content:
            raise InputError(f"upload {safe}: the file is empty")
        # One folder per content: a second upload of the same name never replaces the clip in use.
        target = self.folder / hashlib.sha256(content).hexdigest()[:16] / safe
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(content)
        self.files.add(target)
        return target

    def holds(self, path: Path) -> bool:
        return path.resolve() in {u.resolve() for u in self.files}

    def check_path(self, path: str | Path) -> Path:
        """A path the browser named, refused unless inside sessions/, assets/ or an upload."""
        from solvers.session.paths import is_allowed_path

        p = Path(path)
        if not p.is_absolute():
            p = PROJECT_ROOT / p
        if self.holds(p):
            return p
        if not is_allowed_path(p, (SESSIONS_DIR, ASSETS_DIR, self.folder)):
            raise InputError(f"{path}: outside sessions/ and assets/; refused")
        return p

    def persistent(self, path: Path) -> Path:
        """Where a saved session should point for ``path``: an upload is copied next to the
        sessions first (its temp folder dies with the server), named by content so that an upload
        of the same name never changes an older session's clip."""
        if not self.holds(path):
            return path
        from solvers.session.paths import sha256_file

        digest = sha256_file(path)[:16]
        keep = SAVED_CLIPS_DIR / f"{path.stem}-{digest}{path.suffix}"
        keep.parent.mkdir(parents=True, exist_ok=True)
        if not keep.exists() or sha256_file(keep)[:16] != digest:
            tmp = keep.with_name(f".{keep.name}.tmp")
            shutil.copyfile(path, tmp)
            tmp.replace(keep)
        return keep

    def close(self) -> None:
        """Delete the upload folder this object created (saved sessions keep their own copies)."""
        if self._remove is not None:
            self._remove()
        self.files.clear()
