"""One periodic orbit: the harmonic-balance solution at one mesh frequency, and the Newton solve for it.

:class:`PeriodicOrbit` is the result type; :func:`solve_orbit` solves the harmonic-balance
equations (:mod:`gear_casadi.periodic.harmonic_balance`) by Newton (:func:`gear_casadi.newton.newton_solve`
or ``casadi.rootfinder``) from a start (:func:`initial_coefficients`, :func:`embed_coefficients`)
or through a start strategy (:mod:`gear_casadi.periodic.starts`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import fourier
from .._equality import ValueEquality
from ..deprecation import renamed_keywords
from ..errors import ParameterError
from ..interrupt import guard
from ..limits import check_excited, check_mesh_frequency, check_periodic
from ..model.system import MechanicalSystem
from ..newton import newton_solve
from .harmonic_balance import HarmonicBalanceFunctions, hb_functions, residual_norm

__all__ = ["PeriodicOrbit", "embed_coefficients", "initial_coefficients", "solve_orbit"]


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class PeriodicOrbit(ValueEquality):
    """A harmonic-balance solution at one mesh frequency.

    ``coefficients`` is ``(N, 2R+1)``; ``rms`` is Eq. (14a) (mean excluded,
    sqrt(2) times the statistical r.m.s.); ``amplitudes[i, r-1]`` is
    ``A_{r/eta}`` of coordinate i (Eq. 14b) for n = 1.  ``start_method`` is the start that
    converged (:data:`gear_casadi.periodic.starts.START_METHODS`; "" when not recorded or not
    converged).
    """

    mesh_frequency: float
    period_multiple: int
    excitation_period: int
    coefficients: np.ndarray
    residual_norm: float
    iterations: int
    success: bool
    message: str
    samples: int = 0
    start_method: str = ""

    @property
    def harmonics(self) -> int:
        return (self.coefficients.shape[1] - 1) // 2

    @property
    def fundamental(self) -> float:
        return self.mesh_frequency / (self.period_multiple * self.excitation_period)

    @property
    def period(self) -> float:
        return 2 * np.pi / self.fundamental

    @property
    def mean(self) -> np.ndarray:
        return self.coefficients[:, 0].copy()

    @property
    def amplitudes(self) -> np.ndarray:
        return fourier.harmonic_amplitudes(self.coefficients)

    @property
    def rms(self) -> np.ndarray:
        return fourier.rms_eq14(self.coefficients)

    def state(self, t=0.0) -> np.ndarray:
        """State [p; p'] at time t (a (2N,) vector, or (2N, len(t)))."""
        p = fourier.evaluate(self.coefficients, t, self.fundamental)
        v = fourier.evaluate(self.coefficients, t, self.fundamental, derivative=1)
        return np.concatenate([p, v], axis=0)


def initial_coefficients(system: MechanicalSystem, harmonics: int) -> np.ndarray:
    """A start for Newton: the static configuration, no alternating part."""
    c = np.zeros((system.n_dof, 2 * harmonics + 1))
    c[:, 0] = system.static_guess
    return c


def embed_coefficients(coefficients: np.ndarray, harmonics: int, factor: int = 1) -> np.ndarray:
    """Re-express a series in a fundamental ``factor`` times lower, with ``harmonics`` terms.

    Harmonic r of the old series becomes harmonic ``factor * r``; terms beyond
    the new R are dropped, missing ones are zero.  ``factor = 2`` turns an
    eta-T orbit into its 2 eta-T representation (branch switching).
    """
    c = np.asarray(coefficients, dtype=float)
    out = np.zeros((c.shape[0], 2 * harmonics + 1))
    out[:, 0] = c[:, 0]
    R_old = (c.shape[1] - 1) // 2
    for r in range(1, R_old + 1):
        k = factor * r
        if k > harmonics:
            break
        out[:, 2 * k - 1] = c[:, 2 * r - 1]
        out[:, 2 * k] = c[:, 2 * r]
    return out


#: the static start of :func:`solve_orbit` (whose keyword ``initial_coefficients`` hides the function)
_static_start = initial_coefficients


@renamed_keywords(initial="initial_coefficients")
def solve_orbit(
    system: MechanicalSystem,
    mesh_frequency: float,
    *,
    harmonics: int | None = None,
    period_multiple: int = 1,
    samples: int | None = None,
    initial_coefficients=None,
    theta=None,
    tol: float = 1e-10,
    max_iter: int = 30,
    functions: HarmonicBalanceFunctions | None = None,
    newton: str = "numpy",
    start_strategy=None,
) -> PeriodicOrbit:
    """Solve the harmonic-balance equations (Eq. 9) at one mesh frequency by Newton.

    Parameters
    ----------
    harmonics : int, optional
        R; default :func:`gear_casadi.limits.default_harmonics` (12 on a train whose excitation
        repeats every mesh period).  A count below an excitation frequency is refused.
    initial_coefficients : (N, 2R'+1) array or PeriodicOrbit, optional
        Starting coefficients (re-sized to ``harmonics``); default: the static
        configuration.  (The old keyword ``initial`` still works, with a DeprecationWarning.)
    tol : float
        Convergence threshold on the scaled residual norm (RMS of the residual
        coefficients divided by ``system.forcing_scale``).
    functions : HarmonicBalanceFunctions, optional
        Pre-built (e.g. compiled) functions; default :func:`hb_functions`.
    newton : "numpy" or "rootfinder"
        Newton iterations in numpy on the CasADi residual and Jacobian (default),
        or ``casadi.rootfinder('newton')`` on the same graph.  Both use the same
        exact Jacobian and reach the same point; the rootfinder measured about
        10x slower per solve on this system (its sparse linear algebra and call
        overhead dominate at these sizes), so continuation uses the former.
    start_strategy : callable, optional
        None (default): one Newton run from ``initial_coefficients`` or the static configuration.
        Otherwise (``initial_coefficients`` must be None) the first orbit comes from
        ``start_strategy(system, mesh_frequency, functions=..., theta=..., tol=..., max_iter=...)``,
        e.g. ``gear_casadi.periodic.starts.StartLadder(start_on="ni")``: damped Newton,
        continuation from a nearby mesh frequency, integration to the steady state,
        excitation homotopy, the orbit picked among coexisting ones by ``start_on``.

    Returns
    -------
    PeriodicOrbit
        ``success`` is False (and the coefficients are the last iterate) when
        the norm did not reach ``tol``; ``start_method`` says which start converged.

    Raises
    ------
    ConvergenceError
        From a ``start_strategy`` that found no orbit (the message names every start tried).
    """
    mesh_frequency = check_mesh_frequency(mesh_frequency)
    check_periodic(system, "periodic harmonic balance")
    check_excited(system)
    fns = functions or hb_functions(system, harmonics=harmonics, period_multiple=period_multiple, samples=samples)
    th = system.theta if theta is None else np.asarray(theta, dtype=float)
    if start_strategy is not None:
        if initial_coefficients is not None:
            raise ParameterError("give either initial_coefficients or start_strategy, not both")
        if newton != "numpy":
            raise ParameterError(f"start_strategy needs newton='numpy', got {newton!r}")
        return start_strategy(system, mesh_frequency, functions=fns, theta=th, tol=tol, max_iter=max_iter)
    initial = initial_coefficients
    if initial is None:
        c0 = _static_start(system, fns.harmonics)
    else:
        c_init = initial.coefficients if isinstance(initial, PeriodicOrbit) else np.asarray(initial, dtype=float)
        if c_init.ndim != 2 or c_init.shape[0] != system.n_dof or c_init.shape[1] % 2 != 1:
            raise ParameterError(
                "initial_coefficients must be an (N, 2R+1) coefficient array with "
                f"N = {system.n_dof}, got shape {c_init.shape}")
        c0 = embed_coefficients(c_init, fns.harmonics)
    scale = system.forcing_scale

    def fun(u):
        r, ju, _ = fns.evaluate(u, mesh_frequency, th)
        return r, ju, residual_norm(r, scale)

    if newton == "rootfinder":
        rf = fns.rootfinder
        with guard():  # a Ctrl-C inside the rootfinder stays an interruption
            u = np.array(rf(c0.ravel(), np.concatenate([[mesh_frequency], th]))).ravel()
        stats = rf.stats()
        r, _, _ = fns.evaluate(u, mesh_frequency, th)
        nrm, it = residual_norm(r, scale), int(stats.get("iter_count", 0))
        ok = bool(np.all(np.isfinite(u)) and nrm <= tol)
    elif newton == "numpy":
        u, nrm, it, ok, _ = newton_solve(fun, c0.ravel(), tol=tol, max_iter=max_iter)
    else:
        raise ParameterError(f"newton must be 'numpy' or 'rootfinder', got {newton!r}")
    msg = "converged" if ok else f"Newton did not reach the tolerance {tol:g} (residual {nrm:.3g} after {it} iterations)"
    return PeriodicOrbit(
        mesh_frequency=float(mesh_frequency), period_multiple=fns.period_multiple,
        excitation_period=fns.excitation_period, coefficients=u.reshape(system.n_dof, -1),
        residual_norm=nrm, iterations=it, success=ok, message=msg, samples=fns.samples,
        start_method=("newton" if initial is None else "initial") if ok else "",
    )
