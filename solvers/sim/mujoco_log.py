"""MuJoCo's warnings go to Python logging instead of ``MUJOCO_LOG.TXT`` in the working directory.

By default MuJoCo appends every warning (e.g. "Nan, Inf or huge value in QACC") to a file named
``MUJOCO_LOG.TXT`` in whatever folder the program was started from, which litters the user's
checkout. Installing a user warning handler replaces that file output; MuJoCo 4's log
configuration, where present, is told not to write the file either.
"""
from __future__ import annotations

import logging

log = logging.getLogger("mujoco")

_installed = False


def _warn(message: str) -> None:
    log.warning("MuJoCo: %s", message.strip())


def route_mujoco_log() -> None:
    """Send MuJoCo's warnings to the ``mujoco`` logger and stop it writing MUJOCO_LOG.TXT (idempotent)."""
    global _installed
    if _installed:
        return
    import mujoco

    mujoco.set_mju_user_warning(_warn)
    config_cls = getattr(mujoco, "MjLogConfig", None)
    if config_cls is not None:
        config = config_cls.get()
        config.logto_file = False
        config.set()
    _installed = True
