"""Floquet multipliers: cost and accuracy of the product (Magnus) method against CVODES.

Run:  python benchmarks/bench_floquet.py [--repeat N]

For harmonic-balance orbits of the baseline model (R = 12) it prints, per orbit:

* time per orbit of ``FloquetSolver.compute`` with method "product" (the bulk
  method, automatic steps; numpy kernels, and ``compiled=True``: one generated C
  loop over the Magnus steps, what the continuation uses with compiled equations)
  and "cvodes" (forward sensitivities, the default BDF at 1e-10), and the ratio
  cvodes / product (numpy) -- all measured in this process, on the same orbit;
* |mu_product - mu_cvodes| on the same HB orbit (both see the series'
  truncation error differently: "product" linearises along the series,
  "cvodes" integrates the true flow from its x(0));
* the integration error of "product" alone: against itself with 4x the steps;
* |mu - mu_true| of both, against the multipliers of the true orbit (shooting
  plus a tight CVODES monodromy): the harmonic-balance truncation error.

Then the CVODES settings: error of the monodromy against a DOP853 (rtol 1e-12)
variational integration on a shot orbit with contact loss, and time per call.
"""

from __future__ import annotations

import os

# before numpy: the solvers run single-threaded BLAS, as the gear-casadi command sets it (README#performance)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from gear_casadi import load_model
from gear_casadi.stability.cvodes import period_of
from gear_casadi.stability.floquet import FloquetSolver, monodromy_from_state
from gear_casadi.stability.multipliers import multiplier_distance
from gear_casadi.periodic.orbit import solve_orbit
from gear_casadi.ni.integration import simulate
from gear_casadi.stability.shooting import shoot

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"


def per_call(fn, repeat: int) -> float:
    """Median seconds per call over ``repeat`` calls in 5 batches (after one warm-up call)."""
    fn()
    batch = max(1, repeat // 5)
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(batch):
            fn()
        times.append((time.perf_counter() - t0) / batch)
    return statistics.median(times)


def scipy_monodromy(system, x0, lam, eta):
    from scipy.integrate import solve_ivp
    n = system.n_state
    th = system.theta

    def f(t, y):
        A = np.array(system.rhs_jacobian(y[:n], t, lam, th))
        return np.concatenate([np.array(system.rhs(y[:n], t, lam, th)).ravel(), (A @ y[n:].reshape(n, n)).ravel()])

    sol = solve_ivp(f, (0, period_of(system, lam, eta)), np.concatenate([x0, np.eye(n).ravel()]),
                    method="DOP853", rtol=1e-12, atol=1e-13)
    return sol.y[n:, -1].reshape(n, n)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=500, help="calls of the product method per timing")
    ap.add_argument("--harmonics", type=int, default=12)
    args = ap.parse_args(argv)
    system = load_model(MODEL).system()
    R = args.harmonics
    cases = [  # (label, Lambda, eta)
        ("1T, in contact", 3.0, 1),
        ("1T, unstable (PD)", 3.7, 1),
        ("1T, contact loss", 0.8, 1),
        ("2T, contact loss", 3.8, 2),
        ("3T, contact loss", 2.3, 3),
    ]
    print(f"baseline model, R = {R}; times per orbit (median), product with automatic steps")
    head = (f"{'orbit':20s} {'Lambda':>6s} {'K':>4s} {'product':>9s} {'compiled':>9s} {'cvodes':>9s} {'ratio':>6s} "
            f"{'|prod-cvodes|':>13s} {'prod vs 4K':>10s} {'prod-true':>9s} {'cvodes-true':>11s} {'C vs numpy':>10s}")
    print(head)
    print("-" * len(head))
    for label, lam, eta in cases:
        if "unstable" in label:
            sh = shoot(system, np.concatenate([system.static_guess, [0, 0]]), lam, period_multiple=eta)
            init = None
        else:
            sim = simulate(system, lam, transient=800, periods=16)
            sh = shoot(system, sim.poincare[-1], lam, period_multiple=eta)
            init = sim.coefficients
        orb = solve_orbit(system, lam, harmonics=R, period_multiple=eta, initial_coefficients=init)
        if not (orb.success and sh.success):
            print(f"{label:20s} {lam:6.2f}  (orbit not found: {orb.message}; {sh.message})")
            continue
        prod = FloquetSolver(system, period_multiple=eta, harmonics=R, compiled=False)
        comp = FloquetSolver(system, period_multiple=eta, harmonics=R, compiled=True)
        cvod = FloquetSolver(system, period_multiple=eta, harmonics=R, method="cvodes")
        rp = prod.compute(orb.coefficients, lam)
        rcc = comp.compute(orb.coefficients, lam)
        rc = cvod.compute(orb.coefficients, lam)
        fine = FloquetSolver(system, period_multiple=eta, harmonics=R, steps=4 * rp.steps).compute(orb.coefficients, lam)
        true = monodromy_from_state(system, sh.x0, lam, eta, tol=1e-12, method="adams")
        tp = per_call(lambda: prod.compute(orb.coefficients, lam), args.repeat)
        tcc = per_call(lambda: comp.compute(orb.coefficients, lam), args.repeat)
        tc = per_call(lambda: cvod.compute(orb.coefficients, lam), max(5, args.repeat // 50))
        print(f"{label:20s} {lam:6.2f} {rp.steps:4d} {tp * 1e3:7.3f}ms {tcc * 1e3:7.3f}ms {tc * 1e3:7.2f}ms {tc / tp:6.1f} "
              f"{multiplier_distance(rp.multipliers, rc.multipliers):13.1e} {multiplier_distance(rp.multipliers, fine.multipliers):10.1e} "
              f"{multiplier_distance(rp.multipliers, true.multipliers):9.1e} {multiplier_distance(rc.multipliers, true.multipliers):11.1e} "
              f"{multiplier_distance(rp.multipliers, rcc.multipliers):10.1e}")

    print()
    print("CVODES monodromy settings on the shot 2T orbit at Lambda = 3.8 (contact loss), "
          "error against DOP853 rtol 1e-12")
    sim = simulate(system, 3.8, transient=800, periods=16)
    sh = shoot(system, sim.poincare[-1], 3.8, period_multiple=2)
    mu_ref = np.linalg.eigvals(scipy_monodromy(system, sh.x0, 3.8, 2))
    for integrator, tol in (("bdf", 1e-8), ("bdf", 1e-10), ("bdf", 1e-12), ("adams", 1e-10), ("adams", 1e-12)):
        r = monodromy_from_state(system, sh.x0, 3.8, 2, tol=tol, method=integrator)
        t = per_call(lambda: monodromy_from_state(system, sh.x0, 3.8, 2, tol=tol, method=integrator), 10)
        print(f"  {integrator:5s} tol {tol:.0e}: |mu - mu_ref| = {multiplier_distance(r.multipliers, mu_ref):.1e}, "
              f"{t * 1e3:6.2f} ms per monodromy")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
