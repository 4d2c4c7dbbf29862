"""Benchmark: gear_casadi side by side with AUTO-07p (bifpy), pyHarm and plain numba RK4 loops.

    python benchmarks/bench_peers.py [--quick] [--only auto,pyharm,numba] [--repeat N]

Every job runs on the paper's baseline model (models/al_shyyab_2005.toml), in one
process and one command, and the script ends with a table of times and ratios
(peer / gear_casadi: > 1 means gear_casadi is faster).  The machine is noisy: only
the ratios of one run mean anything, and every time is the best of ``--repeat``.

Jobs
----
1T branch, Lambda from 4.5 down to 0.5 (the peers' direction; benchmarks/bench_hbm.py
runs the same branch upwards), stability at every point:

* gear_casadi: ``frequency_response(system, start=4.5, stop=0.5, harmonics=12)`` with
  bench_hbm.py's options (default ContinuationOptions: shooting cross-checks of the
  special points), compiled C and CasADi VM, each also without the cross-checks
  (stability at every point and every special point located all the same), and
  compiled without stability (the like-for-like job for pyHarm).
* AUTO-07p through bifpy (``transpile=True``: the model is traced with sympy and
  compiled with gfortran into an AUTO executable, exact Jacobian ``AUTO_JACOBIAN``).
  The forcing is autonomised with the oscillator u' = u + Lambda w - u (u^2 + w^2),
  w' = w - Lambda u - w (u^2 + w^2) (u = sin Lambda t, w = cos Lambda t on its limit
  cycle), so kappa_j = 1 + c_j w + s_j u; the dead zone is smoothed as
  g(p) = p - (sqrt((p + b)^2 + eps^2) - sqrt((p - b)^2 + eps^2)) / 2, eps = 1e-3
  (|g - dead zone| <= eps / 2, -> the dead zone as eps -> 0).  Periodic orbits (IPS=2)
  continued in (Lambda, period) with NTST = 50, NCOL = 4, adaptive mesh, Floquet
  multipliers at every point (IID = 2), folds and period doublings located (ILP = 1,
  ISP = 2).  The AUTO time is the compiled AUTO executable alone, re-run from the
  constants file bifpy wrote; bifpy's end-to-end time (tracing, gfortran, parsing) is
  printed as well.
* pyHarm: its harmonic balance with AFT (R = 12 harmonics, 128 time samples, the exact
  dead zone, kappa(t) on the samples) and its continuation (tangent predictor,
  pseudo-arclength corrector, scipy root solver) with the same step limits as
  gear_casadi (0.02 / 0.15).  pyHarm has no element for W diag(kappa(t)) g(p), so a
  small element (an AFT residual with analytic Jacobian) is registered as a pyHarm
  plugin; mass, damping and the constant force are pyHarm's own substructure and
  GOForcing elements.  pyHarm computes no stability (it flags folds only, where a
  Jacobian determinant changes sign).

Fig. 8 sweep (401 Lambda from 4.0 down to 2.0, 300 transient + 64 recorded periods,
128 RK4 steps per mesh period, each Lambda from the previous final state, 300 extra
periods at the first): two numba RK4 loops with the same arithmetic against
``gear_casadi.ni.sweep.sweep`` without exponents (1 and 2 workers) and with them.  The
first numba loop evaluates kappa_j(t) (its cos and sin) at every RK4 stage; the second
tabulates kappa_j at the 3 S stage times tau_k, tau_k + h/2, tau_k + h of a mesh period
once per Lambda (they repeat every period), as gear_casadi's loop does (the forcing is
constant here).  The two loops give the same numbers; their Poincare samples are checked
against gear_casadi's.

The peers are optional (``pip install 'gear_casadi[bench]'``; AUTO-07p also needs
gfortran); one that is missing is reported and skipped.
"""

from __future__ import annotations

import os

# before numpy: the solvers run single-threaded BLAS, as the gear-casadi command sets it (README#performance)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import datetime
import importlib.metadata
import logging
import math
import platform
import shutil
import subprocess
import tempfile
import time
import traceback
from pathlib import Path

import numpy as np

from gear_casadi import load_model
from gear_casadi.ni.sweep import mesh_frequency_grid, sweep
from gear_casadi import fourier
from gear_casadi.periodic.analysis import frequency_response
from gear_casadi.periodic.continuation import ContinuationOptions
from gear_casadi.periodic.options import HarmonicBalanceOptions
from gear_casadi.periodic.harmonic_balance import hb_functions, residual_norm
from gear_casadi.periodic.orbit import solve_orbit

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "models" / "al_shyyab_2005.toml"

