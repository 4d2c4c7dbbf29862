"""Largest Lyapunov exponent from the variational equations.

The tangent vector w of the variational equation ``w' = (df/dx)(x(t), t) w`` is
propagated along the trajectory, renormalised after every Poincare period
P = 2 pi excitation_period / Lambda, and the logs of its growth averaged
(Benettin et al. 1980):

    lambda_1 = (1 / (K P)) * sum_{k=1}^{K} log |w_k|,         per unit time t,

and ``lambda_1 * 2 pi / Lambda`` per mesh period.  A dead-zone right-hand side is
continuous, so the tangent needs no saltation matrix at the switching surfaces:
the plain variational equation holds almost everywhere.

Two implementations:

* ``method="cvodes"``: the augmented system [x; w] integrated by CVODES (Adams,
  default rtol 1e-10), one call per period -- the accurate reference;
* ``method="fixed_step"``: the compiled RK4 loop of :mod:`gear_casadi.ni.fixed_step`
  (the exact tangent of the discrete map), 10-50x faster; the one the sweeps use.

The tangent runs through the transient too (so it is aligned with the most
expanding direction) but only the last ``periods`` periods are averaged.
A periodic orbit gives log|mu_max| / P (mu_max its largest Floquet multiplier):
negative when stable.  A chaotic attractor gives a positive value.
"""

from __future__ import annotations

import functools
import threading
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem
from .._equality import ValueEquality
from ..deprecation import renamed_keywords
from ..errors import ConvergenceError, ParameterError
from ..interrupt import guard
from ..limits import check_int, check_positive
from ..model.flow import flow_integrator, scaled_flow
from .fixed_step import DEFAULT_STEPS_PER_PERIOD, fixed_step_integrator

__all__ = [
    "LyapunovResult",
    "cvodes_poincare_samples",
    "default_tangent",
    "exponent_from_growth",
    "largest_lyapunov_exponent",
]

_METHODS = ("fixed_step", "cvodes")


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class LyapunovResult(ValueEquality):
    """Largest Lyapunov exponent at one mesh frequency.

    ``exponent`` is per unit dimensionless time, ``per_mesh_period`` per mesh
    period 2 pi / Lambda; ``history`` the running estimate after each averaged
    period (its spread shows how well the average has settled);
    ``poincare`` the ``(periods, n_state)`` states at the averaged sections;
    ``final_state``/``final_tangent`` continue a run.
    """

    mesh_frequency: float
    exponent: float
    per_mesh_period: float
    periods: int
    transient: int
    method: str
    history: np.ndarray
    poincare: np.ndarray
    final_state: np.ndarray
    final_tangent: np.ndarray
    success: bool
    message: str


def default_tangent(n_state: int) -> np.ndarray:
    """A fixed, generic unit vector (not aligned with any coordinate) to start the tangent."""
    w = np.linspace(1.0, 2.0, n_state)
    return w / np.linalg.norm(w)


def exponent_from_growth(log_growth, mesh_frequency: float, excitation_period: int = 1) -> float:
    """Average of per-period log growths, per unit dimensionless time."""
    g = np.asarray(log_growth, dtype=float).ravel()
    if g.size == 0:
        raise ParameterError("log_growth must hold at least one period")
    P = 2.0 * np.pi * excitation_period / float(mesh_frequency)
    return float(np.mean(g) / P)


@renamed_keywords(reltol="rtol", abstol="atol")
def largest_lyapunov_exponent(
    system: MechanicalSystem,
    mesh_frequency: float,
    *,
    initial_state,
    tangent=None,
    transient: int = 300,
    periods: int = 64,
    method: str = "fixed_step",
    steps_per_period: int = DEFAULT_STEPS_PER_PERIOD,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    theta=None,
) -> LyapunovResult:
    """Largest Lyapunov exponent of the attractor reached from ``initial_state``.

    Takes the system, Lambda, the start (state at t = 0), an optional start
    tangent, ``transient`` discarded and ``periods`` averaged Poincare periods,
    the method (``"fixed_step"`` or ``"cvodes"``) and its accuracy options.
    Returns a :class:`LyapunovResult`.  Raises ParameterError on bad input and
    ConvergenceError if CVODES fails.
    """
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system must be a MechanicalSystem, got {type(system).__name__}")
    if method not in _METHODS:
        raise ParameterError(f"method must be one of {', '.join(_METHODS)}, got {method!r}")
    lam = check_positive(mesh_frequency, "mesh_frequency", what="a positive finite number")
    transient = check_int(transient, "transient", minimum=0)
    periods = check_int(periods, "periods", minimum=1)
    x0 = _vector(initial_state, system.n_state, "initial_state")
    w0 = default_tangent(system.n_state) if tangent is None else _vector(tangent, system.n_state, "tangent")
    if np.linalg.norm(w0) == 0:
        raise ParameterError("tangent must be a nonzero vector")
    th = system.theta if theta is None else _vector(theta, np.size(system.theta), "theta")
    P = 2.0 * np.pi * system.excitation_period / lam
    if method == "fixed_step":
        integ = fixed_step_integrator(system, steps_per_period=steps_per_period)
        run = integ.advance_tangent(x0, w0, lam, transient + periods, theta=th)
        states, growth, w = run.states, run.log_growth, run.tangent
    else:
        check_positive(rtol, "rtol", what="a positive finite number")
        check_positive(atol, "atol", what="a positive finite number")
        F = _cvodes_variational(system, float(rtol), float(atol))
        n = system.n_state
        p = np.r_[lam, th]
        quasi = system.is_quasi_periodic
        x, w = x0.copy(), w0 / np.linalg.norm(w0)
        states = np.empty((transient + periods, n))
        growth = np.empty(transient + periods)
        for k in range(transient + periods):
            try:
                with guard():
                    # a quasi-periodic excitation never repeats: period k starts its clock at t/T = k b
                    pk = np.r_[p, float(k * system.excitation_period)] if quasi else p
                    zf = np.asarray(F(x0=np.r_[x, w], p=pk)["xf"]).ravel()
            except RuntimeError as exc:
                raise ConvergenceError(f"CVODES failed at Lambda = {lam:g}, period {k}: {exc}") from exc
            x, wt = zf[:n], zf[n:]
            g = float(np.linalg.norm(wt))
            growth[k] = np.log(g)
            w = wt / g
            states[k] = x
    kept = growth[transient:]
    history = np.cumsum(kept) / (np.arange(1, periods + 1) * P)
    ok = bool(np.all(np.isfinite(states)) and np.all(np.isfinite(kept)))
    exponent = float(history[-1])
    return LyapunovResult(
        mesh_frequency=lam, exponent=exponent, per_mesh_period=exponent * 2.0 * np.pi / lam,
        periods=periods, transient=transient, method=method, history=history,
        poincare=states[transient:], final_state=states[-1].copy(), final_tangent=np.asarray(w).copy(),
        success=ok, message="ok" if ok else "non-finite state or tangent (trajectory diverged)",
    )


