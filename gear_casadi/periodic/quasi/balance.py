"""Quasi-periodic harmonic balance: the torus of a second-order system by AFT on a hypertime grid.

For ``p'' = f(p, p', theta1, theta2; params)`` with theta_i = w_i t the torus ``P(theta1, theta2)``
satisfies ``(w . d/dtheta)^2 P = f(P, (w . d/dtheta) P, theta)``.  With P a series on a
:class:`~gear_casadi.periodic.quasi.harmonics.HarmonicSet` (coefficients C, one row per
coordinate) the Fourier-Galerkin residual is

    R(C) = C D^2 - f(E C^T, E (C D)^T, theta) projected back (A),

D the derivative matrix of the set at (w1, w2), E and A the synthesis and analysis matrices of a
:class:`~gear_casadi.periodic.quasi.harmonics.HypertimeGrid` (the alternating frequency-time
scheme in two dimensions: evaluate at the N1 x N2 phases, project back).  ``f`` is a CasADi
Function, evaluated with its exact partial derivatives (CasADi's AD) at every phase in one mapped
call; the Jacobian of R assembles them with the DFT maps,
``dR_i/dC_j = delta_ij D^2 - A diag(df_i/dp_j) E - A diag(df_i/dv_j) E D``.  Newton solves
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

    def state_at(self, theta1, theta2) -> tuple[np.ndarray, np.ndarray]:
        """(p, v) at the torus phases (theta1, theta2) (arrays of one shape S): each (n_dof, *S).

        v is the time derivative along the flow, (w . d/dtheta) P.
        """
        t1, t2 = np.broadcast_arrays(np.asarray(theta1, float), np.asarray(theta2, float))
        k = np.array(self.harmonic_set.pairs, dtype=float)
        arg = k[:, 0, None] * t1.ravel()[None, :] + k[:, 1, None] * t2.ravel()[None, :]
        cos, sin = np.cos(arg), np.sin(arg)
        a, b = self.coefficients[:, 1::2], self.coefficients[:, 2::2]
        w = self.harmonic_set.frequencies(*self.base_frequencies)
        p = self.coefficients[:, :1] + a @ cos + b @ sin
        v = (b * w) @ cos - (a * w) @ sin
        shape = (self.coefficients.shape[0],) + t1.shape
        return p.reshape(shape), v.reshape(shape)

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
        self.acceleration = acceleration
        self.n_dof = int(n_dof)
        self.harmonic_set = harmonic_set
        self.grid = grid or HypertimeGrid.for_set(harmonic_set)
        self.n_params = int(acceleration.size1_in(4))
        E = self.grid.synthesis(harmonic_set)
        A = self.grid.analysis(harmonic_set)
        n, S, Q = self.n_dof, harmonic_set.size, self.grid.samples
        self._E, self._A = E, A
        self._phases = self.grid.phases()
        # the derivative matrix D(w) = w1 D1 + w2 D2, acting on a series: a' = w b, b' = -w a
        self._D1, self._D2 = (np.zeros((S, S)) for _ in range(2))
        for m, (k1, k2) in enumerate(harmonic_set.pairs):
            i = 1 + 2 * m
            self._D1[i, i + 1], self._D1[i + 1, i] = k1, -k1
            self._D2[i, i + 1], self._D2[i + 1, i] = k2, -k2
        # the non-linearity and its exact partial derivatives (CasADi AD) at every grid phase in one call
        p_ = ca.SX.sym("p", n)
        v_ = ca.SX.sym("v", n)
        t1_, t2_ = ca.SX.sym("theta1"), ca.SX.sym("theta2")
        par_ = ca.SX.sym("params", self.n_params)
        a_ = acceleration(p_, v_, t1_, t2_, par_)
        point = ca.Function("qp_point", [p_, v_, t1_, t2_, par_], [a_, ca.jacobian(a_, p_), ca.jacobian(a_, v_)])
        self._point = point.map(Q)

    def _evaluate(self, C: np.ndarray, w: np.ndarray, par: np.ndarray, jacobian: bool):
        n, S, Q = self.n_dof, self.harmonic_set.size, self.grid.samples
        Dw = w[0] * self._D1 + w[1] * self._D2
        Cm = C.reshape(n, S)                        # row i: coordinate i's series
        V = Cm @ Dw.T                               # velocity series
        t1, t2 = self._phases
        F, Jp, Jv = self._point((self._E @ Cm.T).T, (self._E @ V.T).T, t1[None, :], t2[None, :],
                                np.repeat(par[:, None], Q, axis=1))
        F = np.asarray(F)                           # (n, Q)
        R = (V @ Dw.T) - (self._A @ F.T).T          # (n, S): acceleration series minus the projected force
        if not jacobian:
            return R.ravel(), None
        Jp = np.asarray(Jp).reshape(n, Q, n)       # [i, q, j] = d a_i / d p_j at sample q
        Jv = np.asarray(Jv).reshape(n, Q, n)
        ED = self._E @ Dw                           # samples of the velocity of each basis term
        J = np.empty((n * S, n * S))
        D2w = Dw @ Dw
        for i in range(n):
            for j in range(n):
                block = -(self._A @ (Jp[i, :, j][:, None] * self._E + Jv[i, :, j][:, None] * ED))
                if i == j:
                    block += D2w
                J[i * S:(i + 1) * S, j * S:(j + 1) * S] = block
        return R.ravel(), J

    @property
    def size(self) -> int:
        return self.n_dof * self.harmonic_set.size

    def residual(self, coefficients, base_frequencies, params=()) -> np.ndarray:
        """R (n_dof, size) at the coefficients (n_dof, size)."""
        r, _ = self._evaluate(self._flat(coefficients), np.asarray(base_frequencies, float), self._params(params),
                              jacobian=False)
        return r.reshape(self.n_dof, -1)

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
            r, J = self._evaluate(C, w, par, jacobian=True)
            norm = float(np.sqrt(np.mean(r ** 2)))
            if norm < tol:
                return Torus((float(w[0]), float(w[1])), self.harmonic_set, C.reshape(self.n_dof, -1).copy(),
                             norm, it)
            if it == max_iter:
                break
            C = C - np.linalg.solve(J, r)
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
