"""Benchmark: the paper's Fig. 8 sweep (Lambda 4.0 -> 2.0, step 0.005, 300 + 64 periods, with exponents).

Prints the sweep time (one process and two workers), the accuracy of the
fixed-step Poincare samples against CVODES (reltol 1e-10) started from the
same states, and the time ratio against scipy's solve_ivp (DOP853) and CVODES
run on a few Lambda values in the same command, scaled to the 401 steps.

    python benchmarks/bench_bifurcation.py [--quick]
"""

from __future__ import annotations

import os

# before numpy: the solvers run single-threaded BLAS, as the gear-casadi command sets it (README#performance)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from gear_casadi import load_model
from gear_casadi.ni.fixed_step import fixed_step_integrator
from gear_casadi.ni.lyapunov import cvodes_poincare_samples
from gear_casadi.ni.sweep import sweep

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
PROBES = (3.8, 3.0, 2.475, 2.3)


def numpy_rhs(system, lam):
    """Eq. (5a) in plain numpy (K = 1, constant forces): a fair scipy baseline without CasADi call overhead."""
    prm = system.layout.unpack(system.theta)
    om2, C, f0, b = prm["stiffness_matrix"], prm["damping_matrix"], prm["force"], prm["backlash"]
    kc = prm["stiffness_harmonics"][:, 0, :]  # (mesh, [cos, sin]) of the first harmonic
    n = float(prm["frequency_ratio"][1])
    # Check it against the CasADi right-hand side once.
    x = np.array([1.3, -0.4, 0.2, -0.1])
    ref = np.asarray(system.rhs(x, 0.7, lam, system.theta)).ravel()

    def f(t, x):
        p, v = x[:2], x[2:]
        kap = 1 + kc[:, 0] * np.cos(np.array([lam, n * lam]) * t) + kc[:, 1] * np.sin(np.array([lam, n * lam]) * t)
        g = p - np.clip(p, -b, b)
        return np.concatenate([v, f0 - C @ v - om2 @ (kap * g)])

    assert np.allclose(f(0.7, x), ref, rtol=1e-12, atol=1e-12), "numpy baseline disagrees with the model"
    return f


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="skip the two-worker run")
    args = ap.parse_args()
    system = load_model(MODEL).system()
    t0 = time.perf_counter()
    integ = fixed_step_integrator(system)
    print(f"build/load fixed-step integrator: {time.perf_counter() - t0:.2f} s (backend {integ.backend}, "
          f"{integ.steps_per_period} RK4 steps per mesh period)")

    t0 = time.perf_counter()
    res = sweep(system, start=4.0, stop=2.0, step=-0.005, initial_state=[1.0, 1.0, 0.0, 0.0])
    t_seq = time.perf_counter() - t0
    n = len(res.mesh_frequency)
    print(f"Fig. 8 sweep, 1 process: {t_seq:.2f} s for {n} Lambda x 364 periods with exponents "
          f"({t_seq / n * 1e3:.1f} ms per Lambda, {t_seq / (n * 364) * 1e6:.1f} us per period)")
    if not args.quick:
        t0 = time.perf_counter()
        sweep(system, start=4.0, stop=2.0, step=-0.005, initial_state=[1.0, 1.0, 0.0, 0.0], workers=2)
        t_par = time.perf_counter() - t0
        print(f"Fig. 8 sweep, 2 workers: {t_par:.2f} s (speed-up {t_seq / t_par:.2f}x; chunked: the second "
              "chunk starts from the initial state)")

    print("\naccuracy: fixed-step vs CVODES (adams, reltol 1e-10) from the same start, 364 periods")
    per_cv, per_sp = [], []
    for lam in PROBES:
        i = res.at(lam)
        x0 = res.final_state[i - 1]
        t0 = time.perf_counter()
        ref = cvodes_poincare_samples(system, x0, lam, 364, rtol=1e-10, atol=1e-12)
        per_cv.append(time.perf_counter() - t0)
        fs = integ.advance(x0, lam, 364)
        err = np.max(np.abs(fs[-64:] - ref[-64:]))
        kind = f"{res.period_multiple[i]}T" if res.period_multiple[i] else "aperiodic"
        note = "" if res.period_multiple[i] else " (chaotic: trajectories separate, error not meaningful)"
        print(f"  Lambda = {lam:5.3f} ({kind:>9}): max |dx| over the 64 recorded samples = {err:.1e}{note}")

        f = numpy_rhs(system, lam)
        P = 2 * np.pi / lam
        t0 = time.perf_counter()
        sol = solve_ivp(f, (0, 364 * P), x0, method="DOP853", t_eval=np.arange(1, 365) * P, rtol=1e-10, atol=1e-12)
        if res.period_multiple[i]:
            print(f"  {'':22s} scipy DOP853 rtol 1e-10 vs CVODES: {np.max(np.abs(sol.y.T[-64:] - ref[-64:])):.1e}")
        per_sp.append(time.perf_counter() - t0)
    cv, sp = float(np.mean(per_cv)), float(np.mean(per_sp))
    print(f"\nper Lambda (364 periods, states only): CVODES reltol 1e-10 {cv:.3f} s, scipy DOP853 rtol 1e-10 (numpy rhs) {sp:.3f} s")
    print(f"scaled to {n} Lambda: CVODES {cv * n:.1f} s, scipy {sp * n:.1f} s, fixed-step sweep with exponents "
          f"{t_seq:.2f} s")
    print(f"ratio: scipy / fixed-step = {sp * n / t_seq:.0f}x, CVODES / fixed-step = {cv * n / t_seq:.0f}x")
    print(f"target <= 10 s: {'met' if t_seq <= 10 else 'NOT met'}")


if __name__ == "__main__":
    main()
