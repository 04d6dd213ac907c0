"""Small nonlinear least squares in numpy: a few variables, box bounds, a Jacobian from the caller.

scipy.optimize costs about 0.3 s to import at every command start, and its trust-region solver runs
an SVD per iteration that, on a loaded machine, waits on the BLAS thread pool longer than the
whole fit takes here. The problems the project solves (a dozen mass factors, four leg joints) are
small enough for damped Gauss-Newton on the normal equations.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

ResidualAndJacobian = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]

# Relative step below which the iteration has converged: far below any digit a result reports.
LSQ_STEP_TOLERANCE = 1e-10
LSQ_MAX_ITERATIONS = 200


def bounded_least_squares(residual_and_jacobian: ResidualAndJacobian, x0: np.ndarray, lo: np.ndarray,
                          hi: np.ndarray, max_iterations: int = LSQ_MAX_ITERATIONS) -> np.ndarray:
    """Minimise ``|r(x)|^2`` for ``lo <= x <= hi`` by Levenberg-Marquardt on the free variables.

    ``residual_and_jacobian(x)`` returns ``r`` (N,) and its Jacobian (N,V). A variable at a bound
    whose gradient points out of the box is held there for the step; the others take the damped
    Gauss-Newton step, clipped into the box; a step that does not lower the cost is retried with
    more damping. Raises ValueError when the start point gives non-finite residuals, as scipy does.
    For a few variables the normal equations are small, and einsum keeps the products off the BLAS
    thread pool, whose start-up dominates at this size on a busy machine.
    """
    x = np.clip(np.asarray(x0, float), lo, hi)
    r, jac = residual_and_jacobian(x)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(jac))):
        raise ValueError("the residuals or their Jacobian are not finite at the start point")
    cost = float(r @ r)
    damping = 1e-3
    for _ in range(max_iterations):
        grad = np.einsum("kv,k->v", jac, r)
        hess = np.einsum("kv,kw->vw", jac, jac)
        free = ~(((x <= lo) & (grad > 0)) | ((x >= hi) & (grad < 0)))
        if not free.any():
            return x
        h = hess[np.ix_(free, free)]
        diag = np.maximum(np.diag(h), 1e-12 * max(float(np.max(np.diag(h))), 1e-300))
        while True:
            step = np.zeros_like(x)
            step[free] = np.linalg.solve(h + damping * np.diag(diag), -grad[free])
            x_new = np.clip(x + step, lo, hi)
            r_new, jac_new = residual_and_jacobian(x_new)
            cost_new = float(r_new @ r_new)
            if cost_new < cost:
                break
            damping *= 4.0
            if damping > 1e16:  # no step lowers the cost: x is the minimum to rounding
                return x
        moved = np.max(np.abs(x_new - x) / (1.0 + np.abs(x)))
        x, r, jac, cost = x_new, r_new, jac_new, cost_new
        damping = max(damping / 3.0, 1e-12)
        if moved < LSQ_STEP_TOLERANCE:
            return x
    return x


__all__ = ["bounded_least_squares", "LSQ_STEP_TOLERANCE"]