HARMONICS = 12
START, STOP = 4.5, 0.5  # the 1T branch, downwards
LO, HI = min(START, STOP) - 1e-9, max(START, STOP) + 1e-9
AUTO_EPS = 1e-3  # dead-zone smoothing of the AUTO model
AUTO_NTST, AUTO_NCOL, AUTO_DSMAX = 50, 4, 0.05
AUTO_PROBES = (3.0, 1.9)  # AUTO orbits compared with gear_casadi's there (1.9: impacting)
SWEEP_PROBES = (3.8, 3.0, 2.475, 2.3)
PEERS = ("auto", "pyharm", "numba")
INSTALL = {
    "auto": "pip install 'gear_casadi[bench]' and apt-get install gfortran",
    "pyharm": "pip install 'gear_casadi[bench]'",
    "numba": "pip install 'gear_casadi[bench]'",
}
NAMES = {"auto": "AUTO-07p", "pyharm": "pyHarm", "numba": "numba"}


def best_of(fn, repeat):
    """(best time, last result) of ``repeat`` calls of fn()."""
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def version(dist):
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def cpu_name():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def model_arrays(system):
    """W, D, f, b, kappa harmonics (E, K, 2) of the paper's form, checked to be what the peers pose."""
    W = np.array(system.parameter("stiffness_matrix"), dtype=float)
    D = np.array(system.parameter("damping_matrix"), dtype=float)
    f = np.array(system.parameter("force"), dtype=float)
    b = np.array(system.parameter("backlash"), dtype=float)
    kh = np.array(system.parameter("stiffness_harmonics"), dtype=float)
    ratio = np.array(system.parameter("frequency_ratio"), dtype=float)
    if not np.all(ratio == 1.0):
        raise SystemExit(f"bench_peers poses kappa_j(Lambda t) for frequency ratio 1 only, got {ratio}")
    for extra in ("force_harmonics", "transmission_error_harmonics"):
        if np.any(system.parameter(extra)):
            raise SystemExit(f"bench_peers poses a constant force and no transmission error; {extra} is set")
    # Check the peers' form p'' = f - D p' - W diag(kappa) g(p) against the model's right-hand side.
    x, t, lam = np.array([1.3, -0.4, 0.2, -0.1]), 0.7, 1.9
    p, v = x[:2], x[2:]
    kap = 1 + kh[:, :, 0] @ np.cos(np.arange(1, kh.shape[1] + 1) * lam * t) \
        + kh[:, :, 1] @ np.sin(np.arange(1, kh.shape[1] + 1) * lam * t)
    a = f - D @ v - W @ (kap * (p - np.clip(p, -b, b)))
    ref = np.asarray(system.rhs(x, t, lam, system.theta)).ravel()
    assert np.allclose(np.concatenate([v, a]), ref, rtol=1e-13, atol=1e-13), "peer form disagrees with the model"
    return W, D, f, b, kh


def static_state(W, f, b):
    """The static configuration: g(p) = W^-1 f, every mesh in contact."""
    gs = np.linalg.solve(W, f)
    return gs + np.sign(gs) * b


# ---------------------------------------------------------------------------
# gear_casadi: harmonic balance + continuation + Floquet

def gc_branch(system, compiled, cross_check=True, stability="product"):
    fr = frequency_response(system, start=START, stop=STOP, stability=stability,
                            harmonic_balance=HarmonicBalanceOptions(harmonics=HARMONICS, compiled=compiled),
                            continuation=ContinuationOptions(cross_check=cross_check))
    return fr.branches[0]


GC_VARIANTS = (  # label, compiled, shooting cross-checks, stability
    ("compiled C", True, True, "product"),
    ("CasADi VM", False, True, "product"),
    ("compiled C, no cross-checks", True, False, "product"),
    ("CasADi VM, no cross-checks", False, False, "product"),
    ("compiled C, no stability", True, False, None),
)


def run_gear_casadi_hb(system, repeat):
    out = {}
    for label, compiled, cc, stab in GC_VARIANTS:
        gc_branch(system, compiled, cc, stab)  # build / compile / load and warm every cached Function
        t, br = best_of(lambda: gc_branch(system, compiled, cc, stab), repeat)
        out[label] = (t, br)
        what = "stability at every point" if stab else "no stability"
        print(f"  gear_casadi ({label}): {t:.3f} s (best of {repeat}), {len(br)} points, {what}, "
              f"{len(br.special_points)} special points")
    print(f"  VM / compiled: {out['CasADi VM, no cross-checks'][0] / out['compiled C, no cross-checks'][0]:.2f} "
          f"without the cross-checks, {out['CasADi VM'][0] / out['compiled C'][0]:.2f} with them")
    br = out["compiled C"][1]
    for sp in br.special_points:
        print(f"    {sp.kind:16s} Lambda = {sp.mesh_frequency:.4f}  |mu| = {abs(sp.multiplier):.4f}")
    return out


