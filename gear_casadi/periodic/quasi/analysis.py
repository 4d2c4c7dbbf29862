"""Quasi-periodic motions of a train: one torus, a branch of tori, the tori born at Neimark-Sacker points.

* :func:`solve_torus`: the torus at one mesh frequency (Newton).
* :func:`torus_branch`: the branch of forced tori of a train with two base frequencies
  (incommensurate meshes), continued in the mesh frequency or a model parameter through folds.
* :func:`tori_from_neimark_sacker`: the branch of tori born at a Neimark-Sacker point of a
  periodic branch, the second frequency unknown.

Every branch point gets the Lyapunov exponents of its torus (:mod:`.stability`) unless
``stability=None``; a sign change of the deciding exponent is a ``"stability-change"`` special point.
"""

from __future__ import annotations

import time
from fractions import Fraction
from dataclasses import dataclass, replace

import numpy as np

from ...errors import ConvergenceError, ParameterError
from ...interrupt import guard
from ...model.system import as_system
from ..branch import BranchEnd
from .branch import TorusBranch, TorusSpecialPoint
from .continuation import TorusContinuationOptions, correct_at_value, trace_tori
from .harmonics import HarmonicSet, HypertimeGrid
from .neimark_sacker import torus_start
from .problem import TorusProblem
from .stability import stability_crossings, torus_stability

__all__ = ["DEFAULT_FORCED_SET", "TorusStabilityOptions", "solve_torus", "tori_from_neimark_sacker", "torus_at",
           "torus_branch"]

DEFAULT_FORCED_SET = HarmonicSet.box(10, 10)


@dataclass(frozen=True)
class TorusStabilityOptions:
    """How the stability of each torus of a branch is computed (:func:`.stability.torus_stability`).

    periods : the record in base periods (None: adaptive, the shortest of 80 and 200 base periods whose
    verdict is decided, else the default record of 400); steps_per_period : Magnus steps per
    base period (None: chosen from the Jacobian's size); exponents : how many exponents are kept.
    """

    periods: int | None = None
    steps_per_period: int | None = None
    exponents: int = 2

    def __post_init__(self):
        for name in ("periods", "steps_per_period"):
            x = getattr(self, name)
            if x is not None and (isinstance(x, bool) or not isinstance(x, int) or x < 1):
                raise ParameterError(f"TorusStabilityOptions.{name}: expected None or an integer >= 1, got {x!r}")
        if isinstance(self.exponents, bool) or not isinstance(self.exponents, int) or self.exponents < 1:
            raise ParameterError(f"TorusStabilityOptions.exponents: expected an integer >= 1, got {self.exponents!r}")


def _initial(problem: TorusProblem, initial_coefficients):
    n, S = problem.system.n_dof, problem.harmonic_set.size
    if initial_coefficients is None:
        C = np.zeros((n, S))
        C[:, 0] = np.asarray(problem.system.static_guess, dtype=float)
        return C
    C = np.asarray(initial_coefficients, dtype=float)
    if C.shape != (n, S):
        raise ParameterError(f"initial_coefficients: expected shape {(n, S)} ({n} coordinates on the "
                             f"{problem.harmonic_set.kind} set of orders {problem.harmonic_set.orders}), got {C.shape}")
    return C


def solve_torus(model_or_system, mesh_frequency: float, *, harmonic_set: HarmonicSet = DEFAULT_FORCED_SET,
                grid: HypertimeGrid | None = None, initial_coefficients=None, tol: float = 1e-9):
    """The forced torus of a train with two base frequencies at one mesh frequency.

    Newton from ``initial_coefficients`` (default: the static configuration).  Returns a
    :class:`~gear_casadi.periodic.quasi.balance.Torus` (base frequencies in the units of the mesh
    frequency).  Raises ParameterError for a periodic train (its tori have a free frequency:
    :func:`tori_from_neimark_sacker`) and ConvergenceError when Newton fails.
    """
    system = as_system(model_or_system, name="model")
    problem = TorusProblem(system, harmonic_set, grid=grid)
    if problem.free:
        raise ParameterError(f"{system.name}: its excitation has one base frequency, so its forced motions are "
                             "periodic (harmonic balance) and its tori are born at Neimark-Sacker points "
                             "(tori_from_neimark_sacker)")
    y = problem.pack(_initial(problem, initial_coefficients), float(mesh_frequency))
    y, norm, it = correct_at_value(problem, y, tol=tol)
    return problem.torus(y, norm, it)


#: the records (base periods) of the adaptive stability: the shortest that decides the verdict
ADAPTIVE_PERIODS = (80, 200)


