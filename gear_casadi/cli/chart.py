"""``gear-casadi chart MODEL --parameter NAME --from-value A --to-value B``: stability charts in (Lambda, p)."""

from __future__ import annotations

import sys

from ._common import (add_model_argument, add_series_arguments, check_outputs, finite_float, nonnegative_int,
                      positive_float, positive_int,
                      print_json, read_model)

# the choices as literals: importing gear_casadi.charts here would cost every subcommand ~0.15 s
# (the API checks them again: CURVE_KINDS, COUNT_MOTIONS)
_KINDS = ("fold", "period-doubling", "neimark-sacker")
_COUNT_MOTIONS = ("hb", "ni", "none")


def _kinds(text: str) -> list[str]:
    import argparse

    parts = [p.strip() for p in text.split(",") if p.strip()]
    bad = [p for p in parts if p not in _KINDS]
    if not parts or bad:
        raise argparse.ArgumentTypeError(f"expected comma-separated kinds among {', '.join(_KINDS)}, got {text!r}")
    return parts


def register(sub) -> None:
    p = sub.add_parser(
        "chart", help="stability chart: special points continued in (Lambda, a model parameter)",
        description="Finds the special points (folds, period-doublings, Neimark-Sacker points) of the eta-T "
                    "harmonic-balance branch at --from-value and continues each in two parameters, the mesh "
                    "frequency and NAME (any parameter a study can vary: a model-file field such as "
                    "load.input_torque or meshes.damping, damping_ratio, stiffness_amplitude), within the box "
                    "[--from, --to] x [--from-value, --to-value]; codimension-two points on the curves are "
                    "located and the critical multiplier of the exact orbit is checked by shooting.")
    add_model_argument(p)
    p.add_argument("--parameter", required=True, metavar="NAME", help="the second parameter")
    p.add_argument("--from-value", dest="value_from", required=True, type=finite_float, metavar="A",
                   help="its value where the special points are found (one edge of the box)")
    p.add_argument("--to-value", dest="value_to", required=True, type=finite_float, metavar="B",
                   help="the other edge of the box")
    p.add_argument("--seed-value", type=finite_float, default=None, metavar="V",
                   help="find the special points at NAME = V instead of --from-value (a value inside the box: "
                        "every curve is then followed both ways)")
    p.add_argument("--mark", action="append", default=[], metavar="LABEL=LAMBDA",
                   help="with --plot: a vertical guide at LAMBDA labelled LABEL (repeatable), e.g. "
                        "--mark '2 omega_n1=1.921'")
    p.add_argument("--mark-value", action="append", default=[], metavar="LABEL=VALUE",
                   help="with --plot: a horizontal guide at NAME = VALUE labelled LABEL (repeatable), e.g. "
                        "--mark-value 'Fig. 23=0.075'")
    p.add_argument("--kinds", type=_kinds, default=["fold", "period-doubling"], metavar="KIND,...",
                   help="which special points to continue: fold, period-doubling, neimark-sacker "
                        "(default fold,period-doubling)")
    add_series_arguments(p, set_help="a fixed change of the model for the whole chart (repeatable)",
                         eta_help="eta of the eta-T branch (default 1)",
                         start=0.5, start_help="low edge of the mesh-frequency range (default 0.5)",
                         stop=4.5, stop_help="high edge of the mesh-frequency range (default 4.5)")
    p.add_argument("--switch", action="store_true",
                   help="also continue the special points of the branches born at period-doublings")
    p.add_argument("--switch-codim2", action="store_true",
                   help="also follow the curve that starts at each fold-flip (the period-doubling curve through "
                        "it, or the fold curve) and 1:1 / 1:2 resonance when no curve of the chart passes there")
    p.add_argument("--max-points", type=positive_int, default=2000, help="points per curve at most (default 2000)")
    p.add_argument("--max-step", type=positive_float, default=0.1,
                   help="largest arclength step in (coefficients, Lambda, p / |B - A|) (default 0.1)")
    p.add_argument("--criticality", type=nonnegative_int, default=5, metavar="K",
                   help="estimate the criticality of period-doublings at K points per curve (default 5; 0: none)")
    p.add_argument("--certify", action="store_true",
                   help="relocate every checked point (ends, codim-2 points) whose exact orbit's multiplier is more "
                        "than 1e-6 from +1, -1 or the unit circle on the exact orbit, in the mesh frequency at its "
                        "parameter value (certified_mesh_frequency, exact_multiplier in the checks)")
    p.add_argument("--no-check", action="store_true",
                   help="do not shoot the exact orbit at the ends and codim-2 points")
    p.add_argument("--no-regions", action="store_true",
                   help="do not probe the regions between the curves at all")
    p.add_argument("--count-motions", choices=_COUNT_MOTIONS, default="hb",
                   help="how the stable motions of each region between the curves are counted: hb (default: the "
                        "stable orbits of the branches through the region's probe point), ni (the attractors "
                        "reached by integration from the HB orbits and random states: isolas, quasi-periodic "
                        "and chaotic motions too; slower), none")
    p.add_argument("--motion-bands", type=positive_int, default=4, metavar="K",
                   help="cut the regions between the curves into K bands of the parameter, each probed at "
                        "its middle value (one frequency response per band; default 4)")
    p.add_argument("--json", action="store_true", help="print the curves and codim-2 points as JSON on stdout")
    p.add_argument("--out", metavar="DIR",
                   help="write each curve to DIR as soon as it is finished (curve_K.csv, curve_K.json, listed "
                        "with their SHA-256 in chart.json)")
    p.add_argument("--resume", action="store_true",
                   help="with --out: keep the intact curves of an earlier run with the same options")
    p.add_argument("--plot", metavar="FILE", help="write the chart (PNG)")
    p.add_argument("--progress", action="store_true", help="show a progress meter on stderr")
    p.set_defaults(run=run)


