"""The paper's Figs. 3-24, one function per figure.

Every ``figure_N(*, fast=False, out_dir="out/figures", model=BASELINE)``
computes what the figure shows, writes ``<out_dir>/figure_NN.png`` and the
data behind it into ``<out_dir>/figure_NN/`` (CSV or NPZ plus a JSON file with
the model, the settings, the versions and a summary; nothing is pickled), and
returns a :class:`FigureResult`.  ``fast=True`` runs at reduced resolution
(fewer harmonics, coarser sweeps, shorter transients) for continuous
integration; the default is full resolution.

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
======  ==========================================================================

Orbit figures integrate with CVODES from the sweep's state at the nearest
grid point, discard a transient, detect the period and compute the largest
Lyapunov exponent; both are in the figure's title and in its summary.

Computations shared by several figures (the HB branches, the three sweeps)
are done once per process and model; :func:`clear_cache` drops them.

Figures 22-24 (parameter studies, Sec. 4.3) are drawn by
:mod:`gear_casadi.paper.study_figures` and registered in :data:`FIGURES` with
the others; they write ``figure_NN.png``, ``figure_NN.json`` and the study in
``figure_NN_data/`` instead of ``figure_NN/``.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .._equality import ValueEquality
from ..periodic.analysis import branch_from_orbit, frequency_response
from ..ni.coexistence import coexisting_motions, grid_initial_states
from ..periodic.continuation import ContinuationOptions
from ..errors import ConvergenceError, GearCasadiError, ParameterError
from ..periodic.orbit import PeriodicOrbit, solve_orbit
from ..periodic.harmonic_balance import hb_functions
from ..ni.integration import simulate
from ..ni.lyapunov import largest_lyapunov_exponent
from ..model.modelfile import GearTrainModel, load_model
from ..results import Branch, jsonable as to_jsonable, save_branches, versions
from ..ni.sweep import motion_label, sweep
from .base import BASELINE, DEFAULT_OUT, DISK_INERTIA, FigureResult
from .study_figures import STUDY_FIGURES, figure_22, figure_23, figure_24

__all__ = [
    "BASELINE",
    "DEFAULT_OUT",
    "DISK_INERTIA",
    "FIGURES",
    "FigureResult",
    "Resolution",
    "available_figures",
    "bifurcation_sweep",
    "clear_cache",
    "example_main",
    "figure",
    "harmonic_balance_study",
    "ISLAND_MESH_FREQUENCY",
    "model_and_system",
    "ORBIT_FIGURES",
    "to_jsonable",
    "ni_points",
    "orbit_study",
    "resolution",
    "STUDY_FIGURES",
] + [f"figure_{n}" for n in range(3, 25)]


def _rms_label(i: int) -> str:
    """Axis label of the paper's r.m.s. (Eq. 14a has no factor 1/2: sqrt(2) x the statistical value)."""
    return f"$p_{i + 1}$ r.m.s. per Eq. (14a) ($\\sqrt{{2}}\\times$ statistical)"


@dataclass(frozen=True)
class Resolution:
    """Settings of one resolution (:func:`resolution` gives the full and the fast one).

    harmonics : R of the 1T series; 2T branches get 2R, the 3T island 3R.
    hb_max_step : largest arclength step of the continuation.
    ni_step : spacing of the Lambda values at which NI is started on the HB branches.
    ni_transient, ni_periods : mesh periods discarded and recorded there (CVODES).
    grid_points : initial states per state component of the coexistence searches.
    coexistence_transient : periods discarded in the coexistence searches.
    sweep_step_8, sweep_step_12 : |Delta Lambda| of the Fig. 8 and of the Figs. 12/17 sweeps.
    sweep_transient, sweep_record : Poincare periods discarded and recorded per sweep step.
    prerun_3t : extra periods at the first step of the Fig. 17 sweep.
    orbit_transient, orbit_periods : mesh periods discarded and recorded by the orbit figures.
    lyapunov_transient, lyapunov_periods : periods of the orbit figures' Lyapunov exponent.
    certify : relocate the special points of the HB branches on the exact orbit
        (:mod:`gear_casadi.periodic.certify`); their summaries then give the certified
        Lambda, the exact multiplier and the distance from the HB location.
    """

    name: str
    harmonics: int
    hb_max_step: float
    ni_step: float
    ni_transient: int
    ni_periods: int
    grid_points: tuple[int, int, int, int]
    coexistence_transient: int
    sweep_step_8: float
    sweep_step_12: float
    sweep_transient: int
    sweep_record: int
    prerun_3t: int
    orbit_transient: int
    orbit_periods: int
    lyapunov_transient: int
    lyapunov_periods: int
    certify: bool = True

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


_FULL = Resolution(
    name="full", harmonics=12, hb_max_step=0.05, ni_step=0.1, ni_transient=300, ni_periods=64,
    grid_points=(7, 5, 5, 3), coexistence_transient=1000, sweep_step_8=0.005, sweep_step_12=0.0025,
    sweep_transient=300, sweep_record=64, prerun_3t=1000, orbit_transient=2000, orbit_periods=512,
    lyapunov_transient=1000, lyapunov_periods=4000,
)
_FAST = Resolution(
    name="fast", harmonics=6, hb_max_step=0.1, ni_step=0.5, ni_transient=150, ni_periods=32,
    grid_points=(3, 3, 3, 2), coexistence_transient=400, sweep_step_8=0.01, sweep_step_12=0.005,
    sweep_transient=150, sweep_record=32, prerun_3t=300, orbit_transient=300, orbit_periods=96,
    lyapunov_transient=100, lyapunov_periods=400,
)


