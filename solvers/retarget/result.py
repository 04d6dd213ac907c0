"""A solved clip and its verdict: the trajectory, each frame's report, and what every pre-run check
found (solvers.retarget.planner runs them). ``RetargetResult.checks`` reads each finding as a
``Check`` (solvers.retarget.check_terms); whether the plan is feasible and why not derive from them.
``RetargetResult.verdict_kind`` is the verdict as data, ``verdict()`` its English, written here only."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from solvers.retarget.check_terms import REHEARSAL, read_checks, touches_floor_in_rise
from solvers.retarget.checks import Check, first_refusal
from solvers.retarget.floor_clearance import FloorClearance
from solvers.retarget.held_feet import HeldFeetReplay
from solvers.retarget.rehearsal import Rehearsal
from solvers.retarget.tipping import TipCheck
from solvers.sim.pd_stability import DelayCheck
from solvers.trajectory import RobotTrajectory, pace

# What a verdict says, as data (``RetargetResult.verdict_kind``); ``verdict()`` is its English.
VerdictKind = Literal["feasible", "infeasible", "no_plan"]


@dataclass
class FrameReport:
    """What one frame's solve achieved (m). ``before`` holds the same figures before a step."""

    frame: int
    com_error_m: float
    marker_rms_m: float
    marker_max_m: float
    flagged: bool = False
    retried: bool = False  # the hard COM was not met: solved again with the COM soft
    solver_failed: bool = False  # the QP raised (no pose meets every hard task); ``message`` has its text
    # Before seat-off the pose is the seat pass's (``solvers.retarget.planner.seated_pass``);
    # ``replanned``: this solve re-made the plan and that pass first, because a weight or the COM
    # mode had changed.
    seated: bool = False
    replanned: bool = False
    active_limits: list[str] = field(default_factory=list)
    message: str = ""
    before: dict[str, float] | None = None

    def figures(self) -> dict[str, float]:
        return {"com_error_m": self.com_error_m, "marker_rms_m": self.marker_rms_m,
                "marker_max_m": self.marker_max_m}


