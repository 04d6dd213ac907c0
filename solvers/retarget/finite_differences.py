"""Finite differences on the COM plan's uniform clock (``dt`` s between samples).

The plan's QPs (solvers.retarget.com_plan's height path, solvers.retarget.com_axis_qp's horizontal
axes) and its cart-table ZMP measure are built from the same operators, so that the ZMP the plan
bounds is the ZMP it reports. Each comes in the form its user needs: dense matrices for placo's
rows, bands whose Gram products are summed band by band for the fast path's normal equations, and
matrix-free applications to a path.
"""
from __future__ import annotations

import numpy as np


def difference(n: int, order: int) -> np.ndarray:
    """(n - order, n) forward difference of ``order``, per sample (not over ``dt``)."""
    return np.diff(np.eye(n), order, axis=0)


def first_derivative(n: int, dt: float) -> np.ndarray:
    """(n,n) central first difference; zero rows at the ends (the plan is at rest there)."""
    d1 = np.zeros((n, n))
    for i in range(1, n - 1):
        d1[i, i - 1], d1[i, i + 1] = -0.5, 0.5
    return d1 / dt


def second_derivative(n: int, dt: float) -> np.ndarray:
    """(n,n) central second difference; one-sided rows at the ends (the plan is at rest there)."""
    d2 = np.zeros((n, n))
    for i in range(1, n - 1):
        d2[i, i - 1:i + 2] = (1.0, -2.0, 1.0)
    return d2 / dt**2


def banded_gram(coeffs: np.ndarray, first_col: np.ndarray, n: int) -> np.ndarray:
    """(n,n) ``B^T B`` of a banded B whose row r holds ``coeffs[r, a]`` at column ``first_col[r] + a``.

    Summed band by band: the dense product costs O(n^3) and, on a loaded machine, waits on the BLAS
    thread pool for longer than the whole plan takes otherwise.
    """
    out = np.zeros((n, n))
    width = coeffs.shape[1]
    for a in range(width):
        for b in range(width):
            out[first_col + a, first_col + b] += coeffs[:, a] * coeffs[:, b]
    return out


def banded_transpose_times(coeffs: np.ndarray, first_col: np.ndarray, n: int, v: np.ndarray) -> np.ndarray:
    """(n,) ``B^T v`` of the banded B of :func:`banded_gram`."""
    out = np.zeros(n)
    for a in range(coeffs.shape[1]):
        out[first_col + a] += coeffs[:, a] * v
    return out


def jerk_band(n: int, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Band of the third difference over ``dt**3`` (rows as :func:`difference` (n, 3))."""
    row = np.array([-1.0, 3.0, -3.0, 1.0]) / dt**3
    return np.tile(row, (n - 3, 1)), np.arange(n - 3)


def second_difference_of(x: np.ndarray, dt: float) -> np.ndarray:
    """``second_derivative(n, dt) @ x`` without the dense matrix."""
    out = np.zeros_like(x, dtype=float)
    out[1:-1] = (x[:-2] - 2.0 * x[1:-1] + x[2:]) / dt**2
    return out


def first_difference_of(x: np.ndarray, dt: float) -> np.ndarray:
    """``first_derivative(n, dt) @ x`` without the dense matrix."""
    out = np.zeros_like(x, dtype=float)
    out[1:-1] = 0.5 * (x[2:] - x[:-2]) / dt
    return out


def rest_rows(n: int, pinned: set[int]) -> list[tuple[int, int]]:
    """At rest at both ends: the first and last three samples equal; a pair that is pinned already
    needs no equation."""
    return [(i, j) for i, j in ((0, 1), (1, 2), (n - 1, n - 2), (n - 2, n - 3))
            if not (i in pinned and j in pinned)]


__all__ = ["difference", "first_derivative", "second_derivative", "banded_gram", "banded_transpose_times",
           "jerk_band", "second_difference_of", "first_difference_of", "rest_rows"]
