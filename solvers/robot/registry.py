"""The robots there are: each module under ``solvers/robot/robots/`` registers its own description.

A robot module ends with ``register_robot("<id>", description)``, where ``description(directory)``
builds its ``RobotDescription`` on the folder its generated files go to
(``assets/robots/<id>/``). The registry names no robot: it imports every module of that package
the first time a robot is asked for, so a new robot is one new module and nothing else. Listing
the robots imports all of them, so a robot module loads its heavy or optional packages where it
uses them, not at its top.
"""
from __future__ import annotations

import functools
import importlib
import pkgutil
from pathlib import Path
from typing import Callable

from solvers.errors import InputError
from solvers.paths import ASSETS_DIR
from solvers.robot import robots as robot_modules
from solvers.robot.description import RobotDescription

DEFAULT_ROBOT = "cb"

DescriptionFactory = Callable[[Path], RobotDescription]
_FACTORIES: dict[str, DescriptionFactory] = {}


def register_robot(robot_id: str, description: DescriptionFactory) -> None:
    """Make ``robot_id`` loadable: ``description(directory)`` builds its ``RobotDescription``."""
    _FACTORIES[robot_id] = description


@functools.cache
def _import_robot_modules() -> None:
    # Importing a robot's module registers it.
    for module in pkgutil.iter_modules(robot_modules.__path__):
        importlib.import_module(f"{robot_modules.__name__}.{module.name}")


def robot_ids() -> tuple[str, ...]:
    """Every registered robot's id, sorted."""
    _import_robot_modules()
    return tuple(sorted(_FACTORIES))


def load_robot(robot_id: str = DEFAULT_ROBOT) -> RobotDescription:
    """The description of ``robot_id``; InputError naming the known robots if there is none."""
    known = robot_ids()
    if robot_id not in known:
        raise InputError(f"unknown robot {robot_id!r}; known robots: {', '.join(known)}")
    return _FACTORIES[robot_id](ASSETS_DIR / "robots" / robot_id)


__all__ = ["DEFAULT_ROBOT", "register_robot", "robot_ids", "load_robot"]
