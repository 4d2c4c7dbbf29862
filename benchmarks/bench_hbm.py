"""Benchmark: the whole 1T branch of the baseline over Lambda in [0.5, 4.5] at R = 12.

Continuation with Floquet stability at every point and every special point
located, against a plain scipy ``fsolve`` natural-parameter sweep (finite-
difference Jacobian, warm start, no stability) over the same Lambda values, run
in the same command.  The sweep cannot pass folds: the points it loses are
counted.

    python benchmarks/bench_hbm.py [--repeat 3]

The continuation runs with the harmonic-balance equations in CasADi's virtual
machine and compiled to C (``compiled=True``), and compiled once more without the
shooting cross-checks at the special points (stability is still computed at
every point and every special point located).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gear_casadi  # noqa: F401  (first: it pins OpenBLAS to one thread before numpy loads)
import numpy as np

from gear_casadi import load_model
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.continuation import ContinuationOptions
from gear_casadi.periodic.harmonic_balance import hb_functions, residual_norm, solve_orbit

ROOT = Path(__file__).resolve().parents[1]


def continuation_run(system, compiled=False, cross_check=True):
    t0 = time.perf_counter()
    fr = frequency_response(system, start=0.5, stop=4.5, harmonics=12, compiled=compiled,
                            options=ContinuationOptions(cross_check=cross_check))
    return time.perf_counter() - t0, fr.branches[0]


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
    args = ap.parse_args(argv)
    system = load_model(ROOT / "models" / "al_shyyab_2005.toml").system()
    best = {}
    for compiled in (False, True):
        continuation_run(system, compiled)  # build (and compile) and warm every cached Function once
        times = []
        for _ in range(args.repeat):
            dt, br = continuation_run(system, compiled)
            times.append(dt)
        best[compiled] = min(times)
        n = len(br)
        print(f"continuation + stability ({'compiled C' if compiled else 'CasADi VM'}): {n} points, "
              f"{len(br.special_points)} special points, best of {args.repeat}: {best[compiled]:.3f} s "
              f"({1e3 * best[compiled] / n:.2f} ms/point)")
    t_cont = best[True]
    print(f"ratio VM / compiled: {best[False] / best[True]:.2f}")
    times = [continuation_run(system, True, cross_check=False)[0] for _ in range(args.repeat)]
    print(f"compiled, without the shooting cross-checks of the special points: best {min(times):.3f} s")
    for p in br.special_points:
        print(f"  {p.kind:16s} Lambda = {p.mesh_frequency:.4f}  |mu| = {abs(p.multiplier):.4f}")
    grid = np.sort(br.mesh_frequency)
    grid = np.unique(grid)
    t_fs, failed = fsolve_sweep(system, grid)
    print(f"scipy fsolve natural-parameter sweep over the same {len(grid)} Lambda values, no stability: "
          f"{t_fs:.3f} s, {failed} points not converged (folds)")
    print(f"ratio fsolve / continuation (compiled): {t_fs / t_cont:.2f}, (VM): {t_fs / best[False]:.2f}")


if __name__ == "__main__":
    main()
