"""The Newton loop of the solvers: ``y <- y - J(y)^-1 F(y)`` on a numpy callable, with a residual-norm test.

One plain iteration for every solver that needs no damping (a harmonic-balance orbit, Eq. (13) of
the paper; a first orbit of the start ladder; the numpy corrector of a continuation step): the
problem is a callable ``fun(y) -> (F, J, norm)`` of numpy arrays, so the loop knows nothing of
the model or of CasADi.
"""

from __future__ import annotations

import numpy as np

__all__ = ["newton_solve"]


def newton_solve(
    fun,
    y0: np.ndarray,
    *,
    tol: float,
    max_iter: int = 25,
    step_tol: float = 1e-13,
):
    """Newton iteration ``y <- y - J(y)^-1 F(y)`` (Eq. 13) with a residual-norm test.

    ``fun(y) -> (F, J, norm)``.  Returns ``(y, norm, iterations, converged, J)``
    with J the Jacobian evaluated at the returned y.
    Converged means ``norm <= tol``; a step that increases the norm by more than
    a factor 1e3 or produces non-finite numbers stops the iteration.
    """
    y = np.array(y0, dtype=float)
    F, J, nrm = fun(y)
    it = 0
    while nrm > tol and it < max_iter:
        try:
            dy = np.linalg.solve(J, F)
        except np.linalg.LinAlgError:
            return y, nrm, it, False, J
        if not np.all(np.isfinite(dy)):
            return y, nrm, it, False, J
        y = y - dy
        it += 1
        F, J, nrm_new = fun(y)
        if not np.isfinite(nrm_new) or nrm_new > 1e3 * max(nrm, tol):
            return y, nrm_new, it, False, J
        nrm = nrm_new
        if np.max(np.abs(dy)) < step_tol * (1 + np.max(np.abs(y))) and nrm > tol:
            break
    return y, nrm, it, bool(nrm <= tol), J