def _stability(problem: TorusProblem, y, opts: "TorusStabilityOptions"):
    """The torus stability at y: with ``opts.periods`` None, the shortest record of
    :data:`ADAPTIVE_PERIODS` whose verdict is decided (stable or unstable), else the default record."""
    kw = dict(steps_per_period=opts.steps_per_period, exponents=max(opts.exponents, 2 if problem.free else 1),
              free_frequency=2 if problem.free else None)
    torus, params = problem.torus(y), problem.params(y)
    if opts.periods is not None:
        return torus_stability(problem.balance, torus, params, periods=opts.periods, **kw)
    w1, w2 = torus.base_frequencies
    for periods in ADAPTIVE_PERIODS:
        if periods * abs(w2) < 8 * w1:          # fewer than 8 turns of the second phase: not a record
            continue
        r = torus_stability(problem.balance, torus, params, periods=periods, **kw)
        if r.stable is not None:
            return r
    return torus_stability(problem.balance, torus, params, **kw)


def _branch(problem: TorusProblem, traced, stability, started: float, origin: str, extra_special=()) -> TorusBranch:
    P = len(traced.points)
    values = traced.points[:, -1].copy()
    lam = values if problem.index is None else np.full(P, problem.fixed_mesh_frequency)
    w = np.array([problem.base_frequencies(y) for y in traced.points])
    C = np.array([problem.coefficients(y) for y in traced.points])
    specials = [TorusSpecialPoint("fold", i + 1, v, v if problem.index is None else problem.fixed_mesh_frequency)
                for i, v in traced.folds] + list(extra_special)
    exps = err = stable = None
    end, message = traced.end, traced.message
    if stability is not None and P:
        opts = stability if isinstance(stability, TorusStabilityOptions) else TorusStabilityOptions()
        rows = []
        try:
            with guard():
                for y in traced.points:
                    rows.append(_stability(problem, y, opts))
        except KeyboardInterrupt:
            end, message = BranchEnd.INTERRUPTED, f"interrupted while computing stability ({len(rows)} of {P} points)"
        if rows:
            k = min(len(r.exponents) for r in rows)
            exps = np.full((P, k), np.nan)
            err = np.full(P, np.nan)
            stable = np.array([None] * P, dtype=object)
            for i, r in enumerate(rows):
                exps[i] = r.exponents[:k]
                err[i] = r.largest_error
                stable[i] = r.stable
            deciding = np.array([r.largest for r in rows])
            for c in stability_crossings(values[:len(rows)], deciding):
                specials.append(TorusSpecialPoint("stability-change", c.index + 1, c.value,
                                                  c.value if problem.index is None else problem.fixed_mesh_frequency))
    specials.sort(key=lambda s: s.index)
    return TorusBranch(
        parameter=problem.parameter, parameter_values=values, mesh_frequency=lam, base_frequencies=w,
        harmonic_set=problem.harmonic_set, coefficients=C, residual_norm=traced.residual_norm,
        arclength=traced.arclength, special_points=tuple(specials), success=bool(traced.end.complete),
        message=message, end=end, free_frequency=problem.free, period_multiple=problem.period_multiple,
        grid=(problem.balance.grid.n1, problem.balance.grid.n2), lyapunov_exponents=exps, lyapunov_error=err,
        stable=stable, coordinate_names=tuple(problem.system.coordinate_names),
        elapsed=time.perf_counter() - started, origin=origin)


def torus_branch(model_or_system, *, start: float, stop: float, harmonic_set: HarmonicSet = DEFAULT_FORCED_SET,
                 grid: HypertimeGrid | None = None, parameter: str = "mesh_frequency",
                 mesh_frequency: float | None = None, initial_coefficients=None,
                 continuation: TorusContinuationOptions | None = None,
                 stability: TorusStabilityOptions | str | None = "lyapunov", progress=None) -> TorusBranch:
    """The branch of forced tori of a train with two base frequencies from ``start`` towards ``stop``.

    ``parameter``: "mesh_frequency" (the base frequencies scale with it at fixed ratios) or a model
    parameter (theta entry, ``mesh_frequency`` fixed).  ``stability``: "lyapunov" (default
    options), a :class:`TorusStabilityOptions`, or None.
    Returns a :class:`TorusBranch`; ``success`` False (and ``end``) when it stopped short.
    """
    started = time.perf_counter()
    system = as_system(model_or_system, name="model")
    problem = TorusProblem(system, harmonic_set, grid=grid, parameter=parameter, mesh_frequency=mesh_frequency)
    if problem.free:
        raise ParameterError(f"{system.name}: its excitation has one base frequency, so its forced motions are "
                             "periodic (frequency_response) and its tori are born at Neimark-Sacker points "
                             "(tori_from_neimark_sacker)")
    stability = _stability_options(stability)
    opts = continuation or TorusContinuationOptions()
    y = problem.pack(_initial(problem, initial_coefficients), float(start))
    try:
        y, norm, _ = correct_at_value(problem, y, tol=opts.tol)
    except ConvergenceError as exc:
        if initial_coefficients is None and not np.any(system.parameter("force")):
            raise ConvergenceError(f"{system.name}: no torus found at {parameter} = {start:g} ({exc}): without a mean "
                                   "load the static start rests inside the backlash, where the dead zone has no "
                                   "stiffness (a singular Jacobian); pass initial_coefficients (e.g. from an "
                                   "integration's motion) or give the train a load") from None
        raise ConvergenceError(f"{system.name}: no torus found at {parameter} = {start:g} ({exc}); start the branch "
                               "away from a resonance or pass initial_coefficients") from None
    traced = trace_tori(problem, y, start=float(start), stop=float(stop), options=opts, progress=progress,
                        residual_norm=norm)
    return _branch(problem, traced, stability, started, origin="")