def resolution(fast: bool = False) -> Resolution:
    """The settings of the fast (CI) or the full resolution."""
    return _FAST if fast else _FULL


# ---------------------------------------------------------------------------
# models and the per-process cache

_CACHE: dict = {}
# Range of Figs. 3-7 and the coexistence searches that feed them.
_LAMBDA_RANGE = (0.5, 4.5)
#: Where the paper shows its 3T motion (Fig. 18); the 3T island is reached from an orbit found there.
ISLAND_MESH_FREQUENCY = 2.2605
_COEXISTENCE_LAMBDAS = (1.35, 2.2605)
# p1, p2 in units of the backlash, velocities: the box of docs/ni_studies.md.
_GRID_BOUNDS = ((-2.0, 3.0), (-1.0, 3.0), (-1.5, 1.5), (-1.5, 1.5))


def clear_cache() -> None:
    """Forget the computations shared between figures (HB branches, sweeps, orbits)."""
    _CACHE.clear()


@dataclass(frozen=True, eq=False)
class _Context:
    model: GearTrainModel
    system: Any
    key: tuple


def _context(model) -> _Context:
    if isinstance(model, GearTrainModel):
        key = ("object", id(model))
        if key not in _CACHE:
            _CACHE[key] = _Context(model, model.system(), key)
        return _CACHE[key]
    if isinstance(model, (str, Path)):
        p = Path(model).expanduser().resolve()
        if not p.is_file():
            raise ParameterError(f"model must be a model file or a GearTrainModel, got {str(model)!r} (no such file)")
        key = ("file", str(p), p.stat().st_mtime_ns)
        if key not in _CACHE:
            m = load_model(p)
            _CACHE[key] = _Context(m, m.system(), key)
        return _CACHE[key]
    raise ParameterError(f"model must be a model file path or a GearTrainModel, got {type(model).__name__}")


def model_and_system(model=BASELINE):
    """The (cached) GearTrainModel and MechanicalSystem the figure functions use for ``model``."""
    ctx = _context(model)
    return ctx.model, ctx.system


def _cached(ctx: _Context, what: tuple, fn: Callable[[], Any]):
    key = ctx.key + what
    if key not in _CACHE:
        _CACHE[key] = fn()
    return _CACHE[key]


def _model_meta(ctx: _Context) -> dict:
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

    def of_period(self, eta: int) -> tuple[Branch, ...]:
        return tuple(b for b in self.branches if b.period_multiple == eta)


def harmonic_balance_study(model=BASELINE, *, fast: bool = False) -> HBStudy:
    """The 1T, 2T and 3T harmonic-balance branches of Figs. 3-7 (cached per model and resolution)."""
    ctx = _context(model)
    return _cached(ctx, ("hb", fast), lambda: _hb_study(ctx, resolution(fast)))


def _hb_study(ctx: _Context, res: Resolution) -> HBStudy:
    t0 = time.perf_counter()
    system = ctx.system
    lo, hi = _LAMBDA_RANGE
    opts = ContinuationOptions(max_step=res.hb_max_step)
    # From 4.5 downwards: starting inside a resonance from the static guess can fail.
    fr = frequency_response(system, start=hi, stop=lo, harmonics=res.harmonics, switch=True,
                            max_period_multiple=2, options=opts, certify=res.certify)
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
            br = branch_from_orbit(system, m.fourier, ISLAND_MESH_FREQUENCY, period_multiple=3, bounds=_LAMBDA_RANGE,
                                   harmonics=R3, options=isl_opts, certify=res.certify)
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

    def write_csv(self, path: Path) -> Path:
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["mesh_frequency", "source", "branch", "hb_period_multiple", "ni_period_multiple",
                        "rms_p1", "rms_p2", "mean_p1", "mean_p2", "hb_rms_p1", "hb_rms_p2", "hb_mean_p1",
                        "hb_mean_p2", "matched"])
            def period(m):  # an empty cell where there is no period
                return "" if np.isnan(m) else int(m)

            for k in range(len(self.mesh_frequency)):
                w.writerow([repr(float(self.mesh_frequency[k])), self.source[k], int(self.branch[k]),
                            period(self.hb_period[k]), period(self.period_multiple[k]),
                            *[repr(float(v)) for v in self.rms[k]], *[repr(float(v)) for v in self.mean[k]],
                            *[repr(float(v)) for v in self.hb_rms[k]], *[repr(float(v)) for v in self.hb_mean[k]],
                            int(self.matched[k])])
        return path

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
    ctx = _context(model)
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


def _ni_points(ctx: _Context, res: Resolution, hb: HBStudy) -> NIPoints:
    t0 = time.perf_counter()
    system = ctx.system
    lo, hi = _LAMBDA_RANGE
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
                               periods=res.ni_periods * eta, initial=orbit.state(0.0), max_period=12)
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

