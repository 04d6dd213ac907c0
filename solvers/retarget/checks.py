"""A pre-run check's answer on one solved plan, as data.

The terms of ``solvers.retarget.check_terms`` make them; the verdict (``RetargetResult``), the
slower-plan search (``solvers.retarget.planner``) and the summary read them. A failed check either
refuses the plan or only warns (the joint PD's delay margin, a property of the controller), and a
refusal is either one a slower plan may not have (the planner then tries one) or one it keeps.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Check:
    """What one pre-run check found on one plan."""

    name: str  # the term's name (check_terms.TIPPING, ...)
    passed: bool | None  # None: not run (too few frames, cancelled, another controller, or refused already)
    refuses: bool = True  # a failure refuses the plan; False: it only warns
    slower_may_cure: bool = False  # this failure may be gone on a slower plan: the planner tries one
    rollout: bool = False  # it plays the plan in MuJoCo, so it runs only once the cheaper checks pass
    found: str = ""  # the failure in a word or two ("heels", "r_hand"), kept with each refused plan
    brief: str = ""  # the failure in a clause ("the robot tips over its heels"), for a re-plan's note
    explanation: str = ""  # the failure in full, the finding's own reason()
    detail: Any = None  # the finding itself (TipCheck, FloorClearance, ...); None when not run

    @property
    def failed(self) -> bool:
        return self.passed is False

    @property
    def refused(self) -> bool:
        """It failed, and its failure refuses the plan."""
        return self.failed and self.refuses

    @property
    def warned(self) -> bool:
        """It failed, and its failure only warns."""
        return self.failed and not self.refuses

    def reason(self) -> str:
        """Why it failed, in words ("" when it did not)."""
        return self.explanation if self.failed else ""


def first_refusal(checks: Iterable[Check]) -> Check | None:
    """The first check that refuses the plan, in the order they ran; None: none does."""
    return next((c for c in checks if c.refused), None)


__all__ = ["Check", "first_refusal"]
