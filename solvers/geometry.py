"""Small planar geometry shared by the IK and the simulation (m, world floor plane)."""
from __future__ import annotations

import numpy as np


def convex_hull_2d(points: np.ndarray) -> np.ndarray:
    """(K,2) vertices of the convex hull of (N,2) points, counter-clockwise (Andrew's monotone
    chain; a few feet corners do not justify scipy.spatial's import time)."""
    pts = np.unique(np.asarray(points, float).reshape(-1, 2), axis=0)
    if len(pts) < 3:
        return pts

    def cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
        return float((a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]))

    lower: list[np.ndarray] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[np.ndarray] = []
    for p in pts[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def signed_distance_inside(polygon: np.ndarray, point: np.ndarray) -> float:
    """Distance (m) from a point to a convex polygon's boundary: > 0 inside, < 0 outside (then the
    distance to the nearest edge). Either vertex order."""
    poly = np.asarray(polygon, float)
    p = np.asarray(point, float).reshape(2)
    a = poly
    b = np.roll(poly, -1, axis=0)
    edge = b - a
    area = 0.5 * float(np.sum(a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]))
    rel = p - a
    # Positive on the inner side of every edge, whichever way the vertices run.
    side = np.sign(area) * (edge[:, 0] * rel[:, 1] - edge[:, 1] * rel[:, 0])
    t = np.clip(np.sum(rel * edge, axis=1) / np.sum(edge * edge, axis=1), 0.0, 1.0)
    nearest = float(np.min(np.linalg.norm(rel - t[:, None] * edge, axis=1)))
    return nearest if np.all(side >= 0) else -nearest
