"""Equations of motion as CasADi graphs.

The solvers of gear_casadi (harmonic balance, continuation, Floquet
stability, shooting, integration) never look inside a model: they use a
:class:`MechanicalSystem`, i.e. a mass-normalised second-order system

    p'' = a(p, p', t; Lambda, theta),        p in R^N,

frozen into ``casadi.Function``s with named inputs, plus the list of its
switching surfaces (where the right-hand side is continuous but not smooth).
``theta`` is the flat vector of every model parameter, so one built Function
serves a whole frequency sweep or parameter study; :class:`ParameterLayout`
maps names to slices of it.

:func:`two_mesh_system` builds the paper's two-mesh, three-shaft train,
Eq. (5a)-(6d).  A longer chain, a flexible shaft or a planetary stage is a new
builder returning the same interface.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from fractions import Fraction
from typing import Mapping

import casadi as ca
import numpy as np

from ..errors import ParameterError
from .parameters import DimensionlessParameters

__all__ = ["MechanicalSystem", "ParameterLayout", "dead_zone", "two_mesh_system"]


@dataclass(frozen=True)
class ParameterLayout:
    """Names and shapes of the entries of the flat parameter vector theta."""

    entries: tuple[tuple[str, tuple[int, ...]], ...]

    @property
    def size(self) -> int:
        return sum(int(np.prod(s)) for _, s in self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.entries)

    def slice(self, name: str) -> slice:
        start = 0
        for n, shape in self.entries:
            stop = start + int(np.prod(shape))
            if n == name:
                return slice(start, stop)
            start = stop
        raise ParameterError(f"unknown parameter {name!r}; expected one of {', '.join(self.names)}")

    def shape(self, name: str) -> tuple[int, ...]:
        for n, shape in self.entries:
            if n == name:
                return shape
        raise ParameterError(f"unknown parameter {name!r}; expected one of {', '.join(self.names)}")

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        theta = np.zeros(self.size)
        for name, shape in self.entries:
            if name not in values:
                raise ParameterError(f"parameter {name!r} missing")
            arr = np.asarray(values[name], dtype=float)
            if arr.shape != shape:
                raise ParameterError(f"parameter {name!r}: expected shape {shape}, got {arr.shape}")
            theta[self.slice(name)] = arr.ravel()
        return theta

    def unpack(self, theta) -> dict[str, np.ndarray]:
        theta = np.asarray(theta, dtype=float).ravel()
        return {n: theta[self.slice(n)].reshape(s) for n, s in self.entries}

    def split(self, theta_sym):
        """Symbolic view: name -> CasADi expression (vectors, row-major matrices flattened)."""
        return {n: theta_sym[self.slice(n)] for n, _ in self.entries}


@dataclass(frozen=True)
class MechanicalSystem:
    """A mass-normalised N-DOF system ``p'' = a(p, p', t; Lambda, theta)``.

    Functions (all with named inputs and outputs):

    * ``acceleration``: ``(p[N], v[N], t, mesh_frequency, theta) -> (a[N])``
    * ``rhs``: ``(x[2N], t, mesh_frequency, theta) -> (xdot[2N])`` with x = [p; v]
    * ``rhs_jacobian``: same inputs ``-> (A[2N x 2N])``, d xdot / d x
    * ``switching``: ``(p[N], theta) -> (s[S])``; the right-hand side is smooth
      wherever no entry of s changes sign (dead-zone edges p_i = +-b_i).

    ``excitation_period`` is the common period of every excitation in mesh
    periods 2*pi/Lambda (the denominator of the frequency ratio); an eta-T motion
    has period ``eta * excitation_period * 2*pi/Lambda``.
    """

    name: str
    n_dof: int
    coordinate_names: tuple[str, ...]
    layout: ParameterLayout
    theta: np.ndarray
    excitation_period: int
    acceleration: ca.Function
    rhs: ca.Function
    rhs_jacobian: ca.Function
    switching: ca.Function
    forcing_scale: float = 1.0  # typical size of the right-hand side, for scaled residual norms
    static_guess: np.ndarray | None = None  # a static configuration p, to start Newton from

    def __post_init__(self):
        if self.static_guess is None:
            object.__setattr__(self, "static_guess", np.zeros(self.n_dof))

    @property
    def n_state(self) -> int:
        return 2 * self.n_dof

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.coordinate_names + tuple(f"{c}'" for c in self.coordinate_names)

    def parameter(self, name: str) -> np.ndarray:
        return self.layout.unpack(self.theta)[name]

    def with_parameters(self, **values) -> "MechanicalSystem":
        """The same graphs with some entries of theta replaced (shapes must match)."""
        d = self.layout.unpack(self.theta)
        for k, v in values.items():
            shape = self.layout.shape(k)
            arr = np.broadcast_to(np.asarray(v, dtype=float), shape) if np.ndim(v) == 0 else np.asarray(v, dtype=float)
            if arr.shape != shape:
                raise ParameterError(f"parameter {k!r}: expected shape {shape}, got {arr.shape}")
            d[k] = arr
        changes = {"theta": self.layout.pack(d)}
        if "frequency_ratio" in values:
            ratio = Fraction(float(d["frequency_ratio"])).limit_denominator(64)
            if abs(float(ratio) - float(d["frequency_ratio"])) > 1e-12:
                raise ParameterError(
                    f"frequency_ratio must be a ratio of integers up to 64, got {float(d['frequency_ratio'])!r}")
            changes["excitation_period"] = ratio.denominator
        return replace(self, **changes)


def dead_zone(p, b):
    """Eq. (5b) exactly: p - b above b, 0 inside [-b, b], p + b below -b."""
    return p - ca.fmin(ca.fmax(p, -b), b)


def _two_mesh_layout(K: int, L: int, M: int) -> ParameterLayout:
    return ParameterLayout((
        ("omega_squared", (2, 2)),
        ("zeta", (2, 2)),
        ("force", (2,)),
        ("backlash", (2,)),
        ("frequency_ratio", ()),
        ("stiffness_harmonics", (2, K, 2)),
        ("force_harmonics", (2, L, 2)),
        ("transmission_error_harmonics", (2, M, 2)),
    ))


@functools.lru_cache(maxsize=32)
def _two_mesh_functions(K: int, L: int, M: int):
    """Build the CasADi Functions once per structural size (K, L, M)."""
    layout = _two_mesh_layout(K, L, M)
    p = ca.SX.sym("p", 2)
    v = ca.SX.sym("v", 2)
    t = ca.SX.sym("t")
    lam = ca.SX.sym("mesh_frequency")
    theta = ca.SX.sym("theta", layout.size)
    th = layout.split(theta)

    om2 = ca.reshape(th["omega_squared"], 2, 2).T  # row-major -> [[w11^2, w12^2], [w21^2, w22^2]]
    zeta = ca.reshape(th["zeta"], 2, 2).T
    n = th["frequency_ratio"]
    mesh_freq = [lam, n * lam]  # Lambda_1 = Lambda, Lambda_2 = n Lambda (Eq. 6a,b)

    def coeffs(name, i, h):
        base = (i * (K if name == "stiffness_harmonics" else L if name == "force_harmonics" else M) + h) * 2
        return th[name][base], th[name][base + 1]

    # Eq. (6a,b): kappa_i = 1 + sum_h [c cos(h Lambda_i t) + s sin(h Lambda_i t)]
    kappa = []
    for i in range(2):
        k = 1
        for h in range(K):
            c, s = coeffs("stiffness_harmonics", i, h)
            w = (h + 1) * mesh_freq[i]
            k = k + c * ca.cos(w * t) + s * ca.sin(w * t)
        kappa.append(k)
    # Eq. (6c,d): both forces at multiples of Lambda, as the paper writes them;
    # transmission errors at multiples of their own mesh frequency enter as e''.
    force = []
    for i in range(2):
        f = th["force"][i]
        for ell in range(L):
            c, s = coeffs("force_harmonics", i, ell)
            w = (ell + 1) * lam
            f = f + c * ca.cos(w * t) + s * ca.sin(w * t)
        for h in range(M):
            c, s = coeffs("transmission_error_harmonics", i, h)
            w = (h + 1) * mesh_freq[i]
            f = f - w**2 * (c * ca.cos(w * t) + s * ca.sin(w * t))
        force.append(f)

    g = [dead_zone(p[i], th["backlash"][i]) for i in range(2)]
    omega = ca.sqrt(om2)
    a = []
    for i in range(2):  # Eq. (5a), row i
        damping = sum(2 * zeta[i, j] * omega[i, j] * v[j] for j in range(2))
        elastic = sum(om2[i, j] * kappa[j] * g[j] for j in range(2))
        a.append(force[i] - damping - elastic)
    a = ca.vertcat(*a)

    acc = ca.Function("acceleration", [p, v, t, lam, theta], [a],
                      ["p", "v", "t", "mesh_frequency", "theta"], ["a"])
    x = ca.SX.sym("x", 4)
    xdot = ca.vertcat(x[2:], acc(x[:2], x[2:], t, lam, theta))
    rhs = ca.Function("rhs", [x, t, lam, theta], [xdot], ["x", "t", "mesh_frequency", "theta"], ["xdot"])
    jac = ca.Function("rhs_jacobian", [x, t, lam, theta], [ca.jacobian(xdot, x)],
                      ["x", "t", "mesh_frequency", "theta"], ["A"])
    b = th["backlash"]
    sw = ca.Function("switching", [p, theta], [ca.vertcat(p[0] - b[0], p[0] + b[0], p[1] - b[1], p[1] + b[1])],
                     ["p", "theta"], ["s"])
    return layout, acc, rhs, jac, sw


def two_mesh_system(params: DimensionlessParameters, *, name: str = "two-mesh gear train") -> MechanicalSystem:
    """The paper's system, Eq. (5a): coordinates p1, p2 (relative mesh displacements)."""
    K = params.stiffness_harmonics.shape[1]
    L = params.force_harmonics.shape[1]
    M = params.transmission_error_harmonics.shape[1]
    layout, acc, rhs, jac, sw = _two_mesh_functions(K, L, M)
    n: Fraction = params.frequency_ratio
    theta = layout.pack({
        "omega_squared": params.omega_squared,
        "zeta": params.zeta,
        "force": params.force,
        "backlash": params.backlash,
        "frequency_ratio": float(n),
        "stiffness_harmonics": params.stiffness_harmonics,
        "force_harmonics": params.force_harmonics,
        "transmission_error_harmonics": params.transmission_error_harmonics,
    })
    scale = float(max(1e-3, np.max(np.abs(params.force)), np.max(params.omega_squared * params.backlash[None, :])))
    # Gears in contact on the loaded flank: omega^2 (p - b sign(f)) = f.
    g_static = np.linalg.solve(params.omega_squared, params.force)
    static = g_static + np.sign(g_static) * params.backlash
    return MechanicalSystem(
        name=name, n_dof=2, coordinate_names=("p1", "p2"), layout=layout, theta=theta,
        excitation_period=n.denominator, acceleration=acc, rhs=rhs, rhs_jacobian=jac,
        switching=sw, forcing_scale=scale, static_guess=static,
    )
