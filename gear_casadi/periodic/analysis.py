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

from dataclasses import dataclass, replace

import numpy as np

from .compiled import AUTO_COMPILE_MAX_SIZE, compiled_hb_functions
from .certify import CertifyOptions
from .continuation import ContinuationOptions, continue_branch
from ..model.system import MechanicalSystem, as_system
from ..fourier import odd_indices
from ..errors import ConvergenceError, ParameterError
from ..limits import check_excited, check_mesh_frequency, check_period_multiple, check_periodic, resolve_harmonics
from ..native import compiled_or_vm
from ..ni.integration import simulate
from .orbit import PeriodicOrbit, embed_coefficients, solve_orbit
from .harmonic_balance import hb_functions
from .keywords import refuse_unknown, take_certify, take_harmonic_balance, take_range, take_renamed
from .options import HarmonicBalanceOptions, StabilityOptions, stability_method
from . import segments
from .segments import AUTO_START, trace_by_segments, trace_from_point
from .starts import SEED_PERIOD_ATOL, check_start_on, find_orbit
from .._equality import ValueEquality
from ..deprecation import renamed_keywords
from ..progress import as_meter
from .branch import Branch, BranchEnd, SpecialPoint

__all__ = [
    "FrequencyResponse",
    "branch_from_orbit",
    "branch_from_state",
    "frequency_response",
    "switch_at_period_doubling",
]


@dataclass(frozen=True, eq=False)  # ValueEquality: the branches' arrays compared with np.array_equal
class FrequencyResponse(ValueEquality):
    """All branches of one analysis, in the order they were traced.

    ``success`` is True when every branch succeeded; ``message`` says what did not work
    (each branch's own ending is its ``end``).  ``notes``: what was chosen for the caller that
    the caller should know (a harmonic count raised to represent the excitation).
    """

    branches: tuple[Branch, ...]
    success: bool
    message: str
    notes: tuple[str, ...] = ()

    def of_period(self, period_multiple: int) -> tuple[Branch, ...]:
        return tuple(b for b in self.branches if b.period_multiple == period_multiple)

    @property
    def special_points(self) -> tuple[SpecialPoint, ...]:
        return tuple(p for b in self.branches for p in b.special_points)


def _hb(system, *, harmonics, period_multiple, samples=None, compiled="auto"):
    """The harmonic-balance functions, compiled to C (cached) or in CasADi's VM (:func:`~gear_casadi.native.resolve_compiled`)."""
    kw = dict(harmonics=harmonics, period_multiple=period_multiple, samples=samples)
    vm = hb_functions(system, **kw)
    if compiled == "auto" and vm.samples * (2 * vm.harmonics + 1) > AUTO_COMPILE_MAX_SIZE:
        return vm  # gcc would take minutes on the DFT tables of so large a series (the VM costs none)
    return compiled_or_vm(compiled, lambda: compiled_hb_functions(system, **kw, hb=vm), lambda: vm,
                          what="the harmonic-balance functions")


def _certified(system, branch: Branch, certify, certify_options) -> Branch:
    """The branch with its special points certified on the exact orbit (when asked to)."""
    if not certify or not branch.special_points:
        return branch
    from .certify import certify_branch

    return certify_branch(branch, system, options=certify_options)


