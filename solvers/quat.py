"""Quaternion maths, and the one place where quaternion order changes.

placo and pinocchio store the free-flyer orientation as (x, y, z, w); MuJoCo and viser use
(w, x, y, z). Every order conversion in the project goes through ``xyzw_to_wxyz`` and
``wxyz_to_xyzw``; everything else here takes and returns wxyz (Hamilton convention, world frame,
angles in rad).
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
    """Unit wxyz quaternion with w >= 0 of a rotation matrix: (3,3) -> (4,), or (..., 3, 3) -> (..., 4)."""
    r = np.asarray(r, dtype=float)
    if r.ndim == 2:
        return _one_matrix_to_quat_wxyz(r)
    flat = r.reshape(-1, 3, 3)
    return np.array([_one_matrix_to_quat_wxyz(m) for m in flat]).reshape(r.shape[:-2] + (4,))


def _one_matrix_to_quat_wxyz(r: np.ndarray) -> np.ndarray:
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


def sign_continuous(quats: np.ndarray) -> np.ndarray:
    """Flip quaternions (..., T, 4) along T so consecutive ones have a non-negative dot product.

    q and -q are the same rotation; a flip between frames makes slerp and finite differences take
    the long way round (a 2*pi spin in one frame). Works in either order, wxyz or xyzw.
    """
    q = np.array(quats, dtype=float, copy=True)
    for k in range(1, q.shape[-2]):
        dots = np.sum(q[..., k, :] * q[..., k - 1, :], axis=-1)
        q[..., k, :] *= np.where(dots < 0.0, -1.0, 1.0)[..., None]
    return q


def slerp_wxyz(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit wxyz quaternions (N, 4), pair by pair, at fractions
    ``alpha`` (N,) along the shortest arc; unit-norm (N, 4) wxyz."""
    q0 = np.asarray(q0, float)
    q1 = np.asarray(q1, float)
    alpha = np.asarray(alpha, float)[:, None]
    dot = np.sum(q0 * q1, axis=1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.clip(np.abs(dot), -1.0, 1.0)
    theta = np.arccos(dot)
    sin_theta = np.sin(theta)
    # Below ~1e-6 rad apart the slerp weights are 0/0; the chord is exact to round-off there.
    near = sin_theta < 1e-9
    safe = np.where(near, 1.0, sin_theta)
    w0 = np.where(near, 1.0 - alpha, np.sin((1.0 - alpha) * theta) / safe)
    w1 = np.where(near, alpha, np.sin(alpha * theta) / safe)
    out = w0 * q0 + w1 * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)


def quat_multiply_wxyz(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of (..., 4) wxyz quaternions (apply b, then a)."""
    aw, ax, ay, az = np.moveaxis(np.asarray(a, float), -1, 0)
    bw, bx, by, bz = np.moveaxis(np.asarray(b, float), -1, 0)
    return np.stack([
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ], axis=-1)


def quat_conjugate_wxyz(q: np.ndarray) -> np.ndarray:
    """Conjugate of (..., 4) wxyz quaternions: the inverse rotation of a unit quaternion."""
    q = np.asarray(q, float)
    return np.concatenate([q[..., :1], -q[..., 1:]], axis=-1)


def rotation_vector_wxyz(q: np.ndarray) -> np.ndarray:
    """The rotation vector (axis * angle, rad) of unit wxyz quaternions (..., 4), angle in [0, pi]."""
    q = np.asarray(q, float)
    q = np.where(q[..., :1] < 0.0, -q, q)
    v = q[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    w = np.clip(q[..., :1], 0.0, 1.0)
    angle = 2.0 * np.arctan2(s, w)
    # angle / sin(angle / 2) -> 2 / w as the rotation vanishes.
    scale = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0 / np.maximum(w, 1e-12))
    return scale * v


def angular_velocity_world(quat_wxyz: np.ndarray, dt_s: float) -> np.ndarray:
    """World-frame angular velocity (..., T, 3) in rad/s of wxyz orientations (..., T, 4) sampled
    every ``dt_s``; zeros for fewer than two samples.

    Central differences inside, one-sided at the ends, like :func:`numpy.gradient` on positions:
    R(t + dt) = exp(w dt) R(t), so w is the rotation vector of q(t + h) q(t - h)^-1 over 2h.
    """
    q = np.asarray(quat_wxyz, float)
    n = q.shape[-2]
    out = np.zeros(q.shape[:-1] + (3,))
    if n < 2 or dt_s <= 0.0:
        return out
    ahead = np.concatenate([q[..., 1:, :], q[..., -1:, :]], axis=-2)
    behind = np.concatenate([q[..., :1, :], q[..., :-1, :]], axis=-2)
    span = np.full(n, 2.0 * dt_s)
    span[0] = span[-1] = dt_s
    delta = quat_multiply_wxyz(ahead, quat_conjugate_wxyz(behind))
    return rotation_vector_wxyz(delta) / span[:, None]


def tilt_from_vertical_rad(quat_wxyz: np.ndarray) -> np.ndarray:
    """Angle (rad, in [0, pi]) between the body's z axis and world z, of wxyz orientations (..., 4)."""
    return np.arccos(np.clip(quat_wxyz_to_matrix(quat_wxyz)[..., 2, 2], -1.0, 1.0))
