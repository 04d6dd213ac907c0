"""The project's own tables (named columns: time, base position, base quaternion wxyz, joints),
as CSV or NPZ, and the byte writers every export format shares.
"""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from solvers.session.export.motion import Motion
from solvers.trajectory import RobotTrajectory

BASE_COLUMNS = ("time_s", "base_x_m", "base_y_m", "base_z_m", "base_qw", "base_qx", "base_qy", "base_qz")


def trajectory_table(motion: Motion | RobotTrajectory) -> tuple[list[str], np.ndarray]:
    """Column names and the (T, 8 + J) table: time, base position, base quaternion wxyz, joints."""
    n = int(np.asarray(motion.time_s).shape[0])
    names = list(BASE_COLUMNS) + [f"{j}_rad" for j in motion.joint_names]  # units in every name
    table = np.column_stack([
        np.asarray(motion.time_s, float),
        np.asarray(motion.base_pos_m, float),
        np.asarray(motion.base_quat_wxyz, float),
        np.asarray(motion.joints_rad, float).reshape(n, -1),
    ])
    return names, table


def write_csv(path: Path, names: list[str], table: np.ndarray) -> None:
    write_bytes_atomically(path, csv_bytes(table, ",".join(names)))


def write_npz(path: Path, names: list[str], table: np.ndarray, joint_names: list[str]) -> None:
    buf = io.BytesIO()
    arrays = {name: table[:, i] for i, name in enumerate(names)}
    np.savez(buf, columns=np.asarray(names), joint_names=np.asarray(joint_names), table=table, **arrays)
    write_bytes_atomically(path, buf.getvalue())


def csv_bytes(table: np.ndarray, header: str | None = None) -> bytes:
    """UTF-8 CSV text of ``table``, with ``header`` as its first line when given."""
    # %.17g round-trips float64 exactly, so an exported CSV loses nothing.
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", header=header or "", comments="", fmt="%.17g")
    return buf.getvalue().encode("utf-8")


def write_bytes_atomically(path: Path, data: bytes) -> None:
    """``data`` to ``path`` through a temporary file, so a reader never sees half a file."""
    from solvers.session.files import atomic_write

    atomic_write(path, lambda f: f.write(data))
