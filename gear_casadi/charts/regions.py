"""The regions of a stability chart: the cells between its curves, and what lives in each.

:func:`tongue_regions` (the insides of the period-doubling and Neimark-Sacker curves, with the
orbit's stability there), :func:`chart_cells` (the box cut into cells by the curves and bands of
p, :class:`ChartCells`) and :func:`motion_regions` (each cell probed for its stable periodic
motions: the stable orbits of the harmonic-balance branches through the probe, or the attractors
of numerical integration from many initial states).
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from .. import fourier
from .._equality import ValueEquality
from ..deprecation import renamed_attribute, renamed_keywords
from ..errors import ConvergenceError, ParameterError
from ..model.system import MechanicalSystem
from ..ni.coexistence import coexisting_motions, random_initial_states
from ..periodic.analysis import frequency_response
from ..periodic.codim2 import ParameterMap, SpecialPointCurve
from ..periodic.continuation import ContinuationOptions
from ..periodic.harmonic_balance import hb_functions
from ..periodic.orbit import PeriodicOrbit, solve_orbit
from ..progress import as_meter
from ..stability.floquet import FloquetSolver

__all__ = ["MOTION_COUNT_METHODS", "ChartCells", "chart_cells", "motion_regions", "tongue_regions"]


def _inside(poly: np.ndarray, x: float, y: float) -> bool:
    """Ray casting: whether (x, y) lies inside the closed polygon ``poly`` (k, 2)."""
    inside = False
    k = len(poly)
    for i in range(k):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % k]
        if (y1 > y) != (y2 > y):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if xc > x:
                inside = not inside
    return inside


def _probe_stability(pmap, curve, j, lam, value):
    """Unstable multipliers of the orbit at (lam, value), solved from the orbit of curve point j (None: failed)."""
    try:
        system = pmap.system(value)
        fns = hb_functions(system, harmonics=curve.harmonics, period_multiple=curve.period_multiple)
        o = solve_orbit(system, lam, initial_coefficients=curve.coefficients[j], functions=fns)
        if not o.success:
            return None
        solver = FloquetSolver(system, period_multiple=curve.period_multiple, harmonics=curve.harmonics)
        m = solver.compute(o.coefficients, o.mesh_frequency).multipliers
        return int(np.sum(np.abs(m) > 1.0))
    except (ParameterError, ConvergenceError):
        return None


def tongue_regions(curves: Sequence[SpecialPointCurve], source, parameter: str | None = None, *,
                   overrides: Mapping[str, Any] | None = None, parameter_map: ParameterMap | None = None,
                   probe: float = 2e-3) -> list[dict]:
    """The regions the period-doubling and Neimark-Sacker curves enclose, with the orbit's stability inside.

    * A curve that leaves and returns to the same edge p = const (a tongue, its two boundaries
      joined at the tip) encloses a region with that edge; the orbit is probed at one point
      just inside the curve (``probe`` of the box, in the scaled (Lambda, p) norm, off the
      middle point along the normal).
    * Two curves that both cross the box from one p edge to the other (the two boundaries of
      a tongue whose tip lies outside the box, or a strip independent of p) and are neighbours
      in Lambda enclose the strip between them; the orbit is probed half-way between them
      at the middle value of p.

    The orbit is solved at the probe from the nearest curve orbit and its multipliers counted.
    Returns one dict per region: ``curves`` (indices), ``type``, ``polygon`` ((k, 2) Lambda,
    p), ``unstable`` (multipliers outside the unit circle inside; None when the probe
    failed), ``probe`` (Lambda, p).
    """
    out = []
    spanning = []
    for k, c in enumerate(curves):
        if c.kind == "fold" or len(c) < 3:
            continue
        lam, p = np.asarray(c.mesh_frequency), np.asarray(c.values)
        span = float(np.ptp(p)) or 1.0
        pmap = parameter_map or ParameterMap(source, parameter or c.parameter, overrides)
        parameter_map = pmap
        same_edge = abs(p[0] - p[-1]) <= 1e-9 * max(1.0, abs(p[0])) + 1e-12
        if not same_edge:
            if c.end == "boundary" and c.success:
                spanning.append(k)
            continue
        if len(c) < 5:
            continue
        poly = np.column_stack([lam, p])
        lspan = float(np.ptp(lam)) or 1.0
        i = int(np.argmax(np.abs(p - p[0])))  # the tip: as far from the edge as the curve goes
        i = min(max(i, 1), len(c) - 2)
        j = len(c) // 2 if abs(p[len(c) // 2] - p[0]) > 0.2 * span else i
        j = min(max(j, 1), len(c) - 2)
        d = np.array([(lam[j + 1] - lam[j - 1]) / lspan, (p[j + 1] - p[j - 1]) / span])
        nrm = np.array([-d[1], d[0]]) / (np.linalg.norm(d) or 1.0)
        q = None
        for sgn in (1.0, -1.0):
            x = lam[j] + sgn * probe * nrm[0] * lspan
            y = p[j] + sgn * probe * nrm[1] * span
            if _inside(poly, x, y):
                q = (x, y)
                break
        out.append({"curves": [k], "curve": k, "type": c.kind, "polygon": poly.tolist(),
                    "unstable": None if q is None else _probe_stability(pmap, c, j, q[0], q[1]),
                    "probe": None if q is None else [float(q[0]), float(q[1])]})
    # strips between neighbouring curves that cross the whole box
    by_type: dict = {}
    for k in spanning:
        by_type.setdefault((curves[k].kind, curves[k].period_multiple), []).append(k)
    for ks in by_type.values():
        ks.sort(key=lambda k: float(np.mean(curves[k].mesh_frequency)))
        for a, b in zip(ks, ks[1:]):
            ca_, cb = curves[a], curves[b]
            pa, pb = np.asarray(ca_.values), np.asarray(cb.values)
            mid = 0.5 * (min(pa.min(), pb.min()) + max(pa.max(), pb.max()))
            ia, ib = int(np.argmin(np.abs(pa - mid))), int(np.argmin(np.abs(pb - mid)))
            lam_mid = 0.5 * (ca_.mesh_frequency[ia] + cb.mesh_frequency[ib])
            xa = np.column_stack([ca_.mesh_frequency, pa])
            xb = np.column_stack([cb.mesh_frequency, pb])
            xa = xa if pa[0] <= pa[-1] else xa[::-1]  # up one curve, down the other
            xb = xb[::-1] if pb[0] <= pb[-1] else xb
            poly = np.vstack([xa, xb])
            out.append({"curves": [a, b], "curve": a, "type": ca_.kind, "polygon": poly.tolist(),
                        "unstable": _probe_stability(parameter_map, ca_, ia, lam_mid, float(pa[ia])),
                        "probe": [float(lam_mid), float(pa[ia])]})
    return out



@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class ChartCells(ValueEquality):
    """The box of a chart cut into cells by its curves (a raster partition).

    ``labels`` ``(ny, nx)``: 0 on the pixels a curve passes through, k = 1 ... ``count`` on
    the pixels of cell k (4-connected pixels not separated by a curve, nor by the edge of a band
    of p); pixel (i, j) is the square around ``(mesh_frequency[j], values[i])``.
    ``mesh_frequency_range``/``value_range``: the box (``mesh_bounds``/``value_bounds`` their deprecated
    names); ``between_curves`` the same labelling without the bands (the regions the curves alone
    enclose); ``band_rows`` the first row of every band.
    """

    labels: np.ndarray
    mesh_frequency: np.ndarray
    values: np.ndarray
    mesh_frequency_range: tuple[float, float]
    value_range: tuple[float, float]
    between_curves: np.ndarray | None = None
    band_rows: tuple[int, ...] = ()

    @property
    def count(self) -> int:
        return int(self.labels.max())

    def cell_at(self, mesh_frequency: float, value: float) -> int:
        """The label of the pixel holding (Lambda, p) (0: on a curve or outside the box)."""
        ny, nx = self.labels.shape
        (l0, l1), (p0, p1) = self.mesh_frequency_range, self.value_range
        j = int(np.floor((mesh_frequency - l0) / (l1 - l0) * nx))
        i = int(np.floor((value - p0) / (p1 - p0) * ny))
        if not (0 <= i < ny and 0 <= j < nx):
            return 0
        return int(self.labels[i, j])

    def filled(self) -> np.ndarray:
        """``labels`` with every curve pixel given the label of its nearest cell (for shading)."""
        from scipy import ndimage

        if self.count == 0:
            return self.labels.copy()
        _, (ii, jj) = ndimage.distance_transform_edt(self.labels == 0, return_indices=True)
        return self.labels[ii, jj]


ChartCells.mesh_bounds = renamed_attribute("mesh_frequency_range", "mesh_bounds")
ChartCells.value_bounds = renamed_attribute("value_range", "value_bounds")
ChartCells.__init__ = renamed_keywords(mesh_bounds="mesh_frequency_range",
                                       value_bounds="value_range")(ChartCells.__init__)


@renamed_keywords(mesh_bounds="mesh_frequency_range", value_bounds="value_range")
def chart_cells(curves: Sequence[SpecialPointCurve], *, mesh_frequency_range: tuple[float, float],
                value_range: tuple[float, float], resolution: tuple[int, int] = (360, 240),
                bands: int = 1) -> ChartCells:
    """Cut the box ``mesh_frequency_range`` x ``value_range`` into the cells between ``curves``.

    Every curve (of any kind and period) is drawn on a raster of ``resolution`` = (nx, ny)
    pixels, segment by segment at half-pixel spacing (an 8-connected chain, which no
    4-connected path of free pixels crosses); the free pixels are labelled by 4-connected
    components.  A curve that ends inside the box (a failed or cut-off curve) does not
    separate the cells on its two sides.  With ``bands`` > 1 the box is also cut into that many
    equal bands of p, and a region between the curves into its parts in each band (so that a
    change of the motions inside it, at a curve the chart does not follow, is seen band by band).
    """
    from scipy import ndimage

    nx, ny = int(resolution[0]), int(resolution[1])
    if nx < 4 or ny < 4:
        raise ParameterError(f"resolution: expected two integers >= 4, got {resolution!r}")
    l0, l1 = (float(x) for x in mesh_frequency_range)
    p0, p1 = (float(x) for x in value_range)
    lo_l, hi_l, lo_p, hi_p = min(l0, l1), max(l0, l1), min(p0, p1), max(p0, p1)
    if hi_l <= lo_l or hi_p <= lo_p:
        raise ParameterError(f"chart_cells: empty box {mesh_frequency_range!r} x {value_range!r}")
    blocked = np.zeros((ny, nx), dtype=bool)
    for c in curves:
        x = (np.asarray(c.mesh_frequency, dtype=float) - lo_l) / (hi_l - lo_l) * nx
        y = (np.asarray(c.values, dtype=float) - lo_p) / (hi_p - lo_p) * ny
        if len(x) == 1:
            x, y = np.r_[x, x], np.r_[y, y]
        for a in range(len(x) - 1):
            k = int(np.ceil(2.0 * max(abs(x[a + 1] - x[a]), abs(y[a + 1] - y[a])))) + 1
            if not np.isfinite(k) or k > 100 * (nx + ny):
                continue
            f = np.linspace(0.0, 1.0, k + 1)
            xs, ys = x[a] + f * (x[a + 1] - x[a]), y[a] + f * (y[a + 1] - y[a])
            j = np.clip(np.floor(xs).astype(int), 0, nx - 1)
            i = np.clip(np.floor(ys).astype(int), 0, ny - 1)
            inside = (xs >= -0.5) & (xs <= nx + 0.5) & (ys >= -0.5) & (ys <= ny + 0.5)
            blocked[i[inside], j[inside]] = True
    between, _ = ndimage.label(~blocked)  # 4-connectivity
    nb = max(1, min(int(bands), ny))
    rows = tuple(int(round(b * ny / nb)) for b in range(nb))
    labels = np.zeros_like(between)
    offset = 0
    for a, b in zip(rows, rows[1:] + (ny,)):
        part, n = ndimage.label(~blocked[a:b])
        labels[a:b] = np.where(part > 0, part + offset, 0)
        offset += n
    lam = lo_l + (np.arange(nx) + 0.5) / nx * (hi_l - lo_l)
    val = lo_p + (np.arange(ny) + 0.5) / ny * (hi_p - lo_p)
    return ChartCells(labels=labels.astype(np.int32), mesh_frequency=lam, values=val,
                      mesh_frequency_range=(lo_l, hi_l), value_range=(lo_p, hi_p),
                      between_curves=between.astype(np.int32), band_rows=rows)


def _probe_points(cells: ChartCells, *, min_pixels: int) -> dict[int, tuple[int, int]]:
    """One probe pixel (i, j) per cell of at least ``min_pixels`` pixels, far from its boundary.

    Probes are put on a few shared rows (the middle row of every band of ``cells``) so that one
    frequency response per row serves many cells: a cell takes the pixel of those rows farthest
    from its boundary, unless the cell is much wider elsewhere (less than half its largest
    distance, or under 1.5 pixels), in which case its own farthest pixel's row is added.
    """
    from scipy import ndimage

    lab = cells.labels
    ny, _ = lab.shape
    padded = np.pad(lab > 0, 1, constant_values=False)
    dist = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
    starts = list(cells.band_rows) or [0]
    rows = sorted({min(ny - 1, (a + b) // 2) for a, b in zip(starts, starts[1:] + [ny])})
    sizes = np.bincount(lab.ravel(), minlength=cells.count + 1)
    out: dict[int, tuple[int, int]] = {}
    extra_rows: list[int] = []
    for k in range(1, cells.count + 1):
        if sizes[k] < min_pixels:
            continue
        mask = lab == k
        dk = np.where(mask, dist, 0.0)
        i_best, j_best = np.unravel_index(int(np.argmax(dk)), dk.shape)
        top = float(dk[i_best, j_best])
        best = None
        for r in rows + extra_rows:
            j = int(np.argmax(dk[r]))
            if dk[r, j] > 0 and (best is None or dk[r, j] > dk[best[0], best[1]]):
                best = (r, j)
        if best is None or dk[best] < max(1.5, 0.5 * top):
            best = (int(i_best), int(j_best))
            extra_rows.append(int(i_best))
        out[k] = best
    return out


def _motion_key(orbit: PeriodicOrbit) -> np.ndarray:
    """What tells two periodic motions apart whatever their phase: mean and Eq. (14a) r.m.s. per coordinate."""
    c = np.asarray(orbit.coefficients, dtype=float)
    return np.concatenate([c[:, 0], fourier.rms_eq14(c)])


def _hb_motions(system: MechanicalSystem, branches, mesh_frequency: float) -> list[dict]:
    """The distinct periodic orbits of ``branches`` at ``mesh_frequency``, each solved there, with its stability.

    Each crossing of Lambda by a branch is solved at Lambda from the orbit interpolated between
    the two branch points around it and its multipliers computed (bulk method); a 2 eta-T orbit
    that collapses onto an eta-T one (odd harmonics < 1e-7 of the orbit) is that orbit.  Motions
    with the same period multiple and the same means and r.m.s. (to 1e-5 relative) are one.
    """
    lam = float(mesh_frequency)
    found: list[dict] = []
    fns_cache: dict = {}
    for br in branches:
        f = np.asarray(br.mesh_frequency, dtype=float)
        for a in range(len(f) - 1):
            if (f[a] - lam) * (f[a + 1] - lam) > 0 or f[a] == f[a + 1]:
                continue
            t = (lam - f[a]) / (f[a + 1] - f[a])
            guess = (1 - t) * br.coefficients[a] + t * br.coefficients[a + 1]
            key = (br.period_multiple, br.harmonics)
            if key not in fns_cache:
                fns_cache[key] = (hb_functions(system, harmonics=br.harmonics, period_multiple=br.period_multiple),
                                  FloquetSolver(system, period_multiple=br.period_multiple, harmonics=br.harmonics))
            fns, solver = fns_cache[key]
            try:
                o = solve_orbit(system, lam, initial_coefficients=guess, functions=fns)
            except (ConvergenceError, ParameterError):
                continue
            if not o.success:
                continue
            m = br.period_multiple
            coeffs = np.asarray(o.coefficients, dtype=float)
            if m > 1:
                order = np.r_[0, np.repeat(np.arange(1, coeffs.shape[1] // 2 + 1), 2)]  # [c0, a1, b1, a2, ...]
                odd = order % 2 == 1
                if np.linalg.norm(coeffs[:, odd]) <= 1e-7 * max(np.linalg.norm(coeffs), 1e-300):
                    continue  # the parent orbit, found at its own crossing
            mu = np.asarray(solver.compute(o.coefficients, o.mesh_frequency).multipliers)
            k = _motion_key(o)
            if any(g["period_multiple"] == m and np.linalg.norm(g["_key"] - k) <= 1e-5 * (1 + np.linalg.norm(k))
                   for g in found):
                continue
            found.append({"period_multiple": int(m), "kind": f"{m}T", "stable": bool(np.max(np.abs(mu)) < 1.0),
                          "max_multiplier": float(np.max(np.abs(mu))), "rms": fourier.rms_eq14(coeffs).tolist(),
                          "mean": coeffs[:, 0].tolist(), "_key": k, "_orbit": o})
    return found


def _ni_motions(system: MechanicalSystem, mesh_frequency: float, hb: list[dict], *, initial_states: int,
                transient: int, record: int, max_period: int, seed: int) -> list[dict]:
    """The attractors reached by fixed-step integration from the HB orbits and random states around them."""
    N = system.n_dof
    starts = [np.asarray(g["_orbit"].state(0.0), dtype=float) for g in hb]
    if starts:
        S = np.array(starts)
        lo, hi = S.min(axis=0), S.max(axis=0)
        half = np.maximum(0.5 * (hi - lo), 0.5 * np.maximum(np.abs(S).max(axis=0), 1e-3))
        centre = 0.5 * (lo + hi)
    else:
        centre, half = np.zeros(2 * N), np.ones(2 * N)
    n_random = max(0, initial_states - len(starts))
    X = list(starts)
    if n_random:
        X.extend(random_initial_states(np.column_stack([centre - 1.5 * half, centre + 1.5 * half]), n_random,
                                       seed=seed))
    res = coexisting_motions(system, mesh_frequency, np.array(X), transient=transient, record=record,
                             max_period_multiple=max_period)
    out = []
    for m in res.motions:
        if m.kind == "diverged":
            out.append({"kind": "unbounded", "period_multiple": None, "stable": False, "basin_share": m.basin_share})
            continue
        periodic = m.period_multiple is not None
        out.append({"kind": f"{m.period_multiple}T" if periodic else m.kind, "period_multiple": m.period_multiple,
                    "stable": bool(periodic), "lyapunov": float(m.lyapunov), "rms": np.asarray(m.rms).tolist(),
                    "mean": np.asarray(m.mean).tolist(), "basin_share": float(m.basin_share)})
    return out


def _frequency_response_both_ways(system: MechanicalSystem, *, harmonics: int, period_multiple: int,
                                  mesh_frequency_range: tuple[float, float], switch: bool, max_period_multiple: int,
                                  max_points: int = 600) -> list:
    """The branches of :func:`frequency_response` from the low end up and, if it turns back, from the high end down."""
    # a bounded number of points per branch: the 2T branch of a train that keeps contact is
    # vertical (linear equations) and would otherwise be followed to the default limit
    opts = replace(ContinuationOptions(), max_points=max_points)
    lo, hi = float(min(mesh_frequency_range)), float(max(mesh_frequency_range))
    branches = []
    for start, stop in ((lo, hi), (hi, lo)):
        with contextlib.redirect_stderr(io.StringIO()):
            fr = frequency_response(system, start=start, stop=stop, harmonics=harmonics,
                                    period_multiple=period_multiple, switch=switch,
                                    max_period_multiple=max_period_multiple, continuation=opts)
        branches.extend(fr.branches)
        main = fr.branches[0]
        if abs(main.mesh_frequency[-1] - stop) < 1e-9 and main.success:
            break
    return branches


#: How the stable motions of a region are counted (see :func:`motion_regions`).
MOTION_COUNT_METHODS = ("hb", "ni")


@renamed_keywords(mesh_bounds="mesh_frequency_range", value_bounds="value_range")
def motion_regions(curves: Sequence[SpecialPointCurve], source, parameter: str | None = None, *,
                   mesh_frequency_range: tuple[float, float], value_range: tuple[float, float],
                   overrides: Mapping[str, Any] | None = None, parameter_map: ParameterMap | None = None,
                   method: str = "hb", harmonics: int = 12, period_multiple: int = 1, bands: int = 4,
                   max_period_multiple: int = 2,
                   resolution: tuple[int, int] = (360, 240), min_area: float = 2e-3, initial_states: int = 12,
                   transient: int = 500, record: int = 64, max_period: int = 16, seed: int = 0, progress=None
                   ) -> tuple[list[dict], ChartCells]:
    """The cells between the curves of a chart, each probed for the number of its stable periodic motions.

    The box is cut into cells by every curve and into ``bands`` equal bands of p
    (:func:`chart_cells`); in each cell of at least ``min_area`` of the box one probe point is
    chosen far from its boundary, on the middle value of p of its band where it can (one value
    shared by the cells of a band, see :func:`_probe_points`).  At each value of p the branches of the
    eta-T frequency response with ``switch`` (the branches born at its period-doublings, up to
    ``max_period_multiple``), over ``mesh_frequency_range`` from both ends, are traced once, and at every probe
    on that value each crossing of its Lambda is solved and its multipliers computed:

    * ``method="hb"``: the motions counted are the stable orbits of those branches; an isola (a
      branch connected to none of them) or a motion of another period is not seen;
    * ``method="ni"``: the attractors reached by fixed-step integration
      (:func:`gear_casadi.ni.coexistence.coexisting_motions`) from the states of the HB orbits and
      ``initial_states`` in all, the others random around them (``transient``, ``record``
      periods, periods up to ``max_period`` told): every periodic attractor is a stable motion,
      isolas included; quasi-periodic and chaotic attractors (and motions of longer period) are
      listed too (``quasi-periodic``, ``chaotic``, ``aperiodic``, by
      :func:`gear_casadi.ni.motion.classify_motion`), and counted out.

    Returns ``(regions, cells)``: one dict per cell, ``cell`` (its label in ``cells``),
    ``between_curves`` (the label of the region between the curves it is part of), ``band``
    ([low, high] p of its band), ``area`` (its share of the box), ``probe`` ([Lambda, p], None for a cell too small to
    probe), ``stable_motions`` (the number of distinct stable periodic motions; None when not
    probed), ``motions`` (their kinds, e.g. ``["1T", "2T"]``), ``attractors`` (the motions and,
    ni, the quasi-periodic, chaotic or unclassified attractors: ``"quasi-periodic"``, ``"chaotic"``,
    ``"aperiodic"``), ``unstable``
    (the kinds of the unstable orbits of the branches there), ``details`` (per motion: kind, r.m.s.
    and mean per coordinate, largest multiplier or Lyapunov exponent and basin share), ``method``.
    """
    if method not in MOTION_COUNT_METHODS:
        raise ParameterError(f"method: expected one of {', '.join(MOTION_COUNT_METHODS)}, got {method!r}")
    if not curves:
        raise ParameterError("motion_regions: no curves")
    meter = as_meter(progress)
    pmap = parameter_map or ParameterMap(source, parameter or curves[0].parameter, overrides)
    cells = chart_cells(curves, mesh_frequency_range=mesh_frequency_range, value_range=value_range,
                        resolution=resolution, bands=bands)
    min_pixels = max(4, int(min_area * cells.labels.size))
    probes = _probe_points(cells, min_pixels=min_pixels)
    sizes = np.bincount(cells.labels.ravel(), minlength=cells.count + 1)
    by_row: dict[int, list[int]] = {}
    for k, (i, _) in probes.items():
        by_row.setdefault(i, []).append(k)
    results: dict[int, dict] = {}
    done = 0
    for i, ks in sorted(by_row.items()):
        value = float(cells.values[i])
        system = pmap.system(value)
        try:
            branches = _frequency_response_both_ways(system, harmonics=harmonics, period_multiple=period_multiple,
                                                     mesh_frequency_range=cells.mesh_frequency_range, switch=True,
                                                     max_period_multiple=max(max_period_multiple, period_multiple))
        except (ConvergenceError, ParameterError) as exc:
            for k in ks:
                results[k] = {"error": str(exc)}
            continue
        for k in sorted(ks, key=lambda k: probes[k][1]):
            lam = float(cells.mesh_frequency[probes[k][1]])
            hb = _hb_motions(system, branches, lam)
            if method == "hb":
                found = [g for g in hb if g["stable"]]
            else:
                found = _ni_motions(system, lam, hb, initial_states=initial_states, transient=transient,
                                    record=record, max_period=max_period, seed=seed)
            stable = sorted((g for g in found if g["stable"]), key=lambda g: (g["period_multiple"], g["rms"][0]))
            results[k] = {
                "probe": [lam, value], "stable_motions": len(stable), "motions": [g["kind"] for g in stable],
                "attractors": [g["kind"] for g in stable] + sorted(g["kind"] for g in found if not g["stable"]
                                                                   and g["kind"] != "unbounded"),
                "unstable": sorted(g["kind"] for g in hb if not g["stable"]),
                "details": [{kk: v for kk, v in g.items() if not kk.startswith("_")} for g in found]}
            done += 1
            meter.update(done / max(1, len(probes)), f"regions: {done} of {len(probes)} probed")
    regions = []
    starts = list(cells.band_rows) + [cells.labels.shape[0]]
    edges = np.linspace(cells.value_range[0], cells.value_range[1], cells.labels.shape[0] + 1)
    for k in range(1, cells.count + 1):
        ii, jj = np.nonzero(cells.labels == k)
        b = int(np.searchsorted(starts, ii[0], side="right") - 1)
        r = {"cell": k, "between_curves": int(cells.between_curves[ii[0], jj[0]]),
             "band": [float(edges[starts[b]]), float(edges[starts[b + 1]])],
             "area": float(sizes[k] / cells.labels.size), "method": method, "probe": None,
             "stable_motions": None, "motions": [], "attractors": [], "unstable": [], "details": []}
        r.update(results.get(k, {}))
        regions.append(r)
    return regions, cells


# ---------------------------------------------------------------------------
# Storage: each curve written as soon as it is finished (CSV + JSON, atomic)
