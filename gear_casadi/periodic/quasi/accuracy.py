"""How accurate a branch of tori is: its r.m.s., mean and frequency against integration, and the
harmonic set a torus needs for a given accuracy.

* :func:`torus_accuracy`: the counterpart of :func:`gear_casadi.periodic.certify.branch_distance`
  for tori.  At a few stable points of a :class:`~gear_casadi.periodic.quasi.branch.TorusBranch`
  the motion is integrated (:func:`gear_casadi.ni.integration.simulate`) from the torus's own state
  at t = 0, ``Torus.state_at(0, 0)`` (so the integration follows the same attractor), and the
  r.m.s. and mean of every coordinate are compared, with the integration's classification, its
  Lyapunov exponent against the torus's, and, for a torus born at a Neimark-Sacker point, its
  rotation number against the torus's own frequency.
* :func:`choose_harmonic_set`: grows the orders of a box (H1 and H2 separately) or a diamond until
  the torus's r.m.s. and mean change by less than a target.

The r.m.s. is Eq. (14a)'s (sqrt(2) times the standard deviation of the alternating part, the mean
excluded), as ``simulate`` and ``TorusBranch.rms`` define it.  Over a record of a quasi-periodic
motion the plain time average (``simulate(...).rms``) converges only as 1 / (record length); the
comparison uses the weighted Birkhoff average with the bump weight exp(-1 / (s (1 - s))) over
the record (Das, Sander & Yorke, Nonlinearity 30 (2017), as :mod:`.stability` does for the
exponents), which converges faster than any power of the record length on a torus.  Both are
reported.  Relative errors: |delta rms| / rms and |delta mean| / max(|mean|, rms), per
coordinate, the worst over the coordinates.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import ConvergenceError, ParameterError
from ...model.system import as_system
from ...ni.integration import simulate
from .analysis import solve_torus
from .balance import Torus
from .branch import TorusBranch
from .continuation import correct_at_value
from .harmonics import HARMONIC_SET_KINDS, HarmonicSet
from .problem import TorusProblem

__all__ = ["HarmonicSetChoice", "TorusAccuracy", "TorusPointAccuracy", "birkhoff_mean", "choose_harmonic_set",
           "relative_changes", "torus_accuracy"]


def birkhoff_mean(x) -> np.ndarray:
    """The weighted Birkhoff average of samples x (S, ...) over axis 0, bump weight exp(-1 / (s (1 - s)))."""
    x = np.asarray(x, dtype=float)
    S = x.shape[0]
    if S < 3:
        raise ParameterError(f"x: expected at least 3 samples, got {S}")
    s = (np.arange(S) + 0.5) / S
    w = np.exp(-1.0 / (s * (1.0 - s)))
    w /= w.sum()
    return np.tensordot(w, x, axes=(0, 0))


def _rms_mean(x) -> tuple[np.ndarray, np.ndarray]:
    """(rms, mean) per column of samples x (S, N): Eq. (14a) from weighted averages."""
    mean = birkhoff_mean(x)
    return np.sqrt(2.0 * birkhoff_mean((x - mean) ** 2)), mean


def relative_changes(rms_a, mean_a, rms_b, mean_b) -> tuple[float, float]:
    """(worst |delta rms| / rms, worst |delta mean| / max(|mean|, rms)) over the coordinates, b the reference."""
    rms_a, mean_a, rms_b, mean_b = (np.asarray(v, dtype=float) for v in (rms_a, mean_a, rms_b, mean_b))
    tiny = np.finfo(float).tiny
    dr = np.abs(rms_a - rms_b) / np.maximum(np.abs(rms_b), tiny)
    dm = np.abs(mean_a - mean_b) / np.maximum(np.maximum(np.abs(mean_b), np.abs(rms_b)), tiny)
    return float(np.max(dr)), float(np.max(dm))


@dataclass(frozen=True)
class TorusPointAccuracy:
    """One branch point against integration.

    index, mesh_frequency : the point.  rms, mean : (N,) the torus's.  ni_rms, ni_mean : (N,) the
    integration's (weighted averages, see the module doc); ni_plain_rms : ``simulate``'s own plain
    average.  rms_error, mean_error : the worst relative differences.  motion, ni_lyapunov,
    ni_lyapunov_error : the integration's classification and largest Lyapunov exponent (1/time);
    exponent, exponent_error : the torus's deciding exponent (NaN when not computed).
    second_frequency, ni_second_frequency, frequency_error : a free torus's own frequency and the
    integration's (multiples of the mesh frequency; NaN for a forced torus), the distance between
    them modulo the first base frequency and up to sign, relative to the torus's.
    elapsed : seconds of the integration.
    """

    index: int
    mesh_frequency: float
    rms: np.ndarray
    mean: np.ndarray
    ni_rms: np.ndarray
    ni_mean: np.ndarray
    ni_plain_rms: np.ndarray
    rms_error: float
    mean_error: float
    motion: str
    ni_lyapunov: float
    ni_lyapunov_error: float
    exponent: float
    exponent_error: float
    second_frequency: float
    ni_second_frequency: float
    frequency_error: float
    elapsed: float

    @property
    def sign_agrees(self) -> bool | None:
        """The torus's deciding exponent and the integration's have the same sign (None: one is NaN)."""
        if not (math.isfinite(self.exponent) and math.isfinite(self.ni_lyapunov)):
            return None
        return bool(np.sign(self.exponent) == np.sign(self.ni_lyapunov))

    def to_dict(self) -> dict[str, Any]:
        d = {}
        for k, v in self.__dict__.items():
            d[k] = v.tolist() if isinstance(v, np.ndarray) else (None if isinstance(v, float) and math.isnan(v) else v)
        d["sign_agrees"] = self.sign_agrees
        return d


@dataclass(frozen=True)
class TorusAccuracy:
    """A branch of tori against integration (:func:`torus_accuracy`).

    rms_error, mean_error : the worst relative differences over the measured points (NaN when none
    could be measured); frequency_error : the worst of a free torus's frequency (NaN for forced tori).
    points : the :class:`TorusPointAccuracy` of each measured point; unmeasured : why a point
    could not be (its integration failed).  periods, transient : the integration's record and
    transient (mesh periods).  measure : what was compared.
    """

    rms_error: float
    mean_error: float
    frequency_error: float
    points: tuple[TorusPointAccuracy, ...]
    unmeasured: tuple[str, ...]
    periods: int
    transient: int
    measure: str

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready, for ``TorusBranch.accuracy`` (``dataclasses.replace(branch, accuracy=...)``)."""
        nan = (lambda v: None if math.isnan(v) else v)
        return {"rms_error": nan(self.rms_error), "mean_error": nan(self.mean_error),
                "frequency_error": nan(self.frequency_error), "points": [p.to_dict() for p in self.points],
                "unmeasured": list(self.unmeasured), "periods": self.periods, "transient": self.transient,
                "measure": self.measure}


