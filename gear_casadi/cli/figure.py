"""``gear-casadi figure N|all``: the paper's Figs. 3-21 (and 22-24 where defined), one command each."""

from __future__ import annotations

import argparse
import sys

from ._common import print_json


def _figure_number(text: str):
    if text == "all":
        return "all"
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a figure number 3-24 or 'all', got {text!r}") from None
    if not 3 <= n <= 24:
        raise argparse.ArgumentTypeError(f"expected a figure number 3-24 or 'all', got {text!r}")
    return n


def register(sub) -> None:
    p = sub.add_parser(
        "figure",
        help="draw one of the paper's figures (3-21; 22-24 where defined) with the data behind it",
        description="Compute and draw the paper's figure N (PNG) and write its data (CSV/NPZ + JSON) to "
                    "DIR/figure_NN/. 'all' draws every available figure; computations shared by several "
                    "figures run once.",
    )
    p.add_argument("number", type=_figure_number, metavar="N", help="figure number (3-24) or 'all'")
    p.add_argument("--fast", action="store_true",
                   help="reduced resolution (fewer harmonics, coarser sweeps, shorter transients)")
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default out/figures)")
    p.add_argument("--model", metavar="FILE", default=None,
                   help="model file (default: the baseline models/al_shyyab_2005.toml)")
    p.add_argument("--json", action="store_true", help="print every figure's summary as JSON on stdout")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..paper import figures

    out = args.out or figures.DEFAULT_OUT
    model = args.model or figures.BASELINE
    if args.number == "all":
        numbers = sorted(figures.FIGURES)
        available = figures.available_figures()
        for n in sorted(figures.EXTERNAL_FIGURES):
            if n in available:
                numbers.append(n)
            else:
                print(f"Fig. {n}: not registered here (see examples/figure_{n}.py); skipped", file=sys.stderr)
    else:
        numbers = [args.number]
    results = []
    for n in numbers:
        r = figures.figure(n, fast=args.fast, out_dir=out, model=model)
        results.append(r)
        png = getattr(r, "path_png", None)
        print(f"wrote {png}" if png is not None else f"Fig. {n}: done", file=sys.stderr)
        if not args.json:
            print(f"Fig. {n}: {_one_line(getattr(r, 'summary', {}) or {})}  ({getattr(r, 'seconds', 0.0):.1f} s)")
    if args.json:
        print_json([{"figure": getattr(r, "number", None), "png": str(getattr(r, "path_png", "")),
                     "data": [str(p) for p in getattr(r, "data_paths", ())], "summary": getattr(r, "summary", {}),
                     "seconds": getattr(r, "seconds", None)} for r in results])
    return 0


def _one_line(s: dict) -> str:
    """A short human-readable digest of a figure summary."""
    if "type" in s and "mesh_frequency" in s:
        lyap = s.get("lyapunov")
        lyap_text = "n/a" if lyap is None else f"{lyap:+.4f}"
        return (f"Lambda = {s['mesh_frequency']:g}: {s['type']} (paper: {s.get('paper')}), "
                f"largest Lyapunov exponent {lyap_text}")
    if "runs" in s:
        runs = [r for r in s["runs"] if r["steps"] >= 3]
        text = ", ".join(f"{r['type']} {r['from']:.4g}-{r['to']:.4g}" for r in runs[:6])
        return f"{s.get('steps')} steps; {text}{' ...' if len(runs) > 6 else ''}"
    if "branches" in s:
        parts = []
        for b in s["branches"]:
            pds = [p["mesh_frequency"] for p in b["special_points"] if p["type"] == "period-doubling"]
            pd_text = f", PD at {', '.join(f'{x:.3f}' for x in pds)}" if pds else ""
            lo, hi = b["mesh_frequency_range"]
            parts.append(f"{b['period_multiple']}T [{lo:.3f}, {hi:.3f}]{pd_text}")
        return "; ".join(parts)
    return ", ".join(f"{k}={v}" for k, v in list(s.items())[:4])