def frequency_response(
    model_or_system,
    *,
    start: float,
    stop: float,
    harmonics: int | str | None = None,
    period_multiple: int = 1,
    switch: bool = False,
    max_period_multiple: int = 4,
    harmonic_balance: HarmonicBalanceOptions | None = None,
    continuation: ContinuationOptions | None = None,
    stability: StabilityOptions | str | None = "product",
    certify: CertifyOptions | None = None,
    initial_coefficients=None,
    progress=None,
    callback=None,
    on_branch=None,
    **deprecated,
) -> FrequencyResponse:
    """The eta-T frequency-response branch from Lambda = ``start`` towards ``stop``.

    The problem is the system, the range and ``period_multiple``; the options come apart, each
    whole: ``harmonic_balance`` (:class:`~gear_casadi.periodic.options.HarmonicBalanceOptions`:
    harmonics, samples, max_harmonics, target_distance, compiled, start_on), ``continuation``
    (:class:`~gear_casadi.periodic.continuation.ContinuationOptions`), ``stability``
    (:class:`~gear_casadi.periodic.options.StabilityOptions`, or its method: "product",
    "cvodes", None or a callable) and ``certify``
    (:class:`~gear_casadi.periodic.certify.CertifyOptions`, None: no certification).
    ``harmonics`` is a shorthand for ``harmonic_balance.harmonics``.  The keywords of
    earlier releases (``samples``, ``max_harmonics``, ``target_distance``, ``compiled``,
    ``start_on``, ``options``, ``initial``, ``certify=True``, ``certify_options``) keep
    working for one release with a DeprecationWarning.

    The first orbit is solved at ``start`` by the start ladder of
    :func:`~gear_casadi.periodic.starts.find_orbit` (Newton from the static configuration,
    the linear solution there, first; then damped Newton, continuation from a nearby mesh
    frequency, integration to the steady state, excitation homotopy), or by Newton from
    ``initial_coefficients``.  ``start_on`` picks among coexisting orbits: "auto" (the first
    start that converges), "ni" (the orbit integration from rest reaches), "lowest" /
    "highest" (r.m.s.), or a state [p; p'] to integrate from; the main branch's
    ``start_method`` records the start that served.  With
    ``switch=True`` every branch born at a located period-doubling is followed
    too, recursively up to ``max_period_multiple``; each child series has twice
    its parent's harmonics, at most ``max_harmonics``.  ``compiled`` ("auto", the default:
    where a C compiler exists; True; False: CasADi's VM) runs the harmonic-balance equations and
    the Floquet product as C generated by CasADi (compiled once with gcc and cached).  ``progress`` is a
    meter of :mod:`gear_casadi.progress` that every branch reports to (closing it
    is the caller's); ``callback`` is the per-point callback of
    :func:`~gear_casadi.periodic.continuation.continue_branch`.  ``on_branch(branch)``
    is called with every branch as soon as it is finished, in the order of ``branches``
    (so a caller can store each at once; what it raises propagates, KeyboardInterrupt
    ending the analysis like Ctrl-C).

    ``certify=CertifyOptions()`` relocates every special point of every branch on the exact orbit
    (shooting on the CVODES flow map, see :mod:`gear_casadi.periodic.certify`) before the
    branch is handed to ``on_branch``; the HB location is kept, the certified one, the exact
    multiplier and their distance are added to each :class:`SpecialPoint`.

    ``harmonics``: R of the eta-T series; None (the default) is
    :func:`gear_casadi.limits.default_harmonics`, 12 on a train whose excitation repeats every
    mesh period and more on one whose excitation sits higher in the series (then ``notes`` says
    so); a count below an excitation frequency is refused (the balance would not see it).
    ``harmonics="auto"`` chooses R per branch segment by error: the branch is traced at
    :data:`~gear_casadi.periodic.segments.AUTO_START` harmonics, or at the raised default (a branch born at a period-doubling
    at twice its parent's there), its HB orbits are compared with the orbits shot from them at
    :data:`~gear_casadi.periodic.segments.SEGMENT_POINTS` points spread along it
    (:func:`~gear_casadi.periodic.certify.branch_distance`), and every stretch whose ends
    exceed ``target_distance`` is traced again at the R that the R^-2 convergence of the
    series predicts (from :data:`~gear_casadi.periodic.segments.HARMONICS_LADDER`, at most ``max_harmonics``), measured
    again and raised again while it still exceeds it (:mod:`gear_casadi.periodic.segments`).
    Each branch's ``harmonics`` is the largest R used, ``point_harmonics`` the R of every
    point (None when one R served the whole branch) and ``accuracy`` what was measured,
    per segment in ``accuracy["segments"]``.  A branch born at a period-doubling that
    returns onto its parent and whose last segment needs more is traced again whole, at one R.

    Raises
    ------
    ConvergenceError
        If the first orbit does not converge.
    ParameterError
        For a bad argument (the message names it).
    """
    where = "frequency_response"
    hb = take_harmonic_balance(where, harmonic_balance, harmonics, deprecated)
    options = take_renamed(where, deprecated, "options", "continuation", continuation)
    initial = take_renamed(where, deprecated, "initial", "initial_coefficients", initial_coefficients)
    certify_options = take_certify(where, certify, deprecated)
    refuse_unknown(where, deprecated)
    stab = StabilityOptions.of(stability)
    if options is not None and not isinstance(options, ContinuationOptions):
        raise ParameterError(f"continuation must be a ContinuationOptions, got {type(options).__name__}")
    harmonics, samples, max_harmonics = hb.harmonics, hb.samples, hb.max_harmonics
    target_distance, compiled, start_on, stability = hb.target_distance, hb.compiled, hb.start_on, stab.method
    certify = certify_options is not None
    system = as_system(model_or_system)
    check_periodic(system, "a periodic frequency response (harmonic balance)")
    as_meter(progress)  # a bad meter fails here, before any work
    start, stop = check_mesh_frequency(start, "start"), check_mesh_frequency(stop, "stop")
    check_period_multiple(period_multiple)
    check_period_multiple(max_period_multiple, "max_period_multiple")
    check_excited(system)
    if start == stop:
        raise ParameterError(f"start and stop must differ, got {start!r} and {stop!r}")
    bounds = (min(start, stop), max(start, stop))
    auto = harmonics == "auto"
    # None: the default count, raised (and said so in ``notes``) where 12 would not see the excitation
    R_default, note = resolve_harmonics(system, None if auto else harmonics, period_multiple)
    notes = (note,) if note else ()
    if initial is None:
        check_start_on(start_on, system)
    found: dict = {}  # the first orbit the ladder found (a later R starts from it)

    def first_orbit(fns):
        tol = (options or ContinuationOptions()).tol
        if initial is not None:
            return solve_orbit(system, start, initial_coefficients=initial, functions=fns, tol=tol)
        if "orbit" in found:
            # another R: plain Newton from the static configuration again when that served (as it always
            # did), otherwise from the orbit the ladder found
            if found["orbit"].start_method == "newton":
                o = solve_orbit(system, start, functions=fns, tol=tol)
            else:
                o = solve_orbit(system, start, initial_coefficients=found["orbit"], functions=fns, tol=tol)
            if o.success:
                return replace(o, start_method=found["orbit"].start_method)
        o = find_orbit(system, start, functions=fns, tol=tol, start_on=start_on, options=options)
        found["orbit"] = o
        return o

    def trace(R, seed=None, stop_plane=None):
        fns = _hb(system, harmonics=R, period_multiple=period_multiple, samples=samples, compiled=compiled)
        if seed is None:
            first = first_orbit(fns)
        else:
            first = solve_orbit(system, start, initial_coefficients=seed, functions=fns, tol=(options or ContinuationOptions()).tol)
        if not first.success:
            if seed is not None:
                return None
            raise ConvergenceError(f"no {period_multiple}T orbit at mesh_frequency = {start:g}: {first.message}")
        found.setdefault("method", first.start_method)
        return continue_branch(system, first, bounds=bounds, direction=1 if stop > start else -1,
                               options=options, stability=stability, functions=fns, progress=progress,
                               callback=callback, label=f"{period_multiple}T: ", stop_plane=stop_plane)

    def retrace(R, row, b0, stop_plane, last):
        if row == 0:
            return trace(R, seed=embed_coefficients(b0.coefficients[0], R), stop_plane=stop_plane)
        fns = _hb(system, harmonics=R, period_multiple=period_multiple, samples=samples, compiled=compiled)
        return trace_from_point(system, fns, b0, row, stop_plane, options=options, bounds=bounds,
                                 stability=stability, progress=progress, callback=callback,
                                 label=f"{period_multiple}T (R = {R}): ")

    if auto:
        first = min(AUTO_START, max_harmonics)
        if note:  # a raised default: every R tried represents the excitation
            first, max_harmonics = R_default, max(max_harmonics, R_default)
        main = trace_by_segments(trace, retrace, system, first, target=target_distance,
                            max_harmonics=max_harmonics)
    else:
        main = trace(R_default)
    main = replace(main, origin=f"{period_multiple}T from mesh_frequency = {start:g}",
                   start_method=found.get("method", ""))
    messages = [] if main.success else [main.message]
    interrupted = main.end == BranchEnd.INTERRUPTED or _measure_interrupted(main)
    cut_short = interrupted and main.end != BranchEnd.INTERRUPTED
    if cut_short:
        messages.append("interrupted while measuring the HB-vs-shooting distance")
    try:
        if not interrupted:
            main = _certified(system, main, certify, certify_options)
    except KeyboardInterrupt:
        interrupted = cut_short = True
        messages.append("interrupted while certifying the special points")
    branches = [main]
    if on_branch is not None:
        on_branch(main)
    if switch and not interrupted:
        try:
            _follow_period_doublings(system, main, branches, messages, bounds=bounds, options=options,
                                     max_period_multiple=max_period_multiple, max_harmonics=max_harmonics,
                                     compiled=compiled, stability=stability, progress=progress,
                                     callback=callback, on_branch=on_branch, certify=certify,
                                     certify_options=certify_options,
                                     target_distance=target_distance if auto else None)
        except KeyboardInterrupt:
            # a long analysis that is interrupted keeps every branch it finished
            messages.append(f"interrupted after {len(branches)} branches")
            return FrequencyResponse(tuple(branches), False, "; ".join(messages), notes)
    # harmonics="auto" asked for an accuracy: a branch that did not reach it ends the analysis short
    short = [(k, b.accuracy) for k, b in enumerate(branches)
             if b.accuracy and not b.accuracy.get("interrupted") and not b.accuracy.get("reached", True)]
    for k, acc in short:
        d = acc.get("distance")
        messages.append(f"branch {k}: the HB-vs-shooting distance {'unmeasured' if d is None else f'{d:.3g}'} misses "
                        f"target_distance = {acc['target']:g} at harmonics = {acc.get('harmonics')} "
                        f"(max_harmonics = {max_harmonics})")
    ok = all(b.success for b in branches) and not cut_short and not short
    return FrequencyResponse(tuple(branches), ok, "; ".join(messages) if messages else "all branches completed",
                             notes)


