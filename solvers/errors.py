"""Errors the project raises on purpose. Anything else escaping a solver is a bug."""
from __future__ import annotations

import re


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


# placo reports a failed QP as a RuntimeError whose text is all there is to go on; these are its words.
_QP_WORDS = re.compile(r"\b(QPError|Infeasible QP|hard inequality constraints)\b", re.I)
_SOLVER_FAILURE = re.compile(r"solver failed \((?:\w*Error|\w*Exception)[^)]*\)(?:\)|)?", re.I)
_EXCEPTION_PREFIX = re.compile(r"^\s*[A-Z]\w*(Error|Exception)\s*:\s*")

NO_POSE = ("the IK found no pose that meets every hard target (feet, COM, seat) at this frame; "
           "try another sitting frame or scale, or turn the COM task to sagittal")


def is_qp_failure(exc: BaseException) -> bool:
    """``exc`` is placo failing to solve a QP (no pose meets every hard task)."""
    text = str(exc)
    return bool(_QP_WORDS.search(text) or _SOLVER_FAILURE.search(text))


def user_words(exc: BaseException) -> str:
    """What ``exc`` says to a user: for a QP failure of placo's, what it means (``NO_POSE``);
    otherwise its text without an exception class name in front."""
    if is_qp_failure(exc):
        return NO_POSE
    return _EXCEPTION_PREFIX.sub("", str(exc).strip())
