"""What the paper's Figs. 3-21 show, computed (and kept for the process): the HB branches, the NI points
on them, the three NI sweeps and the orbits on those sweeps.

Computations shared by several figures (the HB branches, the three sweeps) are done once per
process and model; :func:`clear_cache` drops them.  The figures drawn from them are in
:mod:`gear_casadi.paper.registry` (each figure: compute here, draw with
:mod:`gear_casadi.paper.figures`, write with :mod:`gear_casadi.paper.records`).

======  ==========================================================================
Figs.   what, and how it is computed
======  ==========================================================================
3-5     r.m.s. (Eq. 14a) of 1T, 2T and 3T motions: harmonic balance (HB) with
        pseudo-arclength continuation and Floquet stability; the 2T branches
        are switched onto at the 1T period-doublings, the 3T island is reached
        from a 3T orbit found by a grid of numerical integrations at
        Lambda = 2.2605.  Squares: numerical integration (NI, CVODES) started
        on the stable HB orbits, and the periodic motions of coexistence
        searches (grids of initial states) at Lambda = 1.35 and 2.2605.
        Fig. 4 shows the means, Fig. 5 the zoom 0.8 <= Lambda <= 2.4.
6, 7    harmonic amplitudes A_{1/3}, A_{1/2}, A_1 (Eq. 14b) of p1 and p2.
8       NI bifurcation diagram sweeping Lambda down from 4.0 to 2.0.
9-11    orbits at Lambda = 3.8, 2.475, 2.35 reached by that sweep.
12      NI bifurcation diagram on the upper 2T branch, 2.05 -> 1.1.  The paper
        starts at 2.1, but on the baseline no 2T motion exists there
        (docs/ni_studies.md): the sweep starts on the HB 2T orbit at 2.05, at
        the top of that branch (it is born at the 1T period-doubling at 2.052).
13-16   orbits at Lambda = 2.0, 1.85, 1.825, 1.65 on that sweep.
17      NI bifurcation diagram of the 3T branch from 2.2605 down to 1.1.
18-21   orbits at Lambda = 2.2605, 1.870, 1.740, 1.720 on that sweep.

Orbit figures integrate with CVODES from the sweep's state at the nearest
grid point, discard a transient, detect the period and compute the largest
Lyapunov exponent; both are in the figure's title and in its summary.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .._equality import ValueEquality
from ..deprecation import renamed_keywords
from ..periodic.analysis import branch_from_orbit, frequency_response
from ..ni.coexistence import coexisting_motions, grid_initial_states
from ..periodic.certify import CertifyOptions
from ..periodic.continuation import ContinuationOptions
from ..errors import ConvergenceError, GearCasadiError, ParameterError
from ..periodic.harmonic_balance import hb_functions
from ..periodic.orbit import PeriodicOrbit, solve_orbit
from ..ni.integration import simulate
from ..ni.lyapunov import largest_lyapunov_exponent
from ..model.modelfile import GearTrainModel, load_model
from ..results import Branch
from ..ni.sweep import motion_label, sweep
from .base import BASELINE, Resolution, resolution

__all__ = [
    "FigureContext",
    "HBStudy",
    "ISLAND_MESH_FREQUENCY",
    "LAMBDA_RANGE",
    "NIPoints",
    "ORBIT_FIGURES",
    "OrbitStudy",
    "SWEEPS",
    "SweepStudy",
    "bifurcation_sweep",
    "branches_holding",
    "clear_cache",
    "context",
    "harmonic_balance_study",
    "is_baseline",
    "model_and_system",
    "model_meta",
    "ni_points",
    "orbit_study",
]


# ---------------------------------------------------------------------------
# models and the per-process cache

_CACHE: dict = {}
#: Range of Figs. 3-7 and the coexistence searches that feed them.
LAMBDA_RANGE = (0.5, 4.5)
#: Where the paper shows its 3T motion (Fig. 18); the 3T island is reached from an orbit found there.
ISLAND_MESH_FREQUENCY = 2.2605
_COEXISTENCE_LAMBDAS = (1.35, 2.2605)
# p1, p2 in units of the backlash, velocities: the box of docs/ni_studies.md.
_GRID_BOUNDS = ((-2.0, 3.0), (-1.0, 3.0), (-1.5, 1.5), (-1.5, 1.5))


def clear_cache() -> None:
    """Forget the computations shared between figures (HB branches, sweeps, orbits)."""
    _CACHE.clear()


@dataclass(frozen=True, eq=False)
class FigureContext:
    """A model of the figures, its system and the key of its computations in the cache."""

    model: GearTrainModel
    system: Any
    key: tuple


def context(model) -> FigureContext:
    """The (cached) FigureContext of a model file path or a GearTrainModel; ParameterError otherwise."""
    if isinstance(model, GearTrainModel):
        key = ("object", id(model))
        if key not in _CACHE:
            _CACHE[key] = FigureContext(model, model.system(), key)
        return _CACHE[key]
    if isinstance(model, (str, Path)):
        p = Path(model).expanduser().resolve()
        if not p.is_file():
            raise ParameterError(f"model must be a model file or a GearTrainModel, got {str(model)!r} (no such file)")
        key = ("file", str(p), p.stat().st_mtime_ns)
        if key not in _CACHE:
            m = load_model(p)
            _CACHE[key] = FigureContext(m, m.system(), key)
        return _CACHE[key]
    raise ParameterError(f"model must be a model file path or a GearTrainModel, got {type(model).__name__}")


def model_and_system(model=BASELINE):
    """The (cached) GearTrainModel and MechanicalSystem the figure functions use for ``model``."""
    ctx = context(model)
    return ctx.model, ctx.system


def _cached(ctx: FigureContext, what: tuple, fn: Callable[[], Any]):
    key = ctx.key + what
    if key not in _CACHE:
        _CACHE[key] = fn()
    return _CACHE[key]


def model_meta(ctx: FigureContext) -> dict:
    """The model's name, source, form and natural frequencies, for the data files."""
    m = ctx.model
    return {"name": m.name, "source": m.source, "form": m.form,
            "natural_frequencies": [float(w) for w in m.natural_frequencies]}


