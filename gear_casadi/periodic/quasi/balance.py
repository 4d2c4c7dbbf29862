"""Quasi-periodic harmonic balance: the torus of a second-order system by AFT on a hypertime grid.

For ``p'' = f(p, p', theta1, theta2; params)`` with theta_i = w_i t the torus ``P(theta1, theta2)``
satisfies ``(w . d/dtheta)^2 P = f(P, (w . d/dtheta) P, theta)``.  With P a series on a
:class:`~gear_casadi.periodic.quasi.harmonics.HarmonicSet` (coefficients C, one row per
coordinate) the Fourier-Galerkin residual is

    R(C) = C D^2 - f(E C^T, E (C D)^T, theta) projected back (A),

D the derivative matrix of the set at (w1, w2), E and A the synthesis and analysis matrices of a
:class:`~gear_casadi.periodic.quasi.harmonics.HypertimeGrid` (the alternating frequency-time
scheme in two dimensions: evaluate at the N1 x N2 phases, project back).  ``f`` is a CasADi
Function, evaluated at every phase by ``map``; the Jacobian of R is CasADi's AD.  Newton solves
R = 0 for given base frequencies.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...errors import ConvergenceError, ParameterError
from .harmonics import HarmonicSet, HypertimeGrid

__all__ = ["QuasiPeriodicBalance", "Torus"]


@dataclass(frozen=True)
class Torus:
    """A quasi-periodic solution: base frequencies, the series on its harmonic set, and how Newton ended.

    coefficients : (n_dof, size) in the order of ``harmonic_set`` (see its docstring).
    """

    base_frequencies: tuple[float, float]
    harmonic_set: HarmonicSet
    coefficients: np.ndarray
    residual_norm: float
    iterations: int

    def amplitude(self, coordinate: int, k1: int, k2: int) -> complex:
        """X with ``p_coordinate = Re(X exp(i (k1 w1 + k2 w2) t))`` for the pair (k1, k2)."""
        return self.harmonic_set.complex_amplitude(self.coefficients[coordinate], k1, k2)

    @property
    def mean(self) -> np.ndarray:
        return self.coefficients[:, 0].copy()

    @property
    def rms(self) -> np.ndarray:
        """Eq. (14a) generalised to the torus: sqrt(sum of the squared amplitudes of every pair), mean excluded."""
        return np.sqrt(np.sum(self.coefficients[:, 1:] ** 2, axis=1))


class QuasiPeriodicBalance:
    """The residual R(C; w1, w2, params) of a second-order system on a harmonic set, with its Jacobian.

    ``acceleration`` is a casadi.Function ``(p[n], v[n], theta1, theta2, params[m]) -> a[n]``.
    """

    def __init__(self, acceleration: ca.Function, n_dof: int, harmonic_set: HarmonicSet,
                 grid: HypertimeGrid | None = None):
        if not isinstance(acceleration, ca.Function) or acceleration.n_in() != 5:
            raise ParameterError("acceleration: expected a casadi.Function (p, v, theta1, theta2, params) -> a")
        self.n_dof = int(n_dof)
        self.harmonic_set = harmonic_set
        self.grid = grid or HypertimeGrid.for_set(harmonic_set)
        self.n_params = int(acceleration.size1_in(4))
        E = self.grid.synthesis(harmonic_set)
        A = self.grid.analysis(harmonic_set)
        n, S, Q = self.n_dof, harmonic_set.size, self.grid.samples
        t1, t2 = self.grid.phases()

        C = ca.SX.sym("C", n * S)
        w = ca.SX.sym("w", 2)
        par = ca.SX.sym("params", self.n_params)
        Cm = ca.reshape(C, S, n)                  # column j: coordinate j's series (coordinate-major flat vector)
        D = ca.SX.zeros(S, S)                     # the derivative matrix, symbolic in w
        for m, (k1, k2) in enumerate(harmonic_set.pairs):
            i = 1 + 2 * m
            wk = k1 * w[0] + k2 * w[1]
            D[i, i + 1] = wk                      # acting on a column: a' = w b, b' = -w a
            D[i + 1, i] = -wk
        V = ca.mtimes(D, Cm)                       # velocity series, (S, n)
        Acc = ca.mtimes(D, V)                      # acceleration series
        P_t = ca.mtimes(ca.DM(E), Cm)              # (Q, n) samples
        V_t = ca.mtimes(ca.DM(E), V)
        f = acceleration.map(Q)
        F_t = f(P_t.T, V_t.T, ca.DM(t1).T, ca.DM(t2).T, ca.repmat(par, 1, Q))   # (n, Q)
        F = ca.mtimes(ca.DM(A), F_t.T)              # (S, n)
        R = ca.reshape(Acc - F, n * S, 1)
        self._residual = ca.Function("qp_residual", [C, w, par], [R])
        self._jacobian = ca.Function("qp_jacobian", [C, w, par], [R, ca.jacobian(R, C)])

    @property
    def size(self) -> int:
        return self.n_dof * self.harmonic_set.size

    def residual(self, coefficients, base_frequencies, params=()) -> np.ndarray:
        """R (n_dof, size) at the coefficients (n_dof, size)."""
        C = self._flat(coefficients)
        r = self._residual(C, np.asarray(base_frequencies, float), self._params(params))
        return np.asarray(r).reshape(self.n_dof, -1)

    def solve(self, base_frequencies, params=(), *, initial_coefficients=None, tol: float = 1e-10,
              max_iter: int = 30) -> Torus:
        """The torus at these base frequencies by Newton from ``initial_coefficients`` (default zeros).

        Converged when the RMS of the residual is below ``tol``.  Raises ConvergenceError
        naming the residual reached otherwise.
        """
        w = np.asarray(base_frequencies, dtype=float)
        if w.shape != (2,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise ParameterError(f"base_frequencies: expected two positive numbers, got {base_frequencies!r}")
        par = self._params(params)
        C = np.zeros(self.size) if initial_coefficients is None else self._flat(initial_coefficients)
        norm = np.inf
        for it in range(max_iter + 1):
            r, J = self._jacobian(C, w, par)
            r = np.asarray(r).ravel()
            norm = float(np.sqrt(np.mean(r ** 2)))
            if norm < tol:
                return Torus((float(w[0]), float(w[1])), self.harmonic_set, C.reshape(self.n_dof, -1).copy(),
                             norm, it)
            if it == max_iter:
                break
            C = C - np.linalg.solve(np.asarray(ca.DM(J)), r)
        raise ConvergenceError(f"quasi-periodic harmonic balance at base frequencies {tuple(w)}: residual {norm:.3g} "
                               f"after {max_iter} Newton iterations (tol {tol:g})")

    def _flat(self, coefficients) -> np.ndarray:
        C = np.asarray(coefficients, dtype=float)
        if C.shape != (self.n_dof, self.harmonic_set.size):
            raise ParameterError(f"coefficients: expected shape {(self.n_dof, self.harmonic_set.size)}, got {C.shape}")
        return C.ravel()

    def _params(self, params) -> np.ndarray:
        p = np.asarray(params, dtype=float).ravel()
        if p.size != self.n_params:
            raise ParameterError(f"params: expected {self.n_params} numbers, got {p.size}")
        return p
