"""Benchmark: the whole 1T branch of the baseline over Lambda in [0.5, 4.5] at R = 12.

Continuation with Floquet stability at every point and every special point
located, against a plain scipy ``fsolve`` natural-parameter sweep (finite-
difference Jacobian, warm start, no stability) over the same Lambda values, run
in the same command.  The sweep cannot pass folds: the points it loses are
counted.

    python benchmarks/bench_hbm.py [--repeat 3]

The continuation runs with the model in CasADi's virtual machine and compiled to C
(``compiled=True``: the harmonic-balance sample function and the Floquet product),
each with and without the shooting cross-checks of the special points (CVODES:
Newton on the flow map and its monodromy at every located stability change);
stability is computed at every point and every special point located in all of
them.  "no stability" is the harmonic balance and continuation alone (folds only).
Every time is the best of ``--repeat`` runs after a warm-up run (builds and C
compilation are not counted).

``--breakdown`` prints where the time of the downward branch (4.5 -> 0.5, the direction of
benchmarks/bench_peers.py) goes, compiled and in the VM: how many residual-and-Jacobian
evaluations, bordered LU solves (corrector steps and tangents) and Floquet monodromies it
takes, and the unit cost of each (best of many calls at Lambda = 3.0, 1.0 and 0.7).
"""

from __future__ import annotations

import os

# before numpy: the solvers run single-threaded BLAS, as the gear-casadi command sets it (README#performance)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import time
from pathlib import Path

import numpy as np

from gear_casadi import load_model
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.continuation import ContinuationOptions
from gear_casadi.periodic.harmonic_balance import hb_functions, residual_norm
from gear_casadi.periodic.options import HarmonicBalanceOptions, stability_method
from gear_casadi.periodic.orbit import solve_orbit

ROOT = Path(__file__).resolve().parents[1]

VARIANTS = (  # label, compiled, shooting cross-checks, stability
    ("compiled C", True, False, "product"),
    ("CasADi VM", False, False, "product"),
    ("compiled C + cross-checks", True, True, "product"),
    ("CasADi VM + cross-checks", False, True, "product"),
    ("compiled C, no stability", True, False, None),
)


def continuation_run(system, compiled=False, cross_check=True, stability="product"):
    t0 = time.perf_counter()
    fr = frequency_response(system, start=0.5, stop=4.5, harmonic_balance=HarmonicBalanceOptions(harmonics=12,
                            compiled=compiled), stability=stability, continuation=ContinuationOptions(cross_check=cross_check))
    return time.perf_counter() - t0, fr.branches[0]


def _best_us(fn, calls=200, repeat=15):
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return 1e6 * best


def cost_breakdown(system, compiled):
    """Counts and unit costs (us) of the downward branch's evaluations, LU solves and monodromies."""
    import gear_casadi.periodic.problem as problem
    from gear_casadi.periodic.analysis import _hb
    from gear_casadi.stability.floquet import FloquetSolver

    opts = ContinuationOptions(cross_check=False)

    def run():
        return frequency_response(system, start=4.5, stop=0.5, continuation=opts,
                                  harmonic_balance=HarmonicBalanceOptions(harmonics=12, compiled=compiled)).branches[0]

    run()
    fns = _hb(system, harmonics=12, period_multiple=1, compiled=compiled)
    counts = {"evaluations": 0, "solves": 0, "monodromies": 0}
    solve, monodromy, bordered = problem.solve, FloquetSolver._monodromy, type(fns).bordered

    def counted_solve(M, b):
        counts["solves"] += 1
        return solve(M, b)

    def counted_monodromy(self, *args):
        counts["monodromies"] += 1
        return monodromy(self, *args)

    evaluators = []

    def counted_bordered(self):
        ev = bordered(self)
        into = ev.into
        evaluators.append(ev)

        def counted_into(*args):
            counts["evaluations"] += 1
            return into(*args)

        ev.into = counted_into
        return ev

    problem.solve, FloquetSolver._monodromy, type(fns).bordered = (counted_solve, counted_monodromy,
                                                                         counted_bordered)
    try:
        br = run()
    finally:
        problem.solve, FloquetSolver._monodromy, type(fns).bordered = solve, monodromy, bordered
    for ev in evaluators:  # what the compiled corrector did without calling back into Python
        inside = getattr(ev, "corrector_counts", (0, 0))
        counts["evaluations"] += inside[0]
        counts["solves"] += inside[1]
    ev = fns.bordered()
    stability = stability_method(system, fns, "product")
    th = system.theta
    unit = {"evaluations": [], "solves": [], "monodromies": []}
    for lam in (3.0, 1.0, 0.7):
        C = solve_orbit(system, lam, harmonics=12, functions=fns).coefficients
        u = C.ravel()
        unit["evaluations"].append(_best_us(lambda: ev.into(u, lam, th)))
        ev.into(u, lam, th)
        ev.matrix[-1] = 1.0 / ev.matrix.shape[0]
        M0, b0 = ev.matrix.copy(order="F"), ev.rhs.copy()
        M, b = M0.copy(order="F"), b0.copy()

        def lu():
            M[...] = M0
            b[:] = b0
            solve(M, b)

        unit["solves"].append(_best_us(lu))
        orbits = [C, C * (1 + 1e-9)]  # two orbits in turn: no cached monodromy

        def floquet():
            orbits.reverse()
            stability(orbits[0], lam, th, vectors=False)

        unit["monodromies"].append(_best_us(floquet, calls=50))
    return len(br), counts, {k: float(np.mean(v)) for k, v in unit.items()}


