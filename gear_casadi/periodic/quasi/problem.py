"""The torus problem of a gear train: its harmonic balance, how the base frequencies follow the
continuation parameter, and the unknown second frequency of a torus born at a Neimark-Sacker point.

Two kinds of tori:

* **forced**: a train whose meshes run on two incommensurate base frequencies
  (``system.base_frequencies = (r1, r2)``, multiples of Lambda): w_i = r_i Lambda, both known;
  the unknowns are the coefficients C.
* **free**: a periodic train (one base r1) whose eta T orbit lost stability at a Neimark-Sacker
  point: w1 = r1 Lambda / eta is the orbit's frequency and w2 is unknown.  The phase theta2 is then
  arbitrary (every shift of a solution is one); the phase condition ``<C_ref d/dtheta2, C> = 0``
  (CoSTAR's integral Poincare condition, against the previous point of the branch) fixes it.

The unknowns are ``y = [C (n_dof * size); w2 (free tori only); lambda]`` with lambda the mesh
frequency or one model parameter (``theta`` entry).  :meth:`TorusProblem.evaluate` returns the
residual and its Jacobian (one column more than rows) for the continuation, all from CasADi AD.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ...errors import ParameterError
from ...model.system import MechanicalSystem, as_system, theta_index
from .balance import QuasiPeriodicBalance, Torus
from .harmonics import HarmonicSet, HypertimeGrid

__all__ = ["TorusProblem", "torus_acceleration"]


def torus_acceleration(system: MechanicalSystem, period_multiple: int = 1) -> ca.Function:
    """``(p, v, theta1, theta2, [Lambda; theta]) -> a``: the system's acceleration on the torus.

    A train with two base frequencies uses ``system.torus_acceleration`` with phases
    (theta1, theta2).  A periodic train (one base r Lambda) depends on theta1 only, the phase of its
    eta T orbit (w1 = r Lambda / eta): the time ``t = eta theta1 / (r Lambda)`` in its acceleration.
    """
    n = system.n_dof
    p, v = ca.SX.sym("p", n), ca.SX.sym("v", n)
    t1, t2 = ca.SX.sym("theta1"), ca.SX.sym("theta2")
    lam = ca.SX.sym("mesh_frequency")
    th = ca.SX.sym("theta", system.theta.size)
    bases = base_frequencies_of(system)
    if len(bases) == 2:
        a = system.torus_acceleration(p, v, ca.vertcat(t1, t2), lam, th)
    elif len(bases) == 1:
        r = float(bases[0])
        a = system.acceleration(p, v, int(period_multiple) * t1 / (r * lam), lam, th)
    else:
        raise ParameterError(f"{system.name}: the excitation has {len(bases)} base frequencies "
                             f"({', '.join(str(b) for b in bases)}); the torus solver handles one or two")
    return ca.Function("torus_acceleration", [p, v, t1, t2, ca.vertcat(lam, th)], [a])


def base_frequencies_of(system: MechanicalSystem):
    """The system's base frequencies (multiples of Lambda); one base 1/excitation_period for older systems."""
    bases = getattr(system, "base_frequencies", None)
    if bases is None:
        from fractions import Fraction
        bases = (Fraction(1, int(system.excitation_period)),)
    return tuple(bases)


