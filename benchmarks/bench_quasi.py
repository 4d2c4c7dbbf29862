"""Benchmark: the quasi-periodic frequency response of the hunting-tooth reducer against an NI sweep.

The reducer (models/two_stage_hunting.toml, stage 1 23/67, stage 2 19/71: base frequencies
(1, 19/67) Lambda) over its first resonances: the branch of tori by harmonic balance on a box
H x H with the Lyapunov exponents of every point (``torus_branch``, default stability options),
against an integration sweep of the same Lambda points, in one run.

The NI sweep is posed as its best user would: the points in the branch's order, each started from
the previous point's final state (its time rescaled so that every excitation phase carries over,
t0' = t_end Lambda_old / Lambda_new), CVODES (rtol 1e-8, atol 1e-10, Adams: ``simulate``'s
defaults) in chunks of ``--chunk`` mesh periods sampled 32 times a period, the first half of
what was integrated at a point discarded as transient, and the r.m.s. and mean of the second
half taken as weighted Birkhoff averages (much faster than plain averages on a torus).  A
point stops at the first chunk where both agree with the torus to ``--accuracy`` (1e-3,
relative, every coordinate): the NI is given the record length it needs, known in advance, which
no user has, so its time is a lower bound.  It is run only at the points where the torus is
stable (an unstable torus is not what integration finds).  The torus's own accuracy against
long integration is checked at ``--verify`` points (``torus_accuracy``: 2000 mesh periods
from the torus's state), so both sides reach the same accuracy.

    python benchmarks/bench_quasi.py [--start 0.4 --stop 1.5 --order 8 --verify 3]

Every time is one run (the branch takes minutes), wall clock and CPU (both sides run on one thread:
on a shared machine the CPU ratio is the fairer); the builds are warmed up first.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import math
import platform
import time
from pathlib import Path

import casadi as ca
import numpy as np

import gear_casadi
from gear_casadi import load_model
from gear_casadi.periodic.quasi import HarmonicSet, solve_torus, torus_branch
from gear_casadi.periodic.quasi.accuracy import birkhoff_mean, torus_accuracy

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = 32


def integrator(system, chunk: int, rtol: float = 1e-8, atol: float = 1e-10):
    """CVODES over ``chunk`` mesh periods from any start time: p = [Lambda; theta; t0]; outputs at every sample."""
    n, m = system.n_state, system.theta.size
    x = ca.SX.sym("x", n)
    tau = ca.SX.sym("tau")
    lam, th, t0 = ca.SX.sym("lam"), ca.SX.sym("theta", m), ca.SX.sym("t0")
    T = 2 * math.pi / lam
    ode = T * system.rhs(x, t0 + T * tau, lam, th)
    grid = list(np.arange(1, chunk * SAMPLES + 1) / SAMPLES)
    return ca.integrator("bench_flow", "cvodes", {"x": x, "t": tau, "p": ca.vertcat(lam, th, t0), "ode": ode},
                         0.0, grid, {"abstol": atol, "reltol": rtol, "max_num_steps": 100000})


def ni_sweep(system, lams, references, *, chunk: int, accuracy: float, x0, max_periods: int = 4000):
    """(seconds, CPU seconds, per point [(periods, rms error, mean error)]) of the NI sweep (see the module doc).

    A point stops at ``max_periods`` mesh periods if it has not met ``accuracy`` by then (the torus's
    own error is of that order at the strongest contact loss): the caller reports those points."""
    F = integrator(system, chunk)
    N = system.n_dof
    theta = np.asarray(system.theta, float)
    x, t_end, lam_old = np.asarray(x0, float), 0.0, lams[0]
    out = []
    started, cpu = time.perf_counter(), time.process_time()
    for lam, (rms_ref, mean_ref) in zip(lams, references):
        t = t_end * lam_old / lam                  # the same excitation phases at the new frequency
        blocks, periods = [], 0
        while True:
            xs = np.asarray(F(x0=x, p=np.r_[lam, theta, t])["xf"])
            blocks.append(xs[:N].T)
            x = xs[:, -1]
            t += chunk * 2 * math.pi / lam
            periods += chunk
            if len(blocks) >= 2:
                rec = np.concatenate(blocks[len(blocks) // 2:])
                mean = birkhoff_mean(rec)
                rms = np.sqrt(2 * birkhoff_mean((rec - mean) ** 2))
                er = float(np.max(np.abs(rms - rms_ref) / rms_ref))
                em = float(np.max(np.abs(mean - mean_ref) / np.maximum(np.abs(mean_ref), rms_ref)))
                if (er < accuracy and em < accuracy) or periods >= max_periods:
                    break
        out.append((periods, er, em))
        t_end, lam_old = t, lam
    return time.perf_counter() - started, time.process_time() - cpu, out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(ROOT / "models" / "two_stage_hunting.toml"),
                    help="a model file with two base frequencies (default the shipped hunting-tooth reducer)")
    ap.add_argument("--start", type=float, default=0.4)
    ap.add_argument("--stop", type=float, default=1.5)
    ap.add_argument("--order", type=int, default=8, help="the box H x H of the torus")
    ap.add_argument("--accuracy", type=float, default=1e-3)
    ap.add_argument("--chunk", type=int, default=10, help="mesh periods per NI chunk")
    ap.add_argument("--verify", type=int, default=3, help="branch points checked against long integration")
    args = ap.parse_args(argv)

    print(f"bench_quasi: {time.strftime('%Y-%m-%d %H:%M')}, {platform.platform()}, {platform.processor() or '?'}, "
          f"{os.cpu_count()} cpus, gear_casadi {gear_casadi.__version__}, casadi {ca.__version__}, "
          f"numpy {np.__version__}")
    system = load_model(args.model).system()
    hset = HarmonicSet.box(args.order, args.order)
    # warm-up: the builds (CasADi functions of the balance, the integrator)
    solve_torus(system, args.start, harmonic_set=hset)
    integrator(system, args.chunk)

    t0, c0 = time.perf_counter(), time.process_time()
    branch = torus_branch(system, start=args.start, stop=args.stop, harmonic_set=hset)
    t_hb, c_hb = time.perf_counter() - t0, time.process_time() - c0
    stable = np.array([s is not False for s in branch.stable])  # stable, or neutral within its error
    print(f"HB: {len(branch)} tori on the box {args.order} x {args.order} (grid {branch.grid}), Lambda "
          f"{args.start} -> {args.stop}, end {branch.end}, {len(branch.folds())} folds, "
          f"{len(branch.stability_changes())} stability changes, {int(sum(s is True for s in branch.stable))} stable and {int(sum(s is None for s in branch.stable))} neutral points: {t_hb:.1f} s "
          f"(stability at every point)")

    idx = np.flatnonzero(stable)
    lams = [float(branch.mesh_frequency[i]) for i in idx]
    refs = [(branch.rms[i], branch.mean[i]) for i in idx]
    p, v = branch.torus(int(idx[0])).state_at(0.0, 0.0)
    x0 = np.r_[p.ravel(), v.ravel()] * (1 + 1e-2)  # the sweep's first start: near the first torus, not on it
    t_ni, c_ni, per = ni_sweep(system, lams, refs, chunk=args.chunk, accuracy=args.accuracy, x0=x0)
    periods = np.array([q[0] for q in per])
    worst = max(max(q[1], q[2]) for q in per)
    short = [f"{lam:.4f}" for lam, q in zip(lams, per) if max(q[1], q[2]) >= args.accuracy]
    print(f"NI: {len(lams)} points (the tori not unstable), {periods.sum()} mesh periods in all (per point: median "
          f"{int(np.median(periods))}, max {periods.max()} at Lambda {lams[int(np.argmax(periods))]:.4f}), "
          f"worst difference from the tori {worst:.2g}: {t_ni:.1f} s (CPU {c_ni:.1f} s)"
          + (f"; {len(short)} points stopped at 4000 mesh periods short of {args.accuracy:g}: {', '.join(short)}"
             if short else ""))
    share = t_hb * len(lams) / len(branch)
    print(f"ratio NI / HB: {t_ni / t_hb:.2f} (whole branch; CPU {c_ni / c_hb:.2f}); {t_ni / share:.2f} per point "
          f"(HB {t_hb / len(branch):.2f} s/point, NI {t_ni / len(lams):.2f} s/point)")

    if args.verify:
        acc = torus_accuracy(system, branch, points=args.verify, periods=2000, transient=200)
        for q in acc.points:
            print(f"  torus at Lambda {q.mesh_frequency:.4f} against 2000 mesh periods: r.m.s. {q.rms_error:.2g}, "
                  f"mean {q.mean_error:.2g}; exponent {q.exponent:.3g} (NI {q.ni_lyapunov:.3g}), NI: {q.motion}")
        print(f"HB accuracy against long integration: r.m.s. {acc.rms_error:.2g}, mean {acc.mean_error:.2g}")


if __name__ == "__main__":
    main()
