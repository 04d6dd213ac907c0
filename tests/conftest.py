from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REAL_DATA = ROOT.parent / "shared" / "data" / "real"


@pytest.fixture(scope="session")
def real_data() -> Path:
    if not REAL_DATA.is_dir():
        pytest.skip(f"real recordings not found at {REAL_DATA}")
    return REAL_DATA


@pytest.fixture(scope="session")
def cb():
    from solvers.robot.description import load_robot

    return load_robot("cb")


@pytest.fixture(scope="session")
def natural_session_plan():
    """The shipped natural-rise session's solved trajectory and its robot, for checks of a plan."""
    from solvers.robot.description import load_robot
    from solvers.session.files import load_session

    session = load_session(ROOT / "sessions" / "example_natural.json")
    assert session.trajectory is not None, session.warnings
    return session.trajectory, load_robot(session.robot_id)
