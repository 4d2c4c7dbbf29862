"""Pseudo-arclength continuation of harmonic-balance branches.

Problem, algorithm and options are kept apart: a branch is traced by
:func:`continue_branch` from a converged :class:`PeriodicOrbit`, with
:class:`ContinuationOptions` (immutable, validated) and an optional per-point
callback that may stop the run.  The paper's Eq. (10g) -- switching the control
parameter near singular points -- is replaced by the standard bordered system

    [ S(U, lambda)              ]         [ J_U  J_lambda ]
    [ t . (y - y_pred)          ] = 0,    [ t^T           ]  (Jacobian),

with y = [U; lambda], which passes folds in both directions.

Every point gets its Floquet multipliers (a pluggable stability method, by
default the cheap product method of :mod:`gear_casadi.stability.floquet`); changes of
stability and folds are located by regula falsi (Illinois) on the arclength to
``|Delta Lambda| <= locate_tol`` and stored as :class:`SpecialPoint` (:mod:`gear_casadi.periodic.special_points`).

The per-point work is arranged for speed without changing a single decision of the
algorithm (the accepted points and special points are those of a plain Newton on
``HarmonicBalanceFunctions.evaluate``, to rounding): the corrector writes residual and
Jacobian straight into one column-major bordered matrix and solves it in place with LAPACK
(:class:`~gear_casadi.periodic.problem.ContinuationProblem`), and with compiled functions the whole corrector is one call of their C library
(the same iteration, evaluations and LAPACK solves; see ``evaluators.AFTEvaluator.correct``); a step that
the drift test rejects gets no tangent; Floquet multipliers are computed without eigenvectors at
ordinary points (those of a special point come from the solver's last monodromy); the regula
falsi of a stability change skips the tangent it does not use; and one interrupt guard covers
the run.  Only a step that failed down to ``min_step`` leaves that path: its rescue (a line-search
corrector, then a finer time grid) runs in numpy.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..model.system import MechanicalSystem
from ..errors import ParameterError
from ..interrupt import guard
from ..limits import check_periodic
from .harmonic_balance import HarmonicBalanceFunctions, hb_functions, residual_norm
from .orbit import PeriodicOrbit
from .options import stability_method
from .problem import ContinuationProblem
from .special_points import call_stability, detect, exact_multipliers, merge_fold_clusters
from ..stability.multipliers import BRANCH_STABILITY_MARGIN, is_stable
from ..progress import as_meter
from .._equality import ValueEquality
from .branch import Branch, BranchEnd, SpecialPoint

__all__ = ["ContinuationOptions", "ContinuationPoint", "continue_branch", "StabilityMethod"]


@dataclass(frozen=True)
class ContinuationOptions:
    """Options of the pseudo-arclength algorithm (all keyword, immutable).

    step, min_step, max_step : arclength steps in the Euclidean norm of
        y = [coefficients; parameter].
    max_points : stop after this many accepted points.
    tol : scaled residual norm every accepted point must reach (see
        :func:`gear_casadi.periodic.harmonic_balance.residual_norm`).
    max_iter : corrector iterations per step; more means the step is halved.
    fast_iterations : a step converging in at most this many iterations grows.
    growth, shrink : step factors.
    min_cos_angle : reject a step whose new tangent makes an angle with the old
        one whose cosine is below this (guard against jumping branches).
    max_drift : reject a step whose corrector moved farther than
        ``max_drift * step`` from the predictor.
    corner_step : at steps below this the angle guard is relaxed (drift up to
        5 steps, any angle): the sampled dead zone makes the harmonic-balance
        branch piecewise smooth, with small corners where a time sample crosses
        a backlash edge, and a step this short cannot reach another part of the branch.
    locate_tol : special points are located to ``|Delta Lambda|`` below this.
    fold_merge : folds closer than this in arclength form one cluster: an even
        number of them cancels (a zig-zag of the piecewise-smooth branch where
        time samples cross a backlash edge), an odd number counts as one fold.
    cross_check : at every located stability change, shoot the exact orbit
        (Newton on the CVODES flow map) and compare its CVODES multipliers with
        the bulk method's; the largest difference is stored.
    """

    step: float = 0.02
    min_step: float = 1e-6
    max_step: float = 0.15
    max_points: int = 20000
    tol: float = 1e-10
    max_iter: int = 8
    fast_iterations: int = 3
    growth: float = 1.5
    shrink: float = 0.5
    min_cos_angle: float = 0.8
    max_drift: float = 0.5
    corner_step: float = 1e-3
    locate_tol: float = 1e-4
    fold_merge: float = 0.01
    cross_check: bool = True

    def __post_init__(self):
        for name in ("step", "min_step", "max_step", "tol", "locate_tol", "max_drift"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"ContinuationOptions.{name} must be a positive number, got {v!r}")
        if not self.min_step <= self.step <= self.max_step:
            raise ParameterError(
                f"ContinuationOptions: need min_step <= step <= max_step, got "
                f"{self.min_step!r} <= {self.step!r} <= {self.max_step!r}")
        if not (0 < self.shrink < 1 < self.growth):
            raise ParameterError(f"ContinuationOptions: need 0 < shrink < 1 < growth, got {self.shrink!r}, {self.growth!r}")
        if not (-1 < self.min_cos_angle < 1):
            raise ParameterError(f"ContinuationOptions.min_cos_angle must lie in (-1, 1), got {self.min_cos_angle!r}")
        if self.max_points < 2 or self.max_iter < 1:
            raise ParameterError(f"ContinuationOptions: max_points >= 2 and max_iter >= 1 needed, got {self.max_points}, {self.max_iter}")


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class ContinuationPoint(ValueEquality):
    """What a per-point callback receives."""

    index: int
    parameter: float
    mesh_frequency: float
    coefficients: np.ndarray
    multipliers: np.ndarray | None
    step: float


StabilityMethod = Callable[[np.ndarray, float, np.ndarray], tuple]
"""``(coefficients (N, 2R+1), mesh_frequency, theta) -> (multipliers, eigenvectors)``"""


def continue_branch(
    system: MechanicalSystem,
    start: PeriodicOrbit,
    *,
    bounds: tuple[float, float],
    direction: int = 1,
    parameter: str = "mesh_frequency",
    theta=None,
    options: ContinuationOptions | None = None,
    stability: StabilityMethod | str | None = "product",
    functions: HarmonicBalanceFunctions | None = None,
    initial_tangent: np.ndarray | None = None,
    stop_condition: Callable[[np.ndarray, np.ndarray], "str | tuple[str, str] | None"] | None = None,
    callback: Callable[[ContinuationPoint], bool | None] | None = None,
    progress=None,
    label: str = "",
    stop_plane: tuple[np.ndarray, np.ndarray, float] | None = None,
) -> Branch:
    """Trace a branch of eta-T motions from ``start`` until the parameter leaves ``bounds``.

    Parameters
    ----------
    start : PeriodicOrbit
        A converged orbit (e.g. from :func:`~gear_casadi.periodic.orbit.solve_orbit`).
    bounds : (low, high)
        Range of the continuation parameter; the run ends at the first point
        outside it (that point is corrected onto the bound).
    direction : +1 or -1
        Initial direction of the parameter.
    parameter : str
        ``"mesh_frequency"`` or one entry of theta, e.g. ``"force[0]"`` or
        ``"zeta[1,1]"`` (then Lambda stays at ``start.mesh_frequency``).
    stability : "product", "cvodes", a callable, or None
        How Floquet multipliers are computed at every point.
    initial_tangent : array, optional
        Tangent in y = [coefficients; parameter] to start along (branch switching).
    stop_condition : callable(y, y_prev) -> None, str or (end, message), optional
        Ends the run when not None: with the status ``end`` (a :class:`BranchEnd`
        value) and ``message``, or with a plain message and the status "stopped".
    callback : callable(ContinuationPoint) -> bool, optional
        Called at every accepted point; returning True stops the run (status "callback").
    progress : a meter of :mod:`gear_casadi.progress`, optional
        Its ``update(fraction, text)`` is called at every accepted point (closing it is
        the caller's).
    stop_plane : (point, normal, radius), optional
        Ends the run (status "stopped") at the first step that crosses the hyperplane
        through ``point`` normal to ``normal`` (both in y = [coefficients; parameter]),
        going the way ``normal`` points, within ``radius`` of ``point``; that last point is
        corrected onto the plane, as a point past a bound is corrected onto the bound.
        The joins of a branch traced with one R per segment (``harmonics="auto"``).

    A step that fails down to ``min_step`` (a grazing orbit: corners and gaps of the sampled
    branch) is rescued before the run gives up: the line-search corrector along the tangent and
    the secant, short steps and leaps (:func:`_rescue`), then the rest of the branch on twice the
    time samples, up to 8 times the first grid (:func:`_finer`; ``Branch.samples`` is the last grid,
    the message lists the raises).  A run started on a bound heading into the range that leaves
    through that bound is followed beyond it for one range width; unless it comes back into the
    range it ends there, cut back to the bound, "returned-to-start" (``success`` False).

    Returns
    -------
    Branch
        Its ``end`` (a :class:`BranchEnd`) says how the run ended; ``success`` is False
        and the points found so far are kept when the step fell below ``min_step``
        ("min-step", the message says where, the residual there and what was tried), the
        branch returned through its start bound ("returned-to-start") or the run was
        interrupted by KeyboardInterrupt ("interrupted").
    """
    check_periodic(system, "continuation of periodic motions")
    opts = options or ContinuationOptions()
    meter = as_meter(progress)
    if direction not in (1, -1):
        raise ParameterError(f"direction must be +1 or -1, got {direction!r}")
    lo, hi = float(min(bounds)), float(max(bounds))
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ParameterError(f"bounds must be two different finite numbers, got {bounds!r}")
    if not start.success:
        raise ParameterError(f"start orbit is not converged ({start.message})")
    fns = functions or hb_functions(system, harmonics=start.harmonics,
                                    period_multiple=start.period_multiple, samples=start.samples or None)
    th = system.theta if theta is None else np.asarray(theta, dtype=float)
    prob = ContinuationProblem(system, fns, parameter, th, start.mesh_frequency)
    stab = stability_method(system, fns, stability)
    cvodes = exact_multipliers(system, prob, fns) if (opts.cross_check and stab is not None) else None

    lam0 = start.mesh_frequency if prob.index is None else float(th[prob.index])
    y = np.concatenate([start.coefficients.ravel(), [lam0]])
    if initial_tangent is not None:
        t = np.asarray(initial_tangent, dtype=float)
        t = t / np.linalg.norm(t)
    else:
        e = np.zeros(prob.n + 1)
        e[-1] = float(direction)
        t = prob.tangent(y, e)
        if t[-1] * direction < 0:
            t = -t

    # a run started on a bound and heading into the range is asked for the other bound: leaving
    # through the one it started on (a fold turned it back) is no arrival
    start_bound = None
    if initial_tangent is None:
        at = 1e-12 * max(1.0, abs(lo), abs(hi))
        start_bound = lo if (direction > 0 and abs(lam0 - lo) <= at) else (
            hi if (direction < 0 and abs(lam0 - hi) <= at) else None)
    # how far beyond its start bound a branch turned back by a fold is followed (one range width;
    # the mesh frequency stays above half the start bound)
    outer = None
    if start_bound is not None:
        outer = start_bound - (hi - lo) if start_bound == lo else start_bound + (hi - lo)
        if prob.index is None:
            outer = max(outer, 0.5 * lo)
    excursion = None  # index of the first point beyond the start bound while following it there
    runaway = _RUNAWAY * max(1.0, float(np.max(np.abs(y[:-1]))))
    plane = None if stop_plane is None else _check_plane(stop_plane, prob.n + 1)
    N = system.n_dof
    pts_y, pts_t, pts_res, pts_mult, pts_vec, arc = [], [], [], [], [], []
    specials: list[SpecialPoint] = []

    def stability_at(yv):
        if stab is None:
            return None, None
        u, lam, thv = prob.split(yv)
        return call_stability(stab, u.reshape(N, -1), lam, thv, vectors=False)  # vectors: at special points

    def accept(yv, tv, res):
        m, vec = stability_at(yv)
        pts_y.append(yv.copy())
        pts_t.append(tv.copy())
        pts_res.append(res)
        pts_mult.append(m)
        pts_vec.append(vec)
        if arc:
            d = yv - pts_y[-2]
            arc.append(arc[-1] + math.sqrt(float(d @ d)))
        else:
            arc.append(0.0)

    r0, _ = prob.evaluate(y)
    accept(y, t, residual_norm(r0, prob.scale))
    ds = opts.step
    message, success, end = "", True, BranchEnd.REACHED
    rescues = 0
    samples0, raised = fns.samples, []  # the grid started on; (parameter, samples) of every raise
    t_start = time.perf_counter()
    try:
        # one guard for the whole run: the guards inside (CVODES, rootfinders) then cost nothing
        with guard():
            while True:
                if len(pts_y) >= opts.max_points:
                    message, end = f"stopped at max_points = {opts.max_points}", BranchEnd.MAX_POINTS
                    break
                y_prev, t_prev = pts_y[-1], pts_t[-1]
                y_pred = y_prev + ds * t_prev
                y_new, nrm, it, ok, J_new = prob.correct(y_pred, t_prev, tol=opts.tol, max_iter=opts.max_iter)
                if ok:
                    d = y_new - y_pred
                    drift = math.sqrt(float(d @ d))
                    # the drift test first: a step it rejects needs no tangent (one solve saved)
                    ok = drift <= (5.0 if ds <= opts.corner_step else opts.max_drift) * ds
                if ok:
                    try:
                        t_new = prob.tangent(y_new, t_prev, J_new)
                    except np.linalg.LinAlgError:
                        # a singular bordered matrix (e.g. an orbit that floats free of contact,
                        # its mean undetermined): a failed step, retried shorter or rescued
                        t_new, ok = None, False
                if ok:
                    if ds <= opts.corner_step:
                        ok = float(t_new @ t_prev) > 0.0
                    else:
                        ok = float(t_new @ t_prev) >= opts.min_cos_angle
                if not ok:
                    ds *= opts.shrink
                    if ds >= opts.min_step:
                        continue
                    y_before = pts_y[-2] if len(pts_y) > 1 else None
                    got, tried = _rescue(prob, opts, y_prev, t_prev, y_before)
                    if got is None and fns.samples < _MAX_SAMPLE_FACTOR * samples0:
                        # the rest of the branch on a finer grid, from the last point or one a few
                        # points back (away from the corner) re-solved there; the points after it go
                        first = 1 if len(pts_y) > 1 else 0
                        for back in sorted({len(pts_y) - 1, max(len(pts_y) - 4, first),
                                            max(len(pts_y) - 16, first)}, reverse=True):
                            finer, why = _finer(system, prob, fns, opts, pts_y[back], pts_t[back])
                            if finer is not None:
                                break
                        tried.append(why)
                        if finer is not None:
                            prob, fns, got = finer
                            raised.append((float(pts_y[back][-1]), fns.samples))
                            del pts_y[back:], pts_t[back:], pts_res[back:], pts_mult[back:], pts_vec[back:]
                            del arc[back:]
                            specials[:] = [p for p in specials if p.index < back]
                            y_prev = pts_y[-1] if pts_y else got[0]
                    if got is None:
                        success, end = False, BranchEnd.MIN_STEP
                        message = (f"step fell below min_step = {opts.min_step:g} at "
                                   f"{prob.parameter} = {y_prev[-1]:.6g} (residual "
                                   f"{pts_res[-1]:.2g} there); tried " + "; ".join(tried))
                        break
                    y_new, t_new, nrm, it, h = got
                    rescues += h > 0  # h = 0: the point re-solved on a finer grid
                    ds = max(h, opts.corner_step)
                # the point just past a bound is corrected onto it
                lam_new = y_new[-1]
                if excursion is not None and lo <= lam_new <= hi:
                    excursion = None  # back in the range after a fold beyond the start bound
                if excursion is not None:
                    bound = outer
                    outside = not (min(outer, start_bound) <= lam_new <= max(outer, start_bound))
                else:
                    outside = lam_new < lo or lam_new > hi
                    bound = lo if lam_new < lo else hi
                if outside:
                    y_b = _correct_at_parameter(prob, y_new, bound, opts)
                    if y_b is not None:
                        y_new = y_b
                        t_new = prob.tangent(y_new, t_prev)
                on_plane = False
                if plane is not None and not outside:
                    y_p = _correct_on_plane(prob, plane, y_prev, y_new, opts)
                    if y_p is not None:
                        y_new, on_plane = y_p, True
                        t_new = prob.tangent(y_new, t_prev)
                if float(np.max(np.abs(y_new[:-1]))) > runaway:
                    success, end = False, BranchEnd.DIVERGED
                    message = (f"the orbit grew without bound near {prob.parameter} = {y_prev[-1]:.6g}: a "
                               f"coefficient exceeded {runaway:.3g}, {_RUNAWAY:g} times the largest of the start "
                               f"(a family of orbits out of contact, whose mean no spring holds)")
                    break
                accept(y_new, t_new, nrm)
                if len(pts_y) > 1:
                    detect(prob, opts, pts_y, pts_t, pts_mult, pts_vec, stab, cvodes, specials, fns, N)
                if callback is not None:
                    m = pts_mult[-1]
                    if callback(ContinuationPoint(len(pts_y) - 1, float(y_new[-1]), prob.mesh_frequency(y_new),
                                                  y_new[:-1].reshape(N, -1), m, ds)):
                        message, end = "stopped by callback", BranchEnd.CALLBACK
                        break
                frac = (y_new[-1] - lo) / (hi - lo)
                meter.update(frac if direction > 0 else 1 - frac,
                             f"{label}{prob.parameter} = {y_new[-1]:.4f}, {len(pts_y)} points")
                if outside:
                    if excursion is not None:
                        message, end = f"passed {prob.parameter} = {y_new[-1]:.6g}", BranchEnd.RETURNED_TO_START
                        break
                    if bound == start_bound and outer is not None:
                        # a fold turned the branch back through its start: follow it beyond the start
                        # bound, down to ``outer``, where it may fold again and come back into the range
                        excursion = len(pts_y)
                        continue
                    message, end = f"reached {prob.parameter} = {y_new[-1]:.6g}", BranchEnd.REACHED
                    break
                if on_plane:
                    message, end = f"reached the stop plane at {prob.parameter} = {y_new[-1]:.6g}", BranchEnd.STOPPED
                    break
                if stop_condition is not None:
                    why = stop_condition(y_new, y_prev)
                    if why:
                        end, message = _stop_status(why)
                        break
                if it <= opts.fast_iterations:
                    ds = min(ds * opts.growth, opts.max_step)
    except KeyboardInterrupt:
        success, end = False, BranchEnd.INTERRUPTED
        message = f"interrupted after {len(pts_y)} points"
    if excursion is not None and end != BranchEnd.INTERRUPTED:
        # the stretch beyond the start bound did not come back: the branch ends on that bound
        beyond = f"followed beyond it to {prob.parameter} = {pts_y[-1][-1]:.6g}: {message}"
        del pts_y[excursion:], pts_t[excursion:], pts_res[excursion:], pts_mult[excursion:], pts_vec[excursion:]
        del arc[excursion:]
        specials[:] = [p for p in specials if p.index < excursion]
        covered = [p[-1] for p in pts_y]
        success, end = False, BranchEnd.RETURNED_TO_START
        message = (f"returned to the start bound at {prob.parameter} = {pts_y[-1][-1]:.6g} after covering "
                   f"[{min(covered):.6g}, {max(covered):.6g}] of [{lo:.6g}, {hi:.6g}] ({beyond})")
    elapsed = time.perf_counter() - t_start
    if rescues:
        message += f" ({rescues} step{'s' if rescues > 1 else ''} past a corner by the line-search corrector)"
    if raised:
        message += (f" (time samples raised from Q = {samples0} at " + ", ".join(
            f"{prob.parameter} = {lam:.6g} to {q}" for lam, q in raised) + ")")
    specials = merge_fold_clusters(specials, arc, opts.fold_merge)
    return _make_branch(system, fns, prob, pts_y, pts_res, pts_mult, arc, specials,
                        success, message, end, stability if isinstance(stability, str) else
                        ("custom" if stability is not None else "none"), elapsed)


#: A branch whose coefficients grow past this factor of the start's largest has run away (no contact
#: on the orbit: the mean deflection is free and the branch follows it at a nearly fixed parameter).
_RUNAWAY = 100.0

#: A rescue raises the time samples by factors of 2 up to this factor of the branch's first grid.
_MAX_SAMPLE_FACTOR = 8


def _finer(system, prob: ContinuationProblem, fns, opts, y_prev, t_prev):
    """``((problem, functions, (y, t, norm, iterations, 0.0)), what)`` on twice the time samples, or
    ``(None, what)``: the last point re-solved there on the plane normal to its tangent.

    The corners of the sampled branch sit where a sample crosses a backlash edge; a finer grid
    moves them and makes them smaller (the branch of the exact dead zone is smooth between
    grazings), so a corner that stopped the corrector on one grid is usually no obstacle on the next.
    """
    Q = 2 * fns.samples
    try:
        fine = hb_functions(system, harmonics=fns.harmonics, period_multiple=fns.period_multiple, samples=Q)
    except ParameterError as exc:  # e.g. the memory limit
        return None, f"Q = {Q} time samples: {exc}"
    p2 = ContinuationProblem(system, fine, prob.parameter, prob.theta, prob.fixed_mesh_frequency)
    y, nrm, it, ok, M = p2.correct(y_prev, t_prev, tol=opts.tol, max_iter=opts.max_iter + 4)
    if not ok:
        y, nrm, it, ok, M = p2.correct_damped(y_prev, t_prev, tol=opts.tol)
    if not ok:
        return None, f"Q = {Q} time samples: the last point did not converge there (residual {nrm:.2g})"
    return (p2, fine, (y, p2.tangent(y, t_prev, M), nrm, it, 0.0)), f"Q = {Q} time samples"


#: Arclength steps of a rescue (:func:`_rescue`): short ones for a corrector that cycled on a corner,
#: long ones that leap across a gap of the sampled branch.
_RESCUE_STEPS = (1e-5, 1e-4, 1e-3)
_LEAP_STEPS = (1e-3, 3e-3, 1e-2, 3e-2)


def _rescue(prob: ContinuationProblem, opts, y_prev, t_prev, y_before):
    """The next point after a step that failed down to ``min_step``: ``((y, t, norm, iterations,
    step), tried)``, or ``(None, tried)`` with ``tried`` saying what was attempted.

    At a grazing orbit (a contact lost or regained somewhere on the orbit) the sampled dead zone
    makes the branch piecewise smooth: corners where a time sample crosses a backlash edge, on
    which plain Newton cycles between two pieces, and gaps where the corrector has no solution
    near the predictor.  The damped corrector is tried along the tangent and then along the
    secant of the last two points (the tangent at a corner is the one of one piece only): first
    short steps (the point must lie ahead, within 5 steps of its predictor), then leaps of
    1e-3 to 3e-2 (within half a step of the predictor, the tangent within 60 degrees).
    """
    directions = [("tangent", t_prev)]
    if y_before is not None:
        sec = y_prev - y_before
        length = math.sqrt(float(sec @ sec))
        if length > 0 and float(sec @ t_prev) / length < 1.0 - 1e-9:
            directions.append(("secant", sec / length))
    tried = []
    for name, d in directions:
        best = math.inf
        for h, leap in [(h, False) for h in _RESCUE_STEPS] + [(h, True) for h in _LEAP_STEPS]:
            y_pred = y_prev + h * d
            y, nrm, it, ok, M = prob.correct_damped(y_pred, d, tol=opts.tol)
            best = min(best, nrm)
            if not ok:
                continue
            drift = math.sqrt(float((y - y_pred) @ (y - y_pred)))
            if float(d @ (y - y_prev)) <= 0.0 or drift > (0.5 if leap else 5.0) * h:
                continue
            t = prob.tangent(y, t_prev, M)
            if float(t @ t_prev) <= (0.5 if leap else 0.0):
                continue
            return (y, t, nrm, it, h), tried
        tried.append(f"line-search Newton along the {name} at steps {_RESCUE_STEPS[0]:g} to {_LEAP_STEPS[-1]:g} "
                     f"(smallest residual {best:.2g})")
    return None, tried


def _stop_status(why) -> tuple[BranchEnd, str]:
    """(end, message) of what a stop_condition returned: a message, or an (end, message) pair."""
    if isinstance(why, str):
        return BranchEnd.STOPPED, why
    if isinstance(why, tuple) and len(why) == 2 and isinstance(why[1], str):
        return BranchEnd.parse(why[0], "stop_condition's end"), why[1]
    raise ParameterError(f"stop_condition: expected None, a message or an (end, message) pair, got {why!r}")


def _check_plane(stop_plane, size: int):
    """(point, unit normal, radius) of a ``stop_plane`` argument; ParameterError naming it."""
    try:
        point, normal, radius = stop_plane
        point = np.asarray(point, dtype=float).ravel()
        normal = np.asarray(normal, dtype=float).ravel()
        radius = float(radius)
    except (TypeError, ValueError):
        raise ParameterError("stop_plane: expected (point, normal, radius)") from None
    length = float(np.linalg.norm(normal)) if normal.shape == (size,) else 0.0
    if point.shape != (size,) or not (length > 0 and math.isfinite(length)) or not radius > 0:
        raise ParameterError(f"stop_plane: expected a point and a nonzero normal of {size} entries "
                             f"(y = [coefficients; parameter]) and a positive radius")
    return point, normal / length, radius


def _correct_on_plane(prob: ContinuationProblem, plane, y_prev, y_new, opts):
    """y_new corrected onto the stop plane when the step y_prev -> y_new crosses it near its point.

    None when the step does not cross it going the way the normal points, crosses it
    farther than the radius from the point, or the corrector fails there.
    """
    point, normal, radius = plane
    s_prev, s_new = float(normal @ (y_prev - point)), float(normal @ (y_new - point))
    if not (s_prev <= 0.0 < s_new):
        return None
    y_guess = y_new - s_new * normal  # on the plane
    if float(np.linalg.norm(y_guess - point)) > radius:
        return None
    y, nrm, it, ok, _ = prob.correct(y_guess, normal, tol=opts.tol, max_iter=opts.max_iter + 4)
    return y if ok else None


def _correct_at_parameter(prob: ContinuationProblem, y_guess, value, opts):
    """Natural-parameter Newton at a fixed parameter value (end points on the bounds)."""
    t = np.zeros(prob.n + 1)
    t[-1] = 1.0
    y0 = y_guess.copy()
    y0[-1] = value
    y, nrm, it, ok, _ = prob.correct(y0, t, tol=opts.tol, max_iter=opts.max_iter + 4)
    return y if ok else None


def _make_branch(system, fns, prob, pts_y, pts_res, pts_mult, arc, specials, success, message, end, method,
                 elapsed):
    N = system.n_dof
    Y = np.array(pts_y)
    coeffs = Y[:, :-1].reshape(len(Y), N, -1)
    if prob.index is None:
        lam = Y[:, -1].copy()
    else:
        lam = np.full(len(Y), prob.fixed_mesh_frequency)
    if all(m is not None for m in pts_mult):
        mult = np.array(pts_mult, dtype=complex)
        stable = is_stable(mult, margin=BRANCH_STABILITY_MARGIN, axis=1)
    else:
        # not computed: NaN multipliers, and no stability at all rather than "unstable everywhere"
        mult = np.full((len(Y), 2 * N), np.nan + 0j)
        stable = None
    return Branch(
        period_multiple=fns.period_multiple, harmonics=fns.harmonics, samples=fns.samples,
        excitation_period=fns.excitation_period, parameter=prob.parameter,
        parameter_values=Y[:, -1].copy(), mesh_frequency=lam, coefficients=coeffs,
        residual_norm=np.array(pts_res), multipliers=mult, stable=stable,
        arclength=np.array(arc), special_points=tuple(specials), success=success, message=message,
        end=end, stability_method=method, coordinate_names=system.coordinate_names, elapsed=elapsed,
    )
