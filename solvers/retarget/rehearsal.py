"""Does the robot the planner knows stand up? The plan played free, on the planner's own robot.

The checks before it each judge one cause of a fall on a model of its own: the COM plan's
cart-table ZMP, the pivot model of ``tipping``, the floor clearance of the sagged poses, the
held-feet replay (the joint PD with the soles welded), and the per-joint delay check of
``solvers.sim.pd_stability``. None plays the whole robot free on its feet under the controller,
and the falls they missed on recordings from other labs came from what lies between them: a G1
whose ankle loops, stable on a loaded foot and unstable on a free one, shook a foot loose at the
seat-off load transfer under a 5 ms delay (the delay check could only warn: no growth figure of
its linear model separated falls from stands on both robots), and rises whose whole-body motion
left the feet's support between the planned seat-off and the moment the seat stopped carrying.

So the plan is rehearsed: the same MuJoCo scene, chair, controller settings and outcome analysis
as the simulation, on the robot the planner has, the true robot's MJCF structure with the plan's
mass model (identified or CAD, ``solvers.robot.planner_model``). The simulated true robot, which
stands in for the hardware, is never played. A rehearsal that does not stand refuses the plan and
says how it failed; where the planner's model is wrong (the CAD arm), the rehearsal is as wrong as
the model, which is the paper's point about identification.
"""
from __future__ import annotations

from dataclasses import dataclass

from solvers.robot.description import RobotDescription

# A robot that stands well has its COP at least 1 cm inside the feet on this share of the stance or
# more (the product's bar for a rise that stands, issue 24).
STANDING_COP_SHARE = 0.9
from solvers.settings import SimSettings
from solvers.trajectory import RobotTrajectory


@dataclass(frozen=True)
class Rehearsal:
    """The planner's robot played free under the simulation settings, as the run will be."""

    stood_up: bool
    fell: bool
    fall_s: float | None  # on the simulation's clock
    what: str  # how it fell, or which standing check failed at the end
    mass_model: str
    settings: str = ""  # the simulation settings in words, when not the defaults
    wall_s: float = 0.0
    # Share of the stance with the COP at least 1 cm inside the feet (None: it fell or never stood).
    cop_inside_fraction: float | None = None

    def on_edge(self) -> bool:
        """It stood, but on the edge of its feet for more of the stance than a robot that stands
        well does (STANDING_COP_SHARE). On the 40 shared rises of both robots (identified, PD)
        this share in the rehearsal was within 0.1 of the run's on 37 and within 0.22 on all,
        and it fell on the same side of STANDING_COP_SHARE on 38."""
        return self.stood_up and self.cop_inside_fraction is not None and \
            self.cop_inside_fraction < STANDING_COP_SHARE

    def edge_warning(self) -> str:
        """"" or the caveat of a rehearsal that stood on the edge of its feet."""
        if not self.on_edge():
            return ""
        assert self.cop_inside_fraction is not None
        return (f"in the rehearsal it stands on the edge of its feet: the COP is 1 cm inside them on "
                f"{100 * self.cop_inside_fraction:.0f} % of the stance")

    @property
    def fails(self) -> bool:
        return not self.stood_up

    def reason(self) -> str:
        if self.stood_up:
            return ""
        how = f", {self.settings}" if self.settings else ""
        model = f"the {self.mass_model} model of the robot{how}"
        if self.fell:
            at = "" if self.fall_s is None else f" at {self.fall_s:.2f} s"
            return f"rehearsed on {model}, the robot falls{at}: {self.what}"
        return f"rehearsed on {model}, the robot does not end standing: {self.what}"


def rehearse(desc: RobotDescription, traj: RobotTrajectory, settings: SimSettings,
             mass_model: str) -> Rehearsal:
    """Play ``traj`` as ``simulate`` will, on the planner's robot of ``mass_model`` (never 'true')."""
    from solvers.sim.playback import simulate

    if mass_model == "true":
        raise ValueError("a rehearsal plays the planner's robot, not the simulated true one")
    result = simulate(desc, traj, settings, mass_model=mass_model)
    what = result.fall_reason if result.fell else str(result.extra.get("not_standing_reason", ""))
    return Rehearsal(stood_up=bool(result.stood_up), fell=bool(result.fell), fall_s=result.fall_s,
                     what=what, mass_model=mass_model, settings=settings.in_words(),
                     wall_s=float(result.wall_s), cop_inside_fraction=result.cop_inside_1cm_fraction)


__all__ = ["Rehearsal", "rehearse", "STANDING_COP_SHARE"]
