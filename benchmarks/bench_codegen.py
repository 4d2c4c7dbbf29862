"""Compiled C versus CasADi's virtual machine for the harmonic-balance functions.

For each R: the time to generate and compile (the full four-function export
and the solver's two-function library, each into a fresh directory), the
library size, then

* residual + Jacobian evaluations through ``HarmonicBalanceFunctions.evaluate``
  (what Newton and continuation call), in-memory MX graph vs compiled;
* a pseudo-arclength continuation of the 1T branch (stability off, so only
  harmonic-balance work is timed), in-memory vs compiled functions, with the
  branches compared point by point.

Both variants run in the same process, alternating, best of ``--repeat``.

    /tmp/venv/bin/python benchmarks/bench_codegen.py [--harmonics 6,12] [--repeat 3]
"""

from __future__ import annotations

import os

# before numpy: the solvers run single-threaded BLAS, as the gear-casadi command sets it (README#performance)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from gear_casadi import codegen, load_model
from gear_casadi.periodic.compiled import compiled_hb_functions
from gear_casadi.periodic.continuation import ContinuationOptions, continue_branch
from gear_casadi.periodic.harmonic_balance import hb_functions
from gear_casadi.periodic.orbit import solve_orbit

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"


def best_time(fn, repeat: int, number: int) -> float:
    """Best over ``repeat`` runs of the mean time of ``number`` calls."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--harmonics", default="6,12", help="comma-separated R values (default 6,12)")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--evaluations", type=int, default=400, help="calls per evaluation timing")
    parser.add_argument("--bounds", default="0.5,1.6", help="continuation range of Lambda")
    parser.add_argument("--cflags", default="-O2", help="compiler flags, space-separated (default -O2)")
    args = parser.parse_args(argv)
    Rs = [int(r) for r in args.harmonics.split(",")]
    lo, hi = (float(v) for v in args.bounds.split(","))
    cflags = tuple(args.cflags.split())

    model = load_model(MODEL)
    system = model.system()
    theta = system.theta
    opts = ContinuationOptions(cross_check=False)
    print(f"model {model.name}, continuation Lambda {lo}..{hi}, cflags {' '.join(cflags)}, best of {args.repeat}")

    for R in Rs:
        vm = hb_functions(system, harmonics=R, period_multiple=1)
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            result = codegen.generate_code(model, Path(tmp) / "export", harmonics=R)
            t_gen = time.perf_counter() - t0
            t0 = time.perf_counter()
            lib = codegen.build(result, cflags=cflags)
            t_build = time.perf_counter() - t0
            export_size = lib.stat().st_size
            source_size = result.source.stat().st_size

            t0 = time.perf_counter()
            compiled = compiled_hb_functions(system, harmonics=R, period_multiple=1,
                                                     cache_dir=Path(tmp) / "cache", cflags=cflags)
            t_cold = time.perf_counter() - t0
            t0 = time.perf_counter()
            compiled_hb_functions(system, harmonics=R, period_multiple=1, cache_dir=Path(tmp) / "cache",
                                          cflags=cflags)
            t_warm = time.perf_counter() - t0
            hb_lib = next((Path(tmp) / "cache").glob("hb_*.so"))
            hb_size = hb_lib.stat().st_size

            print(f"\nR = {R}, Q = {vm.samples}, {vm.n_unknowns} unknowns")
            print(f"  export (4 functions): generate {t_gen:.3f} s, compile {t_build:.2f} s, "
                  f"source {source_size / 1e3:.0f} kB, library {export_size / 1e3:.0f} kB")
            print(f"  compiled_hb_functions: first call {t_cold:.2f} s (generate + compile + load), "
                  f"cached {t_warm:.3f} s, library {hb_size / 1e3:.0f} kB")

            rng = np.random.default_rng(0)
            u = 0.3 * rng.standard_normal(vm.n_unknowns)
            u[0], u[vm.n_coefficients] = 1.2, 1.1
            ref = vm.evaluate(u, 1.2, theta)
            got = compiled.evaluate(u, 1.2, theta)
            err = max(float(np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)) for a, b in zip(got, ref))
            t_vm = t_c = np.inf
            for _ in range(args.repeat):  # alternate, so drifting machine load hits both alike
                t_vm = min(t_vm, best_time(lambda: vm.evaluate(u, 1.2, theta), 1, args.evaluations))
                t_c = min(t_c, best_time(lambda: compiled.evaluate(u, 1.2, theta), 1, args.evaluations))
            print(f"  residual+Jacobian: VM {t_vm * 1e6:.0f} us, compiled {t_c * 1e6:.0f} us, "
                  f"ratio {t_vm / t_c:.2f}x (max rel. difference {err:.1e})")

            start = solve_orbit(system, lo, harmonics=R, functions=vm)
            times, branches = {"VM": np.inf, "compiled": np.inf}, {}
            for _ in range(args.repeat):
                for label, fns in (("VM", vm), ("compiled", compiled)):
                    t0 = time.perf_counter()
                    br = continue_branch(system, start, bounds=(lo, hi), stability=None, functions=fns,
                                         options=opts)
                    times[label] = min(times[label], time.perf_counter() - t0)
                    branches[label] = br
            a, b = branches["VM"], branches["compiled"]
            same = len(a) == len(b) and np.allclose(a.coefficients, b.coefficients, rtol=1e-8, atol=1e-10)
            print(f"  continuation: {len(a)} points, VM {times['VM']:.2f} s "
                  f"({len(a) / times['VM']:.0f} points/s), compiled {times['compiled']:.2f} s "
                  f"({len(b) / times['compiled']:.0f} points/s), ratio {times['VM'] / times['compiled']:.2f}x, "
                  f"same branch: {same}, success: {a.success}/{b.success}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