def fsolve_sweep(system, grid):
    from scipy.optimize import fsolve

    fns = hb_functions(system, harmonics=12)
    theta = system.theta
    u = solve_orbit(system, grid[0], harmonics=12).coefficients.ravel()
    failed = 0
    t0 = time.perf_counter()
    for lam in grid:
        res = lambda x: np.array(fns.residual(x, lam, theta)).ravel()  # noqa: E731
        x, info, ier, _ = fsolve(res, u, full_output=True, xtol=1e-12)
        if ier == 1 and residual_norm(res(x), system.forcing_scale) < 1e-8:
            u = x
        else:
            failed += 1
    return time.perf_counter() - t0, failed


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--breakdown", action="store_true", help="only the cost breakdown of the downward branch")
    args = ap.parse_args(argv)
    system = load_model(ROOT / "models" / "al_shyyab_2005.toml").system()
    if args.breakdown:
        for label, compiled in (("compiled C", True), ("CasADi VM", False)):
            n, counts, unit = cost_breakdown(system, compiled)
            print(f"where the time goes ({label}, 4.5 -> 0.5, {n} points, no cross-checks): "
                  f"{counts['evaluations']} residual-and-Jacobian evaluations at {unit['evaluations']:.1f} us, "
                  f"{counts['solves']} bordered LU solves at {unit['solves']:.1f} us, "
                  f"{counts['monodromies']} Floquet monodromies at {unit['monodromies']:.1f} us "
                  f"(a multipliers call)")
        return
    best, branches = {}, {}
    for label, compiled, cc, stab in VARIANTS:
        continuation_run(system, compiled, cc, stab)  # build (and compile) and warm every cached Function once
        times = []
        for _ in range(args.repeat):
            dt, br = continuation_run(system, compiled, cc, stab)
            times.append(dt)
        best[label], branches[label] = min(times), br
        n = len(br)
        what = "stability at every point" if stab else "no stability"
        print(f"continuation ({label}): {n} points, {what}, {len(br.special_points)} special points, "
              f"best of {args.repeat}: {best[label]:.3f} s ({1e3 * best[label] / n:.2f} ms/point)")
    print(f"ratio VM / compiled: {best['CasADi VM'] / best['compiled C']:.2f} (without cross-checks), "
          f"{best['CasADi VM + cross-checks'] / best['compiled C + cross-checks']:.2f} (with)")
    print(f"shooting cross-checks of the special points: "
          f"{best['compiled C + cross-checks'] - best['compiled C']:.3f} s (compiled), "
          f"stability and special points beyond the harmonic balance: "
          f"{best['compiled C'] - best['compiled C, no stability']:.3f} s")
    br = branches["compiled C + cross-checks"]
    for p in br.special_points:
        check = "" if p.cross_check is None else f"  |mu - mu_shooting| = {p.cross_check:.1e}"
        print(f"  {p.kind:16s} Lambda = {p.mesh_frequency:.4f}  |mu| = {abs(p.multiplier):.4f}{check}")
    grid = np.unique(np.sort(br.mesh_frequency))
    t_fs, failed = fsolve_sweep(system, grid)
    print(f"scipy fsolve natural-parameter sweep over the same {len(grid)} Lambda values, no stability: "
          f"{t_fs:.3f} s, {failed} points not converged (folds)")
    print(f"ratio fsolve / continuation (compiled): {t_fs / best['compiled C']:.2f}, "
          f"(VM): {t_fs / best['CasADi VM']:.2f}")


if __name__ == "__main__":
    main()