_SWEEPS = {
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
    if name not in _SWEEPS:
        raise ParameterError(f"name must be one of {', '.join(map(repr, _SWEEPS))}, got {name!r}")
    ctx = _context(model)
    return _cached(ctx, ("sweep", name, fast), lambda: _sweep(ctx, name, fast))


def _two_t_start(ctx: _Context, fast: bool, lam: float) -> tuple[np.ndarray, str]:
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
    orbit = solve_orbit(ctx.system, lam, initial=_interpolated_orbit(br, i, lam).coefficients, functions=fns)
    if not orbit.success:
        orbit = _interpolated_orbit(br, i, lam)
    note = (f"HB 2T orbit at Lambda = {lam} ({br.origin}; R = {br.harmonics}); the paper starts at 2.1, "
            "where the baseline has no 2T motion")
    return orbit.state(0.0), note


def _three_t_start(ctx: _Context, fast: bool) -> tuple[np.ndarray, str]:
    hb = harmonic_balance_study(ctx.model, fast=fast)
    three = [m for m in hb.island_search.motions if m.period_multiple == 3]
    if not three:
        raise GearCasadiError(f"no 3T motion found at Lambda = {ISLAND_MESH_FREQUENCY}: cannot start the Fig. 17 sweep")
    m = max(three, key=lambda m: m.count)
    note = (f"3T orbit of the coexistence search at Lambda = {ISLAND_MESH_FREQUENCY} (basin {100 * m.basin_share:.0f} % "
            f"of {len(hb.island_search.initial_states)} initial states)")
    return m.orbit_state.copy(), note


def _sweep(ctx: _Context, name: str, fast: bool) -> SweepStudy:
    res = resolution(fast)
    start, stop, step_name, _ = _SWEEPS[name]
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
    ctx = _context(model)
    return _cached(ctx, ("orbit", name, float(mesh_frequency), fast, cvodes_check),
                   lambda: _orbit(ctx, name, float(mesh_frequency), fast, cvodes_check))


def _orbit(ctx: _Context, name: str, lam: float, fast: bool, cvodes_check: bool) -> OrbitStudy:
    res = resolution(fast)
    sw = bifurcation_sweep(name, ctx.model, fast=fast).result
    i = sw.at(lam)
    t0 = time.perf_counter()
    # CVODES at 1e-8 leaves ~1e-6 of noise on the Poincare samples, enough to hide a 20T motion
    # from the period detection; 1e-10 resolves every period up to 64 found here.
    sim = simulate(ctx.system, lam, transient=res.orbit_transient, periods=res.orbit_periods,
                   initial=sw.final_state[i], max_period=64, rtol=_ORBIT_RTOL, atol=_ORBIT_ATOL)
    if sim.period_multiple is None:
        # no period: a longer record fills the Poincare map of the attractor
        sim = simulate(ctx.system, lam, transient=0, periods=4 * res.orbit_periods, initial=sim.final_state,
                       max_period=64, rtol=_ORBIT_RTOL, atol=_ORBIT_ATOL)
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
                                               reltol=reltol, abstol=reltol * 1e-2)
                break
            except ConvergenceError:
                continue
    return OrbitStudy(lam, name, float(sw.mesh_frequency[i]), sim, ly, lc, time.perf_counter() - t0)


# ---------------------------------------------------------------------------
# writing

def _new_figure(figsize):
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def _paths(out_dir, number: int) -> tuple[Path, Path]:
    out = Path(out_dir)
    data = out / f"figure_{number:02d}"
    data.mkdir(parents=True, exist_ok=True)
    return out / f"figure_{number:02d}.png", data


def _save_png(fig, path: Path, dpi: int = 110) -> Path:
    fig.savefig(path, dpi=dpi)
    return path


def _write_summary(data_dir: Path, ctx: _Context, number: int, fast: bool, summary: dict) -> Path:
    path = data_dir / "summary.json"
    doc = {"figure": number, "model": _model_meta(ctx), "resolution": resolution(fast).as_dict(),
           "versions": versions(), "summary": summary}
    path.write_text(json.dumps(to_jsonable(doc), indent=1))
    return path


def _finish(number, png, data_paths, ctx, fast, summary, t0) -> FigureResult:
    summary = to_jsonable(summary)
    js = _write_summary(png.parent / f"figure_{number:02d}", ctx, number, fast, summary)
    return FigureResult(number, png, tuple(data_paths) + (js,), summary, time.perf_counter() - t0)


# ---------------------------------------------------------------------------
# Figs. 3-7: frequency responses

def _branch_record(br: Branch) -> dict:
    lam = br.mesh_frequency
    known = br.multipliers.size and bool(np.all(np.isfinite(br.max_multiplier)))
    return {
        "period_multiple": br.period_multiple, "harmonics": br.harmonics, "points": len(br),
        "mesh_frequency_range": [float(lam.min()), float(lam.max())], "origin": br.origin, "message": br.message,
        "unstable_intervals": br.stability_intervals(stable=False) if known else None,
        "stable_intervals": br.stability_intervals(stable=True) if known else None,
        "special_points": [_special_record(p) for p in br.special_points],
    }


def _special_record(p) -> dict:
    """A special point in a figure summary: the HB location and, when certified, the exact one."""
    rec = {"type": p.kind, "mesh_frequency": float(p.mesh_frequency), "multiplier_modulus": float(abs(p.multiplier)),
           "certification": p.certification}
    if p.certified:
        rec.update(certified_type=p.certified_kind, certified_mesh_frequency=float(p.certified_mesh_frequency),
                   exact_multiplier=[p.exact_multiplier.real, p.exact_multiplier.imag], distance=float(p.distance))
    elif p.certification == "failed":
        rec["certification_message"] = p.certification_message
    return rec