class TorusProblem:
    """The residual G(y) of the tori of one system on one harmonic set (see the module docstring).

    parameter : "mesh_frequency" or a theta entry (``theta_index`` names); a model parameter needs
        ``mesh_frequency`` fixed.  period_multiple : eta of the orbit a free torus is born from.
    """

    def __init__(self, model_or_system, harmonic_set: HarmonicSet, *, grid: HypertimeGrid | None = None,
                 parameter: str = "mesh_frequency", mesh_frequency: float | None = None,
                 period_multiple: int = 1, theta=None):
        system = as_system(model_or_system, name="model")
        self.system = system
        bases = base_frequencies_of(system)
        self.free = len(bases) == 1
        self.period_multiple = int(period_multiple)
        if self.period_multiple < 1:
            raise ParameterError(f"period_multiple: expected an integer >= 1, got {period_multiple!r}")
        if not self.free and self.period_multiple != 1:
            raise ParameterError("period_multiple: a torus of two forced base frequencies has none (expected 1)")
        self.multiples = (float(bases[0]) / self.period_multiple, None if self.free else float(bases[1]))
        self.harmonic_set = harmonic_set
        self.balance = QuasiPeriodicBalance(torus_acceleration(system, self.period_multiple), system.n_dof,
                                            harmonic_set, grid)
        self.theta = np.array(system.theta if theta is None else theta, dtype=float)
        self.parameter = parameter
        if parameter == "mesh_frequency":
            self.index = None
            self.fixed_mesh_frequency = None
        else:
            self.index = theta_index(system, parameter)
            if mesh_frequency is None:
                raise ParameterError("mesh_frequency is required when continuing in a model parameter")
            self.fixed_mesh_frequency = float(mesh_frequency)
        self.n_coefficients = system.n_dof * harmonic_set.size
        self.size = self.n_coefficients + (1 if self.free else 0) + 1  # unknowns, lambda last
        self.scale = float(system.forcing_scale)

    # -- the layout of y ----------------------------------------------------------------------
    def coefficients(self, y) -> np.ndarray:
        return np.asarray(y[: self.n_coefficients]).reshape(self.system.n_dof, -1)

    def value(self, y) -> float:
        """lambda: the continuation parameter's value."""
        return float(y[-1])

    def mesh_frequency(self, y) -> float:
        return float(y[-1]) if self.index is None else self.fixed_mesh_frequency

    def base_frequencies(self, y) -> tuple[float, float]:
        lam = self.mesh_frequency(y)
        w1 = self.multiples[0] * lam
        w2 = float(y[self.n_coefficients]) if self.free else self.multiples[1] * lam
        return (w1, w2)

    def params(self, y) -> np.ndarray:
        th = self.theta.copy()
        if self.index is not None:
            th[self.index] = float(y[-1])
        return np.concatenate([[self.mesh_frequency(y)], th])

    def pack(self, coefficients, value: float, second_frequency: float | None = None) -> np.ndarray:
        """y from its parts (``second_frequency`` only for a free torus)."""
        C = np.asarray(coefficients, dtype=float).ravel()
        if C.size != self.n_coefficients:
            raise ParameterError(f"initial_coefficients: expected {self.n_coefficients} numbers "
                                 f"({self.system.n_dof} coordinates x {self.harmonic_set.size}), got {C.size}")
        extra = []
        if self.free:
            if second_frequency is None or not second_frequency > 0:
                raise ParameterError("second_frequency: a free torus needs a positive starting second frequency")
            extra = [float(second_frequency)]
        return np.concatenate([C, extra, [float(value)]])

    def torus(self, y, residual_norm: float = np.nan, iterations: int = 0) -> Torus:
        return Torus(self.base_frequencies(y), self.harmonic_set, self.coefficients(y).copy(),
                     float(residual_norm), int(iterations))

    # -- the equations --------------------------------------------------------------------------
    def phase_row(self, reference) -> np.ndarray:
        """The phase condition's row over C: <C_ref d/dtheta2, C> = 0, normalised."""
        C = np.asarray(reference, dtype=float).reshape(self.system.n_dof, -1)
        row = (C @ self.balance.derivative((0.0, 1.0)).T).ravel()
        norm = np.linalg.norm(row)
        return row / norm if norm > 0 else row

    def evaluate(self, y, phase_reference=None):
        """(G, dG/dy) with dG/dy of shape (size - 1, size): the balance (+ the phase condition)."""
        C = self.coefficients(y)
        w = self.base_frequencies(y)
        par = self.params(y)
        # d/dlambda: the base frequencies that scale with Lambda, and the parameter itself
        dpar = np.zeros(par.size)
        dpar[0 if self.index is None else 1 + self.index] = 1.0
        R, JC, dw1, dw2, dl = self.balance.evaluate_all(C, w, par, dpar)
        cols = [JC]
        if self.index is None:
            dl = dl + self.multiples[0] * dw1
            if not self.free:
                dl = dl + self.multiples[1] * dw2
        if self.free:
            cols.append(dw2[:, None])
        cols.append(dl[:, None])
        J = np.hstack(cols)
        if self.free:
            row = self.phase_row(C if phase_reference is None else phase_reference)
            G = np.concatenate([R, [row @ C.ravel()]])
            J = np.vstack([J, np.concatenate([row, np.zeros(J.shape[1] - row.size)])[None, :]])
            return G, J
        return R, J

    def residual_norm(self, G) -> float:
        """The RMS of the balance residual relative to the forcing scale."""
        return float(np.sqrt(np.mean(np.asarray(G[: self.n_coefficients]) ** 2)) / self.scale)
