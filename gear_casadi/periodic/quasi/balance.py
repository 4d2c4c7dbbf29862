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
from ...native import compile_functions, compiled_or_vm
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
    The AFT runs by 2-D FFTs on the grid (its dense synthesis and analysis matrices are never
    formed), and every Jacobian block ``A diag(j) E`` is the convolution matrix of the DFT of the
    pointwise partial ``j``: exactly the Galerkin projection on the grid, assembled in O(size^2).
    """

    def __init__(self, acceleration: ca.Function, n_dof: int, harmonic_set: HarmonicSet,
                 grid: HypertimeGrid | None = None, *, compiled="auto"):
        if not isinstance(acceleration, ca.Function) or acceleration.n_in() != 5:
            raise ParameterError("acceleration: expected a casadi.Function (p, v, theta1, theta2, params) -> a")
        self.acceleration = acceleration
        self.n_dof = int(n_dof)
        self.harmonic_set = harmonic_set
        self.grid = grid or HypertimeGrid.for_set(harmonic_set)
        self.grid.check(harmonic_set)
        self.n_params = int(acceleration.size1_in(4))
        n1, n2 = self.grid.n1, self.grid.n2
        Q = self.grid.samples
        k = np.array(harmonic_set.pairs, dtype=int).reshape(-1, 2)
        self._k = k
        self._flat_k = (k[:, 0] % n1) * n2 + (k[:, 1] % n2)        # FFT index of each pair
        self._flat_mk = (-k[:, 0] % n1) * n2 + (-k[:, 1] % n2)     # ... of its mirror
        # indices of k - l and k + l on the grid, for the convolution matrices
        d = k[:, None, :] - k[None, :, :]
        s = k[:, None, :] + k[None, :, :]
        self._minus = (d[..., 0] % n1) * n2 + (d[..., 1] % n2)
        self._plus = (s[..., 0] % n1) * n2 + (s[..., 1] % n2)
        self._phases = self.grid.phases()
        # the derivative matrix D(w) = w1 D1 + w2 D2, acting on a series: a' = w b, b' = -w a
        self._D1 = harmonic_set.derivative_matrix(1.0, 0.0)
        self._D2 = harmonic_set.derivative_matrix(0.0, 1.0)
        # the non-linearity and its exact partial derivatives (CasADi AD) at every grid phase in one call
        n = self.n_dof
        p_ = ca.SX.sym("p", n)
        v_ = ca.SX.sym("v", n)
        t1_, t2_ = ca.SX.sym("theta1"), ca.SX.sym("theta2")
        par_ = ca.SX.sym("params", self.n_params)
        dpar_ = ca.SX.sym("dparams", self.n_params)
        a_ = acceleration(p_, v_, t1_, t2_, par_)
        ins = [p_, v_, t1_, t2_, par_]
        fns = {
            "value": ca.Function("qp_value", ins, [a_]).map(Q),
            "point": ca.Function("qp_point", ins, [a_, ca.jacobian(a_, p_), ca.jacobian(a_, v_)]).map(Q),
            "directional": ca.Function("qp_dparams", ins + [dpar_], [ca.jtimes(a_, par_, dpar_)]).map(Q),
            "full": ca.Function("qp_full", ins + [dpar_], [a_, ca.jacobian(a_, p_), ca.jacobian(a_, v_),
                                                          ca.jtimes(a_, par_, dpar_)]).map(Q),
        }
        fns = compiled_or_vm(compiled, lambda: compile_functions(fns, stem="torus_balance")[0], lambda: fns,
                             what="the torus balance")
        self._value, self._point = fns["value"], fns["point"]
        self._directional, self._full = fns["directional"], fns["full"]
        self._Q = Q

    # -- the AFT ------------------------------------------------------------------------------
    def synthesize(self, C: np.ndarray) -> np.ndarray:
        """Samples (rows, N1 N2) of series C (rows, size) on the grid (theta1-major)."""
        C = np.atleast_2d(C)
        Z = np.zeros((C.shape[0], self._Q), dtype=complex)
        X = 0.5 * (C[:, 1::2] - 1j * C[:, 2::2])
        Z[:, self._flat_k] = X
        Z[:, self._flat_mk] += np.conj(X)
        Z[:, 0] = C[:, 0]
        shape = (C.shape[0], self.grid.n1, self.grid.n2)
        return np.real(np.fft.ifft2(Z.reshape(shape)) * self._Q).reshape(C.shape[0], self._Q)

    def analyze(self, samples: np.ndarray) -> np.ndarray:
        """The projection (rows, size) of grid samples (rows, N1 N2) onto the set (exact on the set)."""
        F = np.atleast_2d(samples)
        Z = np.fft.fft2(F.reshape(F.shape[0], self.grid.n1, self.grid.n2)).reshape(F.shape[0], self._Q) / self._Q
        out = np.empty((F.shape[0], self.harmonic_set.size))
        out[:, 0] = Z[:, 0].real
        X = Z[:, self._flat_k]
        out[:, 1::2] = 2 * X.real
        out[:, 2::2] = -2 * X.imag
        return out

    def _convolution(self, jhat: np.ndarray) -> np.ndarray:
        """(..., size, size): the real matrix of y -> analysis(j * synthesis(y)) from the DFT jhat (..., N1 N2) of j."""
        S = self.harmonic_set.size
        M = np.empty(jhat.shape[:-1] + (S, S))
        Dm, Dp, J0 = jhat[..., self._minus], jhat[..., self._plus], jhat[..., self._flat_k]
        M[..., 0, 0] = jhat[..., 0].real
        M[..., 0, 1::2] = J0.real
        M[..., 0, 2::2] = -J0.imag
        M[..., 1::2, 0] = 2 * J0.real
        M[..., 2::2, 0] = -2 * J0.imag
        M[..., 1::2, 1::2] = (Dm + Dp).real
        M[..., 1::2, 2::2] = Dm.imag - Dp.imag
        M[..., 2::2, 1::2] = -(Dm + Dp).imag
        M[..., 2::2, 2::2] = Dm.real - Dp.real
        return M

    def derivative(self, base_frequencies) -> np.ndarray:
        """D(w): the time derivative of a series at these base frequencies."""
        return base_frequencies[0] * self._D1 + base_frequencies[1] * self._D2

    def _evaluate(self, C: np.ndarray, w: np.ndarray, par: np.ndarray, jacobian: bool):
        n, S, Q = self.n_dof, self.harmonic_set.size, self._Q
        Dw = self.derivative(w)
        Cm = C.reshape(n, S)                        # row i: coordinate i's series
        V = Cm @ Dw.T                               # velocity series
        t1, t2 = self._phases
        P_s, V_s = self.synthesize(Cm), self.synthesize(V)
        pars = par[:, None]
        if not jacobian:
            F = np.asarray(self._value(P_s, V_s, t1[None, :], t2[None, :], pars))
            return (V @ Dw.T - self.analyze(F)).ravel(), None
        F, Jp, Jv = self._point(P_s, V_s, t1[None, :], t2[None, :], pars)
        F = np.asarray(F)                           # (n, Q)
        R = (V @ Dw.T) - self.analyze(F)            # (n, S): acceleration series minus the projected force
        # [i, j, q] = d a_i / d p_j at sample q (CasADi stacks the mapped (n, n) blocks side by side)
        Jp = np.asarray(Jp).reshape(n, Q, n).transpose(0, 2, 1)
        Jv = np.asarray(Jv).reshape(n, Q, n).transpose(0, 2, 1)
        return R.ravel(), self._assemble(Jp, Jv, Dw)

    def evaluate_all(self, coefficients, base_frequencies, params, direction):
        """(R, dR/dC, dR/dw1, dR/dw2, dR/dparams . direction), flat, from one call of the pointwise function."""
        n, S, Q = self.n_dof, self.harmonic_set.size, self._Q
        Cm = self._flat(coefficients).reshape(n, S)
        w = np.asarray(base_frequencies, float)
        par, dpar = self._params(params), self._params(direction)
        Dw = self.derivative(w)
        V = Cm @ Dw.T
        t1, t2 = self._phases
        F, Jp, Jv, dA = self._full(self.synthesize(Cm), self.synthesize(V), t1[None, :], t2[None, :],
                                   par[:, None], dpar[:, None])
        R = (V @ Dw.T) - self.analyze(np.asarray(F))
        Jp = np.asarray(Jp).reshape(n, Q, n).transpose(0, 2, 1)
        Jv = np.asarray(Jv).reshape(n, Q, n).transpose(0, 2, 1)
        J = self._assemble(Jp, Jv, Dw)
        dw = []
        for Di in (self._D1, self._D2):
            force = np.einsum("ijq,jq->iq", Jv, self.synthesize(Cm @ Di.T))
            dw.append((Cm @ (Dw @ Di + Di @ Dw).T - self.analyze(force)).ravel())
        return R.ravel(), J, dw[0], dw[1], (-self.analyze(np.asarray(dA))).ravel()

    def _assemble(self, Jp: np.ndarray, Jv: np.ndarray, Dw: np.ndarray) -> np.ndarray:
        """dR/dC from the pointwise partials [i, j, q] on the grid."""
        n, S, Q = self.n_dof, self.harmonic_set.size, self._Q
        hat = np.fft.fft2(np.concatenate([Jp, Jv]).reshape(2 * n * n, self.grid.n1, self.grid.n2))
        hat = hat.reshape(2, n, n, Q) / Q
        Mp, Mv = self._convolution(hat[0]), self._convolution(hat[1])  # (n, n, S, S)
        blocks = -(Mp + Mv @ Dw)
        blocks[np.arange(n), np.arange(n)] += Dw @ Dw
        return blocks.transpose(0, 2, 1, 3).reshape(n * S, n * S)

    def frequency_derivative(self, coefficients, base_frequencies, params, which: int) -> np.ndarray:
        """dR/dw_which (n_dof * size,) at the coefficients (n_dof, size)."""
        n, Q = self.n_dof, self._Q
        Cm = self._flat(coefficients).reshape(n, -1)
        w = np.asarray(base_frequencies, float)
        Dw, Di = self.derivative(w), (self._D1 if which == 0 else self._D2)
        t1, t2 = self._phases
        par = self._params(params)
        _, _, Jv = self._point(self.synthesize(Cm), self.synthesize(Cm @ Dw.T), t1[None, :], t2[None, :],
                               par[:, None])
        Jv = np.asarray(Jv).reshape(n, Q, n)
        dV = self.synthesize(Cm @ Di.T)                            # (n, Q): the velocity's change
        force = np.einsum("iqj,jq->iq", Jv, dV)
        return (Cm @ (Dw @ Di + Di @ Dw).T - self.analyze(force)).ravel()

    def parameter_derivative(self, coefficients, base_frequencies, params, direction) -> np.ndarray:
        """dR/dparams . direction (n_dof * size,) at the coefficients (n_dof, size)."""
        n = self.n_dof
        Cm = self._flat(coefficients).reshape(n, -1)
        w = np.asarray(base_frequencies, float)
        Dw = self.derivative(w)
        t1, t2 = self._phases
        par, dpar = self._params(params), self._params(direction)
        da = self._directional(self.synthesize(Cm), self.synthesize(Cm @ Dw.T), t1[None, :], t2[None, :],
                               par[:, None], dpar[:, None])
        return (-self.analyze(np.asarray(da))).ravel()

    def evaluate(self, coefficients, base_frequencies, params=()) -> tuple[np.ndarray, np.ndarray]:
        """(R, dR/dC) flat: R (n_dof * size,), dR/dC (n_dof * size, n_dof * size)."""
        return self._evaluate(self._flat(coefficients), np.asarray(base_frequencies, float), self._params(params),
                              jacobian=True)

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
