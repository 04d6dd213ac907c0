"""slerp_matrices against scipy's Slerp, which the pelvis target used before."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from solvers.quat import slerp_matrices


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
