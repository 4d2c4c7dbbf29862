"""The minimally augmented system of a special point: ``F(y) = [S; g]`` in y = [U, Lambda, p, extra].

``S`` is the harmonic-balance residual and ``g`` the bordered test function of a
:class:`~gear_casadi.periodic.codim2.testfunctions.CriticalMatrix`; :class:`AugmentedSystem`
evaluates both with the exact Jacobian, solves them with one added row (Newton) and gives
the tangent of the curve.
"""

from __future__ import annotations

import numpy as np

from ...errors import ParameterError
from ..harmonic_balance import HarmonicBalanceFunctions, residual_norm
from .parameters import ParameterMap
from .testfunctions import CriticalMatrix, null_vectors

__all__ = ["AugmentedSystem"]


class AugmentedSystem:
    """``F(y) = [S; g]`` with its exact Jacobian, y = [U, Lambda, p / p_scale, extra]."""

    def __init__(self, test: CriticalMatrix, pmap: ParameterMap, fns: HarmonicBalanceFunctions, p_scale: float,
                 forcing_scale: float):
        self.test = test
        self.pmap = pmap
        self.fns = fns
        self.n = fns.n_unknowns
        self.ps = float(p_scale)
        self.scale = forcing_scale
        self.width = test.width
        self.n_extra = test.n_extra
        self.size = self.n + 2 + self.n_extra
        self.b = None
        self.c = None
        self._dtheta = None  # (p, dtheta/dp) at the last accepted point

    # y <-> (u, lam, p, e)
    def split(self, y):
        n = self.n
        return y[:n], float(y[n]), float(y[n + 1]) * self.ps, y[n + 2:]

    def p_of(self, y) -> float:
        return float(y[self.n + 1]) * self.ps

    def dtheta(self, p: float) -> np.ndarray:
        if self._dtheta is None:
            self._dtheta = (p, self.pmap.derivative(p))
        return self._dtheta[1]

    def borders(self) -> tuple:
        """The borders and the ``dtheta/dp`` in use (for :meth:`restore` after a trial solve)."""
        return self.b, self.c, self._dtheta

    def restore(self, borders: tuple) -> None:
        """Put back the borders and ``dtheta/dp`` of :meth:`borders`."""
        self.b, self.c, self._dtheta = borders

    def forget_dtheta(self) -> None:
        """Compute ``dtheta/dp`` afresh at the next evaluation (a new start)."""
        self._dtheta = None

    def accept(self, y, v, w):
        """New borders (the null vectors at the accepted point) and dtheta/dp there."""
        self.c = v / np.linalg.norm(v[:, 0])
        self.b = w / np.linalg.norm(w[:, 0])
        p = self.p_of(y)
        self._dtheta = (p, self.pmap.derivative(p))

    def init_borders(self, y):
        u, lam, p, e = self.split(y)
        th = self.pmap.theta(p)
        _, JU, _ = self.fns.evaluate(u, lam, th)
        M = self.test.matrix(u, lam, th, e, JU)
        self.c, self.b = null_vectors(M, self.width)

    def bordered(self, M):
        k = self.width
        m = M.shape[0]
        Bm = np.zeros((m + k, m + k))
        Bm[:m, :m] = M
        Bm[:m, m:] = self.b
        Bm[m:, :m] = self.c.T
        rhs = np.zeros((m + k, k))
        rhs[m:, :] = np.eye(k)
        X = np.linalg.solve(Bm, rhs)
        Y = np.linalg.solve(Bm.T, rhs)
        v, G = X[:m], X[m:]
        w = Y[:m]
        g = G[:, 0]  # k equations (for the complex form the first column holds Re g, Im g)
        return v, w, g

    def evaluate(self, y, *, fixed_dtheta: bool = True):
        """(F, DF, info): F = [S; g] (n + width), DF its Jacobian (n + width) x size."""
        u, lam, p, e = self.split(y)
        th = self.pmap.theta(p)
        S, JU, JL = self.fns.evaluate(u, lam, th)
        dth = self.dtheta(p) * self.ps
        JT = np.array(self.fns.jacobian_theta(u, lam, th, dth)).ravel()
        M = self.test.matrix(u, lam, th, e, JU)
        v, w, g = self.bordered(M)
        n, k = self.n, self.width
        F = np.concatenate([S, g])
        DF = np.zeros((n + k, self.size))
        DF[:n, :n] = JU
        DF[:n, n] = JL
        DF[:n, n + 1] = JT
        for j in range(k):
            gU, gL, gT, gE = self.test.second(u, lam, th, e, v[:, 0], w[:, j], dth)
            DF[n + j, :n] = -gU
            DF[n + j, n] = -gL
            DF[n + j, n + 1] = -gT
            DF[n + j, n + 2:] = -gE
        info = {"S": S, "g": g, "v": v, "w": w, "JU": JU, "M": M, "theta": th}
        return F, DF, info

    def norm(self, F) -> float:
        n = self.n
        return max(residual_norm(F[:n], self.scale), float(np.max(np.abs(F[n:]))))

    def newton(self, y0, row, target, *, tol, max_iter):
        """Newton on ``[F(y); row . y - target] = 0``; returns (y, ok, iterations, info, DF)."""
        y = np.array(y0, dtype=float)
        best = None
        for it in range(max_iter + 1):
            try:
                F, DF, info = self.evaluate(y)
            except (np.linalg.LinAlgError, RuntimeError, ParameterError):
                # singular bordering, or a p the model does not accept (e.g. kappa(t) < 0)
                return y, False, it, None, None
            if not np.all(np.isfinite(F)):
                return y, False, it, None, None
            nrm = self.norm(F)
            if best is None or nrm < best[0]:
                best = (nrm, y.copy(), info, DF)
            if nrm <= tol:
                return y, True, it, info, DF
            if it == max_iter:
                break
            A = np.vstack([DF, row[None, :]])
            rhs = np.concatenate([F, [row @ y - target]])
            try:
                dy = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                return y, False, it, None, None
            if not np.all(np.isfinite(dy)):
                return y, False, it, None, None
            y = y - dy
            if np.max(np.abs(dy)) < 1e-14 * (1 + np.max(np.abs(y))) and nrm < 1e3 * tol:
                return y, True, it, info, DF  # stagnated at rounding level
        return best[1], False, max_iter, best[2], best[3]

    def tangent(self, DF, t_prev):
        A = np.vstack([DF, t_prev[None, :]])
        rhs = np.zeros(self.size)
        rhs[-1] = 1.0
        try:
            t = np.linalg.solve(A, rhs)
        except np.linalg.LinAlgError:  # exactly singular (a corner of the sampled system): least squares
            t = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return t / (np.linalg.norm(t) or 1.0)
