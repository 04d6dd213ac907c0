"""The open document's binding: which clip (and .mot) it is on, which session file it came from or
went to, whether it may be written back, and whether it has unsaved changes.

The document's content is the pipeline's settings and the results (``studio.session_io`` turns them
into a ``Session`` and back); this is what ties that content to files.
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from studio.path_policy import same_file

Identity = tuple[Path, Path | None, Path | None]  # the session file, with the clip and .mot it held


@dataclass
class Document:
    """Where the open document lives on disk."""

    clip_path: Path | None = None
    mot_path: Path | None = None
    session_path: Path | None = None  # the session file it was loaded from or saved to
    # The session file with the clip it held then: Save may replace that file only while the
    # clip is the same.
    identity: Identity | None = None
    read_only: bool = False  # a shipped example: Save writes a copy instead of a tracked file
    dirty: bool = False  # changed since it was opened, loaded or saved

    def fresh(self, clip_path: Path, mot_path: Path | None) -> None:
        """A clip opened on its own: a new, untouched document bound to no session file."""
        self.clip_path, self.mot_path = clip_path, mot_path
        self.session_path, self.dirty, self.read_only = None, False, False

    def bound_to(self, path: Path, clip: tuple[Path | None, Path | None] | None = None) -> None:
        """The document now is the session file ``path``, loaded from or saved to it with ``clip``
        (its clip and .mot; default: the current ones)."""
        self.session_path = path
        self.identity = (path, *(clip or self.clip_identity()))

    def clip_identity(self) -> tuple[Path | None, Path | None]:
        return self.clip_path, self.mot_path

    def is_own_file(self, path: Path) -> bool:
        """``path`` is the session file the document came from or went to, with the same clip."""
        doc, current = self.identity, self.session_path
        if doc is None or current is None:
            return False
        return same_file(doc[0], path, current) and doc[1:] == self.clip_identity()