# ---------------------------------------------------------------------------
# AUTO-07p through bifpy

def auto_model(system, eps):
    """func and stpnt of the autonomised, smoothed model (state [p, p', u, w], PAR(1) = Lambda)."""
    W, D, f, b, kh = model_arrays(system)
    N, E = W.shape
    K = kh.shape[1]
    Wl, Dl, fl, bl = W.tolist(), D.tolist(), f.tolist(), b.tolist()
    khl = kh.tolist()
    p0 = static_state(W, f, b).tolist()

    def g(p, bb):
        return p - (((p + bb) ** 2 + eps**2) ** 0.5 - ((p - bb) ** 2 + eps**2) ** 0.5) / 2

    def func(y, par):
        lam = par[0]
        p, v, u, w = y[:N], y[N:2 * N], y[2 * N], y[2 * N + 1]
        # cos(h Lambda t) + i sin(h Lambda t) = (w + i u)^h on the oscillator's cycle
        cs, c, s = [], 1.0, 0.0
        for _ in range(K):
            c, s = c * w - s * u, s * w + c * u
            cs.append((c, s))
        kg = []
        for e in range(E):
            kap = 1.0
            for h in range(K):
                kap = kap + khl[e][h][0] * cs[h][0] + khl[e][h][1] * cs[h][1]
            kg.append(kap * g(p[e], bl[e]))
        acc = []
        for i in range(N):
            a = fl[i]
            for e in range(E):
                a = a - Dl[i][e] * v[e] - Wl[i][e] * kg[e]
            acc.append(a)
        r2 = u * u + w * w
        return list(v) + acc + [u + lam * w - u * r2, w - lam * u - w * r2]

    def stpnt(y, par, s):
        par[0] = START
        par[10] = 2 * math.pi / START  # PAR(11): the period
        for i in range(N):
            y[i] = p0[i]
            y[N + i] = 0.0
        y[2 * N] = math.sin(2 * math.pi * s)
        y[2 * N + 1] = math.cos(2 * math.pi * s)

    return func, stpnt, 2 * N + 2


def auto_settings(ndim, ntst=AUTO_NTST):
    from bifpy import auto

    return dict(ips=auto.IPS_PERIODIC_ORBIT, ndim=ndim, npar=11, nmx=5000, ntst=ntst, ncol=AUTO_NCOL,
                iad=3, ilp=1, isp=2, mxbf=10, iads=1, itmx=9, itnw=7, nwtn=3, jac=1, iid=2,
                ds=-0.01, dsmin=1e-6, dsmax=AUTO_DSMAX, rl0=min(START, STOP), rl1=max(START, STOP),
                a0=-1e300, a1=1e300, epsl=1e-8, epsu=1e-8, epss=1e-6, npr=10**6)