def _pick(branch: TorusBranch, points: int) -> list[int]:
    """Up to ``points`` indices spread evenly in arclength over the stable points (all when stability is unknown)."""
    P = len(branch)
    if branch.stable is not None:
        ok = np.array([s is True for s in branch.stable])
        candidates = np.flatnonzero(ok) if ok.any() else np.arange(P)
    else:
        candidates = np.arange(P)
    arc = np.asarray(branch.arclength, dtype=float)[candidates]
    targets = np.linspace(arc[0], arc[-1], min(points, len(candidates)))
    return sorted({int(candidates[np.argmin(np.abs(arc - a))]) for a in targets})


def _frequency_distance(f_torus: float, f_ni: float, base: float) -> float:
    """|f_torus - (+-f_ni)| modulo ``base`` (a rotation number has no sign and is defined modulo the section's frequency)."""
    best = math.inf
    for f in (f_ni, -f_ni):
        d = (f_torus - f) / base
        best = min(best, abs(d - round(d)) * base)
    return best


def torus_accuracy(model_or_system, branch: TorusBranch, *, points: int = 4, periods: int = 2000,
                   transient: int = 200, samples_per_period: int = 32, rtol: float = 1e-9,
                   atol: float = 1e-11, section_periods: int | None = None) -> TorusAccuracy:
    """The branch's tori against integration at ``points`` of its stable points (see the module doc).

    Takes the model or system the branch was traced for, the branch, how many points (spread in
    arclength over the points whose torus is stable; over all when its stability was not
    computed), and the integration's record, transient (mesh periods, multiples of the system's
    excitation period), samples per mesh period, CVODES tolerances and ``section_periods``
    (``simulate``'s; None: its default).  The integration starts from the torus's state at t = 0.
    Returns a :class:`TorusAccuracy`.  Raises ParameterError for bad arguments or a branch of a
    model parameter other than the mesh frequency.
    """
    system = as_system(model_or_system, name="model")
    if not isinstance(branch, TorusBranch):
        raise ParameterError(f"branch: expected a TorusBranch, got {type(branch).__name__}")
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ParameterError(f"points: expected a positive integer, got {points!r}")
    if branch.parameter != "mesh_frequency":
        raise ParameterError(f"branch: traced in {branch.parameter!r}; torus_accuracy integrates the model's own "
                             "parameters, so it needs a branch in the mesh frequency")
    if len(branch) == 0:
        raise ParameterError("branch: it has no points")
    if branch.coefficients.shape[1] != system.n_dof:
        raise ParameterError(f"branch: {branch.coefficients.shape[1]} coordinates, the model has {system.n_dof}")
    extra = {} if section_periods is None else {"section_periods": section_periods}
    out, unmeasured = [], []
    exps = branch.lyapunov_exponents
    deciding = 1 if branch.free_frequency else 0
    for i in _pick(branch, points):
        lam = float(branch.mesh_frequency[i])
        torus = branch.torus(i)
        p, v = torus.state_at(0.0, 0.0)
        x0 = np.concatenate([p.ravel(), v.ravel()])
        t0 = time.perf_counter()
        r = simulate(system, lam, periods=periods, transient=transient, initial_state=x0,
                     samples_per_period=samples_per_period, rtol=rtol, atol=atol, **extra)
        elapsed = time.perf_counter() - t0
        if not r.success:
            unmeasured.append(f"point {i} (mesh frequency {lam:.6g}): {r.message}")
            continue
        ni_rms, ni_mean = _rms_mean(r.x[:, : system.n_dof])
        e_rms, e_mean = relative_changes(torus.rms, torus.mean, ni_rms, ni_mean)
        f_hb = f_ni = f_err = math.nan
        if branch.free_frequency:
            f_hb = float(branch.base_frequencies[i, 1]) / lam
            if r.base_frequencies and r.motion == "quasi-periodic":
                f_ni = float(r.base_frequencies[-1])
                f_err = _frequency_distance(f_hb, f_ni, float(branch.base_frequencies[i, 0]) / lam) / f_hb
        ex = ex_err = math.nan
        if exps is not None and exps.shape[1] > deciding:
            ex = float(exps[i, deciding])
            ex_err = float(branch.lyapunov_error[i]) if branch.lyapunov_error is not None else math.nan
        out.append(TorusPointAccuracy(
            index=i, mesh_frequency=lam, rms=torus.rms, mean=torus.mean, ni_rms=ni_rms, ni_mean=ni_mean,
            ni_plain_rms=np.asarray(r.rms, dtype=float), rms_error=e_rms, mean_error=e_mean, motion=r.motion,
            ni_lyapunov=float(r.lyapunov), ni_lyapunov_error=float(r.lyapunov_error), exponent=ex,
            exponent_error=ex_err, second_frequency=f_hb, ni_second_frequency=f_ni, frequency_error=f_err,
            elapsed=elapsed))

    def worst(name):
        vals = [getattr(p, name) for p in out if math.isfinite(getattr(p, name))]
        return max(vals) if vals else math.nan

    measure = (f"Eq. (14a) r.m.s. and mean per coordinate of the torus against CVODES (rtol {rtol:g}, atol {atol:g}) "
               f"from the torus's state at t = 0, {transient} mesh periods of transient, {periods} recorded at "
               f"{samples_per_period} samples per mesh period, weighted Birkhoff averages; at {len(out)} of "
               f"{len(branch)} branch points spread in arclength")
    return TorusAccuracy(rms_error=worst("rms_error"), mean_error=worst("mean_error"),
                         frequency_error=worst("frequency_error"), points=tuple(out), unmeasured=tuple(unmeasured),
                         periods=int(periods), transient=int(transient), measure=measure)