def _options(args) -> dict:
    # how the regions are probed does not change the curves: not among the options --resume compares
    return {"parameter": args.parameter, "from_value": args.value_from, "to_value": args.value_to,
            "kinds": list(args.kinds), "set": [[k, v] for k, v in args.fixed],
            "period_multiple": args.period_multiple, "harmonics": args.harmonics, "from": args.start,
            "to": args.stop, "switch": args.switch, "max_points": args.max_points, "max_step": args.max_step,
            "criticality": args.criticality, "check": not args.no_check, "certify": bool(args.certify),
            "seed_value": _seed_value(args),
            "switch_codim2": args.switch_codim2}


def _seed_value(args) -> float:
    return args.value_from if args.seed_value is None else args.seed_value


def run(args) -> int:
    from ..errors import ParameterError
    from ..limits import check_period_multiple, resolve_harmonics
    from .. import charts
    from ..periodic.codim2 import CurveOptions, ParameterMap
    from ..progress import TextProgress

    if args.resume and not args.out:
        raise ParameterError("--resume needs --out DIR (the directory of the run to continue)")
    if args.value_from == args.value_to:
        raise ParameterError(f"--from-value and --to-value must differ, got {args.value_from:g} twice")
    if args.start == args.stop:
        raise ParameterError(f"--from and --to must differ, got {args.start:g} twice")
    _marks(args.mark)  # a bad guide fails now, not after the computation
    _marks(args.mark_value, option="--mark-value")
    check_outputs(out=args.out, plot=args.plot, resume=args.resume,
                  holds=("chart.json", "a chart") if args.out else None)
    model = read_model(args)
    overrides = dict(args.fixed)
    eta = check_period_multiple(args.period_multiple, "--period-multiple")
    args.harmonics, note = resolve_harmonics(model.system(), args.harmonics, eta, "--harmonics")
    if note:
        print(f"note: {note}", file=sys.stderr)
    options = _options(args)
    meta = {"model": {"name": model.name, "source": model.source, "form": model.form}, "options": options}
    step = min(0.02, args.max_step)
    opts = CurveOptions(step=step, max_step=args.max_step, max_points=max(args.max_points, 2),
                        criticality=args.criticality, check=not args.no_check,
                        certify=bool(args.certify) and not args.no_check)

    stored: dict = {}
    old_records: dict = {}
    if args.resume:
        manifest, stored, old_records = charts.load_chart(args.out)
        if manifest is not None and manifest.get("options") != options:
            print("warning: the chart in --out was computed with other options; starting afresh", file=sys.stderr)
            stored, old_records = {}, {}
    writer = charts.ChartWriter(args.out, metadata=meta, records=old_records) if args.out else None
    seeds_seen: list = []

    def skip(k):
        c = stored.get(k)
        if c is None:
            return None
        if not charts.resumable(c, seeds_seen[k] if k < len(seeds_seen) else None):
            return None
        print(f"curve {k}: kept from the earlier run ({len(c)} points)", file=sys.stderr)
        return c

    def on_curve(k, curve):
        if writer is not None and (k not in stored or stored[k] is not curve):
            path = writer.add(k, curve)
            print(f"wrote {path}", file=sys.stderr)

    progress = TextProgress() if args.progress else None
    try:
        pmap = ParameterMap(model, args.parameter, overrides)
        lo, hi = min(args.value_from, args.value_to), max(args.value_from, args.value_to)
        if not lo <= _seed_value(args) <= hi:
            raise ParameterError(f"--seed-value {args.seed_value:g} must lie within [{lo:g}, {hi:g}]")
        system = pmap.system(_seed_value(args))
        seeds = charts.chart_seeds(system, kinds=args.kinds, period_multiple=args.period_multiple,
                                   harmonics=args.harmonics, mesh_frequency_range=(args.start, args.stop),
                                   switch=args.switch)
        seeds_seen.extend(seeds)
        chart = charts.chart_curves(
            model, args.parameter, seeds, value=_seed_value(args), value_range=(args.value_from, args.value_to),
            mesh_frequency_range=(args.start, args.stop), harmonics=args.harmonics,
            period_multiple=args.period_multiple, overrides=overrides, options=opts,
            switch_codim2=args.switch_codim2, progress=progress, on_curve=on_curve, skip=skip,
            report=lambda text: print(text, file=sys.stderr))
    finally:
        if progress is not None:
            progress.close()
    curves, seeds, indices = list(chart.curves), list(chart.seeds), list(chart.indices)
    tongues, regions, cells = [], [], None
    if not args.no_regions:
        progress = TextProgress() if args.progress else None
        try:
            tongues, regions, cells = charts.chart_regions(
                curves, model, args.parameter, overrides=overrides, mesh_frequency_range=(args.start, args.stop),
                value_range=(args.value_from, args.value_to), count_motions=args.count_motions,
                harmonics=args.harmonics, period_multiple=args.period_multiple, bands=args.motion_bands,
                progress=progress)
        finally:
            if progress is not None:
                progress.close()
    ok = chart.success
    written = {"regions": regions, "tongue_regions": [_region_dict(r, indices) for r in tongues]}
    if writer is not None:
        writer.finish(success=ok, seeds=[_seed_dict(s) for s in seeds], **written)
        print(f"wrote {writer.manifest}", file=sys.stderr)
    if args.plot:
        _plot(curves, tongues, regions, cells, model, args)
    if args.json:
        print_json({**meta, "success": ok, "seeds": [_seed_dict(s) for s in seeds],
                    "curves": [{**c.to_dict(), "seed_index": k} for k, c in zip(indices, curves)],
                    "codim2_points": [{**q.to_dict(c.parameter), "curve": k, "curve_type": c.kind}
                                      for k, c in zip(indices, curves) for q in c.codim2],
                    **written})
    else:
        _print_text(curves, seeds, indices, tongues, regions, model, args)
    return 0 if ok else 1


