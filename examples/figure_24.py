"""The paper's Fig. 24: 2T motions for mesh-stiffness amplitudes kappa_2 = 0.42, 0.3 and 0.2.

Baseline model (Table 1 damping, the paper's "zeta = 0.05"; b1 = b2 = 1) with
kappa_2^(1) = kappa_2^(2) = kappa.  For each kappa: the 1T branch from
Lambda = 4.5 down to 1.5 and the 2T branches born at its period-doublings
(harmonic balance); then 2T motions not connected to them, from orbits found
by numerical integration at Lambda = 3.6 -- at kappa = 0.2 the 1T motions stay
stable near 2 omega_n2 and the 2T curve there is a closed loop.  Numerical
integration (CVODES) on both sides of the kappa = 0.42 period-doubling checks
where the stable 2T motion ends.

Writes ``figure_24.png``, the study (``figure_24_data/``) and ``figure_24.json``.

    python examples/figure_24.py [--fast] [--out DIR] [--executor process|serial] [--workers K]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from gear_casadi import load_model  # noqa: E402
from gear_casadi.periodic.continuation import ContinuationOptions  # noqa: E402
from gear_casadi.periodic.fourier import evaluate, rms_eq14  # noqa: E402
from gear_casadi.ni.integration import simulate  # noqa: E402
from gear_casadi.plotting.study import plot_study  # noqa: E402
from gear_casadi.studies.study import IslandSearch, apply_overrides, run_study  # noqa: E402

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
KAPPAS = (0.42, 0.3, 0.2)
WINDOW = (1.5, 4.2)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fast", action="store_true", help="fewer harmonics, initial states and coarser steps")
    p.add_argument("--out", default="out/figures", help="output directory (default out/figures)")
    p.add_argument("--executor", choices=("process", "serial", "dask"), default="process")
    p.add_argument("--workers", type=int, default=2)
    return p


def near_second_mode(value, branch) -> bool:
    """The 2T resonance near 2 omega_n2: 2T branches reaching above Lambda = 2.5."""
    return branch.period_multiple == 2 and branch.mesh_frequency.max() > 2.5


def describe(branch) -> dict:
    lam = branch.mesh_frequency
    stable = np.asarray(branch.stable, dtype=bool)
    first_pd = next(iter(branch.period_doublings()), None)
    return {
        "origin": branch.origin, "message": branch.message,
        "linked_to_1T": "period-doubling of the 1T" in branch.origin,
        "mesh_frequency_range": [float(lam.min()), float(lam.max())],
        "folds": [p.mesh_frequency for p in branch.folds()],
        "period_doublings": [p.mesh_frequency for p in branch.period_doublings()],
        "cvodes_cross_check": [p.cross_check for p in branch.special_points if p.cross_check is not None],
        "stable_intervals": branch.stability_intervals(stable=True),
        "max_rms": branch.rms.max(axis=0).tolist(),
        "max_rms_stable": branch.rms[stable].max(axis=0).tolist() if stable.any() else None,
        "first_period_doubling": None if first_pd is None else {
            "mesh_frequency": first_pd.mesh_frequency, "rms": rms_eq14(first_pd.coefficients).tolist(),
            "multiplier_modulus": abs(first_pd.multiplier), "cvodes_cross_check": first_pd.cross_check},
    }


def ni_check(system, branch, lam: float, *, transient: int) -> dict:
    """Integrate (CVODES) from the branch's orbit nearest ``lam`` (largest r.m.s. there)."""
    near = np.flatnonzero(np.abs(branch.mesh_frequency - lam) < 0.08)
    i = int(near[np.argmax(branch.rms[near, 1])])
    c = branch.coefficients[i]
    w = branch.mesh_frequency[i] / (branch.period_multiple * branch.excitation_period)
    x0 = np.concatenate([evaluate(c, 0.0, w), evaluate(c, 0.0, w, derivative=1)])
    r = simulate(system, lam, periods=64, transient=transient, initial=x0, max_period=32)
    return {"mesh_frequency": lam, "started_from_hb_point_at": float(branch.mesh_frequency[i]),
            "period_multiple": r.period_multiple, "rms": r.rms.tolist(), "transient": transient}


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.fast:
        harmonics, states, transient = 8, 24, 600
        opts = ContinuationOptions(step=0.04, max_step=0.15, max_points=600, cross_check=False)
    else:
        harmonics, states, transient = 12, 60, 1000
        opts = ContinuationOptions(max_points=3000)
    search = IslandSearch(2, (3.6,), initial_states=states, transient=transient)
    result = run_study(MODEL, parameter="stiffness_amplitude", values=KAPPAS, start=4.5, stop=1.5,
                       harmonics=harmonics, switch=True, max_period_multiple=2, search=search, options=opts,
                       executor=args.executor, workers=args.workers, out_dir=out / "figure_24_data")

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 8.5), sharex=True)
    for i, ax in enumerate(axes):
        plot_study(result, ax=ax, coordinate=i, select=near_second_mode, legend=(i == 1), legend_loc="upper right")
        ax.set_xlim(*WINDOW)
        ax.set_title(f"({'ab'[i]}) $p_{i + 1}$", loc="left", fontsize=10)
    axes[0].set_xlabel("")
    loops = [b for b in result.branches(0.2) if near_second_mode(0.2, b) and "period-doubling" not in b.origin]
    if loops:
        b = loops[0]
        k = int(np.argmax(b.rms[:, 1]))
        for i, ax in enumerate(axes):
            ax.annotate("closed 2T loop ($\\kappa_2$ = 0.2)", (b.mesh_frequency[k], b.rms[k, i]),
                        xytext=(1.65, b.rms[k, i] * 0.3), fontsize=8, color="0.2",
                        arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 0.8})
    fig.suptitle(f"Fig. 24: 2T motions for several mesh-stiffness amplitudes (HB, R = {2 * harmonics} for 2T"
                 + (", fast" if args.fast else "") + ")", fontsize=11)
    fig.tight_layout()
    png = out / "figure_24.png"
    fig.savefig(png, dpi=130)
    plt.close(fig)

    per_value = []
    for value, response in zip(result.values, result.responses):
        per_value.append({"stiffness_amplitude": value,
                          "period_doublings_1T": [p.mesh_frequency for b in response.branches
                                                  if b.period_multiple == 1 for p in b.period_doublings()],
                          "branches_2T": [describe(b) for b in response.branches if near_second_mode(value, b)]})
    # Where does the stable 2T motion of kappa = 0.42 end?  Integrate on both sides of its period-doubling.
    system = apply_overrides(load_model(MODEL), {"stiffness_amplitude": 0.42})
    born = [b for b in result.response(0.42).branches if near_second_mode(0.42, b) and b.period_doublings()]
    checks = []
    if born:
        pd = born[0].period_doublings()[0].mesh_frequency
        for lam in (round(pd + 0.08, 3), round(pd - 0.07, 3)):
            checks.append(ni_check(system, born[0], lam, transient=600 if args.fast else 3000))
    summary = {"figure": 24, "fast": args.fast, "harmonics_1T": harmonics, "study": str(out / "figure_24_data"),
               "success": result.success, "message": result.message, "per_stiffness_amplitude": per_value,
               "ni_checks_kappa_0.42": checks}
    (out / "figure_24.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {png}, {out / 'figure_24.json'} and {out / 'figure_24_data'}", file=sys.stderr)
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
