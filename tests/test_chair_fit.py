"""Re-posing the robot's measured sitting posture for a seat of another height."""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from solvers.errors import InputError
from solvers.retarget.alignment import sitting_q
from solvers.robot.chair_fit import reposed_sitting_q
from solvers.robot.registry import load_robot


@pytest.fixture(scope="module")
def desc():
    return load_robot("cb")


def _seat_and_soles(desc, q):
    model = desc.pin_model("cad")
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    seat = data.oMi[1].act(np.asarray(desc.seat_contact_centre, float))
    soles = [data.oMf[model.getFrameId(f)].copy() for f in desc.sole_frames]
    return seat, soles


@pytest.mark.parametrize("delta_m", [-0.03, 0.04])
def test_reposed_seat_lands_on_the_new_height_with_the_soles_flat_where_they_were(desc, delta_m):
    own = desc.sitting_posture()
    height = own.seat_height_m + delta_m
    q = reposed_sitting_q(desc, height)
    seat, soles = _seat_and_soles(desc, q)
    _, soles0 = _seat_and_soles(desc, sitting_q(desc.pin_model("cad"), own))
    assert seat[2] - desc.seat_contact_radius_m == pytest.approx(height, abs=1e-4)
    for s, s0 in zip(soles, soles0):
        assert s.translation[[0, 2]] == pytest.approx(s0.translation[[0, 2]], abs=1e-4)
        assert abs(pin.log3(s0.rotation.T @ s.rotation)[1]) < 1e-3


def test_a_seat_the_legs_cannot_reach_with_flat_feet_is_refused(desc):
    with pytest.raises(InputError, match="cannot sit"):
        reposed_sitting_q(desc, 1.0)


def test_a_seat_the_legs_cannot_reach_becomes_the_nearest_one_they_can():
    from solvers.robot.chair_fit import REACHABLE_SEAT_TOLERANCE_M, can_sit_on, nearest_reachable_seat
    from solvers.robot.registry import load_robot

    desc = load_robot("cb")
    assert nearest_reachable_seat(desc, 0.5) == 0.5  # reachable: kept as it is
    assert not can_sit_on(desc, 1.1)
    top = nearest_reachable_seat(desc, 1.1)
    assert desc.sitting_posture().seat_height_m < top < 1.1 and can_sit_on(desc, top)
    assert not can_sit_on(desc, top + 2 * REACHABLE_SEAT_TOLERANCE_M)