@dataclass(frozen=True)
class HarmonicSetChoice:
    """The harmonic set a torus needs (:func:`choose_harmonic_set`).

    harmonic_set : the chosen set; torus : its torus.  rms_change, mean_change : the worst relative
    changes of the r.m.s. and mean when each order of the chosen set is raised by ``step`` (the
    largest over the raised orders).  converged : both below the target; history : per set tried,
    ``(orders, rms_change, mean_change)`` against the set it was grown from.  message : what happened.
    """

    harmonic_set: HarmonicSet
    torus: Torus
    rms_change: float
    mean_change: float
    target: float
    converged: bool
    history: tuple[tuple[tuple[int, int], float, float], ...]
    message: str


def _transfer(torus: Torus, harmonic_set: HarmonicSet) -> np.ndarray:
    """The torus's coefficients on another set (pairs it lacks are zero)."""
    n = torus.coefficients.shape[0]
    C = np.zeros((n, harmonic_set.size))
    C[:, 0] = torus.coefficients[:, 0]
    where = {k: j for j, k in enumerate(torus.harmonic_set.pairs)}
    for j, k in enumerate(harmonic_set.pairs):
        if k in where:
            C[:, 1 + 2 * j: 3 + 2 * j] = torus.coefficients[:, 1 + 2 * where[k]: 3 + 2 * where[k]]
    return C