def run_auto(system, gc_branch_ref, repeat, ntst=AUTO_NTST):
    from bifpy import auto

    func, stpnt, ndim = auto_model(system, AUTO_EPS)
    settings = auto_settings(ndim, ntst)
    t0 = time.perf_counter()
    res = auto.run(func, stpnt, settings, icu=[1, auto.PERIOD_INDEX], transpile=True, jac=auto.AUTO_JACOBIAN,
                   uzr={1: list(AUTO_PROBES)}, keep_output=True)
    t_bifpy = time.perf_counter() - t0
    outdir = Path(res.output_directory)
    try:
        ref7 = (outdir / "fort.7").read_text()

        def exe_run():
            with tempfile.TemporaryDirectory(prefix="bench_auto_") as tmp:
                tmp = Path(tmp)
                shutil.copy2(outdir / "model_exe", tmp)
                shutil.copy2(outdir / "fort.2", tmp)
                t = time.perf_counter()
                done = subprocess.run([str(tmp / "model_exe")], cwd=tmp, capture_output=True, text=True)
                dt = time.perf_counter() - t
                if done.returncode != 0:
                    raise RuntimeError(f"AUTO executable failed: {done.stdout[-500:]}{done.stderr[-500:]}")
                if (tmp / "fort.7").read_text().count("\n") != ref7.count("\n"):
                    raise RuntimeError("re-run AUTO executable wrote a different fort.7 than bifpy's run")
                return dt

        t_exe = min(exe_run() for _ in range(repeat))
    finally:
        shutil.rmtree(outdir, ignore_errors=True)

    pts = [p for br in res.branches for p in br.points]
    lam = np.array([p.parameters[0] for p in pts])
    inside = int(np.sum((lam >= LO) & (lam <= HI)))
    with_mu = sum(p.floquet_multipliers is not None for p in pts)
    skip = (auto.PointType.REGULAR, auto.PointType.USER_SPECIFIED_VALUE, auto.PointType.END_POINT)
    special = [p for p in pts if p.point_type not in skip]
    print(f"  AUTO-07p: executable {t_exe:.3f} s (best of {repeat}); bifpy end to end {t_bifpy:.3f} s "
          f"(sympy tracing, gfortran, AUTO, parsing); {len(pts)} points ({inside} in [0.5, 4.5]), "
          f"Floquet multipliers at {with_mu}; {len(special)} special points")
    for p in special:
        mu = sorted(p.floquet_multipliers or (), key=abs)
        print(f"    {p.point_type.name.lower():16s} Lambda = {p.parameters[0]:.4f}  "
              f"multipliers |mu| = {', '.join(f'{abs(m):.3f}' for m in mu)}")
    # The same orbit?  AUTO (eps-smoothed dead zone) against gear_casadi's R = 12 series.
    for p in pts:
        if p.point_type != auto.PointType.USER_SPECIFIED_VALUE:
            continue
        L = p.parameters[0]
        st = np.array([list(s) for s in p.periodic_orbit.state])
        N = (ndim - 2) // 2
        t = np.mod(np.arctan2(st[:, 2 * N], st[:, 2 * N + 1]), 2 * np.pi) / L
        i = int(np.argmin(np.abs(gc_branch_ref.mesh_frequency - L)))
        hb = solve_orbit(system, L, harmonics=HARMONICS, initial_coefficients=gc_branch_ref.orbit(i))
        err = np.max(np.abs(st[:, :N] - fourier.evaluate(hb.coefficients, t, L).T))
        print(f"    orbit at Lambda = {L:.3f}: max |p_AUTO - p_gear_casadi| = {err:.1e} "
              f"(smoothing eps = {AUTO_EPS:g})")
    return t_exe, len(pts), t_bifpy


# ---------------------------------------------------------------------------
# pyHarm

def pyharm_input(system, element_keyword):
    W, D, f, b, kh = model_arrays(system)
    N = W.shape[0]
    connectors = {"mesh": {"type": element_keyword, "connect": "gears", "W": W, "b": b, "kappa_harmonics": kh}}
    for i in range(N):
        connectors[f"force{i}"] = {"type": "GOForcing", "connect": {"gears": [0]}, "dirs": [i],
                                   "ho": 0, "dto": 0, "amp": float(f[i])}
    return {
        "system": {"type": "Base", "nh": HARMONICS, "nti": 128},
        "substructures": {"gears": {"type": "substructure", "ndofs": N,
                                    "matrix": {"M": np.eye(N), "C": D.copy(), "K": np.zeros((N, N))}}},
        "connectors": connectors,
        "analysis": {"frf": {"study": "frf", "puls_inf": min(START, STOP), "puls_sup": max(START, STOP),
                             "sign_ds": -1 if STOP < START else 1, "ds0": 0.02, "ds_min": 1e-6, "ds_max": 0.15,
                             "predictor": "tangent", "corrector": "pseudo_arc_length", "solver": "scipyroot",
                             "stepsizer": "acceptance", "verbose": False}},
    }


