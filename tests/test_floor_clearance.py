"""The floor check (solvers.retarget.floor_clearance) on solved trajectories of both robots."""
from __future__ import annotations

import copy
from pathlib import Path

import pytest

from solvers.retarget.floor_clearance import SEARCH_DISTANCE_M, floor_clearance
from solvers.robot.description import load_robot
from solvers.session.files import load_session

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "sessions" / "example_natural.json"


@pytest.fixture(scope="module")
def natural():
    session = load_session(EXAMPLE)
    assert session.trajectory is not None, session.warnings
    return session.trajectory, load_robot(session.robot_id)


def test_the_shipped_rise_stays_clear_of_the_floor(natural) -> None:
    traj, desc = natural
    clear = floor_clearance(desc, traj)
    assert not clear.into_floor and clear.reason() == ""
    assert 0.0 < clear.min_m <= SEARCH_DISTANCE_M and clear.body


def test_a_robot_lowered_into_the_floor_is_caught_with_the_body_and_time(natural) -> None:
    traj, desc = natural
    sunk = copy.deepcopy(traj)
    last = sunk.n_frames - 1
    sunk.base_pos_m[last:, 2] -= 0.3  # the soles do not count, everything else does
    clear = floor_clearance(desc, sunk)
    assert clear.into_floor and clear.min_m < -0.05
    assert clear.time_s == pytest.approx(float(traj.time_s[last]))
    assert clear.body not in desc.sole_frames
    assert clear.body in clear.reason() and "into the floor" in clear.reason()


def test_a_hand_planned_through_the_floor_makes_the_plan_infeasible() -> None:
    """The G1 on a 0.20 m chair (its own is 0.279 m) with the elderly clip: the IK tracks the low
    human hand through the floor, which MuJoCo scores as a fall. The verdict says so first."""
    from solvers.pipeline import retarget_clip
    from solvers.settings import AlignmentSettings

    result = retarget_clip(ROOT / "assets" / "clips" / "sts_elderly.c3d", "g1",
                           AlignmentSettings(chair_height_m=0.20)).result
    assert result.into_floor and not result.feasible
    assert "wrist" in result.floor.body
    assert result.verdict().startswith("infeasible: the planned motion puts the")
    summary = result.summary()
    assert summary["floor_clearance_min_m"] < 0 and "wrist" in summary["floor_clearance_body"]
