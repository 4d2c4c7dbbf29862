"""The paper's Fig. 23: 2T and 3T motions for zeta = 0.075, 0.05, 0.03, 0.02 with b1 = b2 = 1/3.

zeta is the paper's damping ratio: c1 and c2 of Table 1 scaled by zeta / 0.05
(docs/parameter_studies.md).  For each zeta: the 1T branch from Lambda = 4.5
down to 1.5 and the 2T branches born at its period-doublings (harmonic
balance), then the branches not connected to them -- the 2T island of zeta =
0.075 and the 3T "boomerang" islands -- from orbits found by numerical
integration from many initial states.  Branches of double-sided impacts grow
without bound towards the linear instability boundaries; they are followed up
to an Eq. (14a) r.m.s. of 1.  Numerical integration (CVODES) checks where the
stable 2T motion of zeta = 0.05 ends.

Writes ``figure_23.png``, the study (``figure_23_data/``) and ``figure_23.json``.

    python examples/figure_23.py [--fast] [--out DIR] [--executor process|serial] [--workers K]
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
from gear_casadi.periodic.fourier import evaluate  # noqa: E402
from gear_casadi.ni.integration import simulate  # noqa: E402
from gear_casadi.plotting.study import plot_study  # noqa: E402
from gear_casadi.studies.study import IslandSearch, apply_overrides, run_study  # noqa: E402

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
ZETAS = (0.075, 0.05, 0.03, 0.02)
BACKLASH = 1 / 3
WINDOW = (1.5, 4.1)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fast", action="store_true", help="fewer harmonics, initial states and coarser steps")
    p.add_argument("--out", default="out/figures", help="output directory (default out/figures)")
    p.add_argument("--executor", choices=("process", "serial", "dask"), default="process")
    p.add_argument("--workers", type=int, default=2)
    return p


def near_second_mode(value, branch) -> bool:
    """The 2T resonance near 2 omega_n2 (branches reaching above Lambda = 2.5) and every 3T branch."""
    return branch.period_multiple == 3 or (branch.period_multiple == 2 and branch.mesh_frequency.max() > 2.5)


def contact(branch, i: int, backlash: float = BACKLASH) -> str:
    """"no impact", "single-sided" (teeth separate) or "double-sided" (back collisions) at point i."""
    c = branch.coefficients[i]
    w = branch.mesh_frequency[i] / (branch.period_multiple * branch.excitation_period)
    p = evaluate(c, np.linspace(0.0, 2 * np.pi / w, 512, endpoint=False), w)
    low = p.min(axis=1)
    if np.any(low < -backlash):
        return "double-sided"
    if np.any(low < backlash):
        return "single-sided"
    return "no impact"


def describe(branch) -> dict:
    lam = branch.mesh_frequency
    kinds = [contact(branch, i) for i in range(len(branch))]
    stable_kinds = sorted({k for k, s in zip(kinds, branch.stable) if s})
    unstable_kinds = sorted({k for k, s in zip(kinds, branch.stable) if not s})
    top = int(np.argmax(branch.rms[:, 1]))
    return {
        "period_multiple": branch.period_multiple, "origin": branch.origin, "message": branch.message,
        "mesh_frequency_range": [float(lam.min()), float(lam.max())],
        "folds": [p.mesh_frequency for p in branch.folds()],
        "period_doublings": [p.mesh_frequency for p in branch.period_doublings()],
        "neimark_sackers": [p.mesh_frequency for p in branch.neimark_sackers()],
        "cvodes_cross_check": [p.cross_check for p in branch.special_points if p.cross_check is not None],
        "stable_intervals": branch.stability_intervals(stable=True),
        "stable_share": float(np.mean(branch.stable)),
        "contact_on_stable_part": stable_kinds, "contact_on_unstable_part": unstable_kinds,
        "max_rms": branch.rms.max(axis=0).tolist(), "mesh_frequency_at_max_p2_rms": float(lam[top]),
    }


def ni_check(system, branch, lam: float, *, transient: int) -> dict:
    """Integrate (CVODES) from the upper orbit of ``branch`` near ``lam``: what motion settles there?"""
    near = np.flatnonzero(np.abs(branch.mesh_frequency - lam) < 0.08)
    upper = near[branch.rms[near, 1] >= np.median(branch.rms[near, 1])]
    # the upper-branch point closest to lam: its orbit is nearest to the motion sought there
    i = int(upper[np.argmin(np.abs(branch.mesh_frequency[upper] - lam))])
    c = branch.coefficients[i]
    w = branch.mesh_frequency[i] / (branch.period_multiple * branch.excitation_period)
    x0 = np.concatenate([evaluate(c, 0.0, w), evaluate(c, 0.0, w, derivative=1)])
    r = simulate(system, lam, periods=64, transient=transient, initial=x0, max_period=32)
    return {"mesh_frequency": lam, "started_from_hb_point_at": float(branch.mesh_frequency[i]),
            "period_multiple": r.period_multiple, "rms": r.rms.tolist(), "transient": transient}


def _annotate_islands(axes, result) -> None:
    """Point at the 3T islands (same colours as the 2T curves of their zeta)."""
    three = [b for b in result.branches(period_multiple=3)]
    if not three:
        return
    b = max(three, key=lambda b: b.mesh_frequency.max())
    tip = int(np.argmax(b.mesh_frequency))
    for i, ax in enumerate(axes):
        ax.annotate("3T islands (single-sided)", (b.mesh_frequency[tip], b.rms[tip, i]),
                    xytext=(b.mesh_frequency[tip] + (0.25 if i == 0 else 0.3), b.rms[tip, i] + (0.08 if i == 0 else -0.02)),
                    fontsize=8, color="0.2", arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 0.8})
    top = int(np.argmax(b.rms[:, 0]))
    axes[0].annotate("3T islands (double-sided)", (b.mesh_frequency[top], b.rms[top, 0]),
                     xytext=(b.mesh_frequency[top] + 0.3, b.rms[top, 0] - 0.05), fontsize=8, color="0.2",
                     arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 0.8})


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    spread = (1.0, 2.0, 1.0, 4.0)  # around the static configuration; b = 1/3
    if args.fast:
        harmonics, states, r3, transient, three_at, island_step = 8, 24, 18, 800, (2.3,), 0.06
        opts = ContinuationOptions(step=0.04, max_step=0.15, max_points=600, cross_check=False)
    else:
        harmonics, states, r3, transient, three_at, island_step = 12, 60, 18, 1500, (2.0, 2.3), 0.03
        opts = ContinuationOptions(max_points=3000)
    search = [IslandSearch(2, (3.4,), initial_states=states, spread=spread, transient=transient),
              IslandSearch(3, three_at, initial_states=states, spread=spread, transient=transient, harmonics=r3,
                           bounds=(1.0, 4.5), max_step=island_step)]
    result = run_study(MODEL, parameter="damping_ratio", values=ZETAS, overrides={"backlash": BACKLASH},
                       start=4.5, stop=1.5, harmonics=harmonics, switch=True, max_period_multiple=2,
                       max_rms=1.0, search=search, options=opts, executor=args.executor, workers=args.workers,
                       out_dir=out / "figure_23_data")

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 9), sharex=True)
    for i, ax in enumerate(axes):
        plot_study(result, ax=ax, coordinate=i, select=near_second_mode, legend=(i == 0), legend_loc="upper right")
        ax.set_xlim(*WINDOW)
        ax.set_title(f"({'ab'[i]}) $p_{i + 1}$", loc="left", fontsize=10)
    axes[0].set_xlabel("")
    axes[1].set_ylim(-0.02, 0.7)  # the double-sided 2T branches leave the panel towards their bound
    _annotate_islands(axes, result)
    fig.suptitle("Fig. 23: 2T and 3T motions, $b_1 = b_2 = 1/3$, several $\\zeta$ (HB"
                 + (", fast" if args.fast else "") + ")", fontsize=11)
    fig.tight_layout()
    png = out / "figure_23.png"
    fig.savefig(png, dpi=130)
    plt.close(fig)

    per_value = []
    for value, response in zip(result.values, result.responses):
        per_value.append({"damping_ratio": value,
                          "period_doublings_1T": [p.mesh_frequency for b in response.branches
                                                  if b.period_multiple == 1 for p in b.period_doublings()],
                          "branches": [describe(b) for b in response.branches if near_second_mode(value, b)]})
    # Where does the stable 2T motion of zeta = 0.05 end?  Integrate on both sides of its first period-doubling.
    model = load_model(MODEL)
    system = apply_overrides(model, {"damping_ratio": 0.05, "backlash": BACKLASH})
    two = [b for b in result.response(0.05).branches if b.period_multiple == 2 and near_second_mode(0.05, b)]
    checks = []
    if two and two[0].period_doublings():
        pd = two[0].period_doublings()[0].mesh_frequency
        for lam in (round(pd + 0.05, 3), round(pd - 0.05, 3)):
            checks.append(ni_check(system, two[0], lam, transient=1500 if args.fast else 2000))
    summary = {"figure": 23, "fast": args.fast, "harmonics_1T": harmonics, "harmonics_3T": r3,
               "study": str(out / "figure_23_data"), "success": result.success, "message": result.message,
               "per_damping_ratio": per_value, "ni_checks_zeta_0.05": checks}
    (out / "figure_23.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {png}, {out / 'figure_23.json'} and {out / 'figure_23_data'}", file=sys.stderr)
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