def pyharm_element():
    """A pyHarm element for W diag(kappa(t)) g(p) on all coordinates of one substructure (AFT)."""
    from pyHarm.BaseUtilFuncs import pyHarm_plugin
    from pyHarm.Elements.SubstructureMatrixElements.MatrixElement import MatrixElement

    class GearMeshDeadZone(MatrixElement):
        factory_keyword = "bench_gear_mesh_dead_zone"

        def _generateMatrices(self, data):
            self.W = np.asarray(data["W"], dtype=float)
            self.b = np.asarray(data["b"], dtype=float)
            kh = np.asarray(data["kappa_harmonics"], dtype=float)  # (E, K, 2)
            nti = self.D["ft"].shape[1]
            tau = 2 * np.pi * np.arange(nti) / nti  # tau = Lambda t on pyHarm's time samples
            self.kappa = np.ones((nti, kh.shape[0]))
            for h in range(kh.shape[1]):
                c, sn = np.cos((h + 1) * tau)[:, None], np.sin((h + 1) * tau)[:, None]
                self.kappa += kh[:, h, 0] * c + kh[:, h, 1] * sn

        def __flag_update__(self):
            self.flag_nonlinear = True
            self.flag_AFT = True

        def adim(self, lc, wc):
            pass

        def _samples(self, xg):
            # pyHarm orders the unknowns harmonic block by block, coordinates inside
            return self.D["ft"].T @ xg[self.indices].reshape(-1, self.W.shape[0])

        def evalResidual(self, xg, om):
            P = self._samples(xg)
            F = (self.kappa * (P - np.clip(P, -self.b, self.b))) @ self.W.T
            self.R = (self.D["tf"].T @ F).ravel()
            return self.R

        def evalJacobian(self, xg, om):
            P = self._samples(xg)
            dg = (np.abs(P) > self.b) * self.kappa
            ft, tf = self.D["ft"], self.D["tf"]
            N = self.W.shape[0]
            J = np.zeros((ft.shape[0] * N, ft.shape[0] * N))
            for j in range(N):
                B = tf.T @ (dg[:, j:j + 1] * ft.T)
                for i in range(N):
                    J[i::N, j::N] = self.W[i, j] * B
            self.J, self.dJdom = J, np.zeros(J.shape[0])
            return self.J, self.dJdom

    pyHarm_plugin(GearMeshDeadZone)
    return GearMeshDeadZone.factory_keyword


def run_pyharm(system, repeat):
    from pyHarm.Maestro import Maestro

    keyword = pyharm_element()
    W, D, f, b, kh = model_arrays(system)
    x0 = np.zeros((2 * HARMONICS + 1) * W.shape[0])
    x0[: W.shape[0]] = static_state(W, f, b)  # harmonic 0 = the static configuration, as gear_casadi starts

    def once():
        m = Maestro(pyharm_input(system, keyword))
        m.operate(x0=x0.copy())
        return m.nls["frf"].SolList

    logging.disable(logging.CRITICAL)  # pyHarm logs a banner and every step
    try:
        once()  # numba-compiled pyHarm kernels, first calls
        t, sols = best_of(once, repeat)
    finally:
        logging.disable(logging.NOTSET)
    acc = [s for s in sols if s.flag_accepted]
    om = np.array([s.x[-1] for s in acc])
    inside = int(np.sum((om >= LO) & (om <= HI)))
    folds = [s.x[-1] for s in acc if getattr(s, "flag_bifurcation", False)]
    # The same equations?  gear_casadi's residual at every pyHarm solution.
    fns = hb_functions(system, harmonics=HARMONICS)
    N = W.shape[0]
    # pyHarm: harmonic blocks [h0, h1 cos, h1 sin, ...] x coordinates; gear_casadi: coordinate rows [c0, a1, b1, ...]
    worst = max(residual_norm(np.asarray(fns.residual(s.x[:-1].reshape(-1, N).T.ravel(), s.x[-1],
                                                      system.theta)).ravel(), system.forcing_scale) for s in acc)
    print(f"  pyHarm: {t:.3f} s (best of {repeat}), {len(sols)} solves, {len(acc)} accepted points "
          f"({inside} in [0.5, 4.5]), no stability; folds flagged at Lambda = "
          f"{', '.join(f'{x:.3f}' for x in folds) or 'none'}")
    print(f"    gear_casadi's harmonic-balance residual at pyHarm's points: max {worst:.1e} (scaled norm)")
    return t, len(acc)


# ---------------------------------------------------------------------------
# numba RK4 sweep

