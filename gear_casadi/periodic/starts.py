"""Starts for the harmonic-balance Newton: the first orbit of a branch, from anywhere.

Plain Newton from the static configuration (the linear solution) converges away from
resonance; near a contact-loss resonance the static configuration lies outside the basin
of every orbit and the iteration stalls on a kink of the dead zone.  A *start* is one way of
producing a converged :class:`~gear_casadi.periodic.orbit.PeriodicOrbit` at a
given mesh frequency; :func:`find_orbit` tries them as a ladder, cheapest first, and records
in ``PeriodicOrbit.start_method`` the one that succeeded:

``"newton"``
    plain Newton (:func:`~gear_casadi.newton.newton_solve`) from the
    static configuration -- milliseconds, bit-identical to what a start always was;
``"damped-newton"``
    Newton with a backtracking (Armijo) line search on the residual norm
    (:func:`damped_newton_solve`): every accepted step decreases the norm;
``"continuation"``
    the branch through an easier orbit at a nearby mesh frequency (Newton from the static
    configuration at ``A * f`` for the factors of :class:`NearbyContinuation`) followed by
    pseudo-arclength continuation to ``A``, where it stops on the bound -- measured the most
    robust rung: a fold between the nearby orbit and A just sends the run back to its own
    start, and the other side is tried;
``"homotopy"``
    pseudo-arclength continuation in the excitation amplitude: every stiffness, force and
    transmission-error harmonic scaled by ``s`` from 0 (where the static configuration is an
    exact orbit) to 1, through the folds in s;
``"integration"``
    numerical integration (CVODES, :func:`~gear_casadi.ni.integration.simulate`) from rest,
    or from a given state, to the steady state at A; its period is detected on the Poincaré
    section and the samples of the last period are fitted (DFT) to the series, which starts
    Newton (damped Newton when plain Newton does not converge).  A steady state of another
    period is said so and not used.

``start_on`` picks among coexisting motions: ``"auto"`` the first rung that converges;
``"ni"`` the orbit integration from rest reaches (the plain-Newton orbit when it is the same
one, the ladder when integration settles on another period); ``"lowest"`` / ``"highest"``
every rung run and the orbit of smallest / largest r.m.s. (Eq. 14a, norm over the
coordinates) kept; a state vector ``[p; p']``: the orbit integration from that state reaches.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..errors import ConvergenceError, ParameterError
from ..model.system import MechanicalSystem
from .options import START_CHOICES
from .harmonic_balance import HarmonicBalanceFunctions, residual_norm
from .orbit import PeriodicOrbit, embed_coefficients, initial_coefficients
from ..newton import newton_solve

__all__ = [
    "AmplitudeHomotopy",
    "DampedNewton",
    "IntegrationSeed",
    "NearbyContinuation",
    "Newton",
    "START_METHODS",
    "StartAttempt",
    "StartLadder",
    "check_start_on",
    "damped_newton_solve",
    "find_orbit",
]

#: The values of ``PeriodicOrbit.start_method`` and ``Branch.start_method`` ("" where none applies).
START_METHODS = ("initial", "newton", "damped-newton", "continuation", "integration", "homotopy")

#: Period-detection floor of an integration that seeds Newton: above the ~1e-5 jitter that impacts leave in
#: the Poincaré samples at CVODES's default tolerances (a seed only has to be close; Newton decides).
SEED_PERIOD_ATOL = 1e-4

#: The excitation entries of theta the homotopy scales.
_EXCITATION = ("stiffness_harmonics", "force_harmonics", "transmission_error_harmonics")


def damped_newton_solve(fun, y0, *, tol: float, max_iter: int = 40, armijo: float = 1e-4,
                        min_damping: float = 2.0 ** -12, history: list | None = None):
    """Newton with a backtracking line search on the residual norm (Armijo-type).

    ``fun(y) -> (F, J, norm)`` as for :func:`~gear_casadi.newton.newton_solve`,
    and the same return value ``(y, norm, iterations, converged, J)``.  Each iteration takes
    the Newton step ``dy = J^-1 F`` scaled by the largest ``alpha`` in 1, 1/2, 1/4, ... for
    which ``norm(y - alpha dy) <= (1 - armijo alpha) norm(y)``; below ``min_damping`` the
    iteration stops (a stationary point of the norm, typically a kink of the dead zone).  The
    accepted norms therefore decrease monotonically; ``history`` (a list) receives them,
    the start's first.
    """
    y = np.array(y0, dtype=float)
    F, J, nrm = fun(y)
    if history is not None:
        history.append(nrm)
    it = 0
    while nrm > tol and it < max_iter:
        try:
            dy = np.linalg.solve(J, F)
        except np.linalg.LinAlgError:
            break
        if not np.all(np.isfinite(dy)):
            break
        alpha = 1.0
        while alpha >= min_damping:
            yt = y - alpha * dy
            Ft, Jt, nt = fun(yt)
            if np.isfinite(nt) and nt <= (1.0 - armijo * alpha) * nrm:
                break
            alpha *= 0.5
        else:
            break
        y, F, J, nrm = yt, Ft, Jt, nt
        it += 1
        if history is not None:
            history.append(nrm)
    return y, nrm, it, bool(nrm <= tol), J


@dataclass(frozen=True)
class StartAttempt:
    """One rung tried: its ``method``, whether it converged, what it did (``detail``), the orbit."""

    method: str
    success: bool
    detail: str
    orbit: PeriodicOrbit | None = None


@dataclass(frozen=True)
class _Problem:
    """The harmonic-balance equations at one mesh frequency, as the rungs see them."""

    system: MechanicalSystem
    functions: HarmonicBalanceFunctions
    mesh_frequency: float
    theta: np.ndarray
    tol: float
    max_iter: int
    options: object = None  # ContinuationOptions of the caller (for the continuation rung)

    def fun(self, theta=None, mesh_frequency=None):
        fns, scale = self.functions, self.system.forcing_scale
        th = self.theta if theta is None else theta
        lam = self.mesh_frequency if mesh_frequency is None else mesh_frequency

        def f(u):
            r, ju, _ = fns.evaluate(u, lam, th)
            return r, ju, residual_norm(r, scale)
        return f

    def static(self) -> np.ndarray:
        return initial_coefficients(self.system, self.functions.harmonics).ravel()

    def orbit(self, u, nrm, it, ok, method: str, mesh_frequency=None) -> PeriodicOrbit:
        fns = self.functions
        tol = self.tol
        msg = "converged" if ok else \
            f"Newton did not reach the tolerance {tol:g} (residual {nrm:.3g} after {it} iterations)"
        return PeriodicOrbit(
            mesh_frequency=float(self.mesh_frequency if mesh_frequency is None else mesh_frequency),
            period_multiple=fns.period_multiple, excitation_period=fns.excitation_period,
            coefficients=np.asarray(u, dtype=float).reshape(self.system.n_dof, -1), residual_norm=float(nrm),
            iterations=int(it), success=bool(ok), message=msg, samples=fns.samples,
            start_method=method if ok else "")

    def newton(self, u0, method: str, damped_after: bool = False):
        """Plain Newton from u0 (then damped Newton from u0 when asked and plain failed)."""
        u, nrm, it, ok, _ = newton_solve(self.fun(), u0, tol=self.tol, max_iter=self.max_iter)
        if not ok and damped_after:
            u2, nrm2, it2, ok2, _ = damped_newton_solve(self.fun(), u0, tol=self.tol, max_iter=2 * self.max_iter)
            if ok2 or nrm2 < nrm:
                u, nrm, it, ok = u2, nrm2, it + it2, ok2
        return self.orbit(u, nrm, it, ok, method)


def _residual_text(orbit: PeriodicOrbit) -> str:
    return f"residual {orbit.residual_norm:.3g} after {orbit.iterations} iterations"


@dataclass(frozen=True)
class Newton:
    """Plain Newton from the static configuration."""

    name: str = "newton"

    def __call__(self, problem: _Problem) -> StartAttempt:
        o = problem.newton(problem.static(), self.name)
        return StartAttempt(self.name, o.success, "Newton from the static configuration: "
                            + ("converged" if o.success else _residual_text(o)), o if o.success else None)


@dataclass(frozen=True)
class DampedNewton:
    """Newton with a backtracking line search, from the static configuration."""

    name: str = "damped-newton"
    max_iter: int = 40

    def __call__(self, problem: _Problem) -> StartAttempt:
        u, nrm, it, ok, _ = damped_newton_solve(problem.fun(), problem.static(), tol=problem.tol,
                                                max_iter=self.max_iter)
        o = problem.orbit(u, nrm, it, ok, self.name)
        return StartAttempt(self.name, ok, "damped Newton from the static configuration: "
                            + ("converged" if ok else f"stalled at {_residual_text(o)}"), o if ok else None)


@dataclass(frozen=True)
class NearbyContinuation:
    """Newton at ``A * factor`` (nearest first), then the branch from there continued to A.

    The continuation stops where the mesh frequency reaches A (the bound of the run; the
    last point is corrected onto it).  A branch that folds back before A ends on its own
    start instead, and the next factor is tried.
    """

    name: str = "continuation"
    factors: tuple[float, ...] = (1.1, 0.9, 1.25, 0.75, 1.5, 0.5, 2.0)
    max_points: int = 4000

    def __call__(self, problem: _Problem) -> StartAttempt:
        return self.attempts(problem, every=False)[0]

    def attempts(self, problem: _Problem, *, every: bool) -> list[StartAttempt]:
        """The first success (or one failure naming every factor); ``every``: one attempt per success."""
        from .continuation import ContinuationOptions, continue_branch
        from .branch import BranchEnd

        A = problem.mesh_frequency
        opts = problem.options if problem.options is not None else ContinuationOptions(tol=problem.tol)
        opts = replace(opts, max_points=self.max_points)  # the caller's max_points bounds its branch, not this
        notes, found = [], []
        for f in self.factors:
            lam = A * f
            o = _at(problem, lam)
            if not o.success:
                notes.append(f"{lam:.4g}: no Newton start")
                continue
            br = continue_branch(problem.system, o, bounds=(min(lam, A), max(lam, A)), direction=1 if A > lam else -1,
                                 options=opts, stability=None, functions=problem.functions)
            if br.end == BranchEnd.INTERRUPTED:
                raise KeyboardInterrupt
            last = float(br.mesh_frequency[-1])
            if br.end != BranchEnd.REACHED or abs(last - A) > 1e-9 * A:
                why = "folded back" if br.end == BranchEnd.REACHED else str(br.end)
                notes.append(f"{lam:.4g}: {why} at {last:.4g}")
                continue
            orbit = problem.newton(br.coefficients[-1].ravel(), self.name)
            if not orbit.success:
                notes.append(f"{lam:.4g}: reached A but {_residual_text(orbit)}")
                continue
            found.append(StartAttempt(self.name, True, f"continuation from mesh_frequency = {lam:.4g}", orbit))
            if not every:
                return found
        if found:
            return found
        return [StartAttempt(self.name, False, "continuation from a nearby mesh frequency: " + "; ".join(notes))]


def _at(problem: _Problem, mesh_frequency: float) -> PeriodicOrbit:
    """Plain Newton from the static configuration at another mesh frequency, else the orbit that
    integration from rest settles on there (a train with no mean load has no static contact to
    start Newton from)."""
    u, nrm, it, ok, _ = newton_solve(problem.fun(mesh_frequency=mesh_frequency), problem.static(),
                                     tol=problem.tol, max_iter=problem.max_iter)
    o = problem.orbit(u, nrm, it, ok, "newton", mesh_frequency=mesh_frequency)
    if o.success or np.any(problem.system.static_guess):
        return o
    seeded = IntegrationSeed()(replace(problem, mesh_frequency=mesh_frequency))
    return seeded.orbit if seeded.success else o


def _state_text(state) -> str:
    return "rest" if state is None else "[" + ", ".join(f"{x:g}" for x in np.asarray(state, dtype=float)) + "]"


@dataclass(frozen=True)
class IntegrationSeed:
    """Integrate from ``state`` (None: rest) to the steady state at A, fit it, Newton from the fit."""

    name: str = "integration"
    state: tuple | None = None
    transient: int = 400
    period_atol: float = SEED_PERIOD_ATOL

    def simulate(self, problem: _Problem):
        from ..ni.integration import simulate

        s = problem.system
        eta, E = problem.functions.period_multiple, s.excitation_period
        transient = max(E, (self.transient // E) * E)
        periods = E * max(16 // E + (16 % E > 0), 2 * eta)
        return simulate(s, problem.mesh_frequency, initial_state=None if self.state is None else list(self.state),
                        transient=transient, periods=periods, max_period_multiple=max(64, 2 * eta),
                        period_atol=self.period_atol, section_periods=0)

    def __call__(self, problem: _Problem, sim=None) -> StartAttempt:
        eta = problem.functions.period_multiple
        where = f"integration from {_state_text(self.state)}"
        if sim is None:
            try:
                sim = self.simulate(problem)
            except ParameterError as exc:  # e.g. a record too large for a long excitation period
                return StartAttempt(self.name, False, f"{where}: not run ({exc})")
        if not sim.success:
            return StartAttempt(self.name, False, f"{where}: {sim.message}")
        if sim.period_multiple != eta:
            found = ("no periodic motion (aperiodic or not settled)" if sim.period_multiple is None
                     else f"a {sim.period_multiple}T motion")
            return StartAttempt(self.name, False, f"{where} settled on {found}, not {eta}T")
        c = embed_coefficients(sim.coefficients, problem.functions.harmonics)
        o = problem.newton(c.ravel(), self.name, damped_after=True)
        detail = f"{where}: a {eta}T motion, its fit " + ("converged" if o.success else _residual_text(o))
        if not o.success and _floats(problem.system, o):
            detail += (" (the motion never touches a flank: it floats inside the backlash with its mean "
                       "undetermined, a continuum of orbits with no isolated one for the harmonic balance)")
        return StartAttempt(self.name, o.success, detail, o if o.success else None)


def _floats(system: MechanicalSystem, orbit: PeriodicOrbit) -> bool:
    """Whether ``orbit`` stays strictly inside every dead zone (no contact anywhere on it)."""
    if system.switching_offset is not None:
        return False  # switching surfaces that move in time: not decided here
    p = orbit.state(np.linspace(0.0, orbit.period, 256, endpoint=False))[: system.n_dof]
    sw = np.asarray(system.switching.map(p.shape[1])(p, system.theta))  # rows: delta - b, delta + b per element
    return bool(np.all(sw[0::2] < 0.0) and np.all(sw[1::2] > 0.0))


@dataclass(frozen=True)
class AmplitudeHomotopy:
    """Pseudo-arclength continuation in the excitation amplitude s from 0 (the static orbit) to 1.

    theta(s) scales every stiffness, force and transmission-error harmonic by s.  The curve
    (U(s), s) is followed by arclength, so it passes folds in s (where the orbit's amplitude
    jumps as the excitation grows); dS/ds is a central difference (exact where s enters
    affinely: stiffness, force and error harmonics outside a closed loop).  Where the curve
    crosses s = 1 the point is corrected onto it by Newton at s = 1.
    """

    name: str = "homotopy"
    first_step: float = 0.05
    max_step: float = 0.5
    min_step: float = 1e-5
    max_steps: int = 400
    corrector_iter: int = 8

    def __call__(self, problem: _Problem) -> StartAttempt:
        sys_ = problem.system
        names = dict(sys_.layout.entries)
        mask = np.zeros(len(problem.theta), dtype=bool)
        for k in _EXCITATION:
            if k in names:
                mask[sys_.layout.slice(k)] = True
        th1 = np.asarray(problem.theta, dtype=float)
        fns, lam, scale, tol = problem.functions, problem.mesh_frequency, sys_.forcing_scale, problem.tol

        def theta(s):
            t = th1.copy()
            t[mask] *= s
            return t

        def F(y):
            r, ju, _ = fns.evaluate(y[:-1], lam, theta(y[-1]))
            eps = 1e-6
            rp = fns.evaluate(y[:-1], lam, theta(y[-1] + eps))[0]
            rm = fns.evaluate(y[:-1], lam, theta(y[-1] - eps))[0]
            return r, np.column_stack([ju, (rp - rm) / (2 * eps)])

        def tangent(J, t_prev):
            A = np.vstack([J, t_prev[None, :]])
            b = np.zeros(len(t_prev))
            b[-1] = 1.0
            t = np.linalg.solve(A, b)
            return t / np.linalg.norm(t)

        y = np.concatenate([problem.static(), [0.0]])
        r, J = F(y)
        if residual_norm(r, scale) > tol:  # the static configuration is not an orbit (no mean load)
            return StartAttempt(self.name, False, "excitation homotopy: the static configuration is not an "
                                                  f"orbit without excitation (residual {residual_norm(r, scale):.3g})")
        t0 = np.zeros(len(y))
        t0[-1] = 1.0
        try:
            t = tangent(J, t0)
        except np.linalg.LinAlgError:
            return StartAttempt(self.name, False, "excitation homotopy: singular at s = 0")
        h, steps = self.first_step, 0
        while steps < self.max_steps:
            steps += 1
            yp = y + h * t
            yc, ok = yp.copy(), False
            for it in range(self.corrector_iter):
                r, Jc = F(yc)
                nrm = residual_norm(r, scale)
                if not np.isfinite(nrm):
                    break
                if nrm <= tol:
                    ok = True
                    break
                try:
                    dy = np.linalg.solve(np.vstack([Jc, t[None, :]]), np.concatenate([r, [t @ (yc - yp)]]))
                except np.linalg.LinAlgError:
                    break
                yc = yc - dy
            if ok and np.linalg.norm(yc - yp) <= 0.5 * h + 1e-12:
                try:
                    t_new = tangent(Jc, t)
                except np.linalg.LinAlgError:
                    t_new = None
                if t_new is not None and t_new @ t > 0.5:
                    if yc[-1] >= 1.0:
                        # crossed s = 1: Newton at s = 1 from the point interpolated on the chord
                        a = (1.0 - y[-1]) / (yc[-1] - y[-1])
                        o = problem.newton(((1 - a) * y + a * yc)[:-1], self.name, damped_after=True)
                        detail = f"excitation homotopy: {steps} arclength steps from s = 0 to 1"
                        if o.success:
                            return StartAttempt(self.name, True, detail, o)
                        return StartAttempt(self.name, False, f"{detail}, but Newton at s = 1: {_residual_text(o)}")
                    if yc[-1] < -0.5:
                        return StartAttempt(self.name, False, "excitation homotopy: the curve turned back "
                                                              "past s = 0")
                    y, t = yc, t_new
                    if it <= 3:
                        h = min(1.5 * h, self.max_step)
                    continue
            h *= 0.5
            if h < self.min_step:
                break
        return StartAttempt(self.name, False, f"excitation homotopy stopped at amplitude s = {y[-1]:.3g} "
                                              f"after {steps} arclength steps")


#: The ladder of ``start_on="auto"``, in the order tried (cost measured on the shipped models at R = 12:
#: Newton ms, damped Newton 0.01-0.1 s, continuation 0.01-0.5 s, homotopy 0.1-1.3 s, integration 1-2 s).
DEFAULT_LADDER = (Newton(), DampedNewton(), NearbyContinuation(), AmplitudeHomotopy(), IntegrationSeed())


def check_start_on(start_on, system: MechanicalSystem):
    """``start_on`` checked against ``system``: a choice of START_CHOICES, or a state as a tuple of floats."""
    if isinstance(start_on, str):
        if start_on not in START_CHOICES:
            raise ParameterError(f"start_on must be one of {', '.join(START_CHOICES)} or a state of "
                                 f"{system.n_state} numbers, got {start_on!r}")
        return start_on
    try:
        x = np.asarray(start_on, dtype=float)
    except (TypeError, ValueError):
        x = None
    if x is None or x.shape != (system.n_state,) or not np.all(np.isfinite(x)):
        raise ParameterError(f"start_on must be one of {', '.join(START_CHOICES)} or a state of {system.n_state} "
                             f"finite numbers {list(system.state_names)}, got {start_on!r}")
    return tuple(float(v) for v in x)


def _distance(a: PeriodicOrbit, b: PeriodicOrbit) -> float:
    return float(np.max(np.abs(a.coefficients - b.coefficients)) / (1.0 + np.max(np.abs(a.coefficients))))


#: Two converged orbits closer than this (max coefficient difference, relative) are one orbit.
SAME_ORBIT = 1e-6


def find_orbit(
    system: MechanicalSystem,
    mesh_frequency: float,
    *,
    functions: HarmonicBalanceFunctions,
    theta=None,
    tol: float = 1e-10,
    max_iter: int = 30,
    start_on="auto",
    options=None,
    ladder=None,
) -> PeriodicOrbit:
    """The eta-T orbit at ``mesh_frequency``, found by the start ladder (see the module docstring).

    ``functions`` fixes R, eta and Q; ``options`` (ContinuationOptions) serves the continuation
    rung; ``ladder`` replaces :data:`DEFAULT_LADDER` for ``start_on`` "auto", "lowest" and
    "highest".  Returns the orbit with ``start_method`` set and ``message`` saying which start
    converged (and, for "ni", where integration went when it did not serve).

    Raises
    ------
    ConvergenceError
        When no start converged; the message names every start tried and how it failed.
    ParameterError
        For a bad ``start_on``.
    """
    choice = check_start_on(start_on, system)
    th = system.theta if theta is None else np.asarray(theta, dtype=float)
    problem = _Problem(system, functions, float(mesh_frequency), th, tol, max_iter, options)
    rungs = tuple(DEFAULT_LADDER if ladder is None else ladder)
    tried: list[StartAttempt] = []
    note = ""
    if isinstance(choice, tuple):
        a = IntegrationSeed(state=choice)(problem)
        tried.append(a)
        if a.success:
            return _finish(a, tried)
        raise ConvergenceError(_failure_text(problem, tried))
    if choice == "ni":
        first = Newton()(problem)
        tried.append(first)
        seed = IntegrationSeed()
        a = seed(problem)
        tried.append(a)
        if a.success:
            if first.success and _distance(first.orbit, a.orbit) <= SAME_ORBIT:
                return _finish(first, tried, "the orbit integration from rest reaches")
            return _finish(a, tried)
        note = a.detail
        rungs = tuple(r for r in rungs if not isinstance(r, (Newton, IntegrationSeed)))
        if first.success:
            return _finish(first, tried, note)
    if choice in ("lowest", "highest"):
        found = []
        for r in rungs:
            batch = r.attempts(problem, every=True) if isinstance(r, NearbyContinuation) else [r(problem)]
            tried += batch
            for a in batch:
                if a.success and all(_distance(a.orbit, b.orbit) > SAME_ORBIT for b in found):
                    found.append(a)
        if not found:
            raise ConvergenceError(_failure_text(problem, tried))
        size = [float(np.linalg.norm(a.orbit.rms)) for a in found]
        pick = found[int(np.argmin(size) if choice == "lowest" else np.argmax(size))]
        return _finish(pick, tried, f"the {choice} r.m.s. of {len(found)} distinct orbit(s) found")
    for r in rungs:
        a = r(problem)
        tried.append(a)
        if a.success:
            return _finish(a, tried, note)
    raise ConvergenceError(_failure_text(problem, tried))


def _finish(a: StartAttempt, tried, note: str = "") -> PeriodicOrbit:
    msg = f"converged (start: {a.detail}" + (f"; {note}" if note else "") + ")"
    return replace(a.orbit, message=msg, start_method=a.method)


def _failure_text(problem: _Problem, tried) -> str:
    eta = problem.functions.period_multiple
    return (f"no {eta}T orbit found at mesh_frequency = {problem.mesh_frequency:g}; tried "
            + "; ".join(a.detail for a in tried))


@dataclass(frozen=True)
class StartLadder:
    """The start ladder as a strategy for ``solve_orbit(..., start_strategy=StartLadder(...))``.

    ``start_on``, ``options`` and ``ladder`` as for :func:`find_orbit`.
    """

    start_on: object = "auto"
    options: object = None
    ladder: tuple | None = None

    def __call__(self, system, mesh_frequency, *, functions, theta=None, tol=1e-10, max_iter=30) -> PeriodicOrbit:
        return find_orbit(system, mesh_frequency, functions=functions, theta=theta, tol=tol, max_iter=max_iter,
                          start_on=self.start_on, options=self.options, ladder=self.ladder)
