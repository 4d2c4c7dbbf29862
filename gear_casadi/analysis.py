"""Frequency-response analyses: branches of eta-T motions and branch switching.

The entry points a user scripts with:

* :func:`frequency_response` -- the eta-T branch over a range of Lambda from
  the linear (static) start, optionally following every branch born at a
  period-doubling (1T -> 2T -> 4T ...) in one call;
* :func:`switch_at_period_doubling` -- the 2 eta-T branch born at one
  period-doubling point;
* :func:`branch_from_orbit` -- a branch through a given orbit (e.g. the
  Fourier series of a numerically integrated steady state), the way isolated
  branches such as the paper's 3T island (Fig. 3) are reached.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .continuation import ContinuationOptions, continue_branch
from .equations import MechanicalSystem
from .errors import ConvergenceError, ParameterError
from .harmonic_balance import (
    PeriodicOrbit,
    embed_coefficients,
    hb_functions,
    solve_orbit,
)
from .results import Branch, SpecialPoint

__all__ = [
    "FrequencyResponse",
    "branch_from_orbit",
    "frequency_response",
    "switch_at_period_doubling",
]


@dataclass(frozen=True)
class FrequencyResponse:
    """All branches of one analysis, in the order they were traced."""

    branches: tuple[Branch, ...]
    success: bool
    message: str

    def of_period(self, period_multiple: int) -> tuple[Branch, ...]:
        return tuple(b for b in self.branches if b.period_multiple == period_multiple)

    @property
    def special_points(self) -> tuple[SpecialPoint, ...]:
        return tuple(p for b in self.branches for p in b.special_points)


def _as_system(model_or_system) -> MechanicalSystem:
    if isinstance(model_or_system, MechanicalSystem):
        return model_or_system
    if hasattr(model_or_system, "system"):
        return model_or_system.system()
    raise ParameterError(f"expected a GearTrainModel or MechanicalSystem, got {type(model_or_system).__name__}")


def _odd_indices(n_dof: int, harmonics: int) -> np.ndarray:
    """Indices (in the flat coefficient vector) of the odd harmonics of every coordinate."""
    nc = 2 * harmonics + 1
    idx = []
    for i in range(n_dof):
        for k in range(1, harmonics + 1, 2):
            idx += [i * nc + 2 * k - 1, i * nc + 2 * k]
    return np.array(idx, dtype=int)


def frequency_response(
    model_or_system,
    *,
    start: float,
    stop: float,
    harmonics: int = 12,
    period_multiple: int = 1,
    samples: int | None = None,
    switch: bool = False,
    max_period_multiple: int = 4,
    max_harmonics: int = 48,
    options: ContinuationOptions | None = None,
    stability="product",
    initial=None,
    progress=None,
    callback=None,
) -> FrequencyResponse:
    """The eta-T frequency-response branch from Lambda = ``start`` towards ``stop``.

    The first orbit is solved at ``start`` from the static configuration (the
    linear solution there) or from ``initial`` coefficients.  With
    ``switch=True`` every branch born at a located period-doubling is followed
    too, recursively up to ``max_period_multiple``; each child series has twice
    its parent's harmonics, at most ``max_harmonics``.

    Raises
    ------
    ConvergenceError
        If the first orbit does not converge.
    """
    system = _as_system(model_or_system)
    for nm, v in (("start", start), ("stop", stop)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"{nm} must be a positive mesh frequency, got {v!r}")
    if start == stop:
        raise ParameterError(f"start and stop must differ, got {start!r} and {stop!r}")
    fns = hb_functions(system, harmonics=harmonics, period_multiple=period_multiple, samples=samples)
    first = solve_orbit(system, start, initial=initial, functions=fns,
                        tol=(options or ContinuationOptions()).tol)
    if not first.success:
        raise ConvergenceError(f"no {period_multiple}T orbit at mesh_frequency = {start:g}: {first.message}")
    bounds = (min(start, stop), max(start, stop))
    main = continue_branch(system, first, bounds=bounds, direction=1 if stop > start else -1,
                           options=options, stability=stability, functions=fns, progress=progress,
                           callback=callback, label=f"{period_multiple}T: ")
    main = replace(main, origin=f"{period_multiple}T from mesh_frequency = {start:g}")
    branches = [main]
    messages = [] if main.success else [main.message]
    if switch:
        queue = [main]
        while queue:
            parent = queue.pop(0)
            if 2 * parent.period_multiple > max_period_multiple:
                continue
            done: set[int] = set()
            pds = parent.period_doublings()
            for k, sp in enumerate(pds):
                if k in done:
                    continue
                done.add(k)
                try:
                    child = switch_at_period_doubling(system, parent, sp, bounds=bounds, options=options,
                                                      max_harmonics=max_harmonics,
                                                      stability=stability, progress=progress, callback=callback)
                except ConvergenceError as exc:
                    messages.append(str(exc))
                    continue
                branches.append(child)
                if not child.success:
                    messages.append(child.message)
                if child.message.startswith("returned"):
                    # the child rejoined the parent at its nearest other period-doubling:
                    # that one would spawn the same branch again
                    end = child.mesh_frequency[-1]
                    others = [j for j in range(len(pds)) if j not in done]
                    if others:
                        j = min(others, key=lambda j: abs(pds[j].mesh_frequency - end))
                        if abs(pds[j].mesh_frequency - end) < 0.25:
                            done.add(j)
                queue.append(child)
    ok = all(b.success for b in branches)
    return FrequencyResponse(tuple(branches), ok, "; ".join(messages) if messages else "all branches completed")


def switch_at_period_doubling(
    system: MechanicalSystem,
    parent: Branch,
    point: SpecialPoint,
    *,
    bounds: tuple[float, float] | None = None,
    harmonics: int | None = None,
    max_harmonics: int = 48,
    options: ContinuationOptions | None = None,
    stability="product",
    progress=None,
    callback=None,
) -> Branch:
    """The 2 eta-T branch born at a period-doubling point of an eta-T branch.

    ``harmonics`` defaults to twice the parent's (at most ``max_harmonics``), so
    that the new series covers the same multiples of Lambda.

    In the 2 eta-T harmonic-balance system the parent orbit has only even
    harmonics, a subspace the equations leave invariant (time shift by one
    parent period); the period-doubling is a pitchfork of that system and the
    new branch leaves it along the null vector of the odd-harmonic block of
    the Jacobian.  The branch is followed away from the parent until it leaves
    ``bounds`` or returns to the parent (its odd harmonics vanish again, at
    another period-doubling).
    """
    if point.kind != "period-doubling":
        raise ParameterError(f"point must be a period-doubling, got a {point.kind!r} point")
    eta = 2 * parent.period_multiple
    # The 2 eta-T series needs twice the terms to resolve the same frequencies as
    # its parent: with R terms the period-doubling of the truncated 2 eta-T system
    # drifts away from the parent's, and the switch can miss the new branch.
    R = harmonics or min(2 * parent.harmonics, max(max_harmonics, parent.harmonics))
    opts = options or ContinuationOptions()
    fns = hb_functions(system, harmonics=R, period_multiple=eta, samples=None)
    lam = point.mesh_frequency
    c2 = embed_coefficients(point.coefficients, R, factor=2)
    sym = solve_orbit(system, lam, initial=c2, functions=fns, tol=opts.tol)
    if not sym.success:
        raise ConvergenceError(f"the {eta}T representation of the orbit at mesh_frequency = {lam:.6g} "
                               f"did not converge: {sym.message}")
    _, J, _ = fns.evaluate(sym.coefficients.ravel(), lam, system.theta)
    odd = _odd_indices(system.n_dof, R)
    _, sv, vt = np.linalg.svd(J[np.ix_(odd, odd)])
    phi = np.zeros(fns.n_unknowns + 1)
    phi[odd] = vt[-1]
    scale = 1.0 + float(np.linalg.norm(sym.coefficients))

    state = {"max_odd": 0.0, "points": 0, "ref": None}

    def back_on_parent(y, y_prev):
        # The odd harmonics grow from zero at the birth and vanish again where the
        # branch rejoins its parent (another period-doubling of the parent).  A
        # branch that slips through a symmetric point onto its own copy shifted by
        # one parent period shows up as odd harmonics of the opposite sign.
        v = y[odd]
        odd_norm = float(np.linalg.norm(v))
        if odd_norm >= state["max_odd"]:
            state["max_odd"], state["ref"] = odd_norm, v.copy()
        state["points"] += 1
        if state["points"] > 2 and state["max_odd"] > 1e-6 * scale:
            if odd_norm < 1e-2 * state["max_odd"]:
                return f"returned to the {parent.period_multiple}T branch at mesh_frequency = {y[-1]:.6g}"
            if float(v @ state["ref"]) < 0:
                return (f"passed a symmetric orbit near mesh_frequency = {y_prev[-1]:.6g} onto the copy "
                        f"shifted by one {parent.period_multiple}T period")
        return None

    if bounds is None:
        bounds = (float(np.min(parent.mesh_frequency)), float(np.max(parent.mesh_frequency)))
    br = continue_branch(system, sym, bounds=bounds, options=opts, stability=stability, functions=fns,
                         initial_tangent=phi, stop_condition=back_on_parent, progress=progress,
                         callback=callback, label=f"{eta}T: ")
    if br.message.startswith("returned") and len(br) > 2:
        br = _end_on_parent(system, br, parent, point, fns, stability)
    # The pitchfork of the 2 eta-T system at the start is the parent's
    # period-doubling seen again (a multiplier mu^2 = +1): not a new special point.
    keep = tuple(p for p in br.special_points
                 if not (p.kind in ("branch-point", "fold") and abs(p.mesh_frequency - lam) < 1e-3 and p.index <= 3))
    return replace(br, special_points=keep,
                   origin=f"{eta}T from the period-doubling of the {parent.period_multiple}T branch "
                          f"at mesh_frequency = {lam:.6g}")


def _end_on_parent(system, br: Branch, parent: Branch, birth: SpecialPoint, fns, stability) -> Branch:
    """Replace the last point (already back on the parent) by the parent's period-doubling it rejoined.

    The corrector's last step lands on the parent past the junction; ending the
    branch at the junction itself keeps the drawn curve from cutting a chord.
    """
    end = br.mesh_frequency[-1]
    others = list(parent.period_doublings())
    if not others:
        return br
    pd = min(others, key=lambda p: abs(p.mesh_frequency - end))
    if abs(pd.mesh_frequency - end) > 0.25:
        return br
    orbit = solve_orbit(system, pd.mesh_frequency, initial=embed_coefficients(pd.coefficients, fns.harmonics, 2),
                        functions=fns)
    if not orbit.success:
        return br
    mult = br.multipliers[-1]
    if stability is not None and np.all(np.isfinite(np.abs(br.multipliers))):
        from .continuation import _stability_method

        m, _ = _stability_method(system, fns, stability)(orbit.coefficients, orbit.mesh_frequency, system.theta)
        mult = np.asarray(m, dtype=complex)
    n = len(br) - 1

    def swap(a, v):
        a = np.array(a, copy=True)
        a[n] = v
        return a

    y_prev = np.concatenate([br.coefficients[n - 1].ravel(), [br.parameter_values[n - 1]]])
    y_end = np.concatenate([orbit.coefficients.ravel(), [orbit.mesh_frequency]])
    return replace(
        br,
        parameter_values=swap(br.parameter_values, orbit.mesh_frequency),
        mesh_frequency=swap(br.mesh_frequency, orbit.mesh_frequency),
        coefficients=swap(br.coefficients, orbit.coefficients),
        residual_norm=swap(br.residual_norm, orbit.residual_norm),
        multipliers=swap(br.multipliers, mult),
        stable=swap(br.stable, bool(np.all(np.abs(mult) < 1.0))),
        arclength=swap(br.arclength, br.arclength[n - 1] + float(np.linalg.norm(y_end - y_prev))),
        message=f"returned to the {parent.period_multiple}T branch at its period-doubling at "
                f"mesh_frequency = {orbit.mesh_frequency:.6g}",
    )


def branch_from_orbit(
    system: MechanicalSystem,
    coefficients,
    mesh_frequency: float,
    *,
    period_multiple: int,
    bounds: tuple[float, float],
    harmonics: int | None = None,
    options: ContinuationOptions | None = None,
    stability="product",
    progress=None,
) -> Branch:
    """A branch through a given orbit, traced in both directions (closed loops detected).

    ``coefficients`` is an ``(N, 2R'+1)`` Fourier series with fundamental
    ``mesh_frequency / (period_multiple * excitation_period)``, e.g. from a
    numerically integrated steady state; it only starts Newton.
    """
    c = np.asarray(coefficients, dtype=float)
    R = harmonics or (c.shape[1] - 1) // 2
    opts = options or ContinuationOptions()
    fns = hb_functions(system, harmonics=R, period_multiple=period_multiple)
    orbit = solve_orbit(system, mesh_frequency, initial=c, functions=fns, tol=opts.tol)
    if not orbit.success:
        raise ConvergenceError(f"no {period_multiple}T orbit near the given one at mesh_frequency = "
                               f"{mesh_frequency:g}: {orbit.message}")
    y0 = np.concatenate([orbit.coefficients.ravel(), [orbit.mesh_frequency]])
    travelled = {"s": 0.0}

    def closed(y, y_prev):
        travelled["s"] += float(np.linalg.norm(y - y_prev))
        if travelled["s"] > 20 * opts.step and np.linalg.norm(y - y0) < 1.5 * max(opts.step, np.linalg.norm(y - y_prev)):
            return "closed loop: returned to the starting orbit"
        return None

    up = continue_branch(system, orbit, bounds=bounds, direction=1, options=opts, stability=stability,
                         functions=fns, stop_condition=closed, progress=progress)
    if up.message.startswith("closed loop"):
        return replace(up, origin=f"{period_multiple}T through the orbit at mesh_frequency = {mesh_frequency:g}")
    travelled["s"] = 0.0
    down = continue_branch(system, orbit, bounds=bounds, direction=-1, options=opts, stability=stability,
                           functions=fns, stop_condition=closed, progress=progress)
    joined = _join(down.reversed(), up)
    return replace(joined, origin=f"{period_multiple}T through the orbit at mesh_frequency = {mesh_frequency:g}")


def _join(left: Branch, right: Branch) -> Branch:
    """Concatenate two half-branches that share their first/last point."""
    n = len(left)
    sp = left.special_points + tuple(replace(p, index=p.index + n - 1) for p in right.special_points)
    cat = lambda a, b: np.concatenate([a, b[1:]], axis=0)  # noqa: E731
    return replace(
        left,
        parameter_values=cat(left.parameter_values, right.parameter_values),
        mesh_frequency=cat(left.mesh_frequency, right.mesh_frequency),
        coefficients=cat(left.coefficients, right.coefficients),
        residual_norm=cat(left.residual_norm, right.residual_norm),
        multipliers=cat(left.multipliers, right.multipliers),
        stable=cat(left.stable, right.stable),
        arclength=np.concatenate([left.arclength, left.arclength[-1] + right.arclength[1:]]),
        special_points=sp,
        success=left.success and right.success,
        message=f"{left.message}; {right.message}",
        elapsed=left.elapsed + right.elapsed,
    )
