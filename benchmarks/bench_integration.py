"""CVODES (through CasADi) against scipy's DOP853 and LSODA at matched accuracy.

Run:  python benchmarks/bench_integration.py [--periods 64] [--repeat 3]

Same orbit for every method: the 2T motion of the baseline model at
Lambda = 3.8 (paper Fig. 9, loses contact on the second mesh), integrated over
``--periods`` mesh periods from a point on the attractor, sampled 64 times per
mesh period.  The error is the largest state difference against a DOP853
reference at rtol 1e-13.  scipy gets a scalar pure-Python right-hand side of
Eq. (5a), the fastest form a scipy user would write.  For each scipy method the
cheapest tolerance whose error is at most CVODES' error is "matched accuracy";
the ratios are its time over CVODES' time, measured in this process.
"""

from __future__ import annotations

import os

# before numpy: the solvers run single-threaded BLAS, as the gear-casadi command sets it (README#performance)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from gear_casadi import load_model  # noqa: E402
from gear_casadi.ni.integration import DEFAULT_ATOL, DEFAULT_RTOL, flow_map, simulate, trajectory_map  # noqa: E402

LAMBDA = 3.8
SAMPLES = 64


def scalar_rhs(prm, lam):
    """Eq. (5a)-(6b) with constant forces, K stiffness harmonics, scalar math."""
    (w11, w12), (w21, w22) = prm.omega_squared
    z = prm.zeta
    c11, c12 = 2 * z[0, 0] * math.sqrt(w11), 2 * z[0, 1] * math.sqrt(w12)
    c21, c22 = 2 * z[1, 0] * math.sqrt(w21), 2 * z[1, 1] * math.sqrt(w22)
    f1, f2 = (float(v) for v in prm.force)
    b1, b2 = (float(v) for v in prm.backlash)
    n = float(prm.frequency_ratio)
    kh = [[(h + 1, float(c), float(s)) for h, (c, s) in enumerate(prm.stiffness_harmonics[i])] for i in range(2)]
    cos, sin = math.cos, math.sin

    def f(t, y):
        p1, p2, v1, v2 = y
        k1 = 1.0
        for h, c, s in kh[0]:
            k1 += c * cos(h * lam * t) + s * sin(h * lam * t)
        k2 = 1.0
        for h, c, s in kh[1]:
            k2 += c * cos(h * n * lam * t) + s * sin(h * n * lam * t)
        g1 = p1 - b1 if p1 > b1 else (p1 + b1 if p1 < -b1 else 0.0)
        g2 = p2 - b2 if p2 > b2 else (p2 + b2 if p2 < -b2 else 0.0)
        return [v1, v2,
                f1 - c11 * v1 - c12 * v2 - w11 * k1 * g1 - w12 * k2 * g2,
                f2 - c21 * v1 - c22 * v2 - w21 * k1 * g1 - w22 * k2 * g2]

    return f


def _time_at(curve, target):
    """Seconds needed for ``target`` error, interpolating (error, seconds) in log-log; None if not bracketed."""
    pts = sorted(curve, key=lambda p: -p[0])  # decreasing error
    best = None
    for (e0, s0), (e1, s1) in zip(pts, pts[1:]):
        if e1 <= target <= e0 and e0 > e1:
            w = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
            tm = math.exp(math.log(s0) + w * (math.log(s1) - math.log(s0)))
            best = tm if best is None else min(best, tm)
    return best


