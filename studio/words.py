"""What the page says: solver messages, verdicts and outcomes in a user's words.

The page never shows a raw code (``stood_up``, ``QPError``). What it says about a solver's result
comes from the result's fields (``FrameReport.retried``, a summary's ``verdict_kind``), never from
parsing the solver's English: solvers/ write that in one place, and this module only words fields.
"""
from __future__ import annotations

from typing import Any, Mapping

from solvers.errors import NO_POSE, user_words
from solvers.trajectory import pace

ARM_LABELS = {"identified": "identified COM", "cad": "CAD COM", "markers": "markers only (COM off)"}

SOFT_COM_RETRY = ("the IK could not keep the COM on its plan with both feet in place here, so this "
                  "frame was solved with the COM as a soft target and may be off (e.g. cut into the "
                  "chair); Solve clip solves the frames in order and avoids this")


def frame_problem(report: Any) -> str:
    """Why a frame's solve (a ``FrameReport``) is flagged, in a user's words; "" if it is not."""
    if getattr(report, "retried", False):
        return SOFT_COM_RETRY
    if getattr(report, "solver_failed", False):
        return NO_POSE
    return ""


def plain_error(exc: BaseException) -> str:
    """An unexpected exception as one line without its class name."""
    text = user_words(exc) or "no details"
    return f"internal error ({text}); see the server log"


def capitalised(text: str) -> str:
    return text[:1].upper() + text[1:] if text else text


def plan_verdict(summary: Mapping[str, Any] | None, stale: bool = False) -> tuple[str, list[str]]:
    """The feasibility verdict (a headline) and the chosen time scale, lead-in and chair;
    ``stale``: the settings changed since the solve (its key is not the current one)."""
    s = dict(summary or {})
    kind = verdict_kind(s)
    if kind is None:
        return "", []
    ok = kind == "feasible"
    # The joint PD's delay warning is a caveat on the plan's verdict, on its own line here.
    pd_warning = str(s.get("pd_warning") or "")
    # A summary saved before the headline was a field (an older session) has only the verdict.
    verdict = str(s.get("verdict_headline") or s.get("verdict") or "")
    # So is the rehearsal's: it stands, but on the edge of its feet.
    edge_warning = str(s.get("edge_warning") or "")
    icon = "⚠" if kind == "no_plan" or (ok and (pd_warning or edge_warning)) else ("✓" if ok else "✗")
    head = f"{icon} {capitalised(verdict)}"
    lines = [f"⚠ **{capitalised(w)}**" for w in (pd_warning, edge_warning) if w]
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
    if stale:
        lines.append("**settings changed since this solve: press Solve clip again**")
    return head, lines


def verdict_kind(summary: Mapping[str, Any] | None) -> str | None:
    """A retarget summary's ``verdict_kind`` ("feasible", "infeasible" or "no_plan"), or None when
    it holds no verdict. A summary saved before the kind was a field (an older session) has only
    ``feasible``, so its kind is "feasible" or "infeasible"."""
    s = summary or {}
    if not s.get("verdict"):
        return None
    kind = s.get("verdict_kind")
    if kind in ("feasible", "infeasible", "no_plan"):
        return str(kind)
    return "feasible" if s.get("feasible") else "infeasible"
