"""The small numpy least squares that replaces scipy.optimize in the mass fit and the chair re-pose."""
from __future__ import annotations

import numpy as np
import pytest

from solvers.least_squares import bounded_least_squares


def _linear(a: np.ndarray, b: np.ndarray):
    return lambda x: (a @ x - b, a)


def test_unbounded_linear_problem_reaches_the_normal_equations_solution():
    rng = np.random.default_rng(3)
    a = rng.normal(size=(40, 5))
    b = rng.normal(size=40)
    x = bounded_least_squares(_linear(a, b), np.zeros(5), np.full(5, -np.inf), np.full(5, np.inf))
    assert np.allclose(x, np.linalg.lstsq(a, b, rcond=None)[0], atol=1e-9)


def test_a_bound_that_cuts_the_minimum_holds_and_the_rest_is_optimal_given_it():
    # min (x0 - 2)^2 + (x1 - x0)^2 with x0 <= 1: x0 sits on the bound and x1 follows it.
    def fun(x):
        return np.array([x[0] - 2.0, x[1] - x[0]]), np.array([[1.0, 0.0], [-1.0, 1.0]])

    x = bounded_least_squares(fun, np.zeros(2), np.array([-5.0, -5.0]), np.array([1.0, 5.0]))
    assert x == pytest.approx([1.0, 1.0], abs=1e-9)


def test_nonlinear_problem_converges_from_a_distant_start():
    # Rosenbrock as residuals: the minimum is (1, 1), reached through a curved valley.
    def fun(x):
        r = np.array([10.0 * (x[1] - x[0] ** 2), 1.0 - x[0]])
        jac = np.array([[-20.0 * x[0], 10.0], [-1.0, 0.0]])
        return r, jac

    x = bounded_least_squares(fun, np.array([-1.2, 1.0]), np.full(2, -10.0), np.full(2, 10.0))
    assert x == pytest.approx([1.0, 1.0], abs=1e-8)


def test_start_outside_the_box_is_clipped_into_it():
    a = np.eye(2)
    b = np.array([3.0, -3.0])
    x = bounded_least_squares(_linear(a, b), np.array([10.0, 10.0]), np.array([-1.0, -1.0]), np.array([1.0, 1.0]))
    assert x == pytest.approx([1.0, -1.0])


def test_non_finite_residuals_at_the_start_are_refused():
    def fun(x):
        return np.array([np.nan, x[0]]), np.ones((2, 1))

    with pytest.raises(ValueError, match="not finite"):
        bounded_least_squares(fun, np.zeros(1), np.array([-1.0]), np.array([1.0]))
