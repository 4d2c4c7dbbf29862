"""The torus born where the baseline's 4T motion loses stability, by harmonic balance and by integration.

The baseline (models/al_shyyab_2005.toml) has a 4T branch that loses stability at Lambda ~ 2.4008
by a Neimark-Sacker bifurcation: a pair of Floquet multipliers leaves the unit circle at
exp(+-i alpha).  Below it integration settles on a quasi-periodic motion whose stroboscopic
section (the states once a mesh period) lies on four closed curves visited in turn.

1. ``frequency_response(..., switch=True, max_period_multiple=4)`` traces the 1T, 2T and 4T
   branches and locates the Neimark-Sacker point of the 4T branch.
2. ``tori_from_neimark_sacker`` continues the branch of tori born there (w1 = Lambda / 4, the 4T
   orbit's frequency; w2 unknown, started from alpha w1 / 2 pi; box |k1| <= 48 (all the orbit's harmonics), |k2| <= 4) downwards,
   with the torus's Lyapunov exponents at every point.
3. Integration (CVODES) at Lambda = 2.39 and 2.37, started on the HB torus: the section against
   the torus's four invariant curves theta1 = 2 pi j / 4 (j = 0..3), theta2 over the circle; the
   second frequency of the torus against the rotation number of the integrated section.

    python examples/baseline_torus.py [--fast] [--out DIR] [--json FILE] [--cache FILE]

Writes DIR/baseline_torus.png (default docs/gallery): (a) r.m.s. of p1 near the Neimark-Sacker
point, the 4T branch (stable solid, unstable dashed) and the torus branch, NI squares; (b), (c) the
sections at 2.39 and 2.37 with the HB curves; (d) the spectrum of p1 at 2.39, HB stems and the
lines fitted to the integration.  Prints the numbers (the docs quote them).  --fast: the torus
branch down to 2.385 only, without stability, and a shorter integration at 2.39 alone (the tests).

Measured (the gallery image; docs/quasi_periodic.md): 24 tori from Lambda = 2.4018 down to 2.3 on the
box 48 x 4, r.m.s. of p1 within 1e-4 of integration at 2.39 and 2.37, the second frequency within 4e-3
and 2e-3, the HB invariant curves on the integrated section.
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import gear_casadi as gc  # noqa: E402
from gear_casadi.periodic.quasi import torus_at as exact_torus  # noqa: E402
from gear_casadi.plotting import (  # noqa: E402
    plot_frequency_response, plot_torus_response, plot_torus_section, plot_torus_spectrum,
)

ROOT = Path(__file__).resolve().parents[1]
NI_VALUES = (2.39, 2.37)
HSET = (48, 4)


def torus_at(system, branch, lam):
    """The torus of the branch at exactly lam (``gear_casadi.periodic.quasi.torus_at``) and the nearest point."""
    i = int(np.argmin(np.abs(branch.mesh_frequency - lam)))
    return exact_torus(system, branch, float(lam)), i


class _Cache:
    """Results kept in a pickle between runs (none without a file)."""

    def __init__(self, path):
        self.path = Path(path) if path else None
        self.data = {}
        if self.path is not None and self.path.exists():
            with open(self.path, "rb") as fh:
                self.data = pickle.load(fh)

    def get(self, key, compute):
        if key not in self.data:
            self.data[key] = compute()
            if self.path is not None:
                with open(self.path, "wb") as fh:
                    pickle.dump(self.data, fh)
        return self.data[key]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="short integrations, no torus stability (the tests)")
    ap.add_argument("--out", default=str(ROOT / "docs" / "gallery"), help="directory of the PNG (default docs/gallery)")
    ap.add_argument("--json", metavar="FILE", help="also write the numbers printed to FILE")
    ap.add_argument("--cache", metavar="FILE", help="keep the computed branches and integrations in FILE (a pickle) "
                    "and reuse them on the next run (to redraw the figure)")
    args = ap.parse_args(argv)
    cache = _Cache(args.cache)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    model = gc.load_model(ROOT / "models" / "al_shyyab_2005.toml")
    system = model.system()

    t0 = time.perf_counter()
    fr = cache.get("periodic", lambda: gc.frequency_response(system, start=0.5, stop=4.5, harmonics=12, switch=True,
                                                             max_period_multiple=4))
    t_periodic = time.perf_counter() - t0
    four = [b for b in fr.branches if b.period_multiple == 4]
    ns = min((p for b in four for p in b.neimark_sackers()), key=lambda p: abs(p.mesh_frequency - 2.4))
    print(f"periodic branches {[f'{b.period_multiple}T' for b in fr.branches]} in {t_periodic:.1f} s; "
          f"Neimark-Sacker point of the 4T at Lambda = {ns.mesh_frequency:.5f}, multiplier "
          f"|mu| = {abs(ns.multiplier):.5f}, angle {np.angle(ns.multiplier):.5f} rad")

    t0 = time.perf_counter()
    tori = cache.get("tori", lambda: gc.tori_from_neimark_sacker(
        system, ns, start=2.385 if args.fast else 2.3, stop=2.41, harmonic_set=gc.HarmonicSet.box(*HSET),
        stability=None if args.fast else "lyapunov"))
    t_tori = tori.elapsed
    lam = tori.mesh_frequency
    ratio = tori.base_frequencies[:, 1] / tori.base_frequencies[:, 0]
    print(f"torus branch (box {HSET}, grid {tori.grid}): {len(tori)} points, Lambda {lam.max():.4f} -> "
          f"{lam.min():.4f}, w2/w1 {ratio[np.argmax(lam)]:.4f} -> {ratio[np.argmin(lam)]:.4f}; end {tori.end}: "
          f"{tori.message}; {t_tori:.1f} s ({t_tori / max(len(tori), 1):.2f} s per point)")
    if tori.stable is not None:
        known = [s for s in tori.stable if s is not None]
        print(f"  stable at {sum(bool(s) for s in known)} of {len(tori)} points, unstable at "
              f"{sum(not s for s in known)}; largest exponent from {np.nanmin(tori.lyapunov_exponents[:, -1]):.2e} "
              f"to {np.nanmax(tori.lyapunov_exponents[:, -1]):.2e}")
    for p in tori.special_points:
        print(f"  {p.kind} at Lambda = {p.mesh_frequency:.5f}")

    transient, periods = (400, 400) if args.fast else (2000, 2000)
    rows = []
    for value in NI_VALUES[:1] if args.fast else NI_VALUES:
        torus, i = torus_at(system, tori, value)
        p, v = torus.state_at(0.0, 0.0)
        t0 = time.perf_counter()
        r = cache.get(f"ni {value}", lambda: gc.simulate(system, value, initial_state=np.r_[p, v], transient=transient,
                                                          periods=periods, section_periods=512 if args.fast else 1024))
        t_ni = time.perf_counter() - t0
        w1, w2 = torus.base_frequencies
        f2_hb = w2 / value  # multiples of Lambda
        f2_ni = r.base_frequencies[-1] if r.motion == "quasi-periodic" else float("nan")
        # the section rotates by 4 w2 P / 2 pi per 4 mesh periods; NI's number in [0, 1) of either orientation
        rho_hb = (4 * f2_hb) % 1.0
        rho_ni = r.rotation_number
        rho_diff = min(abs(rho_hb - rho_ni), abs(1 - rho_hb - rho_ni)) if np.isfinite(rho_ni) else float("nan")
        rms_hb = float(torus.rms[0])
        row = {"mesh_frequency": value, "motion": r.motion, "curves": r.section_curves,
               "second_frequency_hb": f2_hb, "second_frequency_ni": float(f2_ni),
               "second_frequency_hb_mod_quarter": f2_hb % 0.25,
               "second_frequency_ni_mod_quarter": float(f2_ni) % 0.25 if np.isfinite(f2_ni) else float("nan"),
               "rotation_number_hb": rho_hb, "rotation_number_ni": float(rho_ni),
               "rotation_number_difference": float(rho_diff), "rotation_error_ni": float(r.rotation_error),
               "lyapunov_ni": float(r.lyapunov), "lyapunov_error_ni": float(r.lyapunov_error),
               "rms_p1_hb": rms_hb, "rms_p1_ni": float(r.rms[0]), "residual_hb": float(torus.residual_norm),
               "seconds_ni": t_ni}
        if tori.stable is not None and tori.stable[i] is not None:
            row["stable_hb"] = bool(tori.stable[i])
        rows.append((row, torus, r))
        print(f"Lambda = {value}: NI {r.motion} ({r.section_curves} curves, {t_ni:.0f} s), largest Lyapunov "
              f"exponent {r.lyapunov:.2e} +- {r.lyapunov_error:.1e}")
        print(f"  second frequency / Lambda: HB {f2_hb:.6f} (mod 1/4: {f2_hb % 0.25:.6f}), NI {f2_ni:.6f} "
              f"(mod 1/4: {row['second_frequency_ni_mod_quarter']:.6f})")
        print(f"  rotation number of the section (per 4 mesh periods): HB {rho_hb:.6f}, NI {rho_ni:.6f} "
              f"+- {r.rotation_error:.1e}: difference {rho_diff:.1e}")
        print(f"  r.m.s. of p1 (Eq. 14a): HB {rms_hb:.5f}, NI {r.rms[0]:.5f} "
              f"(relative {abs(rms_hb - r.rms[0]) / r.rms[0]:.1e})")

    # ---- figure
    fig, axes = plt.subplots(2, 2, figsize=(12, 9.5))
    ax = axes[0, 0]
    shown = [b for b in fr.branches if b.period_multiple == 4 and np.any(
        (b.mesh_frequency > 2.3) & (b.mesh_frequency < 2.45))]
    plot_frequency_response(shown, ax=ax, legend=False)
    plot_torus_response(tori, ax=ax, legend=False,
                        ni_points=[(row["mesh_frequency"], row["rms_p1_ni"]) for row, _, _ in rows])
    ax.set_xlim(2.33, 2.43)
    window = [y for b in shown for x, y in zip(b.mesh_frequency, b.rms[:, 0]) if 2.33 <= x <= 2.43]
    window += list(tori.rms[:, 0])
    ax.set_ylim(0.97 * min(window), 1.03 * max(window))
    ax.legend(fontsize=8, loc="best")
    ax.set_title(f"(a) the 4T branch and the tori born at its Neimark-Sacker point (Λ = {ns.mesh_frequency:.4f})",
                 loc="left", fontsize=9)
    names = list(system.state_names)
    for ax, (row, torus, r) in zip((axes[0, 1], axes[1, 0]), rows):
        plot_torus_section(torus, mesh_frequency=row["mesh_frequency"], excitation_period=r.excitation_period,
                           ni_section=r.section, state=(0, system.n_dof), state_names=names, ax=ax)
        # the four curves are small against their distances: one of them enlarged
        one = r.section[0::4]
        lo, hi = one.min(axis=0), one.max(axis=0)
        pad = 0.15 * (hi - lo)
        zoom = ax.inset_axes([0.28, 0.3, 0.44, 0.42])
        plot_torus_section(torus, mesh_frequency=row["mesh_frequency"], excitation_period=r.excitation_period,
                           ni_section=r.section, state=(0, system.n_dof), state_names=names, ax=zoom)
        zoom.get_legend().remove()
        zoom.set_xlim(lo[0] - pad[0], hi[0] + pad[0])
        zoom.set_ylim(lo[system.n_dof] - pad[system.n_dof], hi[system.n_dof] + pad[system.n_dof])
        zoom.set_xlabel("")
        zoom.set_ylabel("")
        zoom.tick_params(labelsize=7)
        ax.indicate_inset_zoom(zoom, edgecolor="0.4")
        ax.set_title(f"({'b' if ax is axes[0, 1] else 'c'}) section at Λ = {row['mesh_frequency']}: NI {r.motion}, "
                     f"ρ = {row['rotation_number_ni']:.5f} (HB {row['rotation_number_hb']:.5f})",
                     loc="left", fontsize=9)
    row, torus, r = rows[0]
    plot_torus_spectrum(torus, ax=axes[1, 1], coordinate=0, mesh_frequency=row["mesh_frequency"],
                        ni_spectrum=r.spectrum, labels=10, max_frequency=2.2, floor=1e-5)
    axes[1, 1].set_title(f"(d) spectrum of $p_1$ at Λ = {row['mesh_frequency']}: pairs (k₁, k₂) of "
                         f"ω₁ = Λ/4, ω₂ = {row['second_frequency_hb']:.4f} Λ", loc="left", fontsize=9)
    fig.suptitle(f"{model.name}: the torus below the 4T's Neimark-Sacker point, harmonic balance (box {HSET}) "
                 "against integration (CVODES)", fontsize=11)
    fig.tight_layout()
    path = out / "baseline_torus.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)

    data = {"neimark_sacker": {"mesh_frequency": float(ns.mesh_frequency), "multiplier_angle": float(np.angle(ns.multiplier))},
            "torus_branch": {"points": len(tori), "harmonic_set": list(HSET), "grid": list(tori.grid),
                             "mesh_frequency": [float(lam.min()), float(lam.max())], "end": str(tori.end),
                             "message": tori.message, "seconds": t_tori},
            "ni": [row for row, _, _ in rows], "seconds": time.perf_counter() - t_start}
    if args.json:
        Path(args.json).write_text(json.dumps(data, indent=1))
    print(f"wrote {path} ({data['seconds']:.0f} s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
