"""Accuracy of harmonic balance against R for orbits with contact loss.

Run:  python examples/hb_accuracy_table.py [--harmonics 6 12 24 48 96]

For each orbit (baseline model) the true periodic orbit is found by a long
simulation from rest refined by shooting; harmonic balance is then solved with
R harmonics from the simulation's Fourier series, and the table prints

* |x_HB - x_shoot|: the largest difference over one period of all states
  (positions and velocities) between the HB series and the orbit shot from the
  series' x(0) (:func:`gear_casadi.stability.shooting.orbit_distance`), and that of the
  positions alone;
* the convergence ratio to the previous R;
* |mu_HB - mu_true|: product-method multipliers of the HB orbit against the
  CVODES multipliers of the shot orbit.

The dead zone makes p''' jump at every contact change, so the Fourier
coefficients decay only like r^-4 and HB converges algebraically (about R^-2 in
the velocities); orbits without contact loss converge exponentially.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path


from gear_casadi import load_model
from gear_casadi.stability.floquet import floquet_multipliers
from gear_casadi.stability.multipliers import multiplier_distance
from gear_casadi.periodic.orbit import solve_orbit
from gear_casadi.ni.integration import simulate
from gear_casadi.stability.shooting import orbit_distance, shoot

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--harmonics", type=int, nargs="+", default=[6, 12, 24, 48, 96])
    args = ap.parse_args(argv)
    system = load_model(MODEL).system()
    orbits = [("1T, mesh 1 loses contact", 0.8, 1), ("2T, mesh 2 loses contact", 3.8, 2)]
    for label, lam, eta in orbits:
        sim = simulate(system, lam, transient=800, periods=16)
        if sim.period_multiple != eta:
            print(f"{label}: the simulation settled on {sim.period_multiple}T, not {eta}T")
            continue
        sh = shoot(system, sim.poincare[-1], lam, period_multiple=eta)
        if not sh.success:
            print(f"{label}: shooting failed: {sh.message}")
            continue
        print(f"{label}, Lambda = {lam}")
        print(f"  {'R':>4s} {'|x_HB - x_shoot|':>17s} {'ratio':>6s} {'positions':>10s} "
              f"{'|mu_HB - mu_true|':>18s} {'HB solve':>9s}")
        prev = None
        for R in args.harmonics:
            t0 = time.perf_counter()
            orb = solve_orbit(system, lam, harmonics=R, period_multiple=eta, initial_coefficients=sim.coefficients)
            t_hb = time.perf_counter() - t0
            if not orb.success:
                print(f"  {R:4d}  HB failed: {orb.message}")
                continue
            d = orbit_distance(system, orb.coefficients, lam, eta)
            mu = floquet_multipliers(system, orb.coefficients, lam, eta)
            ratio = "" if prev is None else f"{prev / d.absolute:6.1f}"
            print(f"  {R:4d} {d.absolute:17.2e} {ratio:>6s} {d.displacement:10.2e} "
                  f"{multiplier_distance(mu.multipliers, sh.multipliers):18.1e} {t_hb * 1e3:7.0f}ms")
            prev = d.absolute
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
