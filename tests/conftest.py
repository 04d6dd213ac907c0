from __future__ import annotations

import os
from pathlib import Path

import pytest

import tracker_venv

ROOT = Path(__file__).resolve().parents[1]
REAL_DATA = ROOT.parent / "shared" / "data" / "real"

# The suite's studios (and the studio processes its tests start) keep no autosave of their unsaved
# work in sessions/.autosave/; tests/test_autosave.py turns it on for the studios it checks.
os.environ["STS_STUDIO_AUTOSAVE"] = "0"


@pytest.fixture(scope="session")
def real_data() -> Path:
    if not REAL_DATA.is_dir():
        pytest.skip(f"real recordings not found at {REAL_DATA}")
    return REAL_DATA


@pytest.fixture(scope="session")
def cb():
    from solvers.robot.registry import load_robot

    return load_robot("cb")


@pytest.fixture(scope="session")
def natural_session_plan():
    """The shipped natural-rise session's solved trajectory and its robot, for checks of a plan."""
    from solvers.robot.registry import load_robot
    from solvers.session.files import load_session

    session = load_session(ROOT / "sessions" / "example_natural.json")
    assert session.trajectory is not None, session.warnings
    return session.trajectory, load_robot(session.robot_id)


@pytest.fixture(scope="session")
def tracker_venv_python() -> Path:
    """The interpreter of the venv with mjlab and holosoma-retargeting (their pins clash with ours),
    built in the user's cache on first use (minutes) and reused after. Fails, naming the step and
    pip's output, when it cannot be built; skips only on STS_SKIP_TRACKER_VENVS=1."""
    if os.environ.get("STS_SKIP_TRACKER_VENVS") == "1":
        pytest.skip("STS_SKIP_TRACKER_VENVS=1: the trackers' venv is not built")
    try:
        return tracker_venv.tracker_python()
    except tracker_venv.TrackerVenvError as exc:
        pytest.fail(str(exc), pytrace=False)


def _client_python(request: pytest.FixtureRequest, variable: str) -> Path:
    override = os.environ.get(variable)
    if not override:
        return request.getfixturevalue("tracker_venv_python")
    if not Path(override).is_file():
        pytest.fail(f"${variable}={override} is not an interpreter", pytrace=False)
    return Path(override)


@pytest.fixture(scope="session")
def mjlab_python(request: pytest.FixtureRequest) -> Path:
    """An interpreter with mjlab 1.6.0: $STS_MJLAB_PYTHON, else the trackers' venv."""
    return _client_python(request, "STS_MJLAB_PYTHON")


@pytest.fixture(scope="session")
def holosoma_python(request: pytest.FixtureRequest) -> Path:
    """An interpreter with holosoma-retargeting 0.1.0: $STS_HOLOSOMA_PYTHON, else the trackers' venv."""
    return _client_python(request, "STS_HOLOSOMA_PYTHON")