def _measure_interrupted(branch: Branch) -> bool:
    return bool(branch.accuracy and branch.accuracy.get("interrupted"))


def _follow_period_doublings(system, main, branches, messages, *, bounds, options, max_period_multiple,
                             max_harmonics, compiled, stability, progress, callback, on_branch=None,
                             certify=False, certify_options=None, target_distance=None):
    """Switch at every period-doubling, breadth first, appending to ``branches`` as each finishes.

    ``target_distance`` not None: each child's R is chosen by error (``harmonics="auto"``).
    """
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

            def trace(R, parent=parent, sp=sp, stop_plane=None, towards=None):
                return switch_at_period_doubling(system, parent, sp, start=bounds[0], stop=bounds[1], harmonics=R,
                                                 continuation=options,
                                                 max_harmonics=max_harmonics, compiled=compiled,
                                                 stability=stability, progress=progress, callback=callback,
                                                 stop_plane=stop_plane, towards=towards)

            try:
                if target_distance is None:
                    child = trace(None)
                else:
                    R_parent = parent.harmonics_at(min(sp.index, len(parent) - 1))
                    R0 = min(2 * R_parent, max(max_harmonics, R_parent))

                    def retrace(R, row, b0, stop_plane, last, trace=trace):
                        if row == 0:  # from the switch off the parent, onto the copy b0 followed
                            ahead = segments.resized(segments.point_y(b0, min(3, len(b0) - 1)), system.n_dof, R)
                            return trace(R, stop_plane=stop_plane, towards=ahead)
                        # a last segment that returns onto the parent: the whole branch at one R
                        if last and b0.end != BranchEnd.REACHED:
                            return None
                        fns = _hb(system, harmonics=R, period_multiple=b0.period_multiple, compiled=compiled)
                        return trace_from_point(system, fns, b0, row, stop_plane, options=options, bounds=bounds,
                                                 stability=stability, progress=progress, callback=callback,
                                                 label=f"{b0.period_multiple}T (R = {R}): ")

                    child = trace_by_segments(trace, retrace, system, R0, target=target_distance,
                                         max_harmonics=max(max_harmonics, R0))
            except ConvergenceError as exc:
                messages.append(str(exc))
                continue
            if _measure_interrupted(child):
                branches.append(child)
                if on_branch is not None:
                    on_branch(child)
                raise KeyboardInterrupt
            if child.end != BranchEnd.INTERRUPTED:
                try:
                    child = _certified(system, child, certify, certify_options)
                except KeyboardInterrupt:
                    branches.append(child)
                    if on_branch is not None:
                        on_branch(child)
                    raise
            branches.append(child)
            if on_branch is not None:
                on_branch(child)
            if not child.success:
                messages.append(child.message)
            if child.end == BranchEnd.INTERRUPTED:
                raise KeyboardInterrupt
            if child.end == BranchEnd.RETURNED_TO_PARENT:
                # the child rejoined the parent at its nearest other period-doubling:
                # that one would spawn the same branch again
                end = child.mesh_frequency[-1]
                others = [j for j in range(len(pds)) if j not in done]
                if others:
                    j = min(others, key=lambda j: abs(pds[j].mesh_frequency - end))
                    if abs(pds[j].mesh_frequency - end) < 0.25:
                        done.add(j)
            queue.append(child)


