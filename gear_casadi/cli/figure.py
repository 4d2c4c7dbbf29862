"""``gear-casadi figure N|all``: the paper's Figs. 3-24, one command each; and the command line of the
scripts ``examples/figure_NN.py`` (:func:`example_main`)."""

from __future__ import annotations

import argparse
import json
import sys

from ._common import add_command, check_outputs, print_json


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
    p = add_command(sub, "figure", run=run, help=_HELP, description=_DESCRIPTION)
    p.add_argument("number", type=_figure_number, metavar="N", help="figure number (3-24) or 'all'")
    p.add_argument("--fast", action="store_true",
                   help="reduced resolution (fewer harmonics, coarser sweeps, shorter transients)")
    p.add_argument("--out", metavar="DIR", default=None, help="output directory (default out/figures)")
    p.add_argument("--model", metavar="FILE", default=None,
                   help="model file (default: the baseline models/al_shyyab_2005.toml)")
    p.add_argument("--json", action="store_true", help="print every figure's summary as JSON on stdout")


def run(args) -> int:
    from .. import paper

    out = args.out or paper.DEFAULT_OUT
    check_outputs(out=out)  # an unwritable output directory fails before any figure is computed
    model = args.model or paper.BASELINE
    numbers = paper.available_figures() if args.number == "all" else [args.number]
    results = []
    incomplete = []
    for n in numbers:
        r = paper.figure(n, fast=args.fast, out_dir=out, model=model)
        results.append(r)
        # the study figures draw what was computed even when a value failed; the status reports it
        if r.summary.get("success") is False:
            incomplete.append(n)
            print(f"Fig. {n}: the study did not complete: {r.summary.get('message')}", file=sys.stderr)
        print(f"wrote {r.path_png}", file=sys.stderr)
        if not args.json:
            print(f"Fig. {n}: {_one_line(r.summary)}  ({r.seconds:.1f} s)")
    if args.json:
        print_json([{"figure": r.number, "png": str(r.path_png), "data": [str(p) for p in r.data_paths],
                     "summary": r.summary, "seconds": r.seconds} for r in results])
    return 1 if incomplete else 0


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
    per = [k for k in s if k.startswith("per_")]
    if "study" in s and per:  # Figs. 22-24: one entry per value of the varied parameter
        rows = s[per[0]]
        state = "all values completed" if s.get("success") else f"incomplete: {s.get('message')}"
        return f"{len(rows)} values of {per[0][4:]}; {state}; study in {s['study']}"
    if "branches" in s:
        parts = []
        for b in s["branches"]:
            pds = [p["mesh_frequency"] for p in b["special_points"] if p["type"] == "period-doubling"]
            pd_text = f", PD at {', '.join(f'{x:.3f}' for x in pds)}" if pds else ""
            lo, hi = b["mesh_frequency_range"]
            parts.append(f"{b['period_multiple']}T [{lo:.3f}, {hi:.3f}]{pd_text}")
        return "; ".join(parts)
    return ", ".join(f"{k}={v}" for k, v in list(s.items())[:4])


def example_main(number: int, argv=None) -> int:
    """Command line of the scripts ``examples/figure_NN.py``: ``[--fast] [--out DIR] [--model FILE]``.

    Figs. 22-24 also take the study's ``[--executor process|serial|dask] [--workers K]``.  Draws
    the figure, prints where it went and its summary (JSON) on stdout; returns the exit status: 0,
    or 1 when the study of Figs. 22-24 did not complete every value (summary "success" false).
    Raises ParameterError for a number not in :data:`gear_casadi.paper.FIGURES`.
    """
    from .. import paper
    from ..errors import ParameterError

    fn = paper.FIGURES.get(number)
    if fn is None:
        raise ParameterError(f"the paper's figures drawn here are {min(paper.FIGURES)}-{max(paper.FIGURES)}, got {number!r}")
    ap = argparse.ArgumentParser(prog=f"figure_{number:02d}.py", description=fn.__doc__.strip().splitlines()[0])
    ap.add_argument("--fast", action="store_true", help="reduced resolution (CI)")
    ap.add_argument("--out", default=paper.DEFAULT_OUT, metavar="DIR", help=f"output directory (default {paper.DEFAULT_OUT})")
    ap.add_argument("--model", default=str(paper.BASELINE), metavar="FILE", help="model file (default: the baseline)")
    if number in paper.STUDY_FIGURES:
        from ..studies.executors import EXECUTORS

        ap.add_argument("--executor", choices=EXECUTORS, default="process",
                        help="where the study's values run (default process)")
        ap.add_argument("--workers", type=int, default=2, metavar="K", help="worker processes (default 2)")
    args = ap.parse_args(argv)
    if number in paper.STUDY_FIGURES:
        r = fn(fast=args.fast, out_dir=args.out, model=args.model, executor=args.executor, workers=args.workers)
    else:
        r = fn(fast=args.fast, out_dir=args.out, model=args.model)
    print(f"wrote {r.path_png} and {len(r.data_paths)} data files in {r.seconds:.1f} s")
    print(json.dumps(r.summary, indent=1))
    return 1 if r.summary.get("success") is False else 0


#: The sub-command's help line and description.
_HELP = "draw one of the paper's figures (3-24) with the data behind it"
_DESCRIPTION = (
    "Compute and draw the paper's figure N (PNG) and write its data (CSV/NPZ + JSON) to "
    "DIR/figure_NN/ (Figs. 22-24: DIR/figure_NN.json and the study in DIR/figure_NN_data/). "
    "'all' draws every figure; computations shared by several figures run once. Exit "
    "status 1 when the study of Fig. 22-24 did not complete every value."
)
