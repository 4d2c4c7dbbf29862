"""The bordered system of one pseudo-arclength continuation run.

:class:`ContinuationProblem` holds y = [U; lambda] of a run in the mesh frequency or a model
parameter, evaluates S(U, lambda) and [J_U, J_lambda], and corrects a predictor on the plane
normal to the tangent (``correct``: Newton with the bordered matrix written in place and solved
by LAPACK through :func:`solve`, or the compiled corrector; ``correct_damped``: the line-search
rescue in numpy); ``tangent`` gives the unit tangent.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ParameterError
from ..lapack import lapack_routine
from ..model.system import MechanicalSystem, theta_index
from ..newton import newton_solve
from .harmonic_balance import HarmonicBalanceFunctions, residual_norm

__all__ = ["ContinuationProblem", "solve"]


class ContinuationProblem:
    """The bordered system of one continuation run, in numpy."""

    def __init__(self, system: MechanicalSystem, fns: HarmonicBalanceFunctions, parameter: str,
                 theta: np.ndarray, mesh_frequency: float | None):
        self.system = system
        self.fns = fns
        self.n = fns.n_unknowns
        self.theta = np.array(theta, dtype=float)
        self.scale = system.forcing_scale
        if parameter == "mesh_frequency":
            self.index = None
        else:
            self.index = theta_index(system, parameter)
            if mesh_frequency is None:
                raise ParameterError("mesh_frequency is required when continuing in a model parameter")
        self.parameter = parameter
        self.fixed_mesh_frequency = mesh_frequency
        # continuation in Lambda: residual and Jacobian written straight into the bordered matrix
        self.ev = fns.bordered() if self.index is None else None

    def split(self, y):
        u, lam = y[: self.n], float(y[self.n])
        if self.index is None:
            return u, lam, self.theta
        th = self.theta.copy()
        th[self.index] = lam
        return u, self.fixed_mesh_frequency, th

    def mesh_frequency(self, y) -> float:
        return float(y[self.n]) if self.index is None else float(self.fixed_mesh_frequency)

    def evaluate(self, y):
        u, lam, th = self.split(y)
        r, ju, jl = self.fns.evaluate(u, lam, th)
        if self.index is not None:
            e = np.zeros_like(th)
            e[self.index] = 1.0
            jl = np.array(self.fns.jacobian_theta(u, lam, th, e)).ravel()
        return r, np.hstack([ju, jl[:, None]])

    def tangent(self, y, t_prev, J=None):
        """Unit tangent at y, oriented like t_prev.

        ``J``: [J_U, J_lambda] at y if already known, or the bordered matrix that
        :meth:`correct` returned (then it is overwritten).
        """
        n = self.n
        if J is None:
            _, J = self.evaluate(y)
        if J.shape[0] == n + 1:
            M = J
            M[n] = t_prev
        else:
            M = np.vstack([J[:n], t_prev[None, :]])
        rhs = np.zeros(n + 1)
        rhs[-1] = 1.0
        t = solve(M, rhs)
        if t is None:  # as np.linalg.solve would
            raise np.linalg.LinAlgError("singular bordered matrix")
        return t / math.sqrt(float(t @ t))

    def correct(self, y_pred, t, *, tol, max_iter, step_tol=1e-13):
        """Newton on the bordered system from y_pred; ``(y, norm, iterations, converged, M)``.

        The iteration of :func:`~gear_casadi.newton.newton_solve` (same tests, same
        iterates), with the Jacobian written into one preallocated column-major matrix and
        solved in place by LAPACK.  M is the bordered matrix [J_U, J_lambda; t] at the returned
        y (a copy, for :meth:`tangent`).
        """
        if self.ev is None:
            def fun(y):
                r, J = self.evaluate(y)
                F = np.concatenate([r, [t @ (y - y_pred)]])
                return F, np.vstack([J, t[None, :]]), residual_norm(r, self.scale)

            return newton_solve(fun, y_pred, tol=tol, max_iter=max_iter, step_tol=step_tol)
        ev, n, theta = self.ev, self.n, self.theta
        M, F = ev.matrix, ev.rhs
        native = getattr(ev, "correct", None)
        if native is not None:
            # the same iteration in one call of the compiled library (no Python per step)
            got = native(y_pred, t, theta, tol=tol, max_iter=max_iter, step_tol=step_tol,
                         norm_scale=math.sqrt(n) * self.scale)
            if got is not None:
                y, nrm, it, ok = got
                return y, nrm, it, ok, (M.copy(order="F") if ok else None)
        into = ev.into
        norm_scale = math.sqrt(n) * self.scale
        t_pred = float(t @ y_pred)

        def evaluate(y):
            r = into(y[:n], y[n], theta)
            M[n] = t
            F[n] = float(t @ y) - t_pred
            return math.sqrt(float(r @ r)) / norm_scale

        y = np.array(y_pred, dtype=float)
        nrm = evaluate(y)
        it = 0
        root_n1 = math.sqrt(n + 1)
        while nrm > tol and it < max_iter:
            dy = solve(M, F)  # M and F are overwritten; evaluate() fills them again
            dd = float(dy @ dy) if dy is not None else math.nan
            if not math.isfinite(dd):
                return y, nrm, it, False, None
            y = y - dy
            dy = dy.copy()  # a view of F, which the next evaluation overwrites
            it += 1
            nrm_new = evaluate(y)
            if not math.isfinite(nrm_new) or nrm_new > 1e3 * max(nrm, tol):
                return y, nrm_new, it, False, None
            nrm = nrm_new
            # stagnation above the tolerance: max|dy| < step_tol (1 + max|y|); the 2-norms
            # bound both sides (max|dy| >= |dy|/sqrt(n+1), max|y| <= |y|), so the exact test
            # is needed only when that bound does not already rule it out
            if nrm > tol and math.sqrt(dd) / root_n1 < step_tol * (1 + math.sqrt(float(y @ y))):
                if np.max(np.abs(dy)) < step_tol * (1 + np.max(np.abs(y))):
                    break
        ok = bool(nrm <= tol)
        return y, nrm, it, ok, (M.copy(order="F") if ok else None)

    def correct_damped(self, y_pred, t, *, tol, max_iter=40):
        """Newton on the bordered system from y_pred with a backtracking line search.

        ``(y, norm, iterations, converged, M)`` as :meth:`correct`.  Where a time sample sits on a
        backlash edge the residual is only piecewise smooth and the full Newton step can cycle
        between two pieces without converging; halving the step until the merit
        ``norm^2 + (t . (y - y_pred))^2`` decreases (Armijo) stops the cycling.  Always in
        numpy, through :meth:`evaluate`: the rescue of a step that the plain corrector failed.
        """
        def fun(y):
            r, J = self.evaluate(y)
            nrm = residual_norm(r, self.scale)
            g = float(t @ (y - y_pred))
            return np.concatenate([r, [g]]), np.vstack([J, t[None, :]]), nrm, nrm * nrm + g * g

        y = np.array(y_pred, dtype=float)
        F, M, nrm, phi = fun(y)
        it = 0
        while nrm > tol and it < max_iter:
            dy = solve(M.copy(order="F"), F.copy())
            if dy is None or not np.all(np.isfinite(dy)):
                return y, nrm, it, False, None
            it += 1
            lam = 1.0
            while True:
                y_try = y - lam * dy
                got = fun(y_try)
                if math.isfinite(got[3]) and got[3] <= (1.0 - 1e-4 * lam) * phi:
                    break
                lam *= 0.5
                if lam < 1.0 / 1024:
                    return y, nrm, it, False, None
            y, (F, M, nrm, phi) = y_try, got
        ok = bool(nrm <= tol)
        return y, nrm, it, ok, (np.asfortranarray(M) if ok else None)


def solve(M: np.ndarray, b: np.ndarray):
    """x with M x = b by LU (LAPACK dgesv, in place when M is column-major); None if singular.

    M and b may be overwritten.  scipy's LAPACK wrapper is used when scipy is installed (it
    solves a column-major M without copying), else numpy's.
    """
    dgesv = lapack_routine("dgesv")
    if dgesv is not None:
        _, _, x, info = dgesv(M, b, overwrite_a=1, overwrite_b=1)
        return x if info == 0 else None
    try:
        return np.linalg.solve(M, b)
    except np.linalg.LinAlgError:
        return None
