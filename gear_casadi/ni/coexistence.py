"""Coexisting steady motions at one mesh frequency, found from many initial states.

Every initial state (at t = 0, a Poincare section) is integrated with the
fixed-step loop of :mod:`gear_casadi.ni.fixed_step` for ``transient`` periods and
classified from ``record`` Poincare samples (period multiple, largest Lyapunov
exponent).  Runs that end on the same motion are grouped:

* periodic motions (mT) are the same when they have the same m and the same set
  of m Poincare points (up to ``same_tol``; the order of the points, i.e. the
  phase at which the run entered the orbit, does not matter);
* aperiodic motions are the same when the means and standard deviations of
  their Poincare samples agree within ``aperiodic_rtol`` of the attractor's size.

For each motion: its type (``"2T"``, ``"chaotic"`` (positive exponent),
``"quasi-periodic"`` (the section on closed curves, exponent <= 0) or ``"aperiodic"`` (none of
these: a period longer than ``max_period_multiple``, not settled, ...); the classification of
:mod:`gear_casadi.ni.motion`), the mean and the paper's r.m.s. of Eq. (14a)
(:func:`gear_casadi.fourier.rms_eq14`, sqrt(2) x the standard deviation) of every
coordinate, its basin share among the initial states tried, a representative
initial state, the number of switching-surface crossings per period (0 for a
motion that never loses contact, i.e. a linear one), and for periodic motions
the Fourier coefficients over m excitation periods -- an ``(N, 2R+1)`` array in
the convention of :mod:`gear_casadi.fourier` with fundamental
``Lambda / (m * excitation_period)`` and time origin at the forcing's phase
zero -- ready to start the harmonic-balance solver on that orbit.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from ..model.system import MechanicalSystem
from .._equality import ValueEquality
from ..deprecation import renamed_keywords
from ..errors import ParameterError
from ..limits import check_int, check_positive
from ..progress import as_meter
from .fixed_step import DEFAULT_STEPS_PER_PERIOD, fixed_step_integrator
from ..fourier import coefficients_from_samples, rms_eq14
from .lyapunov import default_tangent
from .motion import classify_motion
from .periodicity import DEFAULT_PERIOD_ATOL, DEFAULT_PERIOD_RTOL, PeriodDetection, detect_period_multiple

__all__ = [
    "CoexistenceResult",
    "SteadyMotion",
    "coexisting_motions",
    "grid_initial_states",
    "random_initial_states",
]


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class SteadyMotion(ValueEquality):
    """One distinct steady motion (see the module docstring).

    ``kind`` is ``"mT"``, ``"quasi-periodic"``, ``"chaotic"``, ``"aperiodic"`` or ``"diverged"``;
    ``period_multiple`` m of an mT motion, None for the others;
    ``mean``/``rms`` are ``(n_dof,)`` (``rms`` Eq. 14a); ``orbit_state`` is a state on the motion at
    a Poincare section (t = 0 mod P); ``poincare`` its distinct section points
    ``(m, n_state)`` for an mT motion, the recorded samples otherwise;
    ``fourier`` ``(n_dof, 2R+1)`` (None when aperiodic) with fundamental
    ``fundamental``; ``members`` the indices of the initial states that reached it.
    """

    kind: str
    period_multiple: int | None
    lyapunov: float
    mean: np.ndarray
    rms: np.ndarray
    basin_share: float
    count: int
    initial_state: np.ndarray
    members: np.ndarray
    orbit_state: np.ndarray
    poincare: np.ndarray
    switching_crossings: int
    fourier: np.ndarray | None
    fundamental: float | None
    harmonics: int


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class CoexistenceResult(ValueEquality):
    """All motions found at ``mesh_frequency``, most frequent first.

    ``labels[k]`` is the index into ``motions`` of the motion reached from
    ``initial_states[k]``.
    """

    mesh_frequency: float
    motions: tuple[SteadyMotion, ...]
    initial_states: np.ndarray
    labels: np.ndarray
    options: Mapping[str, Any]
    success: bool
    message: str

    def summary(self) -> list[dict]:
        """One JSON-ready dictionary per motion (without the large arrays); ``rms`` is Eq. (14a)."""
        return [{
            "kind": m.kind, "period_multiple": m.period_multiple, "lyapunov": m.lyapunov,
            "mean": m.mean.tolist(), "rms": m.rms.tolist(), "basin_share": m.basin_share, "count": m.count,
            "initial_state": m.initial_state.tolist(), "orbit_state": m.orbit_state.tolist(),
            "switching_crossings": m.switching_crossings, "fundamental": m.fundamental,
        } for m in self.motions]


def grid_initial_states(bounds, points) -> np.ndarray:
    """The Cartesian grid of initial states.

    ``bounds`` is one ``(low, high)`` pair per state component and ``points``
    an int (same for all) or one int per component (1 means the midpoint).
    Returns a ``(prod(points), n_state)`` array in a fixed order.
    """
    b = _bounds(bounds)
    n = len(b)
    pts = [points] * n if np.ndim(points) == 0 else list(points)
    if len(pts) != n or any(isinstance(k, bool) or int(k) != k or k < 1 for k in pts):
        raise ParameterError(f"points must be a positive integer or {n} positive integers, got {points!r}")
    axes = [np.array([(lo + hi) / 2]) if int(k) == 1 else np.linspace(lo, hi, int(k)) for (lo, hi), k in zip(b, pts)]
    return np.array(list(itertools.product(*axes)), dtype=float)


def random_initial_states(bounds, count: int, *, seed: int = 0) -> np.ndarray:
    """``count`` initial states drawn uniformly in ``bounds`` by a seeded generator (reproducible)."""
    b = _bounds(bounds)
    if isinstance(count, bool) or int(count) != count or count < 1:
        raise ParameterError(f"count must be a positive integer, got {count!r}")
    rng = np.random.default_rng(seed)
    lo, hi = b[:, 0], b[:, 1]
    return lo + (hi - lo) * rng.random((int(count), len(b)))


@renamed_keywords(max_period="max_period_multiple")
def coexisting_motions(
    system: MechanicalSystem,
    mesh_frequency: float,
    initial_states,
    *,
    transient: int = 1000,
    record: int = 64,
    steps_per_period: int = DEFAULT_STEPS_PER_PERIOD,
    max_period_multiple: int = 32,
    period_rtol: float = DEFAULT_PERIOD_RTOL,
    period_atol: float = DEFAULT_PERIOD_ATOL,
    same_tol: float = 1e-4,
    aperiodic_rtol: float = 0.15,
    harmonics: int | None = None,
    progress=None,
) -> CoexistenceResult:
    """Group the steady motions reached from ``initial_states`` at one Lambda.

    Takes the system, Lambda, a ``(K, n_state)`` array of initial states (see
    :func:`grid_initial_states`, :func:`random_initial_states`), the periods
    discarded and recorded, RK4 steps per mesh period, the periodicity test's
    options (``max_period_multiple``: the largest m sought; deprecated name ``max_period``), the grouping tolerances (``same_tol`` relative to
    1 + max |state|) and the number R of harmonics of the Fourier coefficients
    (default ``6 * m * excitation_period``, i.e. up to six times Lambda), and
    ``progress``, a meter of :mod:`gear_casadi.progress` updated after every initial
    state (closing it is the caller's).
    Returns a :class:`CoexistenceResult`.  Raises ParameterError on bad input.
    """
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system must be a MechanicalSystem, got {type(system).__name__}")
    meter = as_meter(progress)
    lam = check_positive(mesh_frequency, "mesh_frequency", what="a positive finite number")
    X0 = np.asarray(initial_states, dtype=float)
    if X0.ndim == 1:
        X0 = X0[None, :]
    if X0.ndim != 2 or X0.shape[1] != system.n_state or X0.shape[0] < 1 or not np.all(np.isfinite(X0)):
        raise ParameterError(f"initial_states must be a (K, {system.n_state}) array of finite numbers, "
                             f"got shape {np.shape(initial_states)}")
    for name, v, lo in (("transient", transient, 0), ("record", record, 2),
                        ("max_period_multiple", max_period_multiple, 1)):
        check_int(v, name, minimum=lo)
    if harmonics is not None and (isinstance(harmonics, bool) or int(harmonics) != harmonics or harmonics < 1):
        raise ParameterError(f"harmonics must be a positive integer or None, got {harmonics!r}")
    for name, v in (("same_tol", same_tol), ("aperiodic_rtol", aperiodic_rtol)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"{name} must be a positive number, got {v!r}")

    integ = fixed_step_integrator(system, steps_per_period=steps_per_period)
    P = integ.poincare_period(lam)
    # m = 0 stands for "no period" inside this function only; the motions get None
    runs = []
    for k, x0 in enumerate(X0):
        run = integ.advance_tangent(x0, default_tangent(system.n_state), lam, transient + record)
        samples = run.states[-record:]
        if not np.all(np.isfinite(samples)):
            runs.append((0, float("nan"), samples))
        else:
            det = detect_period_multiple(samples, max_period_multiple=max_period_multiple, rtol=period_rtol, atol=period_atol)
            runs.append((int(det.period_multiple or 0), float(np.mean(run.log_growth[-record:]) / P), samples))
        meter.update((k + 1) / len(X0), f"Lambda = {lam:g}: initial state {k + 1} of {len(X0)}")

    finite = [r[2] for r in runs if np.all(np.isfinite(r[2]))]
    scale = 1.0 + (max(float(np.max(np.abs(s))) for s in finite) if finite else 0.0)
    groups: list[list[int]] = []
    for k, (m, _, samples) in enumerate(runs):
        if not np.all(np.isfinite(samples)):
            groups.append([k])
            continue
        for g in groups:
            mg, _, sg = runs[g[0]]
            if mg != m or not np.all(np.isfinite(sg)):
                continue
            if m > 0:
                if _set_distance(samples[:m], sg[:m]) <= same_tol * scale:
                    g.append(k)
                    break
            else:
                size = max(float(np.max(np.ptp(samples, axis=0))), float(np.max(np.ptp(sg, axis=0))), 1e-12)
                if (np.max(np.abs(samples.mean(0) - sg.mean(0))) <= aperiodic_rtol * size
                        and np.max(np.abs(samples.std(0) - sg.std(0))) <= aperiodic_rtol * size):
                    g.append(k)
                    break
        else:
            groups.append([k])

    motions = []
    K = len(X0)
    N = system.n_dof
    for g in groups:
        rep = g[0]
        m, lyap, samples = runs[rep]
        members = np.array(g, dtype=int)
        lyaps = [runs[i][1] for i in g]
        exponent = float(np.mean(lyaps)) if np.all(np.isfinite(lyaps)) else float("nan")
        if not np.all(np.isfinite(samples)):
            motions.append(SteadyMotion(
                kind="diverged", period_multiple=None, lyapunov=float("nan"), mean=np.full(N, np.nan),
                rms=np.full(N, np.nan), basin_share=len(g) / K, count=len(g), initial_state=X0[rep].copy(),
                members=members, orbit_state=np.full(system.n_state, np.nan), poincare=samples,
                switching_crossings=0, fourier=None, fundamental=None, harmonics=0))
            continue
        orbit_state = samples[-1].copy()
        periods = m if m > 0 else record
        t, dense = integ.dense(orbit_state, lam, periods, start=transient + record)
        pos = dense[:-1, :N]
        crossings = _switching_crossings(system, dense[:, :N]) / periods
        if m > 0:
            R = int(harmonics) if harmonics is not None else 6 * m * system.excitation_period
            Q = pos.shape[0]
            full = coefficients_from_samples(pos, max(R, (Q - 1) // 2))
            rms = rms_eq14(full)
            mean = full[:, 0].copy()
            fourier = coefficients_from_samples(pos, R)
            fundamental = lam / (m * system.excitation_period)
            kind = f"{m}T"
        else:
            # Parseval: sqrt(sum A_r^2) = sqrt(2) * standard deviation (Eq. 14a without the factor 1/2).
            rms = np.sqrt(2.0) * pos.std(axis=0)
            mean = pos.mean(axis=0)
            fourier, fundamental, R = None, None, 0
            # the same classification as simulate and the sweeps (the exponent's sign decides)
            c = classify_motion(samples, detection=PeriodDetection(None, float("nan"), float("nan"), 0),
                                lyapunov=exponent)
            kind = c.motion if c.motion in ("chaotic", "quasi-periodic") else "aperiodic"
        pts = samples[:m].copy() if m > 0 else samples.copy()
        motions.append(SteadyMotion(
            kind=kind, period_multiple=m if m > 0 else None, lyapunov=exponent, mean=mean, rms=rms,
            basin_share=len(g) / K, count=len(g), initial_state=X0[rep].copy(), members=members, orbit_state=orbit_state, poincare=pts,
            switching_crossings=int(round(crossings)), fourier=fourier, fundamental=fundamental, harmonics=R))

    order = sorted(range(len(motions)), key=lambda i: (-motions[i].count, motions[i].period_multiple or 10**9,
                                                       float(motions[i].rms[0]) if np.isfinite(motions[i].rms[0]) else 0))
    motions = [motions[i] for i in order]
    labels = np.empty(K, dtype=int)
    for new, i in enumerate(order):
        labels[groups[i]] = new
    diverged = sum(m.count for m in motions if m.kind == "diverged")
    options = {"transient": transient, "record": record, "steps_per_period": integ.steps_per_period,
               "max_period": max_period_multiple, "period_rtol": period_rtol, "period_atol": period_atol,
               "same_tol": same_tol, "aperiodic_rtol": aperiodic_rtol, "harmonics": harmonics}
    return CoexistenceResult(
        mesh_frequency=lam, motions=tuple(motions), initial_states=X0.copy(), labels=labels, options=options,
        success=diverged == 0,
        message="ok" if diverged == 0 else f"{diverged} of {K} initial states diverged",
    )


def _bounds(bounds) -> np.ndarray:
    b = np.asarray(bounds, dtype=float)
    if b.ndim != 2 or b.shape[1] != 2 or b.shape[0] < 1 or not np.all(np.isfinite(b)) or np.any(b[:, 1] < b[:, 0]):
        raise ParameterError(f"bounds must be one (low, high) pair with low <= high per state component, got {bounds!r}")
    return b


def _set_distance(a: np.ndarray, b: np.ndarray) -> float:
    """Symmetric Hausdorff distance between two finite point sets."""
    d = np.linalg.norm(a[:, None, :] - b[None, :, :], axis=2)
    return float(max(d.min(axis=1).max(), d.min(axis=0).max()))


def _switching_crossings(system: MechanicalSystem, positions: np.ndarray) -> int:
    """Sign changes of the switching functions along a sampled trajectory."""
    sw = system.switching
    if sw.size1_out(0) == 0:
        return 0
    # A Function called with n columns evaluates column by column: no new graph per call.
    S = np.asarray(sw(positions.T, system.theta)).T
    signs = np.sign(S)
    return int(np.sum(signs[1:] * signs[:-1] < 0))