def _hb_summary(hb: HBStudy) -> dict:
    return {"branches": [_branch_record(b) for b in hb.branches], "harmonics_1T": hb.harmonics,
            "hb_seconds": hb.seconds, "messages": list(hb.messages)}


def _write_hb_data(hb: HBStudy, data_dir: Path, ctx: _Context, fast: bool) -> list[Path]:
    meta = {"model": _model_meta(ctx), "resolution": resolution(fast).as_dict(),
            "how": "1T from Lambda = 4.5 down to 0.5 with switching at period-doublings (2T); 3T island from "
                   f"a coexistence-search orbit at Lambda = {ISLAND_MESH_FREQUENCY}"}
    return save_branches(hb.branches, data_dir, metadata=meta, stem="branch")


def _style_legend(ax, branches, *, ni: bool, loc="upper left"):
    from matplotlib.lines import Line2D

    from ..plotting.branches import PERIOD_COLOURS

    etas = sorted({b.period_multiple for b in branches})
    handles = [Line2D([], [], color=PERIOD_COLOURS.get(e, "tab:gray"), lw=1.8, label=f"{e}T (HB)") for e in etas]
    handles += [Line2D([], [], color="0.3", lw=1.8, label="stable"),
                Line2D([], [], color="0.3", lw=0.9, ls="--", label="unstable")]
    if ni:
        handles.append(Line2D([], [], ls="none", marker="s", ms=4.5, mfc="none", mec="k", mew=0.9,
                              label="NI (CVODES)"))
    ax.legend(handles=handles, fontsize=8, loc=loc, ncol=2, framealpha=0.9)


def _visible_range(branches, quantity, coordinate, xlim) -> tuple[float, float]:
    """Smallest and largest value of the branches inside the Lambda window."""
    lo, hi = np.inf, -np.inf
    for b in branches:
        y = b.rms[:, coordinate] if quantity == "rms" else b.mean[:, coordinate]
        keep = (b.mesh_frequency >= xlim[0]) & (b.mesh_frequency <= xlim[1]) & np.isfinite(y)
        if np.any(keep):
            lo, hi = min(lo, float(np.min(y[keep]))), max(hi, float(np.max(y[keep])))
    return (lo, hi) if np.isfinite(lo) else (0.0, 1.0)


def _response_figure(number: int, quantity: str, *, fast, out_dir, model, xlim=None) -> FigureResult:
    from ..plotting.branches import plot_frequency_response

    t0 = time.perf_counter()
    ctx = _context(model)
    hb = harmonic_balance_study(ctx.model, fast=fast)
    ni = ni_points(ctx.model, fast=fast)
    png, data_dir = _paths(out_dir, number)
    fig = _new_figure((7.5, 8.0))
    axes = fig.subplots(2, 1, sharex=True)
    xl = xlim or _LAMBDA_RANGE
    off_scale: dict = {}
    for i, ax in enumerate(axes):
        pts = [p for p in ni.points(quantity, i) if xl[0] <= p[0] <= xl[1]]
        plot_frequency_response(hb.branches, ax=ax, coordinate=i, quantity=quantity, ni_points=pts,
                                special_points=False, legend=False)
        ax.set_ylabel(_rms_label(i) if quantity == "rms" else f"mean of $p_{i + 1}$")
        ax.set_title(f"({'ab'[i]}) $p_{i + 1}$", loc="left", fontsize=10)
        ax.set_xlim(*xl)
        if i < len(axes) - 1:
            ax.set_xlabel("")
        # The axes follow the HB curves: coexistence searches also find motions far larger than any
        # drawn branch (double-sided impacts, r.m.s. ~ 3 at 1.35); they are counted, not drawn.
        lo_y, hi_y = _visible_range(hb.branches, quantity, i, xl)
        pad = 0.08 * (hi_y - lo_y) if hi_y > lo_y else 0.05
        y0 = 0.0 if quantity == "rms" else lo_y - pad
        ax.set_ylim(y0, hi_y + pad)
        off = [p for p in pts if not (y0 <= p[1] <= hi_y + pad)]
        if off:
            worst = max(off, key=lambda p: abs(p[1]))
            ax.annotate(f"{len(off)} NI motion{'s' if len(off) > 1 else ''} off scale "
                        f"({worst[1]:.3g} at Λ = {worst[0]:g}: double-sided impacts)", (0.99, 0.98), xycoords="axes fraction",
                        ha="right", va="top", fontsize=7.5, color="0.3")
            off_scale[f"p{i + 1}"] = off
    _style_legend(axes[0], hb.branches, ni=True, loc="best")
    what = {"rms": "r.m.s. (Eq. 14a)", "mean": "mean components"}[quantity]
    zoom = f", enlarged {xl[0]} ≤ Λ ≤ {xl[1]}" if xlim else ""
    fig.suptitle(f"Fig. {number}: {what} of 1T, 2T, 3T motions{zoom}\nHB R = {hb.harmonics} (1T), "
                 f"{2 * hb.harmonics} (2T), {3 * hb.harmonics} (3T); squares: NI", fontsize=10)
    axes[1].set_xlabel(r"mesh frequency $\Lambda$")
    fig.tight_layout()
    _save_png(fig, png)
    paths = _write_hb_data(hb, data_dir, ctx, fast)
    paths.append(ni.write_csv(data_dir / "ni_points.csv"))
    summary = {**_hb_summary(hb), "quantity": quantity, "mesh_frequency_range": list(xl),
               "ni": {**ni.agreement(), "points": len(ni.mesh_frequency), "seconds": ni.seconds,
                      "off_scale": off_scale}}
    return _finish(number, png, paths, ctx, fast, summary, t0)