# ---------------------------------------------------------------------------
# harmonic balance: the branches of Figs. 3-7

@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class HBStudy(ValueEquality):
    """The HB branches of Figs. 3-7 and how they were reached.

    ``branches``: the 1T branch (4.5 -> 0.5), the 2T branches born at its
    period-doublings, and the 3T island (empty tuple entry when no 3T orbit
    was found).  ``island_search``: the coexistence search at 2.2605 that gave
    the 3T orbit.  ``messages``: what did not work.
    """

    branches: tuple[Branch, ...]
    island_search: Any
    harmonics: int
    seconds: float
    messages: tuple[str, ...]

    @renamed_keywords(eta="period_multiple")
    def of_period(self, period_multiple: int) -> tuple[Branch, ...]:
        """The branches of period ``period_multiple`` T (the keyword ``eta`` is deprecated)."""
        return tuple(b for b in self.branches if b.period_multiple == period_multiple)


def harmonic_balance_study(model=BASELINE, *, fast: bool = False) -> HBStudy:
    """The 1T, 2T and 3T harmonic-balance branches of Figs. 3-7 (cached per model and resolution)."""
    ctx = context(model)
    return _cached(ctx, ("hb", fast), lambda: _hb_study(ctx, resolution(fast)))


def _hb_study(ctx: FigureContext, res: Resolution) -> HBStudy:
    t0 = time.perf_counter()
    system = ctx.system
    lo, hi = LAMBDA_RANGE
    opts = ContinuationOptions(max_step=res.hb_max_step)
    # From 4.5 downwards: starting inside a resonance from the static guess can fail.
    fr = frequency_response(system, start=hi, stop=lo, harmonics=res.harmonics, switch=True,
                            max_period_multiple=2, continuation=opts,
                            certify=CertifyOptions() if res.certify else None)
    branches, dropped = _distinct_branches(fr.branches)
    messages = ([] if fr.success else [fr.message]) + dropped
    R3 = 3 * res.harmonics
    search = coexisting_motions(system, ISLAND_MESH_FREQUENCY, grid_initial_states(_GRID_BOUNDS, res.grid_points),
                                transient=res.coexistence_transient, harmonics=R3)
    three = [m for m in search.motions if m.period_multiple == 3]
    if three:
        m = max(three, key=lambda m: m.count)
        # Short steps: with long ones the closed-loop test of branch_from_orbit fires on the
        # unstable side of the fold at 2.466, which passes close to the starting orbit.
        isl_opts = ContinuationOptions(max_step=min(res.hb_max_step, 0.03))
        try:
            br = branch_from_orbit(system, m.fourier, ISLAND_MESH_FREQUENCY, period_multiple=3, start=LAMBDA_RANGE[0],
                                   stop=LAMBDA_RANGE[1], harmonics=R3, continuation=isl_opts,
                                   certify=CertifyOptions() if res.certify else None)
            branches.append(br)
        except Exception as exc:  # the island is one figure element; report and carry on
            messages.append(f"3T island: {exc}")
    else:
        messages.append(f"no 3T motion found by the grid search at Lambda = {ISLAND_MESH_FREQUENCY}")
    return HBStudy(tuple(branches), search, res.harmonics, time.perf_counter() - t0, tuple(messages))