def tori_from_neimark_sacker(model_or_system, point, *, start: float, stop: float,
                             harmonic_set: HarmonicSet | None = None, grid: HypertimeGrid | None = None,
                             orbit_coefficients=None, period_multiple: int | None = None,
                             continuation: TorusContinuationOptions | None = None,
                             stability: TorusStabilityOptions | str | None = "lyapunov",
                             progress=None) -> TorusBranch:
    """The branch of tori born at a Neimark-Sacker ``point`` of a periodic branch, within [start, stop].

    ``point`` is a :class:`~gear_casadi.periodic.branch.SpecialPoint` of kind "neimark-sacker"
    (its series, mesh frequency, critical multiplier and period multiple are used; a
    ``period_multiple`` and ``orbit_coefficients`` given here override them).  The default
    harmonic set is a box of all the orbit's harmonics by 4 in the second frequency (on the
    baseline's 4T torus at 2.39 half the orbit's harmonics put its second frequency 4 % off
    integration's, all of them 0.4 %).
    The second frequency starts at alpha w1 / 2 pi from the critical multiplier exp(i alpha) and is
    an unknown of the continuation.  Returns a :class:`TorusBranch` (``free_frequency`` True).
    """
    started = time.perf_counter()
    if getattr(point, "kind", None) != "neimark-sacker":
        raise ParameterError(f"point: expected a neimark-sacker SpecialPoint, got {getattr(point, 'kind', point)!r}")
    system = as_system(model_or_system, name="model")
    eta = int(period_multiple or point.period_multiple)
    orbit = np.asarray(point.coefficients if orbit_coefficients is None else orbit_coefficients, dtype=float)
    R = (orbit.shape[1] - 1) // 2
    hset = harmonic_set or HarmonicSet.box(R, 4)
    lo, hi = sorted((float(start), float(stop)))
    if not lo <= point.mesh_frequency <= hi:
        raise ParameterError(f"start, stop: the range [{lo:g}, {hi:g}] does not contain the Neimark-Sacker point "
                             f"at mesh frequency {point.mesh_frequency:.6g}")
    problem = TorusProblem(system, hset, grid=grid, period_multiple=eta)
    opts = continuation or TorusContinuationOptions()
    y0, tangent, info = torus_start(problem, orbit, point.mesh_frequency, point.multiplier, tol=opts.tol)
    traced = trace_tori(problem, y0, start=lo, stop=hi, options=opts, progress=progress, tangent=tangent,
                        stop_condition=lambda y: _shrunk(problem, y))
    origin = (f"neimark-sacker of the {eta}T branch at mesh frequency {point.mesh_frequency:.6g} "
              f"(multiplier angle {np.angle(info['multiplier']):.4f} rad)")
    traced = _locked(traced, problem)
    return _branch(problem, traced, _stability_options(stability), started, origin)


#: a free torus whose series off the parent orbit (pairs with k2 != 0) falls below this fraction of its
#: alternating part has shrunk onto a periodic orbit
SHRUNK_TORUS = 1e-4


def torus_amplitude(problem: TorusProblem, y) -> float:
    """The share of a torus's alternating part off its periodic orbit: |C(k2 != 0)| / |C(k != 0)|."""
    C = problem.coefficients(y)
    k2 = np.array([k for _, k in problem.harmonic_set.pairs])
    off = np.repeat(k2 != 0, 2)
    alt = C[:, 1:]
    total = float(np.linalg.norm(alt))
    return float(np.linalg.norm(alt[:, off])) / total if total > 0 else 0.0