def choose_harmonic_set(model_or_system, mesh_frequency: float, *, target: float = 1e-3, kind: str = "box",
                        orders=(4, 4), step: int = 2, max_order: int = 24, initial: Torus | None = None,
                        tol: float = 1e-9) -> HarmonicSetChoice:
    """Grow the harmonic set of the torus at ``mesh_frequency`` until its r.m.s. and mean change by less than ``target``.

    kind : "box" (H1 and H2 grown separately: each order whose raise by ``step`` changes the
    torus by ``target`` or more is raised) or "diamond" (one order).  orders : the first set's
    ((H1, H2), or H for a diamond).  max_order : no order beyond it is tried.
    initial : the torus to start from (required for a periodic train, whose tori are free: a torus
    born at a Neimark-Sacker point, e.g. ``branch.torus(i)`` of a branch from
    :func:`~gear_casadi.periodic.quasi.analysis.tori_from_neimark_sacker`, its period multiple
    taken from ``mesh_frequency`` and its first base frequency); for a forced torus it is the
    first Newton guess (default: the static configuration).
    The change after one raise estimates the truncation error; it does not bound it.  A dead zone
    makes the series converge algebraically, and not monotonically, where a mesh loses contact:
    on the hunting-tooth reducer at Lambda = 1.2 the box 6 x 6 changes by 3.8e-4 when raised,
    against an error of 9.5e-4 from long integration.  Pass a target a few times below the
    accuracy wanted, and check it with :func:`torus_accuracy`.
    Returns a :class:`HarmonicSetChoice` (``converged`` False when ``max_order`` was reached
    first).  Raises ParameterError for bad arguments, ConvergenceError when Newton fails (or, for a
    free torus, lands on the periodic orbit, which solves the same equations: measured on the
    baseline at 2.39, a torus of the box 24 x 4 moved onto larger boxes).
    """
    system = as_system(model_or_system, name="model")
    if kind not in HARMONIC_SET_KINDS:
        raise ParameterError(f"kind: expected one of {', '.join(HARMONIC_SET_KINDS)}, got {kind!r}")
    if not (isinstance(target, (int, float)) and target > 0):
        raise ParameterError(f"target: expected a positive number, got {target!r}")
    if isinstance(step, bool) or not isinstance(step, int) or step < 1:
        raise ParameterError(f"step: expected a positive integer, got {step!r}")
    lam = float(mesh_frequency)
    if not lam > 0:
        raise ParameterError(f"mesh_frequency: expected a positive number, got {mesh_frequency!r}")
    current = HarmonicSet.of(kind, orders)
    probe = TorusProblem(system, current)
    free = probe.free
    if free:
        if not isinstance(initial, Torus):
            raise ParameterError(f"initial: {system.name} is periodic, so its tori have a free frequency; pass the "
                                 "torus to start from (e.g. a point of tori_from_neimark_sacker's branch)")
        eta = int(round(float(probe.multiples[0]) * lam / initial.base_frequencies[0]))
        if eta < 1 or abs(probe.multiples[0] * lam / eta - initial.base_frequencies[0]) > 1e-9 * lam:
            raise ParameterError(f"initial: its first base frequency {initial.base_frequencies[0]:.6g} is not the "
                                 f"mesh frequency {lam:g} over a whole period multiple")

    def solve(hset: HarmonicSet, guess: Torus | None) -> Torus:
        if not free:
            C = None if guess is None else _transfer(guess, hset)
            return solve_torus(system, lam, harmonic_set=hset, initial_coefficients=C, tol=tol)
        problem = TorusProblem(system, hset, period_multiple=eta)
        g = guess or initial
        C = _transfer(g, hset)
        y = problem.pack(C, lam, second_frequency=g.base_frequencies[1])
        y, norm, it = correct_at_value(problem, y, tol=tol, phase_reference=C)
        torus = problem.torus(y, norm, it)
        k2 = np.repeat([k[1] != 0 for k in hset.pairs], 2)
        if not np.sqrt(np.sum(torus.coefficients[:, 1:][:, k2] ** 2)) > 1e-8 * max(1.0, float(np.max(torus.rms))):
            # at fixed mesh frequency the periodic orbit solves the same equations, with w2 arbitrary
            raise ConvergenceError(f"the torus on the {hset.kind} {hset.orders} at mesh frequency {lam:g}: Newton "
                                   "reached the periodic orbit (no second-frequency content); continue the "
                                   "branch on this set instead (tori_from_neimark_sacker)")
        return torus

    def change(a: Torus, b: Torus) -> tuple[float, float]:
        dr, dm = relative_changes(a.rms, a.mean, b.rms, b.mean)
        if free:  # the free frequency too
            dr = max(dr, abs(a.base_frequencies[1] - b.base_frequencies[1]) / b.base_frequencies[1])
        return dr, dm

    torus = solve(current, None if free else initial)
    history = []
    while True:
        h1, h2 = current.orders
        if kind == "box":
            trials = [HarmonicSet.box(h1 + step, h2), HarmonicSet.box(h1, h2 + step)]
        else:
            trials = [HarmonicSet.diamond(h1 + step)]
        trials = [t for t in trials if max(t.orders) <= max_order]
        if not trials:
            dr = max(h[1] for h in history[-2:]) if history else math.nan
            dm = max(h[2] for h in history[-2:]) if history else math.nan
            return HarmonicSetChoice(current, torus, dr, dm, float(target), False, tuple(history),
                                     f"the orders reached max_order {max_order} before the torus changed by less "
                                     f"than {target:g}")
        results = []
        for t in trials:
            tt = solve(t, torus)
            dr, dm = change(torus, tt)
            history.append((t.orders, dr, dm))
            results.append((t, tt, dr, dm))
        dr = max(r[2] for r in results)
        dm = max(r[3] for r in results)
        if len(results) == (2 if kind == "box" else 1) and dr < target and dm < target:
            return HarmonicSetChoice(current, torus, dr, dm, float(target), True, tuple(history),
                                     f"raising each order of the {kind} {current.orders} by {step} changes the "
                                     f"r.m.s. by {dr:.2g} and the mean by {dm:.2g} (relative), below {target:g}")
        if kind == "box":
            grow = [max(r[2], r[3]) >= target for r in results]
            if len(results) == 2:
                n1 = h1 + step if grow[0] else h1
                n2 = h2 + step if grow[1] else h2
            else:  # one order already at max_order
                n1, n2 = results[0][0].orders
                if not grow[0]:
                    return HarmonicSetChoice(current, torus, dr, dm, float(target), False, tuple(history),
                                             f"the other order reached max_order {max_order}")
            current = HarmonicSet.box(n1, n2)
            torus = next((r[1] for r in results if r[0] == current), None) or solve(current, torus)
        else:
            current, torus = results[0][0], results[0][1]