def numba_kernels():
    import numba

    @numba.njit(cache=False)
    def rhs(x, t, lam, T, W, D, f, b, kh, out, g):
        N, E = W.shape
        for e in range(E):
            k = 1.0
            for h in range(kh.shape[1]):
                wt = (h + 1) * lam * t
                k += kh[e, h, 0] * math.cos(wt) + kh[e, h, 1] * math.sin(wt)
            p = x[e]
            g[e] = k * (p - min(max(p, -b[e]), b[e]))
        for i in range(N):
            a = f[i]
            for e in range(E):
                a -= D[i, e] * x[N + e] + W[i, e] * g[e]
            out[i] = T * x[N + i]
            out[N + i] = T * a

    @numba.njit(cache=False)
    def sweep_rk4(grid, x0, transient, record, S, prerun, W, D, f, b, kh):
        """gear_casadi's fixed-step arithmetic: tau = t / T, S classical RK4 steps of 1/S per mesh period."""
        n = x0.shape[0]
        out = np.empty((grid.shape[0], record, n))
        x = x0.copy()
        k1, k2, k3, k4, y = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        g = np.empty(W.shape[1])
        h = 1.0 / S
        for il in range(grid.shape[0]):
            lam = grid[il]
            T = 2 * np.pi / lam
            total = transient + record + (prerun if il == 0 else 0)
            for per in range(total):
                for k in range(S):
                    tau = k / S
                    rhs(x, tau * T, lam, T, W, D, f, b, kh, k1, g)
                    for j in range(n):
                        y[j] = x[j] + h / 2 * k1[j]
                    rhs(y, (tau + h / 2) * T, lam, T, W, D, f, b, kh, k2, g)
                    for j in range(n):
                        y[j] = x[j] + h / 2 * k2[j]
                    rhs(y, (tau + h / 2) * T, lam, T, W, D, f, b, kh, k3, g)
                    for j in range(n):
                        y[j] = x[j] + h * k3[j]
                    rhs(y, (tau + h) * T, lam, T, W, D, f, b, kh, k4, g)
                    for j in range(n):
                        x[j] = x[j] + h / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j])
                if per >= total - record:
                    out[il, per - (total - record)] = x
        return out

    @numba.njit(cache=False, inline="always")
    def rhs_tab(x, kap, k, st, T, W, D, f, b, out, g):
        N, E = W.shape
        for e in range(E):
            p = x[e]
            g[e] = kap[k, st, e] * (p - min(max(p, -b[e]), b[e]))
        for i in range(N):
            a = f[i]
            for e in range(E):
                a -= D[i, e] * x[N + e] + W[i, e] * g[e]
            out[i] = T * x[N + i]
            out[N + i] = T * a

    @numba.njit(cache=False)
    def sweep_rk4_tab(grid, x0, transient, record, S, prerun, W, D, f, b, kh):
        """The same RK4 loop with kappa(t) tabulated once per Lambda at the 3 S stage times of a mesh period.

        The stage times tau_k, tau_k + h/2 and tau_k + h (tau_k = k/S) repeat every mesh period, so
        an (S, 3, E) table replaces the cos/sin of every stage (3 S evaluations per Lambda instead of 4 S
        per period).
        """
        n = x0.shape[0]
        E = W.shape[1]
        out = np.empty((grid.shape[0], record, n))
        x = x0.copy()
        k1, k2, k3, k4, y = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
        g = np.empty(E)
        kap = np.empty((S, 3, E))
        h = 1.0 / S
        for il in range(grid.shape[0]):
            lam = grid[il]
            T = 2 * np.pi / lam
            for k in range(S):
                tau = k / S
                for st in range(3):
                    t = (tau + st * (h / 2)) * T if st < 2 else (tau + h) * T
                    for e in range(E):
                        c = 1.0
                        for hh in range(kh.shape[1]):
                            wt = (hh + 1) * lam * t
                            c += kh[e, hh, 0] * math.cos(wt) + kh[e, hh, 1] * math.sin(wt)
                        kap[k, st, e] = c
            total = transient + record + (prerun if il == 0 else 0)
            for per in range(total):
                for k in range(S):
                    rhs_tab(x, kap, k, 0, T, W, D, f, b, k1, g)
                    for j in range(n):
                        y[j] = x[j] + h / 2 * k1[j]
                    rhs_tab(y, kap, k, 1, T, W, D, f, b, k2, g)
                    for j in range(n):
                        y[j] = x[j] + h / 2 * k2[j]
                    rhs_tab(y, kap, k, 1, T, W, D, f, b, k3, g)
                    for j in range(n):
                        y[j] = x[j] + h * k3[j]
                    rhs_tab(y, kap, k, 2, T, W, D, f, b, k4, g)
                    for j in range(n):
                        x[j] = x[j] + h / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j])
                if per >= total - record:
                    out[il, per - (total - record)] = x
        return out

    return sweep_rk4, sweep_rk4_tab


NUMBA_LOOPS = ("cos per stage", "tabulated kappa")  # the two numba loops, in numba_kernels' order