def _shrunk(problem: TorusProblem, y):
    """Why a free torus branch ends at y: it shrank onto a periodic orbit, or its second frequency reached 0."""
    w1, w2 = problem.base_frequencies(y)
    share = torus_amplitude(problem, y)
    if share < SHRUNK_TORUS:
        return (BranchEnd.RETURNED_TO_PARENT,
                f"the torus shrank onto a periodic orbit at {problem.parameter} = {float(y[-1]):.6g} (its part off "
                f"the orbit {share:.2g} of the motion)")
    if w2 <= 0:
        return (BranchEnd.LOCKED,
                f"the torus reached a 0:1 resonance at {problem.parameter} = {float(y[-1]):.6g}: its second "
                f"frequency fell to zero (its part off the orbit {share:.2g} of the motion), where tori lock onto "
                f"{problem.period_multiple}T orbits or break up")
    return None


#: the largest denominator q of a rotation number p/q at which a free torus branch is said to lock
LOCKING_DENOMINATOR = 12


def _locked(traced, problem: TorusProblem):
    """A free torus branch whose corrector gave up with its rotation number closing on p/q (q small): LOCKED."""
    if traced.end != BranchEnd.MIN_STEP or len(traced.points) < 4:
        return traced
    rho = np.array([problem.base_frequencies(y)[1] / problem.base_frequencies(y)[0] for y in traced.points[-4:]])
    target = Fraction(float(rho[-1])).limit_denominator(LOCKING_DENOMINATOR)
    gaps = np.abs(rho - float(target))
    if not (gaps[-1] < 0.01 and gaps[-1] <= gaps[0]):
        return traced
    q = target.denominator * problem.period_multiple
    message = (f"the torus reached a {target.numerator}:{target.denominator} resonance at {problem.parameter} = "
               f"{traced.points[-1][-1]:.6g}: its rotation number w2/w1 = {rho[-1]:.4f} closes on "
               f"{target.numerator}/{target.denominator}, where tori lock onto a {q}T orbit or break up")
    return replace(traced, end=BranchEnd.LOCKED, message=message)


def _stability_options(stability):
    if stability is None or isinstance(stability, TorusStabilityOptions):
        return stability
    if stability == "lyapunov":
        return TorusStabilityOptions()
    raise ParameterError(f"stability: expected 'lyapunov', a TorusStabilityOptions or None, got {stability!r}")


def torus_at(model_or_system, branch: TorusBranch, value: float, *, tol: float = 1e-9):
    """The torus of ``branch`` at exactly ``value`` of its parameter, by Newton from the branch.

    The start is the linear interpolation between the two branch points that bracket ``value``
    (the first pair along the branch); the parameter is held and, for a free torus, the phase fixed
    against the interpolated series.  A free torus that Newton pulled onto its periodic orbit (its part
    off the orbit under half of the bracketing points') is refused.  Returns a
    :class:`~gear_casadi.periodic.quasi.balance.Torus`.  Raises ParameterError when no two points
    bracket ``value`` and ConvergenceError when Newton fails.
    """
    system = as_system(model_or_system, name="model")
    problem = TorusProblem(system, branch.harmonic_set, parameter=branch.parameter,
                           mesh_frequency=None if branch.parameter == "mesh_frequency" else branch.mesh_frequency[0],
                           period_multiple=branch.period_multiple)
    v = branch.parameter_values
    pairs = [i for i in range(len(v) - 1) if min(v[i], v[i + 1]) <= value <= max(v[i], v[i + 1])]
    if not pairs:
        raise ParameterError(f"value: {value:g} is outside the branch's range [{v.min():g}, {v.max():g}] of "
                             f"{branch.parameter}")
    i = pairs[0]
    s = 0.0 if v[i + 1] == v[i] else (value - v[i]) / (v[i + 1] - v[i])

    def y_of(j):
        return problem.pack(branch.coefficients[j], float(v[j]),
                            float(branch.base_frequencies[j, 1]) if problem.free else None)

    y = (1 - s) * y_of(i) + s * y_of(i + 1)
    y[-1] = float(value)
    y, norm, it = correct_at_value(problem, y, tol=tol, phase_reference=y[:problem.n_coefficients].copy())
    if problem.free:
        share = torus_amplitude(problem, y)
        around = min(torus_amplitude(problem, y_of(i)), torus_amplitude(problem, y_of(i + 1)))
        if share < 0.5 * around:
            raise ConvergenceError(f"torus_at {branch.parameter} = {value:g}: Newton fell onto the periodic orbit "
                                   f"(part off the orbit {share:.2g}, {around:.2g} at the branch points around it)")
    return problem.torus(y, norm, it)
