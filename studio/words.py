"""What the page says: solver messages, verdicts and outcomes in a user's words.

The page never shows a raw code (``stood_up``, ``QPError``): solvers/ speak in flags and exception
names, and everything the panels show about them goes through here.
"""
from __future__ import annotations

import re
from typing import Any, Mapping

from solvers.trajectory import pace

# Exception and flag names that mean nothing to a user, and what to say instead.
_SOLVER_FAILURE = re.compile(r"solver failed \((?:\w*Error|\w*Exception)[^)]*\)(?:\)|)?", re.I)
_QP_WORDS = re.compile(r"\b(QPError|Infeasible QP|hard inequality constraints)\b", re.I)
_EXC_PREFIX = re.compile(r"^\s*[A-Z]\w*(Error|Exception)\s*:\s*")

SOFT_COM_RETRY = ("the IK could not keep the COM on its plan with both feet in place here, so this "
                  "frame was solved with the COM as a soft target and may be off (e.g. cut into the "
                  "chair); Solve clip solves the frames in order and avoids this")


def plain_solver_message(message: str) -> str:
    """A solver's report message without exception names or QP vocabulary."""
    msg = (message or "").strip()
    if not msg:
        return ""
    if "retried with the COM soft" in msg:
        return SOFT_COM_RETRY
    if _QP_WORDS.search(msg) or _SOLVER_FAILURE.search(msg):
        return ("the IK found no pose that meets every hard target (feet, COM, seat) at this frame; "
                "try another sitting frame or scale, or turn the COM task to sagittal")
    return _EXC_PREFIX.sub("", msg)


def plain_error(exc: BaseException) -> str:
    """An unexpected exception as one line without its class name."""
    text = plain_solver_message(str(exc)) or "no details"
    return f"internal error ({text}); see the server log"


def capitalised(text: str) -> str:
    return text[:1].upper() + text[1:] if text else text


def plan_verdict(summary: Mapping[str, Any] | None) -> tuple[str, list[str]]:
    """The feasibility verdict (a headline) and the chosen time scale, lead-in and chair."""
    s = dict(summary or {})
    verdict = str(s.get("verdict") or "")
    if not verdict:
        return "", []
    ok = bool(s.get("feasible"))
    no_plan = verdict.startswith("no COM plan")
    # The joint PD's delay warning is a caveat on the plan's verdict, on its own line here.
    pd_warning = str(s.get("pd_warning") or "")
    verdict = verdict.split(" · but ")[0] if pd_warning else verdict
    icon = "⚠" if no_plan or (ok and pd_warning) else ("✓" if ok else "✗")
    head = f"{icon} {capitalised(verdict)}"
    lines = [f"⚠ **{capitalised(pd_warning)}**"] if pd_warning else []
    ts = s.get("time_scale")
    if isinstance(ts, (int, float)):
        lines.append("time scale **1.00x** (the demonstration's own speed)" if abs(ts - 1.0) < 1e-9
                     else f"time scale **{ts:.2f}x**: played {pace(ts)}")
    lead = s.get("lead_in_s")
    if isinstance(lead, (int, float)) and lead > 0:
        lines.append(f"seated lead-in of {lead:.2f} s added before the recording")
    chair, human_chair = s.get("chair_height_m"), s.get("human_chair_height_m")
    if isinstance(chair, (int, float)):
        text = f"chair {100 * chair:.1f} cm"
        if isinstance(human_chair, (int, float)) and abs(human_chair - chair) > 0.005:
            text += f" (the human's, scaled, was {100 * human_chair:.1f} cm)"
        lines.append(text)
    if s.get("held_feet_settings") is not None and ok:
        # The replay ran (it runs once every other check passed) and the PD followed the motion.
        played = s.get("held_feet_settings") or "the default PD"
        lines.append(f"joint PD replay with the feet held ({played}): follows the motion")
    if s.get("stale"):
        lines.append("**settings changed since this solve: press Solve clip again**")
    return head, lines