def run_numba_sweep(system, repeat, quick):
    stop = 3.0 if quick else 2.0
    grid = mesh_frequency_grid(4.0, stop, -0.005)
    x0 = np.array([1.0, 1.0, 0.0, 0.0])
    W, D, f, b, kh = model_arrays(system)
    W, D, kh = (np.ascontiguousarray(a) for a in (W, D, kh))
    kw = dict(start=4.0, stop=stop, step=-0.005, initial_state=x0, transient=300, record=64, steps_per_period=128)

    t_nb, nbs = {}, {}
    for label, kernel in zip(NUMBA_LOOPS, numba_kernels()):
        t0 = time.perf_counter()
        kernel(grid[:2], x0, 1, 2, 128, 0, W, D, f, b, kh)
        t_jit = time.perf_counter() - t0
        t_nb[label], nbs[label] = best_of(lambda: kernel(grid, x0, 300, 64, 128, 300, W, D, f, b, kh), repeat)
        print(f"  numba ({label}): {len(grid)} Lambda x 364 periods (+300 at the first), states only: "
              f"{t_nb[label]:.2f} s (best of {repeat}; JIT compilation {t_jit:.1f} s not counted)")
    nb = nbs[NUMBA_LOOPS[0]]
    d = np.max(np.abs(nbs[NUMBA_LOOPS[1]] - nb), axis=(1, 2))
    print(f"    the two numba loops: {int(np.sum(d <= 1e-8))} of {len(d)} Lambda agree to 1e-8 (max {d.max():.0e})")

    sweep(system, **{**kw, "stop": 4.0 - 0.005}, lyapunov=True)  # load the compiled integrator, warm
    gc = {}
    for label, ly, workers in (("1 worker, no exponents", False, 1), ("2 workers, no exponents", False, 2),
                               ("1 worker, with Lyapunov exponents", True, 1)):
        t, res = best_of(lambda: sweep(system, **kw, lyapunov=ly, workers=workers), repeat)
        gc[label] = (t, res)
        print(f"  gear_casadi sweep ({label}): {t:.2f} s (best of {repeat}); numba / gear_casadi: "
              + ", ".join(f"{t_nb[k] / t:.2f} ({k})" for k in NUMBA_LOOPS))

    res = gc["1 worker, no exponents"][1]
    for lam in SWEEP_PROBES:
        if lam < stop:
            continue
        i = res.at(lam)
        m = res.period_multiple[i]
        print(f"    Lambda = {res.mesh_frequency[i]:.3f} ({'aperiodic' if np.isnan(m) else f'{int(m)}T'}): "
              f"max |numba - gear_casadi| over the 64 Poincare samples = {np.max(np.abs(nb[i] - res.poincare[i])):.1e}")
    d = np.max(np.abs(nb - res.poincare), axis=(1, 2))
    far = np.where(d > 1e-8)[0]
    aper = far[np.isnan(res.period_multiple[far])]
    per = far[~np.isnan(res.period_multiple[far])]
    msg = (f"    over the sweep: {len(d) - len(far)} of {len(d)} Lambda agree to 1e-8 (best {d.min():.0e}); "
           f"{len(aper)} aperiodic ones do not (chaotic: round-off differences grow)")
    if len(per):
        msg += ("; periodic ones that do not: " + ", ".join(
            f"{grid[i]:.3f} ({int(res.period_multiple[i])}T, {d[i]:.0e})" for i in per[:6])
            + (" ..." if len(per) > 6 else "") + " (downstream of chaotic steps: a different point of the attractor"
            " or another coexisting attractor)")
    print(msg)
    return t_nb, gc, len(grid)


# ---------------------------------------------------------------------------