@dataclass
class RetargetResult:
    """A solved clip: trajectory, per-frame diagnostics and the stability preview."""

    trajectory: RobotTrajectory
    reports: list[FrameReport]
    zmp_margin_m: np.ndarray  # (T,) signed distance of the planned ZMP inside the feet (NaN before release)
    support_polygon: np.ndarray  # (K,2)
    seat_off_frame: int
    fps: float
    cancelled: bool = False
    time_scale: float = 1.0
    plan_feasible: bool | None = None  # None when the COM is off (no plan)
    plan_reason: str = ""
    planned_margin_min_m: float = float("nan")  # cart-table ZMP of the COM plan, after seat-off
    lead_in_s: float = 0.0
    joint_speed_ratio_max: float = float("nan")  # planned joint speed / URDF limit, worst frame
    chair_height_m: float | None = None  # the seat the robot plans on
    human_chair_height_m: float | None = None  # the human's seat scaled to the robot, if estimated
    # The pivot model on the solved IK's multibody ZMP (solvers.retarget.tipping); None: not run.
    tip: TipCheck | None = None
    # The faster plans that were solved and refused because the robot tipped over (time scale,
    # the edge it tipped on), fastest first; empty when the first plan solved was kept.
    tipped_at: tuple[tuple[float, str], ...] = ()
    # The lowest any non-sole body of the solved motion comes to the floor, on the true robot's
    # collision geometry (solvers.retarget.floor_clearance); None: not checked.
    floor: FloorClearance | None = None
    # The plan played under the joint PD with the feet welded (solvers.retarget.held_feet); None:
    # not run (another check had already refused the plan).
    held: HeldFeetReplay | None = None
    # The faster plans refused because the PD could not follow them with the feet held (time
    # scale, what happened), fastest first.
    held_fell_at: tuple[tuple[float, str], ...] = ()
    # The faster plans refused because, after seat-off, a body went into the floor as the PD holds
    # the pose (time scale, the body), fastest first.
    floor_at: tuple[tuple[float, str], ...] = ()
    # Each joint's PD loop under the simulation settings' gains and delay (solvers.sim.pd_stability):
    # a property of the controller, not of the plan, so it warns and never refuses; None: not run.
    pd: DelayCheck | None = None
    # The plan played free on the planner's robot under the simulation settings
    # (solvers.retarget.rehearsal); None: not run (another check had already refused the plan).
    rehearsal: Rehearsal | None = None
    # The faster plans refused because their rehearsal did not stand (time scale, how), fastest first.
    rehearsed_at: tuple[tuple[float, str], ...] = ()
    # The faster plans that passed every check but whose rehearsal stood on the edge of its feet
    # (time scale, the share of the stance with the COP 1 cm inside them), fastest first.
    edge_at: tuple[tuple[float, str], ...] = ()

    @property
    def into_floor(self) -> bool:
        return self.floor is not None and self.floor.into_floor

    @property
    def falls_held(self) -> bool:
        return self.held is not None and self.held.falls

    @property
    def rehearsal_fails(self) -> bool:
        return self.rehearsal is not None and self.rehearsal.fails

    @property
    def into_floor_after_seat_off(self) -> bool:
        """The floor touch comes in the rise (check_terms.touches_floor_in_rise)."""
        return self.floor is not None and self.into_floor and \
            touches_floor_in_rise(self.floor, self.trajectory, self.seat_off_frame)

    @property
    def checks(self) -> tuple[Check, ...]:
        """Every pre-run check's finding as a Check, in the order they run."""
        return read_checks(self)

    def refusal(self) -> Check | None:
        """The first check that refuses the plan, the one the verdict names; None: none does."""
        return first_refusal(self.checks)

    @property
    def statically_feasible(self) -> bool:
        """No check before the rollouts refuses the plan (the rollouts only run then)."""
        return first_refusal(c for c in self.checks if not c.rollout) is None

    @property
    def tips_over(self) -> bool:
        return self.tip is not None and self.tip.tips_over

    @property
    def feasible(self) -> bool:
        """The plan keeps the ZMP inside the soles, the IK met it on every frame within the
        joint speed limits, the whole-body motion the IK found neither goes into the floor nor
        tips the robot over, the joint PD can follow it, and the planner's robot, played free
        under the simulation settings, stands up: no check refuses it."""
        return self.refusal() is None

    def verdict(self) -> str:
        """One line a user reads before simulating."""
        if self.plan_feasible is None:
            return f"no COM plan (markers only): nothing guarantees balance{self._warning_caveats()}"
        refusal = self.refusal()
        if refusal is None:
            slow = pace(self.time_scale)
            refused = []
            if self.tipped_at:
                refused.append(f"at {_listed(self.tipped_at)} the whole-body motion tips the robot "
                               f"over its {self.tipped_at[-1][1]}")
            if self.held_fell_at:
                refused.append(f"at {_listed(self.held_fell_at)} the joint PD lags the motion: with "
                               f"the feet held, the {self.held_fell_at[-1][1]}")
            if self.floor_at:
                refused.append(f"at {_listed(self.floor_at)} the {self.floor_at[-1][1]} goes into "
                               f"the floor in the rise")
            if self.rehearsed_at:
                refused.append(f"at {_listed(self.rehearsed_at)} the rehearsal on the planner's model "
                               f"did not stand ({self.rehearsed_at[-1][1]})")
            if self.edge_at:
                refused.append(f"at {_listed(self.edge_at)} the rehearsal stood on the edge of its feet "
                               f"(the COP 1 cm inside them on {self.edge_at[-1][1]} of the stance)")
            why = f" ({'; '.join(refused)})" if refused else ""
            return (f"feasible {slow}: planned ZMP at least {self.planned_margin_min_m * 100:.1f} cm "
                    f"inside the feet after seat-off{why}{self._caveats()}")
        if refusal.name != REHEARSAL:
            return f"infeasible: {refusal.reason()}"
        # The search kept the fastest plan whose rehearsal fell; the slower ones fell too, and an
        # unstable PD loop may be why.
        slower = [r for r in self.rehearsed_at if r[0] > self.time_scale + 1e-9]
        also = f"; played at {_listed(tuple(slower))} it did not stand either" if slower else ""
        return f"infeasible: {refusal.reason()}{also}{self._warning_caveats()}"

    @property
    def verdict_kind(self) -> VerdictKind:
        """"no_plan" with the COM task off (nothing plans the balance), else whether it is feasible."""
        if self.plan_feasible is None:
            return "no_plan"
        return "feasible" if self.feasible else "infeasible"

    def verdict_headline(self) -> str:
        """The verdict without its caveats, which ``pd_warning`` and ``edge_warning`` say alone."""
        verdict = self.verdict()
        for caveat in (self._caveats(), self._warning_caveats()):
            if caveat and verdict.endswith(caveat):
                return verdict[: len(verdict) - len(caveat)]
        return verdict

    def edge_warning(self) -> str:
        """"" or the rehearsal's caveat that the robot stands on the edge of its feet."""
        return "" if self.rehearsal is None else self.rehearsal.edge_warning()

    def _caveats(self) -> str:
        """The warnings' caveats, then the rehearsal's edge caveat, each as " · but ..."."""
        edge = self.edge_warning()
        return self._warning_caveats() + (f" · but {edge}" if edge else "")

    def _warning_caveats(self) -> str:
        """" · but <why>" for each check that only warns and failed (the PD loops unstable at the
        delay), or ""."""
        return "".join(f" · but {check.reason()}" for check in self.checks if check.warned)

    @property
    def flagged_frames(self) -> list[int]:
        return [r.frame for r in self.reports if r.flagged]

    def active_limit_frames(self) -> dict[str, int]:
        """How many frames each joint spent at a position limit."""
        counts: dict[str, int] = {}
        for r in self.reports:
            for name in r.active_limits:
                counts[name] = counts.get(name, 0) + 1
        return dict(sorted(counts.items(), key=lambda kv: -kv[1]))

    def diagnostics(self) -> dict[str, np.ndarray]:
        return {
            "com_error_m": np.array([r.com_error_m for r in self.reports]),
            "marker_rms_m": np.array([r.marker_rms_m for r in self.reports]),
            "marker_max_m": np.array([r.marker_max_m for r in self.reports]),
            "flagged": np.array([r.flagged for r in self.reports]),
            "active_limit_count": np.array([len(r.active_limits) for r in self.reports]),
            "zmp_margin_m": self.zmp_margin_m,
            "support_polygon": self.support_polygon,
        }

    def summary(self) -> dict:
        com = np.array([r.com_error_m for r in self.reports])
        rms = np.array([r.marker_rms_m for r in self.reports])
        after = self.zmp_margin_m[np.isfinite(self.zmp_margin_m)]
        return {
            "frames": len(self.reports),
            "fps": float(self.fps),
            "com_error_max_m": float(np.max(com)) if com.size else float("nan"),
            "com_error_rms_m": float(np.sqrt(np.mean(com**2))) if com.size else float("nan"),
            "marker_rms_m": float(np.sqrt(np.mean(rms**2))) if rms.size else float("nan"),
            "flagged_frames": self.flagged_frames,
            "active_limit_frames": self.active_limit_frames(),
            "zmp_margin_min_m": float(np.min(after)) if after.size else float("nan"),
            "feasible": self.feasible,
            "verdict": self.verdict(),
            "verdict_kind": self.verdict_kind,
            "verdict_headline": self.verdict_headline(),
            "time_scale": float(self.time_scale),
            "planned_margin_min_m": float(self.planned_margin_min_m),
            "lead_in_s": float(self.lead_in_s),
            "chair_height_m": self.chair_height_m,
            "human_chair_height_m": self.human_chair_height_m,
            "joint_speed_ratio_max": float(self.joint_speed_ratio_max),
            "tips_over": self.tips_over,
            "tip_angle_max_rad": float("nan") if self.tip is None else float(self.tip.angle_max_rad),
            "tip_over_s": None if self.tip is None else self.tip.tip_over_s,
            "tip_edge": None if self.tip is None or not self.tip.angle_max_rad else self.tip.edge,
            "tipped_at_time_scales": [scale for scale, _ in self.tipped_at],
            "floor_clearance_min_m": None if self.floor is None else float(self.floor.min_m),
            "floor_clearance_body": None if self.floor is None else (self.floor.body or None),
            # The same body at the same time at the planned angles, before the PD's gravity sag.
            "floor_clearance_planned_m": None if self.floor is None else float(self.floor.planned_min_m),
            "held_feet_fall_s": None if self.held is None else self.held.fall_s,
            "held_feet_fall": None if self.held is None else (self.held.what or None),
            "held_feet_settings": None if self.held is None else self.held.settings,
            "held_fell_at_time_scales": [scale for scale, _ in self.held_fell_at],
            "floor_at_time_scales": [scale for scale, _ in self.floor_at],
            "rehearsal_stood_up": None if self.rehearsal is None else self.rehearsal.stood_up,
            "rehearsal_fall_s": None if self.rehearsal is None else self.rehearsal.fall_s,
            "rehearsal_failure": None if self.rehearsal is None else (self.rehearsal.what or None),
            "rehearsal_mass_model": None if self.rehearsal is None else self.rehearsal.mass_model,
            "rehearsal_cop_inside_1cm_fraction": None if self.rehearsal is None else
            self.rehearsal.cop_inside_fraction,
            "edge_warning": self.edge_warning() or None,
            "rehearsed_at_time_scales": [scale for scale, _ in self.rehearsed_at],
            # The joint PD's delay margin at the simulation's gains, and the loops unstable at its delay.
            "pd_delay_margin_ms": None if self.pd is None else _finite_or_none(self.pd.margin_s * 1e3),
            "pd_delay_margin_joint": None if self.pd is None else (self.pd.margin_joint or None),
            "pd_unstable_joints": [] if self.pd is None else [u.joint for u in self.pd.unstable],
            "pd_warning": None if self.pd is None else (self.pd.warning() or None),
            "cancelled": self.cancelled,
        }


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def _listed(at: tuple[tuple[float, str], ...]) -> str:
    """The time scales of refused passes, "1x" or "1x, 1.2x and 1.4x"."""
    scales = [f"{scale:g}x" for scale, _ in at]
    return scales[0] if len(scales) == 1 else f"{', '.join(scales[:-1])} and {scales[-1]}"


__all__ = ["FrameReport", "RetargetResult", "VerdictKind"]
