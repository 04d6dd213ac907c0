"""The COM plan's axis QP (solvers.retarget.com_axis_qp): the banded fast path is the QP's optimum, and
binding bounds still hold."""
from __future__ import annotations

import numpy as np
import pytest

from solvers.constants import GRAVITY_M_S2
from solvers.retarget import com_axis_qp as axis_qp
from solvers.retarget import finite_differences as fd
from solvers.retarget.com_plan import ComPlanSettings


def _rise(n: int = 200, dt: float = 0.01):
    t = np.arange(n) * dt
    s = 0.5 * (1.0 + np.tanh((t - 1.0) / 0.2))
    ref = -0.10 + 0.16 * s
    height = 0.60 + 0.28 * s
    return ref, height, dt


def _zmp_and_capture(x: np.ndarray, h: np.ndarray, dt: float, after: np.ndarray) -> np.ndarray:
    n = len(x)
    d2 = fd.second_derivative(n, dt)
    zmp = x - h / (d2 @ h + GRAVITY_M_S2) * (d2 @ x)
    capture = x + (fd.first_derivative(n, dt) @ x) / np.sqrt(GRAVITY_M_S2 / h)
    return np.concatenate([zmp[after], capture[after]])


def test_banded_gram_equals_the_dense_product():
    rng = np.random.default_rng(1)
    n = 30
    band = rng.normal(size=(n - 2, 3))
    first = np.arange(n - 2)
    dense = np.zeros((n - 2, n))
    for r, c in enumerate(first):
        dense[r, c:c + 3] = band[r]
    assert np.allclose(fd.banded_gram(band, first, n), dense.T @ dense, rtol=0, atol=1e-12)
    jerk = fd.difference(n, 3) / 0.01**3
    assert np.allclose(fd.banded_gram(*fd.jerk_band(n, 0.01), n), jerk.T @ jerk, rtol=1e-12, atol=0)


@pytest.mark.parametrize("pinned", [1, 60])
def test_fast_path_is_the_qp_optimum_when_the_bounds_do_not_bind(pinned):
    ref, h, dt = _rise()
    settings = ComPlanSettings()
    fixed = {i: float(ref[i]) for i in range(pinned)}
    seat_off = max(80, pinned)
    x = axis_qp.solve_axis(ref, h, dt, -0.2, 0.3, 0.05, seat_off, settings, fixed, hard=True)
    eq = axis_qp._axis_equalities(len(ref), seat_off, fixed)
    qp = axis_qp._solve_axis_qp(ref, h, dt, -0.2, 0.3, 0.05, seat_off, settings, eq)
    assert np.max(np.abs(x - qp)) < 1e-8
    assert all(x[i] == pytest.approx(v, abs=1e-12) for i, v in fixed.items())


def test_bounds_that_bind_are_held_by_the_qp(monkeypatch):
    ref, h, dt = _rise()
    settings = ComPlanSettings()
    seat_off = 80
    after = np.arange(seat_off, len(ref))
    qp_calls = []
    qp = axis_qp._solve_axis_qp
    monkeypatch.setattr(axis_qp, "_solve_axis_qp", lambda *a: qp_calls.append(a) or qp(*a))
    # A box so narrow around the centre that the costs' optimum leaves it.
    lo, hi = 0.045, 0.055
    x = axis_qp.solve_axis(ref, h, dt, lo, hi, 0.05, seat_off, settings, {0: float(ref[0])}, hard=True)
    assert len(qp_calls) == 1
    values = _zmp_and_capture(x, h, dt, after)
    assert values.min() >= lo - 1e-6 and values.max() <= hi + 1e-6