def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="one repeat, sweep 4.0 -> 3.0 only")
    ap.add_argument("--only", default=",".join(PEERS), help="comma list of peers: auto,pyharm,numba")
    ap.add_argument("--repeat", type=int, default=None, help="best of N (default 3, 1 with --quick)")
    ap.add_argument("--auto-ntst", type=int, default=AUTO_NTST, help=f"AUTO mesh intervals (default {AUTO_NTST})")
    args = ap.parse_args(argv)
    only = [s.strip().lower() for s in args.only.split(",") if s.strip()]
    bad = [s for s in only if s not in PEERS]
    if bad:
        ap.error(f"--only: unknown peer(s) {', '.join(bad)}; choose from {', '.join(PEERS)}")
    repeat = args.repeat or (1 if args.quick else 3)
    sweep_repeat = args.repeat or (1 if args.quick else 2)

    print(f"bench_peers: {datetime.datetime.now().astimezone().isoformat(timespec='seconds')}")
    print(f"machine: {platform.platform()}, {cpu_name()}, os.cpu_count() = {os.cpu_count()}, "
          f"Python {platform.python_version()}")
    vers = {"gear_casadi": version("gear_casadi"), "casadi": version("casadi"), "numpy": version("numpy"),
            "bifpy": version("bifpy"), "pyHarm-os": version("pyHarm-os"), "numba": version("numba")}
    print("versions: " + ", ".join(f"{k} {v or '-'}" for k, v in vers.items())
          + f"; gfortran {'found' if shutil.which('gfortran') else 'not found'}")
    system = load_model(MODEL).system()

    available = {
        "auto": vers["bifpy"] is not None and shutil.which("gfortran") is not None,
        "pyharm": vers["pyHarm-os"] is not None,
        "numba": vers["numba"] is not None,
    }
    rows, skipped = [], []
    why = {"auto": "bifpy missing" if vers["bifpy"] is None else "gfortran not on PATH",
           "pyharm": "pyHarm-os missing", "numba": "numba missing"}
    for peer in only:
        if not available[peer]:
            msg = f"{NAMES[peer]}: not installed ({INSTALL[peer]}; {why[peer]}) - skipped"
            print(msg)
            skipped.append(msg)

    hb = None
    if any(available[p] for p in only if p in ("auto", "pyharm")):
        print(f"\n1T branch, Lambda {START} -> {STOP}, R = {HARMONICS} (gear_casadi, as benchmarks/bench_hbm.py)")
        hb = run_gear_casadi_hb(system, repeat)

    def gc_rows(job, t_peer, n_peer, peer, stability):
        for label, (t, br) in hb.items():
            if (br.stable is not None) == stability:
                rows.append((f"{job}: gc {label}", t, len(br), peer, t_peer, n_peer))

    for peer in only:
        if not available[peer]:
            continue
        try:
            if peer == "auto":
                print(f"\nAUTO-07p (bifpy, transpiled): NTST = {args.auto_ntst}, NCOL = {AUTO_NCOL}, "
                      f"DSMAX = {AUTO_DSMAX}, eps = {AUTO_EPS:g}")
                t, n, t_bifpy = run_auto(system, hb["compiled C"][1], repeat, args.auto_ntst)
                gc_rows("1T branch + Floquet", t, n, "AUTO-07p executable", True)
                rows.append(("1T branch + Floquet: gc compiled C", hb["compiled C"][0], len(hb["compiled C"][1]),
                             "AUTO-07p via bifpy, end to end", t_bifpy, n))
            elif peer == "pyharm":
                print("\npyHarm (HB + AFT, R = 12, 128 samples, continuation; no stability)")
                t, n = run_pyharm(system, repeat)
                gc_rows("1T branch + Floquet", t, n, "pyHarm (no stability)", True)
                gc_rows("1T branch, no stability", t, n, "pyHarm", False)
            elif peer == "numba":
                print("\nFig. 8 sweep: numba RK4 loops vs gear_casadi.ni.sweep.sweep")
                t_nb, gc, n = run_numba_sweep(system, sweep_repeat, args.quick)
                for loop in NUMBA_LOOPS:
                    for label, (t, _) in gc.items():
                        rows.append((f"Fig. 8 sweep ({n} Lambda): gc {label}", t, n, f"numba RK4, {loop}",
                                     t_nb[loop], n))
        except Exception as exc:  # a broken peer must not stop the others
            traceback.print_exc()
            msg = f"{NAMES[peer]}: failed ({type(exc).__name__}: {exc})"
            print(msg)
            skipped.append(msg)

    print(f"\nSummary ({datetime.date.today().isoformat()}, {platform.node()}, {platform.machine()}, "
          f"{cpu_name()}, os.cpu_count() = {os.cpu_count()}); ratio = peer / gear_casadi, > 1: gear_casadi faster")
    w = max([len(r[0]) for r in rows] + [10])
    wp = max([len(r[3]) for r in rows] + [4])
    print(f"{'job: gear_casadi variant':{w}s}  {'gc time':>8s}  {'peer':{wp}s}  {'peer time':>9s}  {'ratio':>6s}  "
          f"{'points gc/peer':>14s}  {'ratio per point':>15s}")
    if not rows:
        print("(no peer ran)")
    for job, tg, ng, peer, tp, npeer in rows:
        print(f"{job:{w}s}  {tg:7.3f}s  {peer:{wp}s}  {tp:8.3f}s  {tp / tg:6.2f}  {f'{ng}/{npeer}':>14s}  "
              f"{(tp / npeer) / (tg / ng):15.2f}")
    for msg in skipped:
        print(msg)


if __name__ == "__main__":
    main()