def switch_at_period_doubling(
    system: MechanicalSystem,
    parent: Branch,
    point: SpecialPoint,
    *,
    start: float | None = None,
    stop: float | None = None,
    harmonics: int | None = None,
    max_harmonics: int = 48,
    continuation: ContinuationOptions | None = None,
    stability: StabilityOptions | str | None = "product",
    progress=None,
    callback=None,
    compiled="auto",
    stop_plane=None,
    towards=None,
    **deprecated,
) -> Branch:
    """The 2 eta-T branch born at a period-doubling point of an eta-T branch.

    ``harmonics`` defaults to twice the parent's there (at most ``max_harmonics``), so
    that the new series covers the same multiples of Lambda.  ``stop_plane`` ends the
    branch on a hyperplane (:func:`~gear_casadi.periodic.continuation.continue_branch`).
    ``towards``: y = [coefficients; Lambda] of a point the branch should head for (the two
    copies of a 2 eta-T branch, shifted by one parent period, leave the parent in opposite
    directions: this picks one); by default the sign of the null vector decides.

    In the 2 eta-T harmonic-balance system the parent orbit has only even
    harmonics, a subspace the equations leave invariant (time shift by one
    parent period); the period-doubling is a pitchfork of that system and the
    new branch leaves it along the null vector of the odd-harmonic block of
    the Jacobian.  The branch is followed away from the parent until it leaves
    ``bounds`` or returns to the parent (its odd harmonics vanish again, at
    another period-doubling).  ``start`` and ``stop`` bound Lambda (default: the parent's range);
    the old keywords ``bounds=(low, high)`` and ``options`` keep working for one release with a
    DeprecationWarning.
    """
    where = "switch_at_period_doubling"
    bounds = take_range(where, start, stop, deprecated, required=False)
    options = take_renamed(where, deprecated, "options", "continuation", continuation)
    refuse_unknown(where, deprecated)
    stability = StabilityOptions.of(stability).method
    if point.kind != "period-doubling":
        raise ParameterError(f"point must be a period-doubling, got a {point.kind!r} point")
    eta = 2 * parent.period_multiple
    # The 2 eta-T series needs twice the terms to resolve the same frequencies as
    # its parent: with R terms the period-doubling of the truncated 2 eta-T system
    # drifts away from the parent's, and the switch can miss the new branch.
    R_parent = parent.harmonics_at(min(point.index, len(parent) - 1)) if len(parent) else parent.harmonics
    R = harmonics or min(2 * R_parent, max(max_harmonics, R_parent))
    opts = options or ContinuationOptions()
    fns = _hb(system, harmonics=R, period_multiple=eta, compiled=compiled)
    lam = point.mesh_frequency
    c2 = embed_coefficients(point.coefficients, R, factor=2)
    sym = solve_orbit(system, lam, initial_coefficients=c2, functions=fns, tol=opts.tol)
    if not sym.success:
        raise ConvergenceError(f"the {eta}T representation of the orbit at mesh_frequency = {lam:.6g} "
                               f"did not converge: {sym.message}")
    _, J, _ = fns.evaluate(sym.coefficients.ravel(), lam, system.theta)
    odd = odd_indices(system.n_dof, R)
    _, sv, vt = np.linalg.svd(J[np.ix_(odd, odd)])
    phi = np.zeros(fns.n_unknowns + 1)
    phi[odd] = vt[-1]
    if towards is not None:
        aim = np.asarray(towards, dtype=float) - np.concatenate([sym.coefficients.ravel(), [lam]])
        if float(phi @ aim) < 0:
            phi = -phi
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
                return (BranchEnd.RETURNED_TO_PARENT,
                        f"returned to the {parent.period_multiple}T branch at mesh_frequency = {y[-1]:.6g}")
            if float(v @ state["ref"]) < 0:
                return (BranchEnd.SYMMETRIC_COPY,
                        f"passed a symmetric orbit near mesh_frequency = {y_prev[-1]:.6g} onto the copy "
                        f"shifted by one {parent.period_multiple}T period")
        return None

    if bounds is None:
        bounds = (float(np.min(parent.mesh_frequency)), float(np.max(parent.mesh_frequency)))
    br = continue_branch(system, sym, bounds=bounds, options=opts, stability=stability, functions=fns,
                         initial_tangent=phi, stop_condition=back_on_parent, progress=progress,
                         callback=callback, label=f"{eta}T: ", stop_plane=stop_plane)
    if br.end == BranchEnd.RETURNED_TO_PARENT and len(br) > 3:
        br = _refine_approach(system, br, odd, scale, bounds, opts, stability, fns, parent)
        br = _end_on_parent(system, br, parent, point, fns, stability)
    # The pitchforks of the 2 eta-T system where the branch leaves and rejoins its
    # parent are the parent's period-doublings seen again (a multiplier mu^2 = +1):
    # not new special points.
    n = len(br)
    rejoined = br.end == BranchEnd.RETURNED_TO_PARENT

    def junction(p):
        if p.kind not in ("branch-point", "fold"):
            return False
        at_start = abs(p.mesh_frequency - lam) < 1e-3 and p.index <= 3
        at_end = rejoined and abs(p.mesh_frequency - br.mesh_frequency[-1]) < 1e-3 and p.index >= n - 4
        return at_start or at_end

    keep = tuple(p for p in br.special_points if not junction(p))
    return replace(br, special_points=keep,
                   origin=f"{eta}T from the period-doubling of the {parent.period_multiple}T branch "
                          f"at mesh_frequency = {lam:.6g}")