def _amplitude_figure(number: int, coordinate: int, *, fast, out_dir, model) -> FigureResult:
    from ..plotting.branches import plot_frequency_response

    t0 = time.perf_counter()
    ctx = _context(model)
    hb = harmonic_balance_study(ctx.model, fast=fast)
    png, data_dir = _paths(out_dir, number)
    fig = _new_figure((7.5, 10.0))
    axes = fig.subplots(3, 1, sharex=True)
    orders = ((1, 3), (1, 2), (1, 1))
    peaks = {}
    for ax, (num, den), tag in zip(axes, orders, "abc"):
        order = num / den
        # only branches whose series holds this order (r = order * eta must be a whole harmonic)
        shown = [b for b in hb.branches if abs(order * b.period_multiple - round(order * b.period_multiple)) < 1e-9]
        plot_frequency_response(shown, ax=ax, coordinate=coordinate, quantity=("amplitude", order),
                                special_points=False, legend=False)
        label = f"A_{{{num}/{den}}}" if den > 1 else "A_1"
        ax.set_ylabel(f"${label}^{{({coordinate + 1})}}$ (Eq. 14b)")
        ax.set_title(f"({tag}) ${label}^{{({coordinate + 1})}}$: order {num}/{den} of $p_{coordinate + 1}$"
                     if den > 1 else f"({tag}) $A_1^{{({coordinate + 1})}}$: order 1 of $p_{coordinate + 1}$",
                     loc="left", fontsize=10)
        ax.set_xlim(*_LAMBDA_RANGE)
        ax.set_ylim(bottom=0.0)
        if tag != "c":
            ax.set_xlabel("")
        if shown:
            _style_legend(ax, shown, ni=False, loc="upper right")
        for b in shown:
            r = int(round(order * b.period_multiple))
            a = b.amplitudes[:, coordinate, r - 1]
            j = int(np.argmax(a))
            key = f"{num}/{den} {b.period_multiple}T"
            if key not in peaks or a[j] > peaks[key][1]:
                peaks[key] = (float(b.mesh_frequency[j]), float(a[j]))
    axes[-1].set_xlabel(r"mesh frequency $\Lambda$")
    fig.suptitle(f"Fig. {number}: harmonic amplitudes of $p_{coordinate + 1}$ (HB; stable solid, unstable dashed)",
                 fontsize=10)
    fig.tight_layout()
    _save_png(fig, png)
    paths = _write_hb_data(hb, data_dir, ctx, fast)
    summary = {**_hb_summary(hb), "coordinate": f"p{coordinate + 1}",
               "peak_amplitudes": {k: {"mesh_frequency": v[0], "amplitude": v[1]} for k, v in peaks.items()}}
    return _finish(number, png, paths, ctx, fast, summary, t0)


