"""Islands: branches not connected to the traced ones, reached from numerically integrated orbits.

:class:`IslandSearch` says where and how to look (random initial states integrated at a few
mesh frequencies, :func:`gear_casadi.ni.coexistence.coexisting_motions`);
:func:`search_isolated_branches` converges every new motion by harmonic balance and follows it
both ways (:func:`gear_casadi.periodic.analysis.branch_from_orbit`) -- the 3T "boomerang" of the
paper's Fig. 23 or the closed 2T loop of Fig. 24.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import Sequence

import numpy as np

from ..errors import ParameterError
from ..fourier import harmonic_amplitudes
from ..model.overrides import is_number
from ..model.system import MechanicalSystem
from ..ni.coexistence import coexisting_motions, random_initial_states
from ..periodic.analysis import branch_from_orbit
from ..periodic.continuation import ContinuationOptions
from ..periodic.harmonic_balance import hb_functions
from ..periodic.orbit import solve_orbit
from ..periodic.keywords import refuse_unknown, take_range, take_renamed
from ..periodic.options import StabilityOptions
from ..results import Branch
from ..storage import jsonable

__all__ = ["IslandSearch", "search_isolated_branches"]


@dataclass(frozen=True)
class IslandSearch:
    """Where and how to look for eta-T branches not connected to the traced ones.

    At every Lambda of ``mesh_frequencies`` the fixed-step integrator runs
    ``initial_states`` random initial states (seeded by ``seed``) drawn in the
    box ``static configuration +- spread`` (see :meth:`state_spread`), discards
    ``transient`` excitation periods and classifies ``record`` Poincare samples
    (:func:`gear_casadi.ni.coexistence.coexisting_motions`).  Every
    ``period_multiple``-T motion found that lies on no branch known so far is
    converged by harmonic balance with ``harmonics`` terms (default: the
    study's harmonics times ``period_multiple``) and followed both ways with
    steps of at most ``max_step`` (small steps keep the corrector from jumping
    between the close upper and lower parts of a small island).  ``bounds``
    (default: the study's range) limits the continuation of the branches
    found, e.g. wider than the study's range to close an island that reaches
    beyond it.

    ``spread`` is either 4 numbers, (first coordinate, every other coordinate,
    first velocity, every other velocity) -- for the paper's two-DOF train exactly
    (p1, p2, p1', p2'), and broadcast over the N coordinates of any other model --
    or 2N numbers for N >= 3, one per state (N coordinates then N velocities).
    """

    period_multiple: int
    mesh_frequencies: tuple[float, ...]
    initial_states: int = 48
    spread: tuple[float, ...] = (2.0, 3.0, 1.0, 4.0)
    transient: int = 1000
    record: int = 48
    seed: int = 0
    harmonics: int | None = None
    max_step: float = 0.03
    bounds: tuple[float, float] | None = None

    def __post_init__(self):
        eta = self.period_multiple
        if isinstance(eta, bool) or not isinstance(eta, (int, np.integer)) or eta < 1:
            raise ParameterError(f"IslandSearch.period_multiple must be a positive integer, got {eta!r}")
        lams = self.mesh_frequencies
        if is_number(lams):
            lams = (lams,)
        try:
            lams = tuple(float(x) for x in lams)
        except (TypeError, ValueError):
            raise ParameterError(f"IslandSearch.mesh_frequencies must be positive numbers, got {self.mesh_frequencies!r}") from None
        if not lams or not all(math.isfinite(x) and x > 0 for x in lams):
            raise ParameterError(f"IslandSearch.mesh_frequencies must be positive numbers, got {self.mesh_frequencies!r}")
        object.__setattr__(self, "mesh_frequencies", lams)
        for name, lo in (("initial_states", 1), ("transient", 0), ("record", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ParameterError(f"IslandSearch.{name} must be an integer >= {lo}, got {v!r}")
        try:
            sp = np.asarray(self.spread, dtype=float)
        except (TypeError, ValueError):
            sp = np.zeros(0)
        # 2N = 2 or 4 would be ambiguous with the 4-entry shorthand (and N = 1 needs no more
        # than it gives), so an explicit per-state spread is for N >= 3 only.
        if (sp.ndim != 1 or not (sp.size == 4 or (sp.size >= 6 and sp.size % 2 == 0))
                or not np.all(np.isfinite(sp)) or np.any(sp < 0)):
            raise ParameterError(f"IslandSearch.spread: expected 4 non-negative numbers (first coordinate, other "
                                 f"coordinates, first velocity, other velocities) or 2N for N >= 3 (N coordinates "
                                 f"then N velocities), got {self.spread!r}")
        object.__setattr__(self, "spread", tuple(float(x) for x in sp))
        h = self.harmonics
        if h is not None and (isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1):
            raise ParameterError(f"IslandSearch.harmonics must be a positive integer or None, got {h!r}")
        if not (is_number(self.max_step) and math.isfinite(self.max_step) and self.max_step > 0):
            raise ParameterError(f"IslandSearch.max_step must be a positive number, got {self.max_step!r}")
        if self.bounds is not None:
            try:
                lo, hi = (float(x) for x in self.bounds)
            except (TypeError, ValueError):
                raise ParameterError(f"IslandSearch.bounds must be two mesh frequencies, got {self.bounds!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ParameterError(f"IslandSearch.bounds must be (low, high) with 0 < low < high, got {self.bounds!r}")
            object.__setattr__(self, "bounds", (lo, hi))

    def state_spread(self, n_dof: int) -> np.ndarray:
        """The half-widths of the box of initial states for an ``n_dof``-coordinate model, shape (2 n_dof,).

        A 4-entry spread (a, b, c, d) gives a to the first coordinate, b to every other one,
        c to the first velocity and d to every other one; a 2N-entry spread is used as it is.
        Raises ParameterError when a 2N-entry spread does not have 2 * n_dof entries.
        """
        sp = np.asarray(self.spread, dtype=float)
        if sp.size == 4:
            a, b, c, d = sp
            return np.concatenate([[a], np.full(n_dof - 1, b), [c], np.full(n_dof - 1, d)])
        if sp.size != 2 * n_dof:
            raise ParameterError(f"IslandSearch.spread: expected 4 or {2 * n_dof} numbers for this model of "
                                 f"{n_dof} coordinates ({n_dof} coordinate spreads then {n_dof} velocity "
                                 f"spreads), got {sp.size}")
        return sp.copy()

    def as_dict(self) -> dict:
        return jsonable(asdict(self))


def _on_branch(coefficients: np.ndarray, mesh_frequency: float, branches: Sequence[Branch], *, rtol: float = 0.05) -> bool:
    """Whether an orbit lies on one of ``branches`` (same period multiple), up to ``rtol``.

    Compared by the amplitudes of the first 2 eta harmonics (orders 1/eta .. 2),
    interpolated where a branch crosses ``mesh_frequency``: amplitudes do not
    change under a time shift by whole excitation periods, so the eta shifted
    copies of one motion compare equal.
    """
    amp = harmonic_amplitudes(coefficients)
    for br in branches:
        k = min(2 * br.period_multiple, amp.shape[1], br.harmonics)
        a = amp[:, :k].ravel()
        lam = br.mesh_frequency
        A = br.amplitudes[:, :, :k].reshape(len(br), -1)
        scale = float(np.linalg.norm(a)) + 1e-6
        for i in range(len(br) - 1):
            l0, l1 = lam[i], lam[i + 1]
            if (l0 - mesh_frequency) * (l1 - mesh_frequency) > 0:
                continue
            w = 0.5 if l1 == l0 else (mesh_frequency - l0) / (l1 - l0)
            if np.linalg.norm((1 - w) * A[i] + w * A[i + 1] - a) <= rtol * scale:
                return True
    return False


def _branch_through_orbit(system, orbit, *, bounds, options: ContinuationOptions, stability, callback) -> Branch:
    """Both directions from a converged orbit, closed loops recognised (see branch_from_orbit)."""
    br = branch_from_orbit(system, orbit, orbit.mesh_frequency, period_multiple=orbit.period_multiple,
                           start=bounds[0], stop=bounds[1], harmonics=orbit.harmonics,
                           samples=orbit.samples or None, continuation=options, stability=stability,
                           callback=callback)
    return replace(br, origin=f"{orbit.period_multiple}T through a numerically integrated orbit at "
                              f"mesh_frequency = {orbit.mesh_frequency:.6g}")


def search_isolated_branches(
    system: MechanicalSystem,
    search: IslandSearch,
    *,
    start: float | None = None,
    stop: float | None = None,
    known: Sequence[Branch] = (),
    harmonics: int = 12,
    continuation: ContinuationOptions | None = None,
    stability: StabilityOptions | str | None = "product",
    max_rms: float | None = None,
    callback=None,
    **deprecated,
) -> tuple[tuple[Branch, ...], tuple[str, ...]]:
    """Branches through the ``search.period_multiple``-T motions found by integration (see IslandSearch).

    ``known`` branches (e.g. a frequency response) and the branches found so
    far are not traced again, nor are motions whose Eq. (14a) r.m.s. exceeds
    ``max_rms``.  ``start`` and ``stop`` are the range of Lambda (``search.bounds``
    when set takes precedence for the continuation).  ``harmonics`` is the 1T
    series length the default of ``search.harmonics`` is scaled from.
    Returns the new branches and one message per orbit that could not be
    followed.  The old keywords ``bounds=(low, high)`` and ``options`` keep working
    for one release with a DeprecationWarning.
    """
    where = "search_isolated_branches"
    bounds = take_range(where, start, stop, deprecated)
    options = take_renamed(where, deprecated, "options", "continuation", continuation)
    refuse_unknown(where, deprecated)
    stability = StabilityOptions.of(stability).method
    lo, hi = float(min(bounds)), float(max(bounds))
    trace_bounds = search.bounds or (lo, hi)
    eta = search.period_multiple
    R = search.harmonics or harmonics * eta
    opts = options or ContinuationOptions()
    step_max = min(opts.max_step, search.max_step)
    opts = replace(opts, max_step=step_max, step=min(opts.step, step_max))
    fns = hb_functions(system, harmonics=R, period_multiple=eta)
    centre = np.concatenate([system.static_guess, np.zeros(system.n_dof)])
    sp = search.state_spread(system.n_dof)
    box = np.stack([centre - sp, centre + sp], axis=1)
    X0 = random_initial_states(box, search.initial_states, seed=search.seed)
    found: list[Branch] = []
    notes: list[str] = []
    for lam in search.mesh_frequencies:
        if not trace_bounds[0] <= lam <= trace_bounds[1]:
            raise ParameterError(f"IslandSearch.mesh_frequencies must lie within [{trace_bounds[0]:g}, "
                                 f"{trace_bounds[1]:g}], got {lam:g}")
        res = coexisting_motions(system, lam, X0, transient=search.transient, record=search.record)
        for motion in res.motions:
            if motion.period_multiple != eta or motion.fourier is None:
                continue
            if max_rms is not None and float(np.max(motion.rms)) > max_rms:
                continue
            same = [b for b in (*known, *found) if b.period_multiple == eta]
            if _on_branch(motion.fourier, lam, same):
                continue
            orbit = solve_orbit(system, lam, initial_coefficients=motion.fourier, functions=fns, tol=opts.tol)
            if not orbit.success:
                notes.append(f"{eta}T orbit found by integration at mesh_frequency = {lam:g} did not converge "
                             f"with R = {R}: {orbit.message}")
                continue
            if _on_branch(orbit.coefficients, lam, same):
                continue
            found.append(_branch_through_orbit(system, orbit, bounds=trace_bounds, options=opts,
                                               stability=stability, callback=callback))
    return tuple(found), tuple(notes)
