"""Pseudo-arclength continuation of tori: a branch of quasi-periodic motions through its folds.

:func:`trace_tori` follows ``G(y) = 0`` of a :class:`~gear_casadi.periodic.quasi.problem.TorusProblem`
from a corrected point: tangent predictor, Newton corrector on the plane normal to the tangent,
step halved on failure and grown after easy corrections.  A fold is where the tangent's
lambda component changes sign; the last point is corrected onto the bound it crossed.  Ctrl-C ends
the run with the points traced so far (``BranchEnd.INTERRUPTED``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ConvergenceError, ParameterError
from ...progress import as_meter
from ..branch import BranchEnd
from .problem import TorusProblem

__all__ = ["TorusContinuationOptions", "TracedTori", "correct_at_value", "trace_tori"]


@dataclass(frozen=True)
class TorusContinuationOptions:
    """Step control of a torus continuation (arclength in the unknowns y = [C; (w2); lambda]).

    tol : the RMS of the balance residual relative to the forcing scale at which Newton stops.
    max_turn : the largest angle (radians) between consecutive tangents; a step that turns more is
        retried at half the length (a corner of a contact-loss branch is passed in small steps, and a
        predictor that jumped onto the branch behind it is not accepted).
    """

    step: float = 0.05
    min_step: float = 1e-5
    max_step: float = 0.3
    max_points: int = 1000
    tol: float = 1e-9
    max_iter: int = 8
    max_turn: float = 1.0

    def __post_init__(self):
        for name in ("step", "min_step", "max_step", "tol"):
            x = getattr(self, name)
            if not (isinstance(x, (int, float)) and np.isfinite(x) and x > 0):
                raise ParameterError(f"TorusContinuationOptions.{name}: expected a positive number, got {x!r}")
        if self.min_step > self.step or self.step > self.max_step:
            raise ParameterError("TorusContinuationOptions: expected min_step <= step <= max_step, got "
                                 f"{self.min_step}, {self.step}, {self.max_step}")
        for name in ("max_points", "max_iter"):
            x = getattr(self, name)
            if isinstance(x, bool) or not isinstance(x, int) or x < 1:
                raise ParameterError(f"TorusContinuationOptions.{name}: expected an integer >= 1, got {x!r}")


@dataclass(frozen=True)
class TracedTori:
    """The points of one continuation run: y per point, residuals, arclength, folds, how it ended."""

    points: np.ndarray          # (P, size)
    residual_norm: np.ndarray   # (P,)
    iterations: np.ndarray      # (P,)
    arclength: np.ndarray       # (P,)
    folds: tuple[tuple[int, float], ...]  # (index of the point before, interpolated lambda)
    end: BranchEnd
    message: str
    rejected: dict | None = None  # steps retried: {"corrector": failed corrections, "turn": too sharp a turn}


def _newton(problem: TorusProblem, y, extra, tol, max_iter, phase_reference):
    """Newton on [G(y); extra(y)] with extra = (row, rhs): a plane or a fixed lambda."""
    row, rhs = extra
    norm = np.inf
    for it in range(max_iter + 1):
        G, J = problem.evaluate(y, phase_reference)
        norm = problem.residual_norm(G)
        plane = float(row @ y - rhs)
        if not np.isfinite(norm):
            return y, norm, it, False
        if norm < tol and abs(plane) < 1e-12 * max(1.0, abs(rhs)):
            return y, norm, it, True
        if it == max_iter:
            break
        M = np.vstack([J, row[None, :]])
        try:
            dy = np.linalg.solve(M, np.concatenate([G, [plane]]))
        except np.linalg.LinAlgError:
            return y, norm, it, False
        if not np.all(np.isfinite(dy)):
            return y, norm, it, False
        y = y - dy
    return y, norm, max_iter, False


def correct_at_value(problem: TorusProblem, y, *, tol: float = 1e-9, max_iter: int = 30, phase_reference=None):
    """The torus at lambda = y[-1] by Newton from y (lambda held): returns (y, residual, iterations).

    Raises ConvergenceError naming the value and the residual reached.
    """
    row = np.zeros(problem.size)
    row[-1] = 1.0
    y1, norm, it, ok = _newton(problem, np.array(y, dtype=float), (row, float(y[-1])), tol, max_iter,
                               phase_reference)
    if not ok:
        raise ConvergenceError(f"quasi-periodic harmonic balance at {problem.parameter} = {y[-1]:.6g}: residual "
                               f"{norm:.3g} (relative to the forcing) after {it} Newton iterations (tol {tol:g})")
    return y1, norm, it


def _tangent(problem: TorusProblem, y, previous, phase_reference):
    _, J = problem.evaluate(y, phase_reference)
    M = np.vstack([J, previous[None, :]])
    rhs = np.zeros(problem.size)
    rhs[-1] = 1.0
    t = np.linalg.solve(M, rhs)
    t /= np.linalg.norm(t)
    return t if t @ previous >= 0 else -t


def trace_tori(problem: TorusProblem, y0, *, start: float, stop: float,
               options: TorusContinuationOptions = TorusContinuationOptions(), progress=None,
               residual_norm: float | None = None, tangent=None, stop_condition=None) -> TracedTori:
    """Continue from the corrected point y0 (at lambda = start) towards lambda = stop.

    With ``tangent`` (a direction in y) the run starts from y0 inside [start, stop] along it
    (a branch born at a bifurcation) and ends at whichever bound it reaches.  ``stop_condition(y)``
    returning ``(BranchEnd, message)`` for an accepted point ends the run there.  Returns a
    :class:`TracedTori`; its ``end`` says why it ended (REACHED, RETURNED_TO_START, MAX_POINTS,
    MIN_STEP, DIVERGED, INTERRUPTED).
    """
    meter = as_meter(progress)
    opts = options
    y = np.array(y0, dtype=float)
    direction = 1.0 if stop >= start else -1.0
    span = abs(stop - start) or 1.0
    guess = np.zeros(problem.size)
    guess[-1] = direction
    points, norms, iters, arc = [y.copy()], [residual_norm if residual_norm is not None else 0.0], [0], [0.0]
    folds: list[tuple[int, float]] = []
    end, message = BranchEnd.MAX_POINTS, f"{opts.max_points} points"
    h = opts.step
    rejected = {"corrector": 0, "turn": 0}
    scale0 = max(1.0, float(np.max(np.abs(y[:problem.n_coefficients]))))
    try:
        if tangent is None:
            t = _tangent(problem, y, guess, y[:problem.n_coefficients])
        else:
            t = _tangent(problem, y, np.asarray(tangent, dtype=float), y[:problem.n_coefficients])
        while len(points) < opts.max_points:
            ref = y[:problem.n_coefficients]
            yp = y + h * t
            y_new, norm, it, ok = _newton(problem, yp, (t, float(t @ yp)), opts.tol, opts.max_iter, ref)
            if not ok:
                rejected["corrector"] += 1
                h *= 0.5
                if h < opts.min_step:
                    end, message = BranchEnd.MIN_STEP, (f"the corrector failed at {problem.parameter} = {y[-1]:.6g} "
                                                        f"with the step at its minimum {opts.min_step:g}")
                    break
                continue
            t_new = _tangent(problem, y_new, t, y_new[:problem.n_coefficients])
            if float(t_new @ t) < np.cos(opts.max_turn) and h > opts.min_step:
                rejected["turn"] += 1
                h = max(0.5 * h, opts.min_step)
                continue
            lam_old, lam_new = float(y[-1]), float(y_new[-1])
            crossed = (lam_new - stop) * direction >= 0
            back = (lam_new - start) * direction < 0
            if crossed or back:
                bound = stop if crossed else start
                frac = (bound - lam_old) / (lam_new - lam_old) if lam_new != lam_old else 1.0
                guess_b = y + frac * (y_new - y)
                guess_b[-1] = bound
                y_b, norm_b, it_b = correct_at_value(problem, guess_b, tol=opts.tol, phase_reference=ref)
                points.append(y_b)
                norms.append(norm_b)
                iters.append(it_b)
                arc.append(arc[-1] + float(np.linalg.norm(y_b - y)))
                meter.update(1.0, f"{problem.parameter} {bound:.4f}")
                if crossed or tangent is not None:
                    end, message = BranchEnd.REACHED, f"reached {problem.parameter} = {bound:g}"
                else:
                    end, message = BranchEnd.RETURNED_TO_START, (f"turned back at a fold and left through "
                                                                 f"{problem.parameter} = {bound:g}")
                break
            if t_new[-1] * t[-1] < 0:
                # a fold between the two points: interpolate lambda where its rate vanishes
                s = t[-1] / (t[-1] - t_new[-1])
                folds.append((len(points) - 1, lam_old + s * (lam_new - lam_old)))
            points.append(y_new)
            norms.append(norm)
            iters.append(it)
            arc.append(arc[-1] + float(np.linalg.norm(y_new - y)))
            if np.max(np.abs(y_new[:problem.n_coefficients])) > 100 * scale0:
                end, message = BranchEnd.DIVERGED, (f"the torus grew without bound at {problem.parameter} = "
                                                    f"{lam_new:.6g}")
                break
            why = None if stop_condition is None else stop_condition(y_new)
            if why is not None:
                end, message = why
                break
            y, t = y_new, t_new
            h = min(opts.max_step, h * (1.5 if it <= 3 else 1.0 if it <= 5 else 0.6))
            meter.update(min(1.0, abs(lam_new - start) / span), f"{problem.parameter} {lam_new:.4f}")
    except KeyboardInterrupt:
        end, message = BranchEnd.INTERRUPTED, f"interrupted at {problem.parameter} = {float(points[-1][-1]):.6g}"
    finally:
        meter.close()
    return TracedTori(np.array(points), np.array(norms), np.array(iters, dtype=int), np.array(arc), tuple(folds),
                      end, message, dict(rejected))