def _head(br: Branch, k: int) -> Branch:
    """The first k points of a branch (and the special points among them)."""
    return replace(
        br, parameter_values=br.parameter_values[:k], mesh_frequency=br.mesh_frequency[:k],
        coefficients=br.coefficients[:k], residual_norm=br.residual_norm[:k], multipliers=br.multipliers[:k],
        stable=None if br.stable is None else br.stable[:k], arclength=br.arclength[:k],
        special_points=tuple(p for p in br.special_points if p.index < k))


def _refine_approach(system, br: Branch, odd, scale, bounds, opts, stability, fns, parent) -> Branch:
    """Retrace the last step before a branch rejoins its parent with short steps.

    Near the junction the odd harmonics vanish like a square root, so the curve
    turns steeply; the last full step lands on the parent and would leave a
    long chord.  The stretch is followed again from the last point off the parent.
    """
    n = len(br)
    y = [np.concatenate([br.coefficients[i].ravel(), [br.parameter_values[i]]]) for i in (n - 3, n - 2, n - 1)]
    chord = float(np.linalg.norm(y[2] - y[1]))
    if chord < 20 * opts.min_step:
        return br
    short = replace(opts, step=chord / 12, max_step=chord / 6, min_step=min(opts.min_step, chord / 1e4),
                    max_points=60, corner_step=min(opts.corner_step, chord / 12))
    max_odd = float(np.max(np.linalg.norm(br.coefficients.reshape(n, -1)[:, odd], axis=1)))

    ref = y[1][odd]

    def rejoined(yv, y_prev):
        # back on the parent, or just through it onto the copy shifted by one parent period
        v = yv[odd]
        if float(np.linalg.norm(v)) < 1e-2 * max_odd or float(v @ ref) < 0:
            return (BranchEnd.RETURNED_TO_PARENT,
                    f"returned to the {parent.period_multiple}T branch at mesh_frequency = {yv[-1]:.6g}")
        return None

    tail = continue_branch(system, br.orbit(n - 2), bounds=bounds, options=short, stability=stability,
                           functions=fns, initial_tangent=y[1] - y[0], stop_condition=rejoined)
    if tail.end != BranchEnd.RETURNED_TO_PARENT or len(tail) < 3:
        return br
    return replace(_join(_head(br, n - 1), tail), message=tail.message, end=tail.end, success=br.success)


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
    orbit = solve_orbit(system, pd.mesh_frequency, initial_coefficients=embed_coefficients(pd.coefficients, fns.harmonics, 2),
                        functions=fns)
    if not orbit.success:
        return br
    mult = br.multipliers[-1]
    if stability is not None and np.all(np.isfinite(np.abs(br.multipliers))):
        m, _ = stability_method(system, fns, stability)(orbit.coefficients, orbit.mesh_frequency, system.theta)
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
        stable=None if br.stable is None else swap(br.stable, bool(np.all(np.abs(mult) < 1.0))),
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
    start: float | None = None,
    stop: float | None = None,
    harmonics: int | None = None,
    samples: int | None = None,
    continuation: ContinuationOptions | None = None,
    stability: StabilityOptions | str | None = "product",
    progress=None,
    callback=None,
    compiled="auto",
    certify: CertifyOptions | None = None,
    **deprecated,
) -> Branch:
    """A branch through a given orbit, traced in both directions (closed loops detected).

    ``coefficients`` is an ``(N, 2R'+1)`` Fourier series (or a PeriodicOrbit) with
    fundamental ``mesh_frequency / (period_multiple * excitation_period)``, e.g.
    from a numerically integrated steady state; it only starts Newton.  A closed
    loop is recognised when the branch passes through the starting orbit again,
    moving the way it started, or when its two halves stop at one point (a
    non-smooth turning point the corrector cannot pass).  ``start`` and ``stop`` are the range of
    Lambda the branch is traced within.  ``certify=CertifyOptions()`` relocates its special points
    on the exact orbit (see :func:`frequency_response`).  The old keywords ``bounds=(low, high)``,
    ``options``, ``certify=True`` and ``certify_options`` keep working for one release with a
    DeprecationWarning.
    """
    where = "branch_from_orbit"
    bounds = take_range(where, start, stop, deprecated)
    options = take_renamed(where, deprecated, "options", "continuation", continuation)
    certify_options = take_certify(where, certify, deprecated)
    refuse_unknown(where, deprecated)
    certify, stability = certify_options is not None, StabilityOptions.of(stability).method
    c = coefficients.coefficients if isinstance(coefficients, PeriodicOrbit) else np.asarray(coefficients, float)
    R = harmonics or (c.shape[1] - 1) // 2
    opts = options or ContinuationOptions()
    fns = _hb(system, harmonics=R, period_multiple=period_multiple, samples=samples, compiled=compiled)
    orbit = solve_orbit(system, mesh_frequency, initial_coefficients=c, functions=fns, tol=opts.tol)
    if not orbit.success:
        raise ConvergenceError(f"no {period_multiple}T orbit near the given one at mesh_frequency = "
                               f"{mesh_frequency:g}: {orbit.message}")
    y0 = np.concatenate([orbit.coefficients.ravel(), [orbit.mesh_frequency]])
    state: dict = {}

    def closed(y, y_prev):
        d = y - y_prev
        h = float(np.linalg.norm(d))
        if h == 0.0:
            return None
        if "d0" not in state:
            state["d0"], state["s"] = d / h, 0.0
        state["s"] += h
        if state["s"] < 10 * opts.step + 3 * h:
            return None
        w = y0 - y_prev
        a = min(max(float(w @ d) / (h * h), 0.0), 1.0)
        # the start lies on the chord just travelled, and the branch moves the way it started
        if np.linalg.norm(w - a * d) < 0.25 * h and float(d @ state["d0"]) > 0.5 * h:
            return BranchEnd.CLOSED_LOOP, "closed loop: returned to the starting orbit"
        return None

    origin = f"{period_multiple}T through the orbit at mesh_frequency = {mesh_frequency:.6g}"
    kw = dict(bounds=bounds, options=opts, stability=stability, functions=fns, stop_condition=closed,
              progress=progress, callback=callback)
    up = continue_branch(system, orbit, direction=1, **kw)
    # a closed loop is complete in one direction; after Ctrl-C the other direction is not traced
    if up.end == BranchEnd.INTERRUPTED:
        return replace(up, origin=origin)
    if up.end == BranchEnd.CLOSED_LOOP:
        return _certified(system, replace(up, origin=origin), certify, certify_options)
    state.clear()
    down = continue_branch(system, orbit, direction=-1, **kw)
    joined = _join(down.reversed(), up)
    if not (up.success or down.success):
        ya = np.concatenate([up.coefficients[-1].ravel(), [up.mesh_frequency[-1]]])
        yb = np.concatenate([down.coefficients[-1].ravel(), [down.mesh_frequency[-1]]])
        if np.linalg.norm(ya - yb) <= 0.05 * opts.max_step + 1e-3 * np.linalg.norm(ya):
            lam_c = 0.5 * (up.mesh_frequency[-1] + down.mesh_frequency[-1])
            joined = replace(joined, success=True, end=BranchEnd.CLOSED_LOOP,
                             message=f"closed loop: both ends meet at a non-smooth turning point near "
                                     f"mesh_frequency = {lam_c:.5g}")
    joined = replace(joined, origin=origin)
    return joined if joined.end == BranchEnd.INTERRUPTED else _certified(system, joined, certify, certify_options)


