"""Stability chart in (Lambda, kappa): two-parameter continuation against a grid of one-parameter runs.

Run:  python benchmarks/bench_charts.py [--values K] [--quick]

The chart of the baseline's 1T motion with every period-doubling tongue for
kappa_2 = 0 ... 0.5 (the stiffness amplitude of both meshes) is computed two ways:

* "chart": :func:`gear_casadi.charts.stability_chart` -- the period-doublings of
  the 1T branch at kappa = 0.5, each continued in (Lambda, kappa) by the minimally augmented
  system (shooting checks and criticality off, so that both ways compute the same thing:
  the boundaries);
* "brute": :func:`gear_casadi.frequency_response` at K values of kappa (default 51, a step
  of 0.01), the period-doublings it locates (to |Delta Lambda| <= 1e-4, Floquet multipliers of
  every point) joined value by value into boundaries.

Printed: both times and their ratio (brute / chart, > 1: the chart is faster); the tips of
the tongues each way (the grid can only bracket a tip between two of its values); and the
distance between the two sets of boundaries at every grid value -- the chart curve is solved
exactly at each grid value (:func:`~gear_casadi.periodic.codim2.curve_crossings`) and
compared with the nearest point the grid located, separately for orbits that keep contact
(where both should agree to the grid's locate tolerance) and for orbits with contact loss
(where the two criteria differ by the harmonic-balance truncation: the grid locates sign
changes of the continuous-time Floquet multipliers along the series, the chart zeros of the
harmonic-balance test matrix).
"""

from __future__ import annotations

import os

# before numpy: the solvers run single-threaded BLAS, as the gear-casadi command sets it (README#performance)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import platform
import time
from pathlib import Path

import numpy as np

import gear_casadi as gc
from gear_casadi import charts
from gear_casadi.periodic import codim2
from gear_casadi.model.overrides import apply_overrides

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
BOX = (0.5, 4.5)


def brute(model, values):
    """Period-doublings of the 1T branch at every value: {kappa: [Lambda, ...]}."""
    out = {}
    for k in values:
        system = apply_overrides(model, {"stiffness_amplitude": float(k)})
        seeds = charts.chart_seeds(system, kinds=("period-doubling",), mesh_frequency_range=BOX)
        out[float(k)] = sorted(p.mesh_frequency for p in seeds)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--values", type=int, default=51, help="kappa values of the brute grid (default 51)")
    ap.add_argument("--quick", action="store_true", help="a coarse grid of 11 values")
    args = ap.parse_args()
    n_values = 11 if args.quick else args.values
    model = gc.load_model(MODEL)
    version = getattr(gc, "__version__", "")
    print(f"{platform.platform()}, {os.cpu_count()} CPUs, gear_casadi {version}")
    # warm-up: the CasADi graphs (HB, 2T, test matrices) are built once per structure
    charts.stability_chart(model, "stiffness_amplitude", start_value=0.5, stop_value=0.45,
                           kinds=("period-doubling",), options=codim2.CurveOptions(check=False, criticality=0,
                                                                                   max_points=3))
    opts = codim2.CurveOptions(check=False, criticality=0)
    t0 = time.perf_counter()
    curves, seeds = charts.stability_chart(model, "stiffness_amplitude", start_value=0.5, stop_value=0.0,
                                           kinds=("period-doubling",), mesh_frequency_range=BOX, options=opts)
    t_chart = time.perf_counter() - t0
    values = np.linspace(0.0, 0.5, n_values)
    t0 = time.perf_counter()
    grid = brute(model, values)
    t_brute = time.perf_counter() - t0

    print(f"chart: {len(curves)} curves, {sum(len(c) for c in curves)} points, {t_chart:.2f} s")
    print(f"brute: {n_values} frequency responses, {sum(len(v) for v in grid.values())} period-doublings, "
          f"{t_brute:.2f} s")
    print(f"time ratio brute / chart = {t_brute / t_chart:.1f}")

    print("\ntongue tips (minimum kappa of each tongue)")
    for c in curves:
        for q in c.points_of_kind("tip"):
            near = [k for k, v in grid.items() if k >= q.value
                    and any(abs(x - q.mesh_frequency) < 0.05 for x in v)]
            below = max((k for k in values if k < q.value), default=float("nan"))
            print(f"  chart: Lambda = {q.mesh_frequency:.6f}, kappa = {q.value:.6f};  grid: lowest value with "
                  f"a period-doubling within 0.05 of it = {min(near) if near else float('nan'):.3f}, the value "
                  f"below the tip = {below:.3f}")

    print("\nboundaries: chart solved at each grid value vs. the grid's located period-doublings")
    pmap = codim2.ParameterMap(model, "stiffness_amplitude")
    err = {False: [], True: []}
    missed = {False: 0, True: 0}
    matched = set()
    for k in values[1:]:
        found = grid.get(float(k), [])
        for c in curves:
            for lam in codim2.curve_crossings(c, float(k), model, parameter_map=pmap):
                i = int(np.argmin(np.abs(c.values - k) / 0.5 + np.abs(c.mesh_frequency - lam)))
                loss = bool(c.contact_loss[i]) if c.contact_loss is not None else False
                d = min((abs(lam - x) for x in found), default=np.inf)
                if d < 0.02:
                    err[loss].append(d)
                    matched.add((float(k), min(found, key=lambda x: abs(lam - x))))
                else:
                    missed[loss] += 1
    for loss in (False, True):
        what = "with contact loss" if loss else "keeping contact"
        e = err[loss]
        if e:
            print(f"  {what:18s}: {len(e)} boundaries found both ways, median |dLambda| = {np.median(e):.1e}, "
                  f"max = {max(e):.1e}; {missed[loss]} the grid missed (a tongue narrower than its step)")
    extra = sum(len(v) for v in grid.values()) - len(matched)
    print(f"  {extra} period-doublings of the grid not on a chart curve")
    print(f"\nsummary: chart {t_chart:.2f} s, brute {t_brute:.2f} s ({n_values} values), ratio {t_brute / t_chart:.1f}")


if __name__ == "__main__":
    main()
