"""The robot's sitting posture on a chair of another height.

People's chairs are not the robot's chair: the alignment's uniform scale maps the human's seat to
a height that can differ from the one the robot's posture was measured on by several centimetres.
This module re-poses the measured sitting posture for another seat height (the leg's pitch joints
move so that the buttock contact drops or rises onto the new seat while the soles stay flat where
they were) and settles the true robot on that chair in MuJoCo, as ``sts-studio build-robot`` does
for the robot's own chair.
"""
from __future__ import annotations

import dataclasses
import functools

import numpy as np

from solvers.errors import InputError
from solvers.robot.description import RobotDescription, SittingPosture
from solvers.settings import AlignmentSettings

# Below this change the measured posture is used as it is: the settle itself moves the seat by
# about a millimetre.
SAME_SEAT_TOLERANCE_M = 0.005


def leg_pitch_joints(model, sole_frame: str) -> list[str]:
    """Names of the pitch (about y) joints between the root and a sole frame, root first."""
    jid = model.frames[model.getFrameId(sole_frame)].parentJoint
    names = []
    while jid > 1:  # joint 1 is the free flyer
        joint = model.joints[jid]
        if joint.shortname().endswith("RY"):
            names.append(model.names[jid])
        jid = model.parents[jid]
    return names[::-1]


def reposed_sitting_q(desc: RobotDescription, seat_height_m: float) -> np.ndarray:
    """Pinocchio q of the sitting posture with the buttock contact moved to ``seat_height_m``.

    The leg pitch joints change symmetrically, the root drops or rises, the pelvis keeps its tilt
    and the soles stay flat at their place on the floor. Raises InputError where the legs cannot
    reach that seat with the feet flat.
    """
    import pinocchio as pin

    from solvers.least_squares import bounded_least_squares
    from solvers.retarget.alignment import sitting_q

    posture = desc.sitting_posture()
    model = desc.pin_model("cad")
    data = model.createData()
    q0 = sitting_q(model, posture)
    legs = [leg_pitch_joints(model, f) for f in desc.sole_frames]
    if any(len(chain) < 2 for chain in legs) or len({len(c) for c in legs}) != 1:
        raise InputError(f"robot {desc.robot_id!r}: cannot find the leg pitch joints for re-seating")
    idx = [[model.joints[model.getJointId(j)].idx_q for j in chain] for chain in legs]
    soles = [model.getFrameId(f) for f in desc.sole_frames]
    pin.framesForwardKinematics(model, data, q0)
    sole0 = [data.oMf[f].copy() for f in soles]
    seat_local = np.asarray(desc.seat_contact_centre, float)
    target_z = seat_height_m + desc.seat_contact_radius_m

    def pose(x: np.ndarray) -> np.ndarray:
        q = q0.copy()
        q[2] += x[0]
        for chain in idx:
            q[chain] += x[1:]
        return q

    def residual(x: np.ndarray) -> np.ndarray:
        q = pose(x)
        pin.framesForwardKinematics(model, data, q)
        seat = data.oMi[1].act(seat_local)
        res = [seat[2] - target_z]
        for f, ref in zip(soles, sole0):
            m = data.oMf[f]
            res += [m.translation[0] - ref.translation[0], m.translation[2] - ref.translation[2],
                    0.3 * pin.log3(ref.rotation.T @ m.rotation)[1]]
        return np.asarray(res)

    x0 = np.zeros(1 + len(idx[0]))
    unbounded = np.full(len(x0), np.inf)
    x = bounded_least_squares(functools.partial(_with_central_jacobian, residual), x0, -unbounded, unbounded)
    q = pose(x)
    lo, hi = model.lowerPositionLimit, model.upperPositionLimit
    joints = np.concatenate(idx)
    if np.max(np.abs(residual(x))) > 2e-3 or np.any(q[joints] < lo[joints]) or \
            np.any(q[joints] > hi[joints]):
        raise InputError(f"robot {desc.robot_id!r} cannot sit on a {seat_height_m:.3f} m seat with "
                         f"its feet flat (its own chair is {posture.seat_height_m:.3f} m)")
    return q