@renamed_keywords(state="initial_state")
def branch_from_state(
    system: MechanicalSystem,
    initial_state,
    mesh_frequency: float,
    *,
    period_multiple: int,
    start: float | None = None,
    stop: float | None = None,
    harmonics: int | None = None,
    transient: int = 1000,
    continuation: ContinuationOptions | None = None,
    stability: StabilityOptions | str | None = "product",
    progress=None,
    compiled="auto",
    certify: CertifyOptions | None = None,
    **deprecated,
) -> Branch:
    """Integrate from ``initial_state`` at ``mesh_frequency``, then trace the branch through the steady motion.

    The steady motion must be of the requested period (checked on the Poincaré
    section); its Fourier series starts :func:`branch_from_orbit` (whose keywords these are;
    ``initial_state`` is a state [p; p'] (the old keyword ``state`` keeps working for one release
    with a DeprecationWarning), ``start`` and ``stop`` the range of Lambda).

    Raises
    ------
    ConvergenceError
        If the integration does not settle on a ``period_multiple``-T motion.
    """
    where = "branch_from_state"
    bounds = take_range(where, start, stop, deprecated)
    options = take_renamed(where, deprecated, "options", "continuation", continuation)
    certify = take_certify(where, certify, deprecated)
    refuse_unknown(where, deprecated)
    harmonics, _ = resolve_harmonics(system, harmonics, period_multiple)
    E, span = system.excitation_period, period_multiple * system.excitation_period
    # the transient in whole excitation periods, the record in whole motion periods (two at least)
    sim = simulate(system, mesh_frequency, initial_state=initial_state, transient=E * -(-transient // E),
                   periods=span * max(2, -(-16 // span)), period_atol=SEED_PERIOD_ATOL, section_periods=0)
    if sim.period_multiple != period_multiple:
        found = "no periodic motion" if sim.period_multiple is None else f"a {sim.period_multiple}T motion"
        raise ConvergenceError(
            f"integrating from [{', '.join(f'{x:g}' for x in np.asarray(initial_state, dtype=float))}] at mesh_frequency = "
            f"{mesh_frequency:g} settled on {found}, not {period_multiple}T; choose another start state")
    coeffs = sim.coefficients[:, : 2 * harmonics + 1]
    br = branch_from_orbit(system, coeffs, mesh_frequency, period_multiple=period_multiple, start=bounds[0],
                           stop=bounds[1], harmonics=harmonics, continuation=options, stability=stability,
                           progress=progress, compiled=compiled, certify=certify)
    return replace(br, start_method="integration")


def _join(left: Branch, right: Branch) -> Branch:
    """Concatenate two half-branches that share their first/last point.

    The joined branch has both ends of its halves: its ``end`` is the more serious one
    (:meth:`BranchEnd.worse`), its message both messages.
    """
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
        stable=None if left.stable is None or right.stable is None else cat(left.stable, right.stable),
        arclength=np.concatenate([left.arclength, left.arclength[-1] + right.arclength[1:]]),
        special_points=sp,
        success=left.success and right.success,
        message=f"{left.message}; {right.message}",
        end=left.end.worse(right.end),
        elapsed=left.elapsed + right.elapsed,
    )
