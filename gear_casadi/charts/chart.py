"""A stability chart: every special point of a branch at one value of p, continued in (Lambda, p).

:func:`chart_seeds` finds the special points of the eta-T branch, :func:`stability_chart`
continues each (:func:`gear_casadi.periodic.codim2.continue_special_point`);
:func:`chart_curves` does so for given seeds, optionally switching at the codim-2 points
(:class:`ChartCurves`), and :func:`chart_regions` probes the regions between the curves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping, Sequence

from ..deprecation import renamed_keywords
from ..errors import ConvergenceError, ParameterError
from ..limits import check_periodic
from ..model.system import MechanicalSystem
from ..periodic.analysis import frequency_response
from ..periodic.codim2 import (CURVE_KINDS, CurveOptions, ParameterMap, SpecialPointCurve, codim2_switches,
                               continue_special_point, switch_at_codim2)
from ..periodic.codim2.curve import failed_curve, passes_through
from .regions import MOTION_COUNT_METHODS, ChartCells, motion_regions, tongue_regions

__all__ = ["COUNT_MOTIONS", "ChartCurves", "chart_curves", "chart_regions", "chart_seeds", "stability_chart"]


@renamed_keywords(mesh_bounds="mesh_frequency_range")
def stability_chart(
    model,
    parameter: str,
    *,
    start_value: float,
    stop_value: float,
    kinds: Sequence[str] = ("fold", "period-doubling"),
    period_multiple: int = 1,
    harmonics: int = 12,
    mesh_frequency_range: tuple[float, float] = (0.5, 4.5),
    switch: bool = False,
    overrides: Mapping[str, Any] | None = None,
    options: CurveOptions | None = None,
    progress=None,
    on_curve: Callable[[int, SpecialPointCurve], None] | None = None,
    skip: Callable[[int], SpecialPointCurve | None] | None = None,
    seed_value: float | None = None,
) -> tuple[list[SpecialPointCurve], list]:
    """The special points of the eta-T branch at ``parameter = seed_value``, each continued in (Lambda, p).

    The branch is traced over ``mesh_frequency_range`` (deprecated name ``mesh_bounds``) by
    :func:`frequency_response` (with ``switch`` also the 2 eta-T ... branches) at ``seed_value``
    (default ``start_value``), and every special point of a kind in ``kinds`` is followed within
    the box ``mesh_frequency_range`` x
    [start_value, stop_value] (both ways from a seed value inside it).  A seed that an
    earlier curve already passed through (e.g. the second period-doubling of a tongue) is
    not followed again.  ``on_curve(k, curve)`` is called as each curve is finished;
    ``skip(k)`` may return a stored curve k (resume), which is then used instead.

    Returns ``(curves, seeds)``: the curves and the special points they started from.
    """
    for k in kinds:
        if k not in CURVE_KINDS:
            raise ParameterError(f"kinds: expected some of {', '.join(CURVE_KINDS)}, got {k!r}")
    pmap = ParameterMap(model, parameter, overrides)
    seed_value = start_value if seed_value is None else float(seed_value)
    system = pmap.system(seed_value)
    seeds = chart_seeds(system, kinds=kinds, period_multiple=period_multiple, harmonics=harmonics,
                        mesh_frequency_range=mesh_frequency_range, switch=switch)
    curves: list[SpecialPointCurve] = []
    bounds = (start_value, stop_value)
    opts = options or CurveOptions()
    for k, sp in enumerate(seeds):
        curve = _seed_curve(model, parameter, k, seeds, curves, value=seed_value, value_range=bounds,
                            mesh_frequency_range=mesh_frequency_range, harmonics=harmonics,
                            period_multiple=period_multiple, options=opts, pmap=pmap, progress=progress, skip=skip)
        if curve is None:
            continue
        curves.append(curve)
        if curve.end == "interrupted":
            break  # Ctrl-C: the curves so far are returned, the last one marked interrupted
        if on_curve is not None:
            on_curve(k, curve)
    return curves, seeds


@renamed_keywords(mesh_bounds="mesh_frequency_range")
def chart_seeds(system: MechanicalSystem, *, kinds=CURVE_KINDS, period_multiple: int = 1, harmonics: int = 12,
                mesh_frequency_range: tuple[float, float] = (0.5, 4.5), switch: bool = False) -> list:
    """The special points of the eta-T branch over ``mesh_frequency_range`` (and with ``switch`` its 2 eta-T ...).

    The branch is traced from the low end up; when it does not get to the high end (it
    turns back at a fold, e.g. into the hysteresis of a softening resonance whose second
    fold lies below the low end) it is traced again from the high end down, and the
    special points not already found are added.  Sorted by period multiple, then Lambda.
    """
    check_periodic(system, "a stability chart (special points of periodic branches)")
    lo, hi = float(min(mesh_frequency_range)), float(max(mesh_frequency_range))
    found, births = [], []
    for start, stop in ((lo, hi), (hi, lo)):
        fr = frequency_response(system, start=start, stop=stop, harmonics=harmonics,
                                period_multiple=period_multiple, switch=switch)
        births += [(q.period_multiple, q.mesh_frequency) for q in fr.special_points if q.kind == "period-doubling"]
        for p in fr.special_points:
            if p.kind not in kinds:
                continue
            if any(q.kind == p.kind and q.period_multiple == p.period_multiple
                   and abs(q.mesh_frequency - p.mesh_frequency) < 1e-3 for q in found):
                continue
            found.append(p)
        main = fr.branches[0]
        if abs(main.mesh_frequency[-1] - stop) < 1e-9 and main.success:
            break
    # A fold of a 2 eta-T branch at its parent's period-doubling is the branch's own birth seen
    # again: where the parent orbit keeps contact the new branch leaves it vertically (linear
    # equations) and only bends once it opens a clearance, so the turning of Lambda there is no
    # fold of a 2 eta-T motion to follow.
    found = [p for p in found if not (p.kind == "fold" and any(
        2 * m == p.period_multiple and abs(lam - p.mesh_frequency) < 2e-3 * max(1.0, lam) for m, lam in births))]
    return sorted(found, key=lambda p: (p.period_multiple, p.mesh_frequency))


def _seed_curve(model, parameter, k, seeds, curves, *, value, value_range, mesh_frequency_range, harmonics,
                period_multiple, options, pmap, progress, skip):
    """The curve of seed k: the stored one (``skip``), None where an earlier curve of ``curves`` passed
    through the seed, or the seed continued (a failed one-point curve where that did not converge)."""
    stored = skip(k) if skip is not None else None
    if stored is not None:
        return stored
    sp = seeds[k]
    if any(passes_through(c, sp, value) for c in curves):
        return None
    R = harmonics * sp.period_multiple // period_multiple
    try:
        return continue_special_point(model, sp, parameter, value=value, value_range=value_range,
                                      mesh_frequency_range=mesh_frequency_range, harmonics=R, options=options,
                                      parameter_map=pmap, progress=progress, label=f"curve {k + 1}/{len(seeds)} ")
    except ConvergenceError as exc:
        return failed_curve(sp, parameter, value, R, str(exc))


@dataclass(frozen=True)
class ChartCurves:
    """The curves of a chart (:func:`chart_curves`).

    curves : the curves, in the order they were followed.
    seeds : the special points the chart started from.
    indices : per curve, its number: the index of its seed, or ``len(seeds) + j`` for the j-th
        curve switched onto at a codim-2 point.
    """

    curves: tuple[SpecialPointCurve, ...]
    seeds: tuple
    indices: tuple[int, ...]

    @property
    def success(self) -> bool:
        """Whether every curve was followed to its end (none failed or stopped short)."""
        return all(c.success for c in self.curves)


def chart_curves(
    model,
    parameter: str,
    seeds: Sequence,
    *,
    value: float,
    value_range: tuple[float, float],
    mesh_frequency_range: tuple[float, float],
    harmonics: int,
    period_multiple: int = 1,
    overrides: Mapping[str, Any] | None = None,
    options: CurveOptions | None = None,
    switch_codim2: bool = False,
    progress=None,
    on_curve: Callable[[int, SpecialPointCurve], None] | None = None,
    skip: Callable[[int], SpecialPointCurve | None] | None = None,
    report: Callable[[str], None] | None = None,
) -> ChartCurves:
    """The curve of every seed found at ``parameter = value``, each continued in the box, as :func:`stability_chart`.

    ``seeds`` are the special points of :func:`chart_seeds`; the seed k is followed within
    ``mesh_frequency_range`` x ``value_range`` with ``harmonics * eta_k / period_multiple``
    harmonics, unless an earlier curve passed through it.  With ``switch_codim2`` the curves
    that start at the chart's fold-flips and 1:1 / 1:2 resonances (:func:`codim2_switches`)
    are followed too.  ``on_curve(k, curve)`` is called as each curve is finished; ``skip(k)``
    may return a stored curve k (resume), used instead; ``report(text)`` receives one line on
    every seed passed over and every switch.  A curve that ends ``interrupted`` (Ctrl-C) raises
    KeyboardInterrupt: the finished curves have been handed to ``on_curve``.
    """
    say = report or (lambda text: None)
    pmap = ParameterMap(model, parameter, overrides)
    curves, indices = [], []
    value = float(value)
    for k, sp in enumerate(seeds):
        c = _seed_curve(model, parameter, k, seeds, curves, value=value, value_range=value_range,
                        mesh_frequency_range=mesh_frequency_range, harmonics=harmonics,
                        period_multiple=period_multiple, options=options, pmap=pmap, progress=progress, skip=skip)
        if c is None:
            say(f"curve {k}: the {sp.kind} point at Lambda = {sp.mesh_frequency:.5f} lies on an earlier curve")
            continue
        if c.end == "interrupted":
            raise KeyboardInterrupt  # the finished curves are handed on; the interrupted one is not
        curves.append(c)
        indices.append(k)
        if on_curve is not None:
            on_curve(k, c)
    if switch_codim2:
        k = len(seeds)
        for j, q in codim2_switches(curves, mesh_frequency_range=mesh_frequency_range, value_range=value_range):
            c = skip(k) if skip is not None else None
            if c is None:
                say(f"curve {k}: from the {q.kind} point of curve {indices[j]} at Lambda = {q.mesh_frequency:.5f}, "
                    f"{parameter} = {q.value:.5g}")
                try:
                    c = switch_at_codim2(model, curves[j], q, value_range=value_range,
                                         mesh_frequency_range=mesh_frequency_range, options=options,
                                         parameter_map=pmap, progress=progress)
                except ConvergenceError as exc:
                    say(f"curve {k}: {exc}")
                    k += 1
                    continue
            if c.end == "interrupted":
                raise KeyboardInterrupt
            curves.append(c)
            indices.append(k)
            if on_curve is not None:
                on_curve(k, c)
            k += 1
    return ChartCurves(curves=tuple(curves), seeds=tuple(seeds), indices=tuple(indices))


#: How the regions of :func:`chart_regions` are probed: ``none`` leaves the motions uncounted.
COUNT_MOTIONS = MOTION_COUNT_METHODS + ("none",)


def chart_regions(curves: Sequence[SpecialPointCurve], model, parameter: str, *,
                  mesh_frequency_range: tuple[float, float], value_range: tuple[float, float],
                  overrides: Mapping[str, Any] | None = None, count_motions: str = "hb", harmonics: int = 12,
                  period_multiple: int = 1, bands: int = 4, progress=None
                  ) -> tuple[list[dict], list[dict], ChartCells | None]:
    """The regions of a chart: ``(tongues, regions, cells)``.

    ``tongues`` are the regions the period-doubling and Neimark-Sacker curves enclose
    (:func:`tongue_regions`); ``regions`` and ``cells`` the cells between the curves of at
    least two points with their stable motions counted by ``count_motions`` ("hb" or "ni",
    :func:`motion_regions`; "none", or no such curve: ``[]`` and None).
    """
    if count_motions not in COUNT_MOTIONS:
        raise ParameterError(f"count_motions: expected one of {', '.join(COUNT_MOTIONS)}, got {count_motions!r}")
    tongues = tongue_regions(curves, model, parameter, overrides=overrides)
    drawn = [c for c in curves if len(c) >= 2]
    if count_motions == "none" or not drawn:
        return tongues, [], None
    regions, cells = motion_regions(drawn, model, parameter, overrides=overrides,
                                    mesh_frequency_range=mesh_frequency_range, value_range=value_range,
                                    method=count_motions, harmonics=harmonics, period_multiple=period_multiple,
                                    bands=bands, progress=progress)
    return tongues, regions, cells
