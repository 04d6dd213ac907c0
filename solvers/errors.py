"""Errors the project raises on purpose. Anything else escaping a solver is a bug."""
from __future__ import annotations


class StudioError(Exception):
    """Base class for every error with a message meant for the user."""


class InputError(StudioError):
    """Bad user input: a missing, corrupt or unsupported file, or an out-of-range setting.

    The CLI maps it to exit code 2 and the studio to a notification; the message is one line that says
    what was wrong and, where it helps, what was expected.
    """


class SessionError(InputError):
    """A session file that does not validate. The message names the offending field."""


class SolverError(StudioError):
    """A numerical step that could not produce a trustworthy result (e.g. an infeasible IK frame)."""