def figure_3(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Fig. 3: r.m.s. (Eq. 14a) of p1 and p2 on the 1T, 2T and 3T HB branches, with NI points."""
    return _response_figure(3, "rms", fast=fast, out_dir=out_dir, model=model)


def figure_4(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Fig. 4: mean components of p1 and p2 on the same branches, with NI points."""
    return _response_figure(4, "mean", fast=fast, out_dir=out_dir, model=model)


def figure_5(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Fig. 5: Fig. 3 enlarged to 0.8 <= Lambda <= 2.4."""
    return _response_figure(5, "rms", fast=fast, out_dir=out_dir, model=model, xlim=(0.8, 2.4))


def figure_6(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Fig. 6: A_{1/3}, A_{1/2} and A_1 of p1."""
    return _amplitude_figure(6, 0, fast=fast, out_dir=out_dir, model=model)


def figure_7(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Fig. 7: A_{1/3}, A_{1/2} and A_1 of p2."""
    return _amplitude_figure(7, 1, fast=fast, out_dir=out_dir, model=model)


# ---------------------------------------------------------------------------
# Figs. 8, 12, 17: bifurcation diagrams

#: The orbit figures: number -> (sweep, Lambda, the motion the paper names).
ORBIT_FIGURES = {
    9: ("fig8", 3.8, "2T"), 10: ("fig8", 2.475, "4T"), 11: ("fig8", 2.35, "chaotic"),
    13: ("fig12", 2.0, "2T"), 14: ("fig12", 1.85, "4T"), 15: ("fig12", 1.825, "8T"), 16: ("fig12", 1.65, "chaotic"),
    18: ("fig17", 2.2605, "3T"), 19: ("fig17", 1.870, "6T"), 20: ("fig17", 1.740, "12T"), 21: ("fig17", 1.720, "chaotic"),
}


def _transitions(r) -> list[dict]:
    """Runs of equal motion type along the sweep (Lambda range, type)."""
    out = []
    labels = r.labels()
    start = 0
    for k in range(1, len(labels) + 1):
        if k == len(labels) or labels[k] != labels[start]:
            out.append({"type": labels[start], "from": float(r.mesh_frequency[start]),
                        "to": float(r.mesh_frequency[k - 1]), "steps": k - start})
            start = k
    return out


def _write_sweep(study: SweepStudy, data_dir: Path) -> list[Path]:
    r = study.result
    npz = data_dir / "sweep.npz"
    # the file keeps its integer column, 0 where no period was found (as the format says)
    np.savez_compressed(npz, mesh_frequency=r.mesh_frequency,
                        period_multiple=np.nan_to_num(r.period_multiple, nan=0.0).astype(int),
                        lyapunov=r.lyapunov, mismatch=r.mismatch, poincare=r.poincare, final_state=r.final_state)
    js = data_dir / "sweep.json"
    js.write_text(json.dumps(to_jsonable({
        "format": "gear_casadi.figure_sweep/1", "arrays": "sweep.npz (mesh_frequency, period_multiple (0 = none), "
        "lyapunov (per unit time), mismatch, poincare (n_lambda, record, n_state), final_state)",
        "state_names": list(r.state_names), "options": dict(r.options), "initial_state": study.initial_state,
        "start": study.start_note, "prerun": study.prerun, "seconds": r.seconds}), indent=1))
    return [npz, js]


def _bifurcation_figure(number: int, name: str, *, fast, out_dir, model) -> FigureResult:
    from ..plotting.bifurcation import plot_bifurcation, plot_lyapunov

    t0 = time.perf_counter()
    ctx = _context(model)
    study = bifurcation_sweep(name, ctx.model, fast=fast)
    r = study.result
    png, data_dir = _paths(out_dir, number)
    fig = _new_figure((8.0, 7.0))
    ax, axl = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.3]})
    plot_bifurcation(r, ax=ax, coordinate=0, markersize=0.8)
    plot_lyapunov(r, ax=axl)
    ax.set_xlabel("")
    ax.set_ylabel(r"$p_1(kP)$ (Poincaré section, $P$ = mesh period)")
    axl.set_ylabel("largest Lyapunov\nexponent per unit t", fontsize=9)
    marks = [(n, lam, kind) for n, (sw, lam, kind) in ORBIT_FIGURES.items() if sw == name]
    lo, hi = float(r.mesh_frequency.min()), float(r.mesh_frequency.max())
    last, lift = None, 0
    for n, lam, kind in sorted(marks, key=lambda m: m[1]):
        for a in (ax, axl):
            a.axvline(lam, color="tab:red", lw=0.6, ls=":")
        # neighbours closer than 3 % of the axis get staggered labels
        lift = 9 - lift if last is not None and lam - last < 0.03 * (hi - lo) else 0
        last = lam
        ax.annotate(f"{n}", (lam, 1.0), xycoords=("data", "axes fraction"), xytext=(0, 2 + lift),
                    textcoords="offset points", fontsize=7.5, color="tab:red", ha="center", va="bottom")
    pad = 0.01 * (hi - lo)
    ax.set_xlim(lo - pad, hi + pad)
    finite = r.lyapunov[np.isfinite(r.lyapunov)]
    if finite.size:
        top = float(np.percentile(np.abs(finite), 99.5))
        axl.set_ylim(-1.1 * top, 1.1 * top)
    step = abs(float(r.options.get("step", 0)) if "step" in r.options else
               float(np.median(np.abs(np.diff(r.mesh_frequency)))))
    fig.suptitle(f"{_SWEEPS[name][3]}\nNI (fixed-step RK4), ΔΛ = {step:g}, {r.options['transient']} + "
                 f"{r.options['record']} periods per step; red numbers: the orbit figures\n{study.start_label}",
                 fontsize=9)
    fig.tight_layout()
    _save_png(fig, png)
    paths = _write_sweep(study, data_dir)
    summary = {"sweep": name, "start": study.start_note, "initial_state": study.initial_state,
               "mesh_frequency_range": [lo, hi], "steps": len(r.mesh_frequency), "sweep_seconds": r.seconds,
               "runs": _transitions(r),
               "at": {str(lam): {"type": r.labels()[r.at(lam)],
                                 "grid_mesh_frequency": float(r.mesh_frequency[r.at(lam)]),
                                 "lyapunov": float(r.lyapunov[r.at(lam)])} for _, lam, _ in marks}}
    return _finish(number, png, paths, ctx, fast, summary, t0)


def figure_8(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Fig. 8: bifurcation diagram sweeping Lambda down from 4.0 to 2.0."""
    return _bifurcation_figure(8, "fig8", fast=fast, out_dir=out_dir, model=model)


def figure_12(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Fig. 12: bifurcation diagram on the upper 2T branch, 2.05 -> 1.1 (the paper: 2.1 -> 1.1)."""
    return _bifurcation_figure(12, "fig12", fast=fast, out_dir=out_dir, model=model)


def figure_17(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Fig. 17: bifurcation diagram of the 3T branch from 2.2605 down to 1.1."""
    return _bifurcation_figure(17, "fig17", fast=fast, out_dir=out_dir, model=model)


# ---------------------------------------------------------------------------
# orbit figures

def _orbit_title(number: int, o: OrbitStudy, paper: str, model_name: str | None = None) -> str:
    sim, ly = o.simulation, o.lyapunov
    found = f"{sim.period_multiple}T" if sim.period_multiple else f"no period ≤ {sim.max_period}"
    rms = ", ".join(f"{n} {v:.4g}" for n, v in zip(sim.state_names[: sim.n_dof], sim.rms))
    who = f" [{model_name}]" if model_name else ""
    return (f"Fig. {number}{who}: Λ = {o.mesh_frequency:g}; paper: {paper}; found: {o.kind}\n"
            f"period: {found}; largest Lyapunov exponent λ₁ = {ly.exponent:+.4f} per unit t "
            f"({ly.per_mesh_period:+.3f} per mesh period, {ly.periods} periods)\n"
            f"r.m.s. per Eq. (14a) (√2 × statistical): {rms}")


def _write_orbit(o: OrbitStudy, data_dir: Path, stem: str = "orbit") -> list[Path]:
    sim, ly = o.simulation, o.lyapunov
    npz = data_dir / f"{stem}.npz"
    np.savez_compressed(npz, t=sim.t, tau=sim.tau, x=sim.x, poincare=sim.poincare, orders=sim.orders,
                        amplitudes=sim.amplitudes, coefficients=sim.coefficients, lyapunov_history=ly.history)
    js = data_dir / f"{stem}.json"
    doc = {"format": "gear_casadi.figure_orbit/1",
           "arrays": f"{stem}.npz (t, tau, x (samples, n_state), poincare, orders, amplitudes, coefficients, "
                     "lyapunov_history)",
           "simulation": {k: v for k, v in sim.to_dict().items()
                          if k not in ("poincare", "coefficients", "amplitudes", "orders")},
           "lyapunov": {"exponent": ly.exponent, "per_mesh_period": ly.per_mesh_period, "periods": ly.periods,
                        "transient": ly.transient, "method": ly.method},
           "sweep": o.sweep_name, "sweep_mesh_frequency": o.sweep_mesh_frequency}
    if o.lyapunov_cvodes is not None:
        doc["lyapunov_cvodes"] = {"exponent": o.lyapunov_cvodes.exponent, "periods": o.lyapunov_cvodes.periods}
    js.write_text(json.dumps(to_jsonable(doc), indent=1))
    return [npz, js]


def _orbit_summary(o: OrbitStudy, paper: str) -> dict:
    sim = o.simulation
    return {"mesh_frequency": o.mesh_frequency, "sweep": o.sweep_name,
            "started_from_sweep_step": o.sweep_mesh_frequency, "period_multiple": sim.period_multiple,
            "period_mismatch": sim.period_mismatch, "type": o.kind, "paper": paper, "agrees": o.kind == paper,
            "lyapunov": o.lyapunov.exponent, "lyapunov_per_mesh_period": o.lyapunov.per_mesh_period,
            "lyapunov_periods": o.lyapunov.periods, "rms": sim.rms, "mean": sim.mean,
            "poincare_points_distinct": int(sim.period_multiple) if sim.period_multiple else None,
            "simulation_success": sim.success}


def _draw_orbit(o: OrbitStudy, title: str, system):
    from ..plotting.orbit import plot_orbit

    fig = _new_figure((10.0, 7.5))
    b = float(system.theta[system.layout.slice("backlash")][0]) if "backlash" in dict(system.layout.entries) else 1.0
    plot_orbit(o.simulation, fig=fig, coordinate=0, max_order=3.0, edges=(-b, b), title=title)
    if o.simulation.period_multiple is None:
        # a long aperiodic record: fine lines and small dots show the attractor's structure
        ax_p, ax_m = fig.axes[2], fig.axes[3]
        for line in ax_p.lines[:1]:
            line.set_linewidth(0.15)
        for line in ax_m.lines[:1]:
            line.set_markersize(1.2)
    return fig


def _orbit_figure(number: int, *, fast, out_dir, model) -> FigureResult:
    t0 = time.perf_counter()
    name, lam, paper = ORBIT_FIGURES[number]
    ctx = _context(model)
    o = orbit_study(name, lam, ctx.model, fast=fast)
    png, data_dir = _paths(out_dir, number)
    fig = _draw_orbit(o, _orbit_title(number, o, paper), ctx.system)
    _save_png(fig, png, dpi=100)
    paths = _write_orbit(o, data_dir)
    summary = _orbit_summary(o, paper)
    if number == 11 and _is_baseline(ctx):
        summary["disk_inertia"], extra = _disk_inertia_companion(fast, out_dir, png)
        paths += extra
    return _finish(number, png, paths, ctx, fast, summary, t0)


def _is_baseline(ctx: _Context) -> bool:
    return ctx.key[0] == "file" and Path(ctx.key[1]) == BASELINE.resolve()


def _disk_inertia_companion(fast: bool, out_dir, png: Path) -> tuple[dict, list[Path]]:
    """Fig. 11 under the disk-inertia reading (docs/model.md): its slightly different inertias and omega_c
    move the periodic windows of the Fig. 8 sweep by a few 0.01 in Lambda."""
    if not DISK_INERTIA.is_file():
        return {"skipped": f"{DISK_INERTIA} not found"}, []
    ctx = _context(DISK_INERTIA)
    o = orbit_study("fig8", 2.35, ctx.model, fast=fast)
    fig = _draw_orbit(o, _orbit_title(11, o, "chaotic", model_name="disk-inertia reading"), ctx.system)
    companion = png.with_name(png.stem + "_disk_inertia.png")
    _save_png(fig, companion, dpi=100)
    data_dir = png.parent / png.stem
    paths = [companion] + _write_orbit(o, data_dir, stem="orbit_disk_inertia")
    return {**_orbit_summary(o, "chaotic"), "model": _model_meta(ctx), "png": str(companion)}, paths


def _make_orbit_function(n: int):
    sweep_name, lam, paper = ORBIT_FIGURES[n]

    def fn(*, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
        return _orbit_figure(n, fast=fast, out_dir=out_dir, model=model)

    fn.__name__ = fn.__qualname__ = f"figure_{n}"
    src = {"fig8": "Fig. 8", "fig12": "Fig. 12", "fig17": "Fig. 17"}[sweep_name]
    fn.__doc__ = (f"Fig. {n}: the motion at Lambda = {lam} reached by the {src} sweep (paper: {paper}); "
                  "(a) p1 against t/T, (b) spectrum, (c) phase plane, (d) Poincaré map.")
    return fn


figure_9 = _make_orbit_function(9)
figure_10 = _make_orbit_function(10)
figure_11 = _make_orbit_function(11)
figure_13 = _make_orbit_function(13)
figure_14 = _make_orbit_function(14)
figure_15 = _make_orbit_function(15)
figure_16 = _make_orbit_function(16)
figure_18 = _make_orbit_function(18)
figure_19 = _make_orbit_function(19)
figure_20 = _make_orbit_function(20)
figure_21 = _make_orbit_function(21)

#: Every figure drawn here, by the paper's number: 3-21 in this module, 22-24 in study_figures.
FIGURES: dict[int, Callable[..., FigureResult]] = {
    3: figure_3, 4: figure_4, 5: figure_5, 6: figure_6, 7: figure_7, 8: figure_8, 9: figure_9, 10: figure_10,
    11: figure_11, 12: figure_12, 13: figure_13, 14: figure_14, 15: figure_15, 16: figure_16, 17: figure_17,
    18: figure_18, 19: figure_19, 20: figure_20, 21: figure_21, **STUDY_FIGURES,
}


def available_figures() -> list[int]:
    """The figure numbers :func:`figure` draws (3-24), sorted."""
    return sorted(FIGURES)


def figure(number: int, *, fast: bool = False, out_dir=DEFAULT_OUT, model=BASELINE) -> FigureResult:
    """Draw the paper's figure ``number`` (3-24); see the module docstring.

    Takes the figure number, ``fast`` (reduced resolution), the output folder and the model (a model
    file path or a GearTrainModel); returns the figure's FigureResult.  Figs. 22-24 run their studies
    with the default executor of :mod:`gear_casadi.paper.study_figures` (2 worker processes).
    Raises ParameterError for a number that is not an integer in 3-24, or for a bad model.
    """
    if isinstance(number, bool) or not isinstance(number, (int, np.integer)):
        raise ParameterError(f"number must be an integer figure number, got {number!r}")
    n = int(number)
    if n not in FIGURES:
        raise ParameterError(f"the paper's figures drawn here are {min(FIGURES)}-{max(FIGURES)}, got {n}")
    return FIGURES[n](fast=fast, out_dir=out_dir, model=model)


def example_main(number: int, argv=None) -> int:
    """Command line of the scripts ``examples/figure_NN.py``: ``[--fast] [--out DIR] [--model FILE]``.

    Figs. 22-24 also take the study's ``[--executor process|serial|dask] [--workers K]``.  Draws
    the figure, prints where it went and its summary (JSON) on stdout; returns the exit status: 0,
    or 1 when the study of Figs. 22-24 did not complete every value (summary "success" false).
    Raises ParameterError for a number not in :data:`FIGURES`.
    """
    import argparse

    fn = FIGURES.get(number)
    if fn is None:
        raise ParameterError(f"the paper's figures drawn here are {min(FIGURES)}-{max(FIGURES)}, got {number!r}")
    ap = argparse.ArgumentParser(prog=f"figure_{number:02d}.py", description=fn.__doc__.strip().splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="reduced resolution (CI)")
    ap.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default {DEFAULT_OUT})")
    ap.add_argument("--model", default=str(BASELINE), metavar="FILE", help="model file (default: the baseline)")
    if number in STUDY_FIGURES:
        from ..studies.study import EXECUTORS

        ap.add_argument("--executor", choices=EXECUTORS, default="process",
                        help="where the study's values run (default process)")
        ap.add_argument("--workers", type=int, default=2, metavar="K", help="worker processes (default 2)")
    args = ap.parse_args(argv)
    if number in STUDY_FIGURES:
        r = fn(fast=args.fast, out_dir=args.out, model=args.model, executor=args.executor, workers=args.workers)
    else:
        r = fn(fast=args.fast, out_dir=args.out, model=args.model)
    print(f"wrote {r.path_png} and {len(r.data_paths)} data files in {r.seconds:.1f} s")
    print(json.dumps(r.summary, indent=1))
    return 1 if r.summary.get("success") is False else 0
