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


def _rise_into_the_ceiling(n: int = 300, dt: float = 0.01) -> tuple[np.ndarray, float]:
    """A height that is still rising at 0.4 m/s as it crosses the robot's straight-leg height
    (s4_STS1's rises on the CB cross it at 0.25-0.4 m/s)."""
    t = np.arange(n) * dt
    return 0.45 + 0.4 * np.clip(t - 1.0, 0.0, None), dt


@pytest.mark.parametrize("pinned", [{0: 0.45}, {i: 0.45 for i in range(100)}])
def test_the_height_brakes_into_the_straight_leg_height_with_the_feet_loaded(pinned):
    """Clipped at z_max, such a rise stops dead: the feet would have to pull on the floor (on
    s4_STS1 rise 3 the CB's plan asked z'' = -12 m/s^2, and the robot left the floor for 40 ms). The height path reaches z_max no faster than the feet, carrying
    ``min_feet_load_share`` of the weight, can brake it."""
    from solvers.retarget.com_plan import height_path

    z_ref, dt = _rise_into_the_ceiling()
    z_max, seat_off = 0.75, 100
    settings = ComPlanSettings()
    z = height_path(z_ref, dt, z_max, settings, pinned, seat_off=seat_off)
    acc = fd.second_difference_of(z, dt)[seat_off:-1]
    assert acc.min() >= -(1.0 - settings.min_feet_load_share) * GRAVITY_M_S2 - 1e-6
    assert z.max() <= z_max + 1e-9
    assert np.all(np.diff(z[seat_off - 1:]) >= -1e-9)
    assert z[-1] == pytest.approx(z_max, abs=2e-3)  # it still gets there
    for i, zi in pinned.items():
        assert z[i] == pytest.approx(zi, abs=1e-9)
    # The unbounded fit clipped at z_max (what the planner did before) stops dead.
    clipped = height_path(z_ref, dt, z_max, settings, pinned, seat_off=None)
    assert fd.second_difference_of(clipped, dt)[seat_off:-1].min() < \
        -(1.0 - settings.min_feet_load_share) * GRAVITY_M_S2


def test_a_height_that_meets_the_straight_leg_height_gently_is_left_as_the_fit_makes_it():
    """Only a stop harder than the feet can brake bounds the fit: a rise slow enough at z_max is
    the clipped fit, the plan the planner made before the braking bound existed."""
    from solvers.retarget.com_plan import height_path

    dt = 0.01
    t = np.arange(300) * dt
    slow = 0.45 + 0.03 * (1.0 + np.tanh((t - 1.8) / 0.3)) / 2  # meets z_max at 5 cm/s, smoothly
    z_max, seat_off, settings = 0.47, 100, ComPlanSettings()
    from solvers.retarget.com_plan import _rising_height_qp

    bounded = height_path(slow, dt, z_max, settings, {0: 0.45}, seat_off=seat_off)
    # The fit rings a few um below itself past the kink of the clipped reference, so it is the
    # rising fit (no sink after seat-off), clipped.
    rising = np.minimum(_rising_height_qp(np.minimum(slow, z_max), settings.height_jerk_weight, {0: 0.45},
                                          seat_off, dt), z_max)
    assert fd.second_difference_of(rising, dt)[seat_off:-1].min() > \
        -(1.0 - settings.min_feet_load_share) * GRAVITY_M_S2
    np.testing.assert_array_equal(bounded, rising)