def _region_dict(r, indices) -> dict:
    """A region as written: the curves by their seed index, without the polygon (the curves give it)."""
    return {**{k: v for k, v in r.items() if k not in ("polygon", "curve")},
            "curves": [indices[k] for k in r["curves"]]}


def _seed_dict(sp) -> dict:
    return {"type": sp.kind, "mesh_frequency": float(sp.mesh_frequency), "period_multiple": int(sp.period_multiple),
            "multiplier": [float(sp.multiplier.real), float(sp.multiplier.imag)]}


def _print_text(curves, seeds, indices, tongues, regions, model, args) -> None:
    print(f"model: {model.name}; chart in (Lambda, {args.parameter}) over [{args.start:g}, {args.stop:g}] x "
          f"[{min(args.value_from, args.value_to):g}, {max(args.value_from, args.value_to):g}]")
    print(f"{len(seeds)} special points at {args.parameter} = {_seed_value(args):g}: "
          + ", ".join(f"{s.kind} {s.mesh_frequency:.4f} ({s.period_multiple}T)" for s in seeds))
    for k, c in zip(indices, curves):
        lam, p = c.mesh_frequency, c.values
        print(f"curve {k}: {c.kind} of {c.period_multiple}T from Lambda = {c.seed[0]:.5f}, {len(c)} points, "
              f"Lambda in [{lam.min():.4f}, {lam.max():.4f}], {args.parameter} in [{p.min():.4g}, {p.max():.4g}], "
              f"{c.elapsed:.1f} s, {c.message}")
        for q in c.codim2:
            chk = ""
            if q.check is not None:
                chk = (f", exact orbit: |mu - target| = {q.check['distance']:.1e}"
                       + (" (contact loss)" if q.check.get("contact_loss") else ""))
            print(f"  {q.kind:28s} Lambda = {q.mesh_frequency:.6f}  {args.parameter} = {q.value:.6g}{chk}")
        crit = [x for x in c.criticality if x.get("criticality") in ("supercritical", "subcritical")]
        if crit:
            print("  criticality: " + ", ".join(f"{x['criticality'][:3]} at {x['mesh_frequency']:.4f}" for x in crit))
    for r in tongues:
        state = "unknown" if r["unstable"] is None else f"{r['unstable']} unstable multiplier(s)"
        which = " and ".join(str(indices[k]) for k in r["curves"])
        print(f"inside curve{'s' if len(r['curves']) > 1 else ''} {which} ({r['type']}): {state}")
    for r in regions:
        if r["probe"] is None:
            continue
        lam, v = r["probe"]
        what = "probe failed" if r["stable_motions"] is None else (
            f"{r['stable_motions']} stable motion(s) {' '.join(r['motions'])}".rstrip())
        print(f"region {r['cell']} ({100 * r['area']:.1f} % of the box), probed at Lambda = {lam:.4f}, "
              f"{args.parameter} = {v:.4g}: {what}")


def _marks(texts, *, option: str = "--mark") -> dict:
    from ..errors import ParameterError

    marks = {}
    for text in texts:
        label, sep, x = text.rpartition("=")
        try:
            if not sep or not label:
                raise ValueError(text)
            marks[label] = float(x)
        except ValueError:
            what = "LAMBDA" if option == "--mark" else "VALUE"
            raise ParameterError(f"{option}: expected LABEL={what}, got {text!r}") from None
    return marks


def _plot(curves, tongues, regions, cells, model, args) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plotting.charts import plot_chart
    from ._common import save_figure

    marks = _marks(args.mark)
    counted = bool(regions) and cells is not None
    fig, ax = plt.subplots(figsize=(11.0, 5.5) if counted else (8.0, 5.5))
    plot_chart(curves, ax, regions=tongues, motion_regions=regions if counted else None, cells=cells,
               title=f"{model.name}: stability chart, R = {args.harmonics}",
               mesh_frequency_range=(args.start, args.stop), value_range=(args.value_from, args.value_to),
               marks=marks,
               value_marks=_marks(args.mark_value, option="--mark-value"))
    fig.tight_layout()
    save_figure(fig, args.plot)
    plt.close(fig)