# Step of the central differences (m, rad): their error, about step^2 times the third derivative
# of the kinematics, stays far below the 1e-10 the least squares converges to.
JACOBIAN_STEP = 1e-6


def _with_central_jacobian(residual, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r = residual(x)
    jac = np.empty((len(r), len(x)))
    for k in range(len(x)):
        dx = np.zeros_like(x)
        dx[k] = JACOBIAN_STEP
        jac[:, k] = (residual(x + dx) - residual(x - dx)) / (2.0 * JACOBIAN_STEP)
    return r, jac


def can_sit_on(desc: RobotDescription, seat_height_m: float) -> bool:
    """Whether the legs reach a seat ``seat_height_m`` high with the feet flat, within joint limits."""
    try:
        reposed_sitting_q(desc, seat_height_m)
    except InputError:
        return False
    return True


# How close the search below gets to the seat the legs can just reach (m).
REACHABLE_SEAT_TOLERANCE_M = 1e-3


def nearest_reachable_seat(desc: RobotDescription, seat_height_m: float) -> float:
    """``seat_height_m`` if the robot can sit there, else the reachable seat height nearest to it
    on the way to the robot's own chair (found by bisection: reach shrinks monotonically as the
    seat moves away from the height the legs were built around)."""
    own = desc.sitting_posture().seat_height_m
    if can_sit_on(desc, seat_height_m):
        return float(seat_height_m)
    near, far = own, float(seat_height_m)  # near is reachable, far is not
    while abs(far - near) > REACHABLE_SEAT_TOLERANCE_M:
        mid = 0.5 * (near + far)
        near, far = (mid, far) if can_sit_on(desc, mid) else (near, mid)
    return near


@functools.lru_cache(maxsize=16)
def _posture_cached(robot_id: str, directory: str, seat_mm: int) -> SittingPosture:
    from solvers.robot.registry import load_robot

    desc = load_robot(robot_id)
    if str(desc.directory) != directory:
        desc = dataclasses.replace(desc, directory=type(desc.directory)(directory))
    return settled_posture(desc, seat_mm / 1000.0)


def settled_posture(desc: RobotDescription, seat_height_m: float) -> SittingPosture:
    """The true robot settled in MuJoCo on a chair whose seat is ``seat_height_m`` high."""
    from solvers.robot.build import settle_on_chair

    posture = desc.sitting_posture()
    q = reposed_sitting_q(desc, seat_height_m)
    # The soles stay where they were, so the seat's front edge stays too.
    return settle_on_chair(desc, q, seat_height_m, posture.seat_front_x_m)


def posture_for_seat(desc: RobotDescription, seat_height_m: float) -> SittingPosture:
    """The robot's sitting posture on a seat ``seat_height_m`` high (its own one when close)."""
    lo, hi = AlignmentSettings.bounds("chair_height_m")
    if not np.isfinite(seat_height_m) or not lo <= seat_height_m <= hi:
        raise InputError(f"chair height must be between {lo:g} and {hi:g} m, got {seat_height_m!r}")
    own = desc.sitting_posture()
    if abs(seat_height_m - own.seat_height_m) < SAME_SEAT_TOLERANCE_M:
        return own
    from solvers.robot.registry import robot_ids

    # The cache reloads registered robots by id; a description built elsewhere is settled as is.
    if desc.sitting_override is not None or desc.robot_id not in robot_ids():
        return settled_posture(desc, seat_height_m)
    return _posture_cached(desc.robot_id, str(desc.directory), int(round(seat_height_m * 1000)))


def seated_on(desc: RobotDescription, seat_height_m: float | None) -> RobotDescription:
    """``desc`` sitting on a chair ``seat_height_m`` high (None: the robot's own chair)."""
    if seat_height_m is None:
        return desc
    posture = posture_for_seat(desc, float(seat_height_m))
    return desc if posture is desc.sitting_posture() else desc.with_sitting(posture)


__all__ = ["leg_pitch_joints", "reposed_sitting_q", "settled_posture", "posture_for_seat", "seated_on",
           "can_sit_on", "nearest_reachable_seat"]
