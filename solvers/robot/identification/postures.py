"""Which static postures to record: symmetric stances from upright to a deep squat.

Only the CAD model is used here, as an operator would use it to choose postures.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from solvers.robot.description import RobotDescription
from solvers.robot.identification.five_link import (
    JOINTS,
    FiveLinkParams,
    cad_params,
    five_link_com,
    five_link_geometry,
)

# As many as the paper recorded.
DEFAULT_N_POSTURES = 88


@dataclass(frozen=True)
class PostureCommand:
    """A commanded symmetric standing posture: (ankle, knee, hip, torso) in rad."""

    angles_rad: np.ndarray


# Sampling ranges of the postures (rad). The paper's data spans hip 1.47, knee 1.69, ankle 0.56 and
# torso 0.56 rad; the ankle is solved for balance and ends up spanning about that.
KNEE_RANGE = (0.0, 1.69)
TORSO_RANGE = (0.0, 0.56)
ANKLE_WINDOW = (-0.64, -0.06)  # where the balancing ankle may land (dorsiflexion), paper-like span
# Where the ankle puts the CAD COM ahead of mid-foot: 1-5 cm on a 24 cm foot, scaled to the robot's
# foot length. The true COM may lie a little behind the CAD one, and a robot with short feet needs
# a target inside them (5 cm would be the toe of a 10 cm foot).
REFERENCE_FOOT_LENGTH_M = 0.24
COM_AHEAD_OF_MID_FOOT_M = (0.01, 0.05)  # on the reference foot


def foot_scale(desc: RobotDescription) -> float:
    """The robot's foot length over the reference foot's: what the distances set on it scale by."""
    return desc.foot_length_m / REFERENCE_FOOT_LENGTH_M


def plan_postures(desc: RobotDescription, n: int, seed: int) -> list[PostureCommand]:
    """Statically stable symmetric postures, from upright to a deep squat.

    Like an operator would, this uses the CAD model only to choose postures: the knee, pelvis lean
    and torso are sampled (stratified on the knee), then the ankle is solved so the CAD COM sits
    ahead of mid-foot (the true COM is further back, so this keeps it well inside the feet).
    """
    rng = np.random.default_rng(seed)
    geometry = five_link_geometry(desc)
    cad = cad_params(desc, geometry)
    spec = desc.spec()
    limits = {j.name: (j.lower, j.upper) for j in spec.joints}
    lim = {k: limits[desc.five_link_joints[k][0]] for k in JOINTS}
    foot_centre_x = 0.0  # sole frame
    ahead_m = tuple(x * foot_scale(desc) for x in COM_AHEAD_OF_MID_FOOT_M)
    knees = KNEE_RANGE[0] + (KNEE_RANGE[1] - KNEE_RANGE[0]) * (np.arange(n) + rng.uniform(size=n)) / n
    rng.shuffle(knees)
    out: list[PostureCommand] = []
    for knee0 in knees:
        for attempt in range(400):
            # After many misses, wander off the stratum a little rather than drop the posture.
            knee = float(np.clip(knee0 + (attempt // 100) * 0.03 * rng.normal(), *KNEE_RANGE))
            depth = knee / KNEE_RANGE[1]
            # Deeper squats lean the pelvis further forward (thighs near horizontal).
            pelvis_lean = rng.uniform(-0.05, 0.05) + depth * rng.uniform(0.0, 0.40)
            torso = rng.uniform(*TORSO_RANGE)
            target_x = foot_centre_x + rng.uniform(*ahead_m)
            ankle = _balance_ankle(cad, knee, pelvis_lean, torso, target_x,
                                   (max(lim["ankle"][0] + 0.02, ANKLE_WINDOW[0]),
                                    min(lim["ankle"][1] - 0.02, ANKLE_WINDOW[1])))
            if ankle is None:
                continue
            hip = -(pelvis_lean + knee + ankle)  # pelvis pitch = -(hip + knee + ankle)
            a = np.array([ankle, knee, hip, torso])
            if all(lim[k][0] + 0.02 <= a[i] <= lim[k][1] - 0.02 for i, k in enumerate(JOINTS)):
                out.append(PostureCommand(a))
                break
    return out


def _balance_ankle(cad: FiveLinkParams, knee: float, pelvis_pitch: float, torso: float,
                   target_x: float, bounds: tuple[float, float]) -> float | None:
    """Ankle angle (rad) putting the CAD COM x at ``target_x`` in the sole frame, or None."""
    from scipy.optimize import brentq

    def com_x(ankle: float) -> float:
        hip = -(pelvis_pitch + knee + ankle)
        return float(five_link_com(cad, np.array([[ankle, knee, hip, torso]]))[0, 0]) - target_x

    lo, hi = bounds
    if com_x(lo) * com_x(hi) > 0:
        return None
    return float(brentq(com_x, lo, hi, xtol=1e-9))
