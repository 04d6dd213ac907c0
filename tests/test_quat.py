"""solvers.quat against scipy's Rotation and Slerp, and on rotations whose answer is known."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from solvers.quat import (angular_velocity_world, matrix_to_quat_wxyz, quat_conjugate_wxyz, quat_multiply_wxyz,
                          quat_wxyz_to_matrix, rotation_vector_wxyz, sign_continuous, slerp_matrices, slerp_wxyz,
                          tilt_from_vertical_rad, xyzw_to_wxyz, yaw_quat_wxyz)


def _rotation(rotvec: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(rotvec).as_matrix()


@pytest.mark.parametrize("angle", [1e-9, 0.05, 0.4, 1.5, 3.0, np.pi - 1e-6])
def test_slerp_matrices_matches_scipy(angle: float) -> None:
    rng = np.random.default_rng(int(angle * 1000))
    r_from = _rotation(rng.normal(size=3))
    axis = rng.normal(size=3)
    r_to = r_from @ _rotation(angle * axis / np.linalg.norm(axis))
    u = np.concatenate([[0.0, 1.0], rng.uniform(size=20)])
    expected = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([r_from, r_to])))(u).as_matrix()
    np.testing.assert_allclose(slerp_matrices(r_from, r_to, u), expected, rtol=0, atol=1e-12)


def test_slerp_matrices_of_equal_ends_stays_put() -> None:
    r = _rotation(np.array([0.1, -0.3, 0.2]))
    out = slerp_matrices(r, r, np.linspace(0.0, 1.0, 5))
    np.testing.assert_array_equal(out, np.broadcast_to(r, (5, 3, 3)))


def test_slerp_matrices_turns_at_constant_rate_about_one_axis() -> None:
    r_to = _rotation(np.array([0.0, 0.8, 0.0]))
    out = slerp_matrices(np.eye(3), r_to, np.array([0.25, 0.5]))
    np.testing.assert_allclose(out[0], _rotation(np.array([0.0, 0.2, 0.0])), atol=1e-15)
    np.testing.assert_allclose(out[1], _rotation(np.array([0.0, 0.4, 0.0])), atol=1e-15)


def _random_wxyz(n: int, seed: int) -> np.ndarray:
    return xyzw_to_wxyz(Rotation.random(n, random_state=seed).as_quat())


def _same_rotation(a: np.ndarray, b: np.ndarray, atol: float) -> None:
    """q and -q are one rotation: compare up to sign, frame by frame."""
    np.testing.assert_allclose(np.abs(np.sum(a * b, axis=-1)), 1.0, rtol=0, atol=atol)


def test_hamilton_product_composes_like_rotation_matrices() -> None:
    a, b = _random_wxyz(10, 1), _random_wxyz(10, 2)
    np.testing.assert_allclose(quat_wxyz_to_matrix(quat_multiply_wxyz(a, b)),
                               quat_wxyz_to_matrix(a) @ quat_wxyz_to_matrix(b), rtol=0, atol=1e-12)
    identity = quat_multiply_wxyz(a, quat_conjugate_wxyz(a))
    np.testing.assert_allclose(identity, np.tile([1.0, 0.0, 0.0, 0.0], (10, 1)), rtol=0, atol=1e-12)


def test_rotation_vector_matches_scipy_and_takes_the_short_way() -> None:
    rotvecs = np.random.default_rng(3).normal(size=(50, 3))
    rotvecs *= (np.random.default_rng(4).uniform(0.0, np.pi - 1e-3, 50) / np.linalg.norm(rotvecs, axis=1))[:, None]
    q = xyzw_to_wxyz(Rotation.from_rotvec(rotvecs).as_quat())
    np.testing.assert_allclose(rotation_vector_wxyz(q), rotvecs, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rotation_vector_wxyz(-q), rotvecs, rtol=0, atol=1e-12)
    tiny = np.array([1.0, 1e-14, 0.0, 0.0])
    np.testing.assert_allclose(rotation_vector_wxyz(tiny), [2e-14, 0.0, 0.0], rtol=1e-12, atol=0)


def test_angular_velocity_of_a_constant_spin_is_that_spin() -> None:
    rate = np.array([0.3, -0.8, 0.5])  # rad/s, world frame
    dt = 0.02
    t = np.arange(30) * dt
    start = Rotation.from_rotvec([0.2, 0.1, -0.4])
    q = xyzw_to_wxyz((Rotation.from_rotvec(rate * t[:, None]) * start).as_quat())
    w = angular_velocity_world(sign_continuous(q), dt)
    np.testing.assert_allclose(w, np.tile(rate, (30, 1)), rtol=0, atol=1e-9)
    assert np.array_equal(angular_velocity_world(q[:1], dt), np.zeros((1, 3)))


def test_sign_continuous_undoes_flips_along_time_only() -> None:
    q = np.array([yaw_quat_wxyz(0.1 * k) for k in range(8)])
    flipped = q * np.array([1, -1, -1, 1, -1, 1, 1, -1])[:, None]
    np.testing.assert_array_equal(sign_continuous(flipped), q)
    bodies = np.stack([flipped, -flipped])  # (B, T, 4): each body's first sign is kept
    np.testing.assert_array_equal(sign_continuous(bodies), np.stack([q, -q]))


def test_slerp_wxyz_matches_scipy_pair_by_pair() -> None:
    q0, q1 = _random_wxyz(40, 5), _random_wxyz(40, 6)
    alpha = np.random.default_rng(7).uniform(size=40)
    expected = np.array([
        Slerp([0.0, 1.0], Rotation.from_quat(np.stack([a, b])[:, [1, 2, 3, 0]]))(u).as_quat()
        for a, b, u in zip(q0, q1, alpha)])
    out = slerp_wxyz(q0, -q1, alpha)  # the sign of an end does not choose the long arc
    _same_rotation(out, xyzw_to_wxyz(expected), 1e-12)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), 1.0, rtol=0, atol=1e-15)
    same = slerp_wxyz(q0, q0, alpha)
    np.testing.assert_allclose(same, q0, rtol=0, atol=1e-15)


def test_matrix_to_quat_round_trips_single_and_batched() -> None:
    q = _random_wxyz(24, 8)
    q = np.where(q[:, :1] < 0.0, -q, q)  # the converter returns w >= 0
    batch = matrix_to_quat_wxyz(quat_wxyz_to_matrix(q).reshape(4, 6, 3, 3))
    assert batch.shape == (4, 6, 4)
    np.testing.assert_allclose(batch.reshape(24, 4), q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(batch[1, 2], matrix_to_quat_wxyz(quat_wxyz_to_matrix(q[8])))
    half_turn = np.diag([1.0, -1.0, -1.0])  # trace -1: the branch without w
    _same_rotation(matrix_to_quat_wxyz(half_turn), np.array([0.0, 1.0, 0.0, 0.0]), 1e-15)


def test_tilt_from_vertical_of_known_rotations() -> None:
    pitch = xyzw_to_wxyz(Rotation.from_euler("y", [[0.0], [0.3], [-1.2], [np.pi]]).as_quat())
    np.testing.assert_allclose(tilt_from_vertical_rad(pitch), [0.0, 0.3, 1.2, np.pi], rtol=0, atol=1e-7)
    assert tilt_from_vertical_rad(yaw_quat_wxyz(2.0)) == pytest.approx(0.0, abs=1e-7)
    # Unnormalised input is a rotation too.
    assert tilt_from_vertical_rad(3.0 * pitch[1]) == pytest.approx(0.3, abs=1e-12)
