"""Can the joint PD follow the planned motion? The plan played on the planner's robot with its feet held.

The balance checks (the COM plan's ZMP, the pivot model of ``tipping``) judge whether the floor can
carry the motion; the floor check (``floor_clearance``) whether the planned poses, sagged under
gravity, stay clear of the floor. Neither sees the limbs' dynamics: a plan faster than the
demonstration on a 0.16 m chair swung the CB's hand from 0.47 m down to 0.19 m above the floor in
0.17 s, planned 8 cm clear of it; the arm and waist PD lag such a swing and overshoot it, and in
MuJoCo the hand came down onto the floor, a fall the static checks called feasible.

So the plan is also played in the simulation's scene, with the same chair, gains and commands,
but with both soles welded to the floor where they rest after settling
(``solvers.sim.playback.held_feet_fall``), and on the planner's own model of the robot: the true
robot's MJCF with the plan's mass model (``solvers.robot.planner_model``), never the simulated
true robot, which stands in for the hardware the planner cannot rehearse on. Welded, the robot
cannot tip or slip: what can still go wrong is the PD failing the motion, a hand or elbow
reaching the floor, or the legs letting the pelvis down. It costs one rollout without the
analysis. It plays with the simulation settings the motion is meant for (the studio's Sim tab;
the defaults otherwise): a lower gain or an actuation delay lets the same swing overshoot further.
"""
from __future__ import annotations

from dataclasses import dataclass

from solvers.robot.description import RobotDescription
from solvers.settings import IKSettings, SimSettings
from solvers.sim.playback import held_feet_fall
from solvers.trajectory import RobotTrajectory


@dataclass(frozen=True)
class HeldFeetReplay:
    """What the joint PD did to the planned motion with the feet welded to the floor."""

    fall_s: float | None = None  # on the trajectory's clock; None: it followed the motion
    what: str = ""  # the simulation's words: "r_hand touched the floor", "base dropped to 0.20 m"
    settings: str = ""  # the simulation settings it was played with, when not the defaults
    controller: str = "joint PD"  # what drove the joints: "joint PD" or "id controller"

    @property
    def falls(self) -> bool:
        return self.fall_s is not None

    def reason(self) -> str:
        if not self.falls:
            return ""
        how = f" ({self.settings})" if self.settings else ""
        return (f"the {self.controller} cannot follow the planned motion: played with the feet held in "
                f"place{how}, the {self.what} at {self.fall_s:.2f} s (in MuJoCo that is a fall); a "
                f"slower rise, a higher chair or a lower weight on that limb's markers avoids it")


def held_feet_replay(desc: RobotDescription, traj: RobotTrajectory,
                     settings: SimSettings | None = None,
                     mass_model: str = IKSettings().mass_model) -> HeldFeetReplay:
    """Play ``traj`` under the joint PD of ``settings`` (default: the simulation's defaults) with
    both soles welded, on the planner's robot of ``mass_model`` (the plan's; default the IK's
    default), see the module docstring."""
    settings = SimSettings() if settings is None else settings
    fall_s, what = held_feet_fall(desc, traj, settings, mass_model)
    at = None if fall_s is None else float(traj.time_s[0]) + fall_s / float(settings.playback_time_scale)
    controller = "id controller" if settings.controller == "id" else "joint PD"
    return HeldFeetReplay(at, what, settings.in_words(), controller)


__all__ = ["HeldFeetReplay", "held_feet_replay"]