@renamed_keywords(reltol="rtol", abstol="atol")
def cvodes_poincare_samples(
    system: MechanicalSystem,
    initial_state,
    mesh_frequency: float,
    periods: int,
    *,
    rtol: float = 1e-10,
    atol: float = 1e-12,
    theta=None,
) -> np.ndarray:
    """States at the Poincare sections t = k P, k = 1..periods, by CVODES (the accuracy reference).

    Returns a ``(periods, n_state)`` array.  Raises ParameterError on bad
    input, ConvergenceError if CVODES fails.
    """
    lam = check_positive(mesh_frequency, "mesh_frequency", what="a positive finite number")
    periods = check_int(periods, "periods", minimum=1)
    x = _vector(initial_state, system.n_state, "initial_state")
    th = system.theta if theta is None else _vector(theta, np.size(system.theta), "theta")
    F = _cvodes_plain(system, check_positive(rtol, "rtol", what="a positive finite number"),
                      check_positive(atol, "atol", what="a positive finite number"), periods)
    try:
        with guard():
            X = np.asarray(F(x0=x, p=np.r_[lam, th])["xf"])
    except RuntimeError as exc:
        raise ConvergenceError(f"CVODES failed at Lambda = {lam:g}: {exc}") from exc
    return X.T.copy()


# ---------------------------------------------------------------------------
# CVODES graphs, built once per system structure and tolerance

_LOCK = threading.Lock()
#: CVODES steps per output interval (one excitation period, or several at small Lambda).
_MAX_NUM_STEPS = 200_000


@functools.lru_cache(maxsize=16)
def _cvodes_variational_cached(rhs_key, system_holder, rtol, atol):
    system = system_holder.system
    # time in mesh periods, p = [Lambda; theta] (and the start time tau0 for a quasi-periodic system,
    # whose excitation never repeats); the tangent w' = (df/dx) w alongside (an MX graph)
    dae = scaled_flow(system.rhs, system.n_state, int(np.size(system.theta)), time="mesh", variational="tangent",
                      symbolic=ca.MX, time_offset=system.is_quasi_periodic)
    return flow_integrator("lyapunov_cvodes", dae, float(system.excitation_period), rtol=rtol, atol=atol,
                           method="adams", max_num_steps=_MAX_NUM_STEPS)


@functools.lru_cache(maxsize=16)
def _cvodes_plain_cached(rhs_key, system_holder, rtol, atol, periods):
    system = system_holder.system
    dae = scaled_flow(system.rhs, system.n_state, int(np.size(system.theta)), time="mesh", symbolic=ca.MX)
    grid = [float(system.excitation_period * k) for k in range(1, periods + 1)]
    return flow_integrator("poincare_cvodes", dae, grid, rtol=rtol, atol=atol, method="adams",
                           max_num_steps=_MAX_NUM_STEPS)


class _Holder:
    """Hashable by the identity of the system's Functions (the system itself holds arrays)."""

    def __init__(self, system):
        self.system = system
        self.key = (id(system.rhs), system.n_state, system.excitation_period, system.is_quasi_periodic)

    def __hash__(self):
        return hash(self.key)

    def __eq__(self, other):
        return isinstance(other, _Holder) and self.key == other.key and self.system.rhs is other.system.rhs


def _cvodes_variational(system, rtol, atol):
    with _LOCK:
        return _cvodes_variational_cached(id(system.rhs), _Holder(system), rtol, atol)


def _cvodes_plain(system, rtol, atol, periods):
    with _LOCK:
        return _cvodes_plain_cached(id(system.rhs), _Holder(system), rtol, atol, periods)


def _vector(x, n, name) -> np.ndarray:
    arr = np.asarray(x, dtype=float).ravel()
    if arr.shape != (n,) or not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be {n} finite numbers, got shape {np.shape(x)}")
    return arr