def _polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each point (n, d) to the polyline through ``line`` (m, d)."""
    if len(line) == 1:
        return np.linalg.norm(points - line[0], axis=1)
    a, b = line[:-1], line[1:]
    ab = b - a
    L2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    t = np.clip(np.einsum("nmd,md->nm", points[:, None, :] - a[None], ab) / L2, 0.0, 1.0)
    foot = a[None] + t[..., None] * ab[None]
    return np.min(np.linalg.norm(points[:, None, :] - foot, axis=2), axis=1)


def _distinct_branches(branches, *, tol: float = 1e-3, share: float = 0.95) -> tuple[list[Branch], list[str]]:
    """Drop a branch that retraces one already kept (same period, the same curve in Lambda and r.m.s.).

    Switching at both period-doublings that bound one 2T branch can trace it twice, once from each end.
    """
    kept: list[Branch] = []
    dropped: list[str] = []
    for b in branches:
        pts = np.column_stack([b.mesh_frequency, b.rms])
        same = None
        for k in kept:
            if k.period_multiple != b.period_multiple:
                continue
            d = _polyline_distance(pts, np.column_stack([k.mesh_frequency, k.rms]))
            if np.mean(d < tol) >= share:
                same = k
                break
        if same is None:
            kept.append(b)
        else:
            dropped.append(f"left out a second tracing of the {b.period_multiple}T branch ({b.origin}): "
                           f"it retraces the one {same.origin[0].lower() + same.origin[1:]}")
    return kept, dropped


# ---------------------------------------------------------------------------
# NI points on the HB branches (the squares of Figs. 3-5)

@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class NIPoints(ValueEquality):
    """NI solutions of Figs. 3-5: one row per integration (arrays of length n).

    ``source`` is "branch" (started on a stable HB orbit of branch ``branch``)
    or "coexistence" (a periodic motion of a grid search); ``period_multiple``
    the period NI found and ``hb_period`` the HB branch's (float arrays, NaN for none:
    no period found, or no HB branch for a coexistence row; empty cells in the CSV);
    ``branch`` the HB branch's index (-1 for coexistence rows); ``hb_rms``/``hb_mean``
    the HB values at the start (NaN for coexistence rows); ``matched`` whether NI kept
    the HB period.
    """

    mesh_frequency: np.ndarray
    source: tuple[str, ...]
    branch: np.ndarray
    hb_period: np.ndarray
    period_multiple: np.ndarray
    rms: np.ndarray
    mean: np.ndarray
    hb_rms: np.ndarray
    hb_mean: np.ndarray
    matched: np.ndarray
    seconds: float

    def points(self, quantity: str, coordinate: int, *, periods=(1, 2, 3)) -> list[tuple[float, float]]:
        """(Lambda, value) pairs of the periodic NI motions with a period in ``periods``."""
        vals = self.rms if quantity == "rms" else self.mean
        keep = np.isin(self.period_multiple, periods)
        return [(float(a), float(b)) for a, b in zip(self.mesh_frequency[keep], vals[keep, coordinate])]

    def agreement(self) -> dict:
        """Largest |NI - HB| of r.m.s. and mean over the matched rows."""
        m = self.matched
        if not np.any(m):
            return {"matched": 0, "started": int(np.sum(np.array(self.source) == "branch"))}
        return {"matched": int(np.sum(m)), "started": int(np.sum(np.array(self.source) == "branch")),
                "max_abs_rms_difference": [float(x) for x in np.max(np.abs(self.rms[m] - self.hb_rms[m]), axis=0)],
                "max_abs_mean_difference": [float(x) for x in np.max(np.abs(self.mean[m] - self.hb_mean[m]), axis=0)],
                "max_rms": [float(x) for x in np.max(self.rms[m], axis=0)]}


def ni_points(model=BASELINE, *, fast: bool = False) -> NIPoints:
    """NI solutions started on every stable HB branch point of the NI grid, plus coexistence searches."""
    ctx = context(model)
    return _cached(ctx, ("ni", fast), lambda: _ni_points(ctx, resolution(fast), harmonic_balance_study(
        ctx.model, fast=fast)))


def _periods(values) -> np.ndarray:
    """Period multiples (int or None) as a float array, NaN for None."""
    return np.array([np.nan if m is None else m for m in values], dtype=float)


def _interpolated_orbit(br: Branch, i: int, lam: float) -> PeriodicOrbit:
    """The HB series between branch points i and i+1, linear in Lambda (a start for NI only)."""
    l0, l1 = br.mesh_frequency[i], br.mesh_frequency[i + 1]
    w = 0.0 if l1 == l0 else (lam - l0) / (l1 - l0)
    c = (1 - w) * br.coefficients[i] + w * br.coefficients[i + 1]
    return PeriodicOrbit(float(lam), br.period_multiple, br.excitation_period, c, 0.0, 0, True, "", br.samples)


def _ni_points(ctx: FigureContext, res: Resolution, hb: HBStudy) -> NIPoints:
    t0 = time.perf_counter()
    system = ctx.system
    lo, hi = LAMBDA_RANGE
    grid = np.round(np.arange(lo, hi + 1e-9, res.ni_step), 6)
    rows = []
    for k, br in enumerate(hb.branches):
        lam_b, st = br.mesh_frequency, np.asarray(br.stable, dtype=bool)
        eta = br.period_multiple
        for lam in grid:
            for i in range(len(br) - 1):
                a, b = lam_b[i], lam_b[i + 1]
                if not (min(a, b) <= lam <= max(a, b) and a != b and st[i] and st[i + 1]):
                    continue
                orbit = _interpolated_orbit(br, i, float(lam))
                sim = simulate(system, float(lam), transient=res.ni_transient * eta,
                               periods=res.ni_periods * eta, initial_state=orbit.state(0.0), max_period_multiple=12,
                               section_periods=0)
                m = sim.period_multiple
                hb_rms, hb_mean = orbit.rms, orbit.mean
                ok = bool(sim.success and m == eta)
                rows.append((float(lam), "branch", k, eta, m, sim.rms, sim.mean, hb_rms, hb_mean, ok))
    nan2 = np.full(system.n_dof, np.nan)
    for lam in _COEXISTENCE_LAMBDAS:
        if abs(lam - ISLAND_MESH_FREQUENCY) < 1e-12:
            co = hb.island_search
        else:
            co = _cached(ctx, ("coexistence", lam, res.name), lambda lam=lam: coexisting_motions(
                system, lam, grid_initial_states(_GRID_BOUNDS, res.grid_points), transient=res.coexistence_transient))
        for mo in co.motions:
            if mo.period_multiple is not None:
                rows.append((float(lam), "coexistence", -1, None, mo.period_multiple, mo.rms, mo.mean, nan2, nan2,
                             False))
    if not rows:
        z = np.zeros((0, system.n_dof))
        return NIPoints(np.zeros(0), (), np.zeros(0, int), np.zeros(0), np.zeros(0), z, z, z, z,
                        np.zeros(0, bool), time.perf_counter() - t0)
    col = list(zip(*rows))
    return NIPoints(
        mesh_frequency=np.array(col[0]), source=tuple(col[1]), branch=np.array(col[2], dtype=int),
        hb_period=_periods(col[3]), period_multiple=_periods(col[4]),
        rms=np.array(col[5], dtype=float), mean=np.array(col[6], dtype=float), hb_rms=np.array(col[7], dtype=float),
        hb_mean=np.array(col[8], dtype=float), matched=np.array(col[9], dtype=bool),
        seconds=time.perf_counter() - t0)


# ---------------------------------------------------------------------------
# NI sweeps (Figs. 8, 12, 17) and orbits on them (Figs. 9-11, 13-16, 18-21)

#: The NI sweeps: name -> (start, stop, the Resolution field of its step, the paper's caption).
SWEEPS = {
    # name: (start, stop, which step, paper caption)
    "fig8": (4.0, 2.0, "sweep_step_8", "Fig. 8: bifurcation diagram, Λ swept down from 4.0 to 2.0"),
    "fig12": (2.05, 1.1, "sweep_step_12", "Fig. 12: bifurcation diagram on the upper 2T branch, Λ from 2.05 to 1.1"),
    "fig17": (ISLAND_MESH_FREQUENCY, 1.1, "sweep_step_12",
              "Fig. 17: bifurcation diagram of the 3T branch, Λ from 2.2605 to 1.1"),
}


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class SweepStudy(ValueEquality):
    """A bifurcation sweep and where it started."""

    name: str
    result: Any
    initial_state: np.ndarray
    start_note: str
    start_label: str
    prerun: int
    seconds: float


def bifurcation_sweep(name: str, model=BASELINE, *, fast: bool = False) -> SweepStudy:
    """The sweep of Fig. 8 (``"fig8"``), Fig. 12 (``"fig12"``) or Fig. 17 (``"fig17"``), cached."""
    if name not in SWEEPS:
        raise ParameterError(f"name must be one of {', '.join(map(repr, SWEEPS))}, got {name!r}")
    ctx = context(model)
    return _cached(ctx, ("sweep", name, fast), lambda: _sweep(ctx, name, fast))


def _two_t_start(ctx: FigureContext, fast: bool, lam: float) -> tuple[np.ndarray, str]:
    """State at t = 0 of the HB 2T orbit at ``lam`` on the branch born at the 1T period-doubling near 2.05."""
    hb = harmonic_balance_study(ctx.model, fast=fast)
    best = None
    for br in hb.of_period(2):
        lam_b = br.mesh_frequency
        if not (lam_b.min() <= lam <= lam_b.max()):
            continue
        # the first crossing of lam along the branch, i.e. nearest its birth
        for i in range(len(br) - 1):
            if min(lam_b[i], lam_b[i + 1]) <= lam <= max(lam_b[i], lam_b[i + 1]):
                cand = (abs(lam_b[0] - lam), br, i)
                if best is None or cand[0] < best[0]:
                    best = cand
                break
    if best is None:
        raise GearCasadiError(f"no HB 2T branch passes Lambda = {lam}: cannot start the Fig. 12 sweep")
    _, br, i = best
    fns = hb_functions(ctx.system, harmonics=br.harmonics, period_multiple=2)
    orbit = solve_orbit(ctx.system, lam, initial_coefficients=_interpolated_orbit(br, i, lam).coefficients, functions=fns)
    if not orbit.success:
        orbit = _interpolated_orbit(br, i, lam)
    note = (f"HB 2T orbit at Lambda = {lam} ({br.origin}; R = {br.harmonics}); the paper starts at 2.1, "
            "where the baseline has no 2T motion")
    return orbit.state(0.0), note


def _three_t_start(ctx: FigureContext, fast: bool) -> tuple[np.ndarray, str]:
    hb = harmonic_balance_study(ctx.model, fast=fast)
    three = [m for m in hb.island_search.motions if m.period_multiple == 3]
    if not three:
        raise GearCasadiError(f"no 3T motion found at Lambda = {ISLAND_MESH_FREQUENCY}: cannot start the Fig. 17 sweep")
    m = max(three, key=lambda m: m.count)
    note = (f"3T orbit of the coexistence search at Lambda = {ISLAND_MESH_FREQUENCY} (basin {100 * m.basin_share:.0f} % "
            f"of {len(hb.island_search.initial_states)} initial states)")
    return m.orbit_state.copy(), note


def _sweep(ctx: FigureContext, name: str, fast: bool) -> SweepStudy:
    res = resolution(fast)
    start, stop, step_name, _ = SWEEPS[name]
    step = getattr(res, step_name)
    t0 = time.perf_counter()
    prerun = res.sweep_transient
    if name == "fig8":
        x0, note = np.array([1.0, 1.0, 0.0, 0.0]), "state [1, 1, 0, 0] (teeth in contact, at rest relative)"
        label = "start: p = [1, 1], p' = 0"
    elif name == "fig12":
        x0, note = _two_t_start(ctx, fast, start)
        label = f"start: HB 2T orbit at {start} (no 2T exists at the paper's 2.1 on this model)"
    else:
        x0, note = _three_t_start(ctx, fast)
        prerun = res.prerun_3t
        label = f"start: 3T orbit of a coexistence search at {start}, {prerun}-period pre-run"
    r = sweep(ctx.system, start=start, stop=stop, step=-step, initial_state=x0, transient=res.sweep_transient,
              record=res.sweep_record, prerun=prerun, lyapunov=True)
    return SweepStudy(name, r, np.asarray(x0, dtype=float), note, label, prerun, time.perf_counter() - t0)


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class OrbitStudy(ValueEquality):
    """A motion of an orbit figure: CVODES simulation and largest Lyapunov exponent."""

    mesh_frequency: float
    sweep_name: str
    sweep_mesh_frequency: float
    simulation: Any
    lyapunov: Any
    lyapunov_cvodes: Any
    seconds: float

    @property
    def kind(self) -> str:
        return motion_label(self.simulation.period_multiple, self.lyapunov.exponent)


_ORBIT_RTOL, _ORBIT_ATOL = 1e-10, 1e-12


def orbit_study(name: str, mesh_frequency: float, model=BASELINE, *, fast: bool = False,
                cvodes_check: bool = False) -> OrbitStudy:
    """The motion at ``mesh_frequency`` reached by sweep ``name``, simulated and its exponent computed.

    Starts from the sweep's final state at the nearest grid point, integrates
    with CVODES (transient, record, period detection up to 64) and computes
    the largest Lyapunov exponent on the fixed-step loop from the end of the
    record; ``cvodes_check=True`` adds the CVODES exponent (30x slower).
    """
    ctx = context(model)
    return _cached(ctx, ("orbit", name, float(mesh_frequency), fast, cvodes_check),
                   lambda: _orbit(ctx, name, float(mesh_frequency), fast, cvodes_check))


def _orbit(ctx: FigureContext, name: str, lam: float, fast: bool, cvodes_check: bool) -> OrbitStudy:
    res = resolution(fast)
    sw = bifurcation_sweep(name, ctx.model, fast=fast).result
    i = sw.at(lam)
    t0 = time.perf_counter()
    # CVODES at 1e-8 leaves ~1e-6 of noise on the Poincare samples, enough to hide a 20T motion
    # from the period detection; 1e-10 resolves every period up to 64 found here.
    sim = simulate(ctx.system, lam, transient=res.orbit_transient, periods=res.orbit_periods,
                   initial_state=sw.final_state[i], max_period_multiple=64, rtol=_ORBIT_RTOL, atol=_ORBIT_ATOL,
                   section_periods=0)
    if sim.period_multiple is None:
        # no period: a longer record fills the Poincare map of the attractor
        sim = simulate(ctx.system, lam, transient=0, periods=4 * res.orbit_periods, initial_state=sim.final_state,
                       max_period_multiple=64, rtol=_ORBIT_RTOL, atol=_ORBIT_ATOL, section_periods=0)
    ly = largest_lyapunov_exponent(ctx.system, lam, initial_state=sim.final_state,
                                   transient=res.lyapunov_transient, periods=res.lyapunov_periods)
    lc = None
    if cvodes_check:
        # CVODES on the variational equations can fail near grazing (CV_ERR_FAILURE at a kink);
        # a looser tolerance gets through, and the check is then reported at that tolerance
        for reltol in (1e-10, 1e-9, 1e-8):
            try:
                lc = largest_lyapunov_exponent(ctx.system, lam, initial_state=sim.final_state, transient=100,
                                               periods=min(res.lyapunov_periods, 1000), method="cvodes",
                                               rtol=reltol, atol=reltol * 1e-2)
                break
            except ConvergenceError:
                continue
    return OrbitStudy(lam, name, float(sw.mesh_frequency[i]), sim, ly, lc, time.perf_counter() - t0)




#: The orbit figures: number -> (sweep, Lambda, the motion the paper names).
ORBIT_FIGURES = {
    9: ("fig8", 3.8, "2T"), 10: ("fig8", 2.475, "4T"), 11: ("fig8", 2.35, "chaotic"),
    13: ("fig12", 2.0, "2T"), 14: ("fig12", 1.85, "4T"), 15: ("fig12", 1.825, "8T"), 16: ("fig12", 1.65, "chaotic"),
    18: ("fig17", 2.2605, "3T"), 19: ("fig17", 1.870, "6T"), 20: ("fig17", 1.740, "12T"), 21: ("fig17", 1.720, "chaotic"),
}


def is_baseline(ctx: FigureContext) -> bool:
    """Whether ``ctx`` is the baseline model file."""
    return ctx.key[0] == "file" and Path(ctx.key[1]) == BASELINE.resolve()


def branches_holding(branches, order: float) -> list[Branch]:
    """The branches whose series holds the harmonic ``order`` (``order * eta`` a whole harmonic)."""
    return [b for b in branches if abs(order * b.period_multiple - round(order * b.period_multiple)) < 1e-9]
