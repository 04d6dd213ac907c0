"""`sts-studio export`: write a session's robot joint trajectory as CSV or NPZ, with named columns."""
from __future__ import annotations

import argparse
import io
from pathlib import Path
from typing import Any

import numpy as np

from solvers.errors import InputError
from studio.cli import add_json_flag

FORMATS = ("csv", "npz")
BASE_COLUMNS = ("time_s", "base_x_m", "base_y_m", "base_z_m", "base_qw", "base_qx", "base_qy", "base_qz")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="write a session's robot joint trajectory (CSV or NPZ, named columns, clip rate)",
        description="Columns: time_s, base position (m, world), base quaternion (wxyz), then one column "
        "per joint (rad), named by joint, one row per clip frame. If the session's results are missing "
        "or stale they are recomputed first.",
        epilog="examples:\n"
        "  sts-studio export sessions/example_natural.json --format csv --out natural.csv\n"
        "  sts-studio export sessions/tmp.json --format npz --out /tmp/traj.npz --json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("session", help="session file (.json)")
    p.add_argument("--format", choices=FORMATS, default=None,
                   help="output format (default: from the --out suffix)")
    p.add_argument("--out", required=True, type=Path, help="output file")
    add_json_flag(p)
    p.set_defaults(func=run)


def trajectory_table(trajectory: Any) -> tuple[list[str], np.ndarray]:
    """Column names and the (T, 8 + J) table of a RobotTrajectory."""
    names = list(BASE_COLUMNS) + list(trajectory.joint_names)
    table = np.column_stack([
        np.asarray(trajectory.time_s, float),
        np.asarray(trajectory.base_pos_m, float),
        np.asarray(trajectory.base_quat_wxyz, float),
        np.asarray(trajectory.joints_rad, float).reshape(trajectory.n_frames, -1),
    ])
    return names, table


def write_csv(path: Path, names: list[str], table: np.ndarray) -> None:
    # %.17g round-trips float64 exactly, so an exported CSV loses nothing.
    buf = io.StringIO()
    np.savetxt(buf, table, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    _atomic_bytes(path, buf.getvalue().encode("utf-8"))


def write_npz(path: Path, names: list[str], table: np.ndarray, joint_names: list[str]) -> None:
    buf = io.BytesIO()
    arrays = {name: table[:, i] for i, name in enumerate(names)}
    np.savez(buf, columns=np.asarray(names), joint_names=np.asarray(joint_names), table=table, **arrays)
    _atomic_bytes(path, buf.getvalue())


def _atomic_bytes(path: Path, data: bytes) -> None:
    from solvers.session import _atomic_write

    _atomic_write(path, lambda f: f.write(data))


def run(args: argparse.Namespace) -> dict[str, Any]:
    from studio.commands._common import load_computed_session

    out: Path = args.out.expanduser()
    fmt = args.format or out.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise InputError(f"--format: choose csv or npz (could not tell from {out.name!r})")
    if out.is_dir():
        raise InputError(f"--out {out} is a folder; name a file")
    if not out.parent.exists():
        raise InputError(f"--out: folder {out.parent} does not exist")
    session, recomputed = load_computed_session(args.session)
    traj = session.trajectory
    if traj is None or traj.n_frames == 0:
        raise InputError(f"session {session.name} has no trajectory to export")
    # A tracker fed NaN rows fails far from here; refuse them where they can still be explained.
    traj.validate(f"session {session.name}")
    names, table = trajectory_table(traj)
    if not np.all(np.isfinite(table)):
        raise InputError(f"session {session.name}: the trajectory holds NaN or inf values; nothing exported")
    if fmt == "csv":
        write_csv(out, names, table)
    else:
        write_npz(out, names, table, list(traj.joint_names))
    return {
        "session": str(session.path),
        "out": str(out.resolve()),
        "format": fmt,
        "frames": traj.n_frames,
        "rate_hz": traj.rate_hz,
        "columns": len(names),
        "joints": len(traj.joint_names),
        "recomputed": recomputed,
        "warnings": list(session.warnings),
    }
