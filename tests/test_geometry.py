"""Planar geometry helpers."""
from __future__ import annotations

import numpy as np

from solvers.geometry import convex_hull_2d


def _area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_hull_of_two_feet_is_their_outline_counter_clockwise():
    corners = np.array([[0.12, 0.15], [0.12, 0.05], [-0.12, 0.05], [-0.12, 0.15],
                        [0.12, -0.05], [0.12, -0.15], [-0.12, -0.15], [-0.12, -0.05]])
    hull = convex_hull_2d(corners)
    assert len(hull) == 4
    assert _area(hull) > 0  # counter-clockwise
    assert np.isclose(_area(hull), 0.24 * 0.30)


def test_hull_keeps_every_extreme_point_and_drops_inner_ones():
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(50, 2))
    hull = convex_hull_2d(pts)
    # Every point lies inside or on the hull (all edge cross products >= 0).
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        edge = b - a
        assert np.all(edge[0] * (pts[:, 1] - a[1]) - edge[1] * (pts[:, 0] - a[0]) >= -1e-12)
    assert 3 <= len(hull) < 50
