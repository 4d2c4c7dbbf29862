"""The paper's published reading of Table 1 against the statically balanced train.

Both are models/al_shyyab_2005_topology.toml (T4 = +25 N m: the output torque drives, the
paper's f2 > 0) and models/al_shyyab_2005_balanced.toml (T4 = -25 N m, Eq. (2)'s sign):
the same equations with another mean force f2.  Traces the 1T branch over Lambda in
[0.5, 4.5] with stability, prints the special points (folds, period-doublings) of each,
and draws the two frequency responses (p1, p2 r.m.s.) into one figure.

    python examples/balanced_vs_paper.py [--out DIR] [--harmonics R]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import gear_casadi as gc  # noqa: E402
from gear_casadi.plotting.branches import plot_frequency_response  # noqa: E402

MODELS = {"paper reading (T4 = +25 N m)": "al_shyyab_2005_topology",
          "balanced (T4 = -25 N m)": "al_shyyab_2005_balanced"}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="out/balanced_vs_paper")
    ap.add_argument("--harmonics", type=int, default=12)
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 2, figsize=(12, 7), sharex=True, squeeze=False)
    for col, (label, name) in enumerate(MODELS.items()):
        model = gc.load_model(gc.shipped_model_path(name))
        r = model.reduction
        fr = gc.frequency_response(model.system(), start=4.5, stop=0.5, harmonics=args.harmonics)
        one = fr.branches[0]
        print(f"{label}: f = {model.system_parameters.force.round(5).tolist()}, static mesh forces "
              f"{r.static_element_force.round(1).tolist()} N")
        for p in one.special_points:
            print(f"  {p.kind:16s} Lambda = {p.mesh_frequency:.4f}  |mu| = {abs(p.multiplier):.4f}")
        unstable = [(round(a, 4), round(b, 4)) for a, b in one.stability_intervals(stable=False)]
        print(f"  1T unstable on {unstable}")
        for row in range(2):
            plot_frequency_response([one], ax=axes[row, col], coordinate=row, legend=row == 0)
        axes[0, col].set_title(label)
    fig.tight_layout()
    path = out / "balanced_vs_paper.png"
    fig.savefig(path, dpi=120)
    print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
