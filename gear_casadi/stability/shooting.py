"""Periodic orbits by single shooting on the CVODES flow map.

An eta-T orbit through x0 satisfies ``phi_P(x0) = x0`` with P the orbit's
period (``P = 2 pi eta b / Lambda``, b the excitation period).  :func:`shoot`
solves this by damped Newton: the Jacobian
``d phi_P / d x0 - I`` comes from CVODES forward sensitivities, so Newton
converges in a few iterations and does not care whether the orbit is stable.
Its multipliers are then computed by
:func:`~gear_casadi.stability.floquet.monodromy_from_state`.

The residual tolerance must sit above the integration noise: with the default
CVODES tolerance 1e-11 the flow map is reproducible to ~1e-10, so ``tol`` of
1e-12 would never be met (measured with tolerance 1e-10: 1e-12 failed).  On
orbits that lose contact the noise is larger (Adams at 1e-11: Newton stagnates
at 1-4e-9 on the baseline's 1T orbit at Lambda = 0.788), and a step across a
kink of the right-hand side can fail CVODES's error test.  Newton is therefore
run on a ladder of flow maps (:func:`~gear_casadi.stability.cvodes.fallback_settings`):
when it stagnates at the noise above ``tol`` or CVODES fails, it carries on from its
best iterate with the same method ten times tighter, then with the other method
(not when it got nowhere near the orbit: another flow map would not help).
Every failure is a result (``success=False`` and the reason of every attempt
in ``message``), never an exception, and nothing is printed.

:func:`orbit_distance` measures how far a harmonic-balance orbit is from the
true periodic orbit: it shoots from the series' x(0) and compares both over
one period.

:func:`flow_jacobian` gives the flow map with its derivatives with respect to
the initial state *and* the continuation parameter (the mesh frequency, which
also sets the period, or one entry of theta): the Jacobian of the augmented
shooting system ``phi_P(x0; q) - x0 = 0`` in ``(x0, q)`` that
:mod:`gear_casadi.periodic.certify` follows to locate special points on the
exact orbit.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem
from .._equality import ValueEquality
from ..errors import ParameterError
from ..limits import check_int, check_periodic, check_positive, check_theta
from ..deprecation import renamed_attribute, renamed_keywords
from ..model.flow import flow_integrator, scaled_flow
from .cvodes import (
    CVODES_METHOD,
    CVODES_TOL,
    CvodesFailure,
    check_cvodes_method,
    check_orbit_start,
    check_system,
    cvodes_call,
    fallback_settings,
    flow_parameters,
    period_integrator,
    period_of,
    settings_name,
)
from .floquet import monodromy_from_state
from .multipliers import FloquetResult, is_stable

__all__ = ["FlowJacobian", "OrbitDistance", "ShootingResult", "flow_jacobian", "orbit_distance", "shoot"]

#: CVODES tolerance of the flow map that shooting solves on.
FLOW_TOL = 1e-11
#: Default residual tolerance max|phi_P(x0) - x0| (10-100x the flow-map noise).
SHOOTING_TOL = 1e-9


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class ShootingResult(ValueEquality):
    """A periodic orbit found by shooting.

    Attributes
    ----------
    x0 : (2N,) array
        State [p; p'] at t = 0 on the orbit (the last iterate after a failure).
    period : float
        P in dimensionless time.
    mesh_frequency : float
    period_multiple : int
    multipliers : (2N,) complex array
        Floquet multipliers (modulus descending) from CVODES sensitivities;
        NaN if not computed.
    monodromy : (2N, 2N) array
    success : bool
        The residual reached ``tol`` (and the multipliers were computed).
    residual : float
        ``max |phi_P(x0) - x0|``.
    iterations : int
        Newton iterations (over every flow map tried).
    message : str
    method, flow_tol : str, float
        The CVODES method and tolerance of the flow map on which the residual
        was measured last (the one Newton converged on after a success);
        ``integrator`` is the deprecated name of ``method``.
    """

    x0: np.ndarray
    period: float
    mesh_frequency: float
    period_multiple: int
    multipliers: np.ndarray
    monodromy: np.ndarray
    success: bool
    residual: float
    iterations: int
    message: str
    method: str = ""
    flow_tol: float = math.nan

    integrator = renamed_attribute("method", "integrator")

    @property
    def max_multiplier(self) -> float:
        """Largest ``|mu|`` (NaN when the multipliers were not computed)."""
        return float(np.max(np.abs(self.multipliers)))

    @property
    def stable(self) -> bool:
        """All ``|mu| < 1 - STABILITY_TOLERANCE`` (False when unknown)."""
        return bool(self.success and is_stable(self.multipliers))


@functools.lru_cache(maxsize=32)
def _periodicity_function(rhs: ca.Function, n_state: int, n_theta: int, flow_tol: float,
                          integrator: str) -> ca.Function:
    """``(x0, p) -> (phi_P(x0) - x0, its Jacobian M - I)``, the Jacobian by CVODES forward sensitivities."""
    F = period_integrator(rhs, n_state, n_theta, flow_tol, integrator, 0)
    x0 = ca.MX.sym("x0", n_state)
    par = ca.MX.sym("p", n_theta + 2)  # [Lambda; theta; P]
    g = F(x0=x0, p=par)["xf"] - x0
    return ca.Function("periodicity", [x0, par], [g, ca.jacobian(g, x0)], ["x0", "p"], ["residual", "jacobian"])


#: Newton has stagnated at the noise of the flow map when its residual, within this factor of
#: ``tol``, fell by less than half in one iteration.
_NOISE_FACTOR = 100.0


def _newton(fn: ca.Function, x: np.ndarray, par: np.ndarray, tol: float, max_iter: int):
    """Damped Newton on ``fn = (g, dg/dx0)`` from x.

    Returns ``(x_best, r_best, steps, converged, why)``: the iterate with the smallest
    residual max|g| seen, that residual (NaN when not even x could be evaluated), the
    Newton steps taken, and why it stopped short of ``tol`` (empty after a success).
    A step whose residual is not smaller is halved (at most 4 times; a CVODES failure at
    the trial point counts as not smaller); after that the last trial is taken as it is.
    """
    def evaluate(z):
        g, J = cvodes_call(fn, z, par)
        g = np.array(g, dtype=float).ravel()
        return g, np.array(J, dtype=float), float(np.max(np.abs(g)))

    try:
        g, J, r = evaluate(x)
    except CvodesFailure as exc:
        return x, math.nan, 0, False, f"CVODES failed: {exc}"
    best_x, best_r = x, r
    r_prev, steps = math.inf, 0
    while True:
        if not math.isfinite(r):
            return best_x, best_r, steps, False, "the flow map is not finite"
        if r <= tol:
            return x, r, steps, True, ""
        if steps >= max_iter:
            return best_x, best_r, steps, False, f"residual {best_r:.3g} after {steps} iterations"
        if r <= _NOISE_FACTOR * tol and r > 0.5 * r_prev:
            return best_x, best_r, steps, False, (f"residual stagnated at {best_r:.3g} after {steps} iterations "
                                                  "(the noise of the flow map)")
        try:
            dx = np.linalg.solve(J, -g)
        except np.linalg.LinAlgError:
            dx = np.linalg.lstsq(J, -g, rcond=None)[0]
        if not np.all(np.isfinite(dx)):
            return best_x, best_r, steps, False, "singular Jacobian"
        alpha, trial, failure = 1.0, None, ""
        for _ in range(5):
            try:
                trial = (x + alpha * dx, *evaluate(x + alpha * dx))
            except CvodesFailure as exc:
                trial, failure = None, str(exc)
            if trial is not None and trial[3] < r:
                break
            alpha *= 0.5
        if trial is None:
            return best_x, best_r, steps, False, f"CVODES failed: {failure}"
        steps += 1
        r_prev = r
        x, g, J, r = trial
        if r < best_r:
            best_x, best_r = x, r


@renamed_keywords(x0_guess="initial_state", integrator="method")
def shoot(system: MechanicalSystem, initial_state, mesh_frequency: float, *, period_multiple: int = 1, theta=None,
          tol: float = SHOOTING_TOL, max_iter: int = 20, flow_tol: float = FLOW_TOL,
          method: str = "adams", multipliers: bool = True) -> ShootingResult:
    """Find the eta-T periodic orbit near ``initial_state`` by Newton shooting.

    Takes
        system: a MechanicalSystem; initial_state: a state [p; p'] at t = 0 near
        the orbit (e.g. from a long simulation or a harmonic-balance orbit);
        mesh_frequency: Lambda > 0; period_multiple: eta; theta: parameter
        vector (default ``system.theta``); tol: residual tolerance on
        ``max |phi_P(x0) - x0|``; max_iter: Newton iterations per flow map;
        flow_tol: CVODES tolerance of the (first) flow map; method:
        ``"adams"`` or ``"bdf"`` for it (the fallbacks: the module docstring);
        multipliers: also compute the Floquet multipliers
        (CVODES sensitivities, :data:`~gear_casadi.stability.cvodes.CVODES_METHOD` at
        :data:`~gear_casadi.stability.cvodes.CVODES_TOL`).  Deprecated names: ``x0_guess``, ``integrator``.
    Returns
        a :class:`ShootingResult`; ``success`` is False (not an exception)
        when Newton did not reach ``tol`` or CVODES failed.
    Raises
        ParameterError for invalid arguments.
    """
    system, x_guess, lam, eta, th = check_orbit_start(system, initial_state, mesh_frequency, period_multiple, theta)
    tol = check_positive(tol, "tol")
    flow_tol = check_positive(flow_tol, "flow_tol")
    max_iter = check_int(max_iter, "max_iter", minimum=1)
    method = check_cvodes_method(method, "method")
    n = system.n_state
    P = period_of(system, lam, eta)
    par = flow_parameters(lam, th, P)
    nan_mu = np.full(n, np.nan + 0j)
    nan_M = np.full((n, n), np.nan)

    def result(x, success, residual, iterations, message, settings, mu=nan_mu, M=nan_M):
        return ShootingResult(x0=x, period=P, mesh_frequency=lam, period_multiple=eta, multipliers=mu,
                              monodromy=M, success=success, residual=residual, iterations=iterations,
                              message=message, method=settings[0], flow_tol=settings[1])

    x, best_r, iterations, attempts = x_guess, math.inf, 0, []
    converged = False
    for settings in fallback_settings(method, flow_tol):
        fn = _periodicity_function(system.rhs, n, system.layout.size, settings[1], settings[0])
        # each flow map starts from the best iterate so far (residuals of different maps agree
        # to their noise, far below the distances Newton moves)
        xs, r, steps, converged, why = _newton(fn, x, par, tol, max_iter)
        iterations += steps
        if converged:
            break
        attempts.append(f"{settings_name(*settings)}: {why}")
        if math.isfinite(r) and r < best_r:
            x, best_r = xs, r
        if not why.startswith("CVODES failed") and not r <= _NOISE_FACTOR * tol:
            break  # Newton got nowhere near the orbit: another flow map would not help
    if not converged:
        return result(x, False, best_r if math.isfinite(best_r) else math.nan, iterations,
                      f"Newton did not reach tol = {tol:g} ({'; '.join(attempts)})", settings)
    x = xs
    note = f" with {settings_name(*settings)} ({'; '.join(attempts)})" if attempts else ""
    if not multipliers:
        return result(x, True, r, iterations, f"converged{note}", settings)
    fl: FloquetResult = monodromy_from_state(system, x, lam, eta, theta=th, tol=CVODES_TOL, method=CVODES_METHOD)
    if not fl.success:
        return result(x, False, r, iterations, f"converged{note}, but the monodromy failed: {fl.message}", settings)
    return result(x, True, r, iterations, f"converged{note}", settings, fl.multipliers, fl.monodromy)


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class OrbitDistance(ValueEquality):
    """Distance between a Fourier-series orbit and the periodic orbit shot from its x(0).

    Attributes
    ----------
    absolute : float
        ``max_t max_i |x_series,i(t) - x_shoot,i(t)|`` over one period, all
        2N states (positions and velocities).
    relative : float
        ``absolute / max_t max_i |x_shoot,i(t)|``.
    displacement : float
        The absolute distance over the N positions only.
    shooting : ShootingResult
    success : bool
    message : str
    samples : int
        Time points per period at which both were compared.
    """

    absolute: float
    relative: float
    displacement: float
    shooting: ShootingResult
    success: bool
    message: str
    samples: int


def orbit_distance(system: MechanicalSystem, coefficients, mesh_frequency: float, period_multiple: int, *,
                   theta=None, samples: int = 1024, tol: float = SHOOTING_TOL,
                   flow_tol: float = FLOW_TOL) -> OrbitDistance:
    """How far a harmonic-balance orbit lies from the true periodic orbit.

    Takes
        system; coefficients: (N, 2R+1) Fourier coefficients (fourier.py
        convention) of an eta-T orbit with fundamental Lambda / (eta b);
        mesh_frequency: Lambda; period_multiple: eta; theta: parameter vector;
        samples: comparison points per period; tol, flow_tol: see :func:`shoot`.
    Returns
        an :class:`OrbitDistance` (NaN distances and ``success=False`` when
        shooting failed).
    Raises
        ParameterError for invalid arguments.
    """
    system = check_system(system)
    check_periodic(system, "shooting")
    N = system.n_dof
    try:
        C = np.asarray(coefficients, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"coefficients must be an (N, 2R+1) array with N = {N}") from None
    if C.ndim != 2 or C.shape[0] != N or C.shape[1] % 2 != 1:
        raise ParameterError(f"coefficients must be an (N, 2R+1) array with N = {N}, got shape {C.shape}")
    if not np.all(np.isfinite(C)):
        raise ParameterError("coefficients must be finite")
    lam = check_positive(mesh_frequency, "mesh_frequency")
    eta = check_int(period_multiple, "period_multiple", minimum=1)
    th = check_theta(system, theta)
    samples = check_int(samples, "samples", minimum=8)
    P = period_of(system, lam, eta)
    omega = 2.0 * math.pi / P
    R = (C.shape[1] - 1) // 2
    r = np.arange(1, R + 1)
    x0 = np.concatenate([C[:, 0] + C[:, 1::2].sum(axis=1), omega * (C[:, 2::2] * r).sum(axis=1)])
    sh = shoot(system, x0, lam, period_multiple=eta, theta=th, tol=tol, flow_tol=flow_tol, multipliers=False)
    if not sh.success:
        return OrbitDistance(math.nan, math.nan, math.nan, sh, False, f"shooting failed: {sh.message}", samples)
    # sampled on the flow map Newton converged on (or the next ones where that run fails)
    X, failures = None, []
    for m, t in fallback_settings(sh.method, sh.flow_tol):
        F = period_integrator(system.rhs, system.n_state, system.layout.size, t, m, samples)
        try:
            X = np.array(cvodes_call(F, x0=sh.x0, p=flow_parameters(lam, th, P))["xf"], dtype=float)
            break
        except CvodesFailure as exc:
            failures.append(f"{settings_name(m, t)}: {exc}")
    if X is None:
        return OrbitDistance(math.nan, math.nan, math.nan, sh, False,
                             f"CVODES failed sampling the shot orbit: {'; '.join(failures)}", samples)
    X = np.concatenate([sh.x0[:, None], X[:, :-1]], axis=1)  # t_q = q P / samples, q = 0..samples-1
    t = np.arange(samples) * (P / samples)
    ph = np.multiply.outer(t, r * omega)
    cs, sn = np.cos(ph), np.sin(ph)
    a, b = C[:, 1::2], C[:, 2::2]
    p = (C[:, 0] + cs @ a.T + sn @ b.T).T
    v = (omega * (cs @ (b * r).T - sn @ (a * r).T)).T
    diff = np.abs(np.concatenate([p, v]) - X)
    absolute = float(np.max(diff))
    scale = float(np.max(np.abs(X)))
    return OrbitDistance(
        absolute=absolute, relative=absolute / scale if scale > 0 else math.inf,
        displacement=float(np.max(diff[:N])), shooting=sh, success=True, message="ok", samples=samples,
    )


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class FlowJacobian(ValueEquality):
    """The flow map over one period and its derivatives (see :func:`flow_jacobian`).

    Attributes
    ----------
    xf : (2N,) array
        ``phi_P(x0; q)``.
    monodromy : (2N, 2N) array
        ``d phi_P / d x0``: the monodromy matrix when x0 lies on the orbit.
    parameter_derivative : (2N,) array
        ``d phi_P / d q`` (for the mesh frequency including the change of the period).
    success : bool
    message : str
    """

    xf: np.ndarray
    monodromy: np.ndarray
    parameter_derivative: np.ndarray
    success: bool
    message: str


@functools.lru_cache(maxsize=32)
def _flow_jacobian_function(rhs: ca.Function, n_state: int, n_theta: int, tol: float, integrator: str,
                            index: int) -> ca.Function:
    """``(x0, lam, theta, eta_b) -> (xf, d xf / d[x0; q])``; q is Lambda (index < 0) or theta[index].

    The flow and its derivatives come from one CVODES run of the state augmented with the
    variational equation ``X' = A X + [0, d f / d q]``, ``X(0) = [I, 0]``, in scaled time
    tau = t / P.  Measured on the baseline's 1T, 2T and 4T orbits with contact loss, it is 3-4x
    cheaper than ``casadi.jacobian`` of the integrator (CVODES forward sensitivities) at the same
    tolerance, with the same or better accuracy (monodromy within 1e-8 of a 1e-13 reference at 1e-11).
    """
    dae = scaled_flow(rhs, n_state, n_theta, time="period_multiple", variational="matrix",
                      parameter_index=None if index < 0 else index)
    # a run that stalls (e.g. started exactly on a backlash edge) fails within about a second
    F = flow_integrator("flow_jacobian", dae, 1.0, rtol=tol, atol=tol, method=integrator, max_num_steps=100_000)
    x0 = ca.MX.sym("x0", n_state)
    lam0 = ca.MX.sym("lam")
    th0 = ca.MX.sym("theta", n_theta)
    etab0 = ca.MX.sym("eta_b")
    X0 = np.hstack([np.eye(n_state), np.zeros((n_state, 1))]).ravel(order="F")
    out = F(x0=ca.vertcat(x0, ca.DM(X0)), p=ca.vertcat(lam0, th0, etab0))["xf"]
    jac = ca.reshape(out[n_state:], n_state, n_state + 1)
    return ca.Function("flow_jacobian", [x0, lam0, th0, etab0], [out[:n_state], jac])


@renamed_keywords(x0="initial_state", integrator="method")
def flow_jacobian(system: MechanicalSystem, initial_state, mesh_frequency: float, *, period_multiple: int = 1,
                  theta=None, parameter_index: int | None = None, flow_tol: float = FLOW_TOL,
                  method: str = "bdf") -> FlowJacobian:
    """The flow over one eta-T period from a state and its derivatives in that state and in one parameter.

    Takes
        system; initial_state: state [p; p'] at t = 0; mesh_frequency: Lambda (it sets
        the period ``P = 2 pi eta b / Lambda``); period_multiple: eta; theta:
        parameter vector (default ``system.theta``); parameter_index: None to
        differentiate with respect to Lambda (period included), or the flat
        index of the entry of theta; flow_tol: CVODES tolerance; method:
        ``"bdf"`` (default: on the baseline's orbits with contact loss its
        monodromy at 1e-11 is within ~1e-8 of a 1e-13 reference, Adams's within
        ~1e-6) or ``"adams"``.  Deprecated names: ``x0``, ``integrator``.
    Returns
        a :class:`FlowJacobian` (``success=False`` with NaN arrays when CVODES failed).
    Raises
        ParameterError for invalid arguments.
    """
    system, x, lam, eta, th = check_orbit_start(system, initial_state, mesh_frequency, period_multiple, theta)
    flow_tol = check_positive(flow_tol, "flow_tol")
    method = check_cvodes_method(method, "method")
    n, n_theta = system.n_state, system.layout.size
    if parameter_index is None:
        index = -1
    else:
        index = check_int(parameter_index, "parameter_index", minimum=0)
        if index >= n_theta:
            raise ParameterError(f"parameter_index must be below {n_theta} (the size of theta), got {index}")
    failures = []
    for m, t in fallback_settings(method, flow_tol):
        fn = _flow_jacobian_function(system.rhs, n, n_theta, t, m, index)
        try:
            xf, J = cvodes_call(fn, x, lam, th, float(eta * system.excitation_period))
        except CvodesFailure as exc:
            failures.append(f"{settings_name(m, t)}: {exc}")
            continue
        J = np.array(J, dtype=float)
        message = f"ok with {settings_name(m, t)} (CVODES failed with {'; '.join(failures)})" if failures else "ok"
        return FlowJacobian(np.array(xf, dtype=float).ravel(), J[:, :n], J[:, n].copy(), True, message)
    nan = np.full(n, np.nan)
    return FlowJacobian(nan, np.full((n, n), np.nan), nan.copy(), False, f"CVODES failed: {'; '.join(failures)}")
