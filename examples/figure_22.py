"""The paper's Fig. 22: 2T motions for input torques T1 = 50, 100 and 150 N m.

Harmonic balance on the baseline model (Table 1 damping, b1 = b2 = 1): the 1T
branch from Lambda = 4.5 down to 1.0 and every 2T branch born at one of its
period-doublings.  Writes ``figure_22.png`` (p1 and p2 r.m.s. of Eq. 14a),
the study (``figure_22_data/``: one CSV per branch + JSON) and
``figure_22.json`` with the quantities compared in docs/parameter_studies.md.

    python examples/figure_22.py [--fast] [--out DIR] [--executor process|serial] [--workers K]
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

from gear_casadi.periodic.continuation import ContinuationOptions  # noqa: E402
from gear_casadi.plotting.study import plot_study  # noqa: E402
from gear_casadi.studies.study import run_study  # noqa: E402

MODEL = Path(__file__).resolve().parents[1] / "models" / "al_shyyab_2005.toml"
TORQUES = (50.0, 100.0, 150.0)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fast", action="store_true", help="fewer harmonics and coarser steps (a quick check)")
    p.add_argument("--out", default="out/figures", help="output directory (default out/figures)")
    p.add_argument("--executor", choices=("process", "serial", "dask"), default="process")
    p.add_argument("--workers", type=int, default=2)
    return p


def measure(result) -> dict:
    """Where the 2T motions are born, fold, lose stability; how their amplitude scales with T1."""
    rows = []
    for value, response in zip(result.values, result.responses):
        one = [b for b in response.branches if b.period_multiple == 1][0]
        two = []
        for b in response.branches:
            if b.period_multiple != 2:
                continue
            two.append({
                "origin": b.origin,
                "mesh_frequency_range": [float(b.mesh_frequency.min()), float(b.mesh_frequency.max())],
                "period_doublings": [p.mesh_frequency for p in b.period_doublings()],
                "folds": [p.mesh_frequency for p in b.folds()],
                "stable_intervals": b.stability_intervals(stable=True),
                "max_rms": b.rms.max(axis=0).tolist(),
            })
        rows.append({"input_torque": value, "period_doublings_1T": [p.mesh_frequency for p in one.period_doublings()],
                     "branches_2T": two})
    # Do the special points move with the load?  Compare each with the T1 = 100 N m study.
    ref = rows[len(rows) // 2]
    spread = {"period_doublings_1T": 0.0, "period_doublings_2T": 0.0, "folds_2T": 0.0}
    for row in rows:
        a, b = np.array(row["period_doublings_1T"]), np.array(ref["period_doublings_1T"])
        if a.shape == b.shape:
            spread["period_doublings_1T"] = max(spread["period_doublings_1T"], float(np.max(np.abs(a - b), initial=0)))
        for br, br0 in zip(row["branches_2T"], ref["branches_2T"]):
            for key, name in (("period_doublings", "period_doublings_2T"), ("folds", "folds_2T")):
                x, y = np.array(br[key]), np.array(br0[key])
                if x.shape == y.shape and x.size:
                    spread[name] = max(spread[name], float(np.max(np.abs(x - y))))
    ratio = [[float(r / q) for r, q in zip(row["branches_2T"][0]["max_rms"], ref["branches_2T"][0]["max_rms"])]
             for row in rows] if all(row["branches_2T"] for row in rows) else []
    return {"per_torque": rows, "largest_shift_from_T1_100": spread,
            "max_rms_of_first_2T_branch_relative_to_T1_100": ratio}


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.fast:
        harmonics, opts = 8, ContinuationOptions(step=0.04, max_step=0.15, max_points=400, cross_check=False)
    else:
        harmonics, opts = 12, ContinuationOptions(max_points=3000)
    result = run_study(MODEL, parameter="load.input_torque", values=TORQUES, start=4.5, stop=1.0,
                       harmonics=harmonics, switch=True, max_period_multiple=2, options=opts,
                       executor=args.executor, workers=args.workers, out_dir=out / "figure_22_data")

    fig, axes = plt.subplots(2, 1, figsize=(7.5, 8.5), sharex=True)
    for i, ax in enumerate(axes):
        plot_study(result, ax=ax, coordinate=i, period_multiples=(2,), legend=(i == 0), legend_loc="upper right")
        ax.set_xlim(1.0, 4.2)
        ax.set_title(f"({'ab'[i]}) $p_{i + 1}$", loc="left", fontsize=10)
    axes[0].set_xlabel("")
    fig.suptitle(f"Fig. 22: 2T motions for several mean loads (HB, R = {2 * harmonics} for 2T"
                 + (", fast" if args.fast else "") + ")", fontsize=11)
    fig.tight_layout()
    png = out / "figure_22.png"
    fig.savefig(png, dpi=130)
    plt.close(fig)

    summary = {"figure": 22, "fast": args.fast, "harmonics_1T": harmonics, "study": str(out / "figure_22_data"),
               "success": result.success, "message": result.message, **measure(result)}
    (out / "figure_22.json").write_text(json.dumps(summary, indent=1))
    print(f"wrote {png}, {out / 'figure_22.json'} and {out / 'figure_22_data'}", file=sys.stderr)
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())
