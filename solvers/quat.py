"""The one place where quaternion order changes.

placo and pinocchio store the free-flyer orientation as (x, y, z, w); MuJoCo and viser use
(w, x, y, z). Every conversion in the project goes through these two functions.
"""
from __future__ import annotations

import numpy as np


def xyzw_to_wxyz(q: np.ndarray) -> np.ndarray:
    """(..., 4) xyzw -> (..., 4) wxyz."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def wxyz_to_xyzw(q: np.ndarray) -> np.ndarray:
    """(..., 4) wxyz -> (..., 4) xyzw."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def yaw_quat_wxyz(yaw_rad: float) -> np.ndarray:
    """Rotation about world Z, as wxyz."""
    return np.array([np.cos(yaw_rad / 2), 0.0, 0.0, np.sin(yaw_rad / 2)])


def quat_wxyz_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a wxyz quaternion: (4,) -> (3,3), or (N,4) -> (N,3,3)."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], -2)


def matrix_to_quat_wxyz(r: np.ndarray) -> np.ndarray:
    r = np.asarray(r, dtype=float)
    tr = np.trace(r)
    if tr > 0:
        s = np.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = np.sqrt(1.0 + r[i, i] - r[j, j] - r[k, k]) * 2
        q = [0.0, 0.0, 0.0, 0.0]
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.asarray(q)
    return q / np.linalg.norm(q) * (1 if q[0] >= 0 else -1)


def slerp_matrices(r_from: np.ndarray, r_to: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations along the shortest arc from ``r_from`` (u = 0) to ``r_to`` (u = 1), at
    constant angular speed in u (k,): r_from @ exp(u log(r_from^T r_to))."""
    u = np.atleast_1d(np.asarray(u, dtype=float))
    r_from = np.asarray(r_from, dtype=float)
    w, *v = matrix_to_quat_wxyz(r_from.T @ np.asarray(r_to, dtype=float))
    v = np.asarray(v)
    sin_half = float(np.linalg.norm(v))
    if sin_half == 0.0:
        return np.broadcast_to(r_from, (len(u), 3, 3)).copy()
    angle = 2.0 * np.arctan2(sin_half, w)  # w >= 0, so the arc is at most pi
    x, y, z = v / sin_half
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    theta = (u * angle)[:, None, None]
    steps = np.eye(3) + np.sin(theta) * k + (1.0 - np.cos(theta)) * (k @ k)
    return r_from @ steps