def best_time(fn, repeat):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--periods", type=int, default=64)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)

    model = load_model(ROOT / "models" / "al_shyyab_2005.toml")
    system = model.system()
    settled = simulate(model, LAMBDA)  # also warms the integrator cache
    assert settled.period_multiple == 2, settled.message
    x0 = settled.poincare[-1]
    T = 2 * math.pi / LAMBDA
    t = np.arange(args.periods * SAMPLES + 1) * (T / SAMPLES)
    f = scalar_rhs(model.parameters, LAMBDA)
    print(f"orbit: baseline model, Lambda = {LAMBDA}, 2T motion with contact loss; "
          f"{args.periods} mesh periods, {SAMPLES} samples per period; best of {args.repeat}")

    t0 = time.perf_counter()
    ref = solve_ivp(f, (t[0], t[-1]), x0, method="DOP853", rtol=1e-13, atol=1e-15, t_eval=t)
    print(f"reference DOP853 rtol 1e-13: {time.perf_counter() - t0:.2f} s, {ref.nfev} evaluations")
    ref = ref.y.T

    def err(x):
        return float(np.max(np.abs(x - ref)))

    # CVODES: one call of the cached dense-output flow (trajectory_map).
    def cvodes(rtol, atol):
        F = trajectory_map(system, periods=args.periods, samples_per_period=SAMPLES, rtol=rtol, atol=atol)
        return lambda: np.vstack([x0, np.array(F(x0, LAMBDA, system.theta)).T])

    tolerances = [1e-6, 3e-7, 1e-7, 3e-8, 1e-8, 3e-9, 1e-9, 3e-10, 1e-10, 1e-11, 1e-12]
    curves = {}  # method -> [(error, seconds)]
    rows = []
    for rtol in tolerances:
        if rtol > 1e-7:
            continue
        atol = rtol * 1e-2
        t0 = time.perf_counter()
        run = cvodes(rtol, atol)
        build = time.perf_counter() - t0
        sec, x = best_time(run, args.repeat)
        e = err(x)
        curves.setdefault("CVODES", []).append((e, sec))
        rows.append(("CVODES adams", rtol, sec, e, f"(build {build * 1e3:.0f} ms, then cached)"))
    sec, x = best_time(cvodes(DEFAULT_RTOL, DEFAULT_ATOL), args.repeat)
    cv_time, cv_err = sec, err(x)

    for method in ("DOP853", "LSODA", "RK45"):
        for rtol in tolerances:
            sec, sol = best_time(
                lambda: solve_ivp(f, (t[0], t[-1]), x0, method=method, rtol=rtol, atol=rtol * 1e-2, t_eval=t),
                1 if rtol < 1e-9 else args.repeat)
            e = err(sol.y.T)
            curves.setdefault(method, []).append((e, sec))
            rows.append((method, rtol, sec, e, f"{sol.nfev} evaluations"))
            if e <= 0.03 * cv_err:
                break

    print(f"\n{'method':14s} {'rtol':>8s} {'time [s]':>10s} {'max error':>10s}   (atol = rtol / 100)")
    for name, rtol, sec, e, note in rows:
        print(f"{name:14s} {rtol:8.0e} {sec:10.4f} {e:10.2e}  {note}")

    print(f"\nCVODES with the defaults rtol {DEFAULT_RTOL:g}, atol {DEFAULT_ATOL:g}: {cv_time:.4f} s, "
          f"error {cv_err:.2e}")
    print("cheapest scipy run with error <= that:")
    for method in ("DOP853", "LSODA", "RK45"):
        ok = [(sec, e) for e, sec in curves[method] if e <= cv_err]
        if ok:
            sec, e = min(ok)
            print(f"  {method:7s} {sec:.4f} s (error {e:.2e}) -> CVODES {sec / cv_time:.1f}x faster")
        else:
            print(f"  {method:7s} no tolerance tried reached {cv_err:.2e}")

    # Work-precision: time at equal error, each curve interpolated in log-log
    # (errors jump with the tolerance where a step lands on a kink, so the
    # cheapest-run comparison above can favour either side).
    targets = [1e-6, 1e-7, 1e-8]
    print("\ntime at equal error (log-log interpolation of the runs above):")
    print(f"  {'error':>8s} " + " ".join(f"{m:>16s}" for m in curves))
    for target in targets:
        times = {m: _time_at(c, target) for m, c in curves.items()}
        cells = []
        for m in curves:
            tm = times[m]
            if tm is None:
                cells.append(f"{'-':>16s}")
            elif m == "CVODES" or times["CVODES"] is None:
                cells.append(f"{tm:10.4f} s     ")
            else:
                cells.append(f"{tm:8.4f} s {tm / times['CVODES']:4.1f}x")
        print(f"  {target:8.0e} " + " ".join(cells))

    # Whole-pipeline numbers a sweep sees.
    sec, r = best_time(lambda: simulate(model, LAMBDA), args.repeat)
    print(f"\nsimulate(model, {LAMBDA}) with defaults (400 + 64 periods, 64 samples/T): {sec:.3f} s "
          f"({r.n_steps} CVODES steps, {r.period_multiple}T)")
    import casadi as ca

    F2 = flow_map(system, periods=2)
    X0 = ca.MX.sym("x0", 4)
    M = ca.Function("M", [X0], [ca.jacobian(F2(X0, LAMBDA, system.theta), X0)])
    s_flow, _ = best_time(lambda: F2(x0, LAMBDA, system.theta), 10)
    s_mono, _ = best_time(lambda: M(x0), 10)
    print(f"flow_map over 2 T: {s_flow * 1e3:.2f} ms; monodromy by forward sensitivities: {s_mono * 1e3:.2f} ms "
          f"({s_mono / s_flow:.1f}x)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
