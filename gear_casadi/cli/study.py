"""``gear-casadi study MODEL --parameter NAME --values v1,v2,...``: families of frequency responses."""

from __future__ import annotations

import sys

from ._common import (add_continuation_arguments, add_model_argument, add_series_arguments, check_outputs,
                      continuation_options, positive_float, positive_int, print_json, read_model,
                      save_coordinate_panels, stability_options, value_list)


def register(sub) -> None:
    p = sub.add_parser("study", help="frequency responses for several values of one parameter (Figs. 22-24)",
                       description="Frequency responses for several values of one parameter. NAME is a model-file "
                                   "field (load.input_torque; in a topology model the element is named: "
                                   "mesh.stage1.mean_stiffness, shaft.input.torque), a dimensionless coefficient "
                                   "of the two-mesh forms (zeta, backlash, ...), damping_ratio (the paper's zeta: "
                                   "c1, c2 scaled by zeta/0.05) or stiffness_amplitude (kappa_2 of every mesh).")
    add_model_argument(p)
    p.add_argument("--parameter", required=True, metavar="NAME", help="the parameter to vary")
    p.add_argument("--values", required=True, type=value_list, metavar="V1,V2,...",
                   help="its values, comma-separated (fractions such as 1/3 allowed)")
    add_series_arguments(
        p, set_help="a fixed change for every value, e.g. --set backlash=1/3 (repeatable)",
        eta_help="eta of the eta-T motion to start with (default 1)",
        start=4.5, start_help="mesh frequency to start at (default 4.5: outside the resonances)",
        stop=0.5, stop_help="mesh frequency to continue towards (default 0.5)")
    p.add_argument("--switch", action="store_true",
                   help="also follow every branch born at a period-doubling")
    p.add_argument("--max-period-multiple", type=positive_int, default=4, metavar="ETA",
                   help="deepest period multiple followed with --switch (default 4)")
    p.add_argument("--max-rms", type=positive_float, default=None, metavar="X",
                   help="end a branch where an Eq. (14a) r.m.s. exceeds X")
    add_continuation_arguments(p, max_points=3000, max_points_help="points per branch at most (default 3000)",
                               stability_help="Floquet method at every point (default: product)")
    p.add_argument("--executor", choices=("process", "serial", "dask"), default="process",
                   help="where the values run (default: process pool)")
    p.add_argument("--workers", type=positive_int, default=2, help="processes (or dask workers) (default 2)")
    p.add_argument("--dask-address", metavar="ADDR", default=None,
                   help="scheduler of a running dask.distributed cluster (with --executor dask)")
    p.add_argument("--out", metavar="DIR", help="write every finished curve here (CSV + JSON)")
    p.add_argument("--resume", action="store_true",
                   help="continue the study in --out: finished values are checked and read back, damaged ones "
                        "recomputed (without --resume a DIR holding a study is refused)")
    p.add_argument("--plot", metavar="FILE", help="write the figure (PNG, one panel per coordinate)")
    p.add_argument("--json", action="store_true", help="print the study as JSON on stdout")
    p.add_argument("--progress", action="store_true", help="show a progress meter on stderr")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..errors import ParameterError
    from ..limits import check_period_multiple, resolve_harmonics
    from ..progress import TextProgress
    from ..studies.study import run_study

    if args.resume and not args.out:
        raise ParameterError("--resume needs --out DIR (the directory of the study to resume)")
    # a path that cannot be written, or a used --out without --resume, fails before any computing
    check_outputs(out=args.out, plot=args.plot, resume=args.resume, holds=("study.json", "a study"))
    model = read_model(args)
    if args.dask_address and args.executor != "dask":
        raise ParameterError("--dask-address needs --executor dask")
    eta = check_period_multiple(args.period_multiple, "--period-multiple")
    args.harmonics, note = resolve_harmonics(model.system(), args.harmonics, eta, "--harmonics")
    if note:
        print(f"note: {note}", file=sys.stderr)
    progress = TextProgress() if args.progress else None
    try:
        result = run_study(
            model, parameter=args.parameter, values=args.values, start=args.start, stop=args.stop,
            period_multiple=args.period_multiple, harmonics=args.harmonics, switch=args.switch,
            max_period_multiple=args.max_period_multiple, overrides=dict(args.fixed),
            continuation=continuation_options(args), stability=stability_options(args), max_rms=args.max_rms,
            executor=args.executor, workers=args.workers, dask_address=args.dask_address,
            out_dir=args.out, resume=args.resume, progress=progress)
    finally:
        if progress is not None:
            progress.close()
    if args.out:
        print(f"wrote {args.out}/study.json and one directory per value", file=sys.stderr)
    if args.plot:
        _plot(result, model, args.plot)
    if args.json:
        print_json(result.summary())
    else:
        _print_text(result, model)
    return 0 if result.success else 1


def _print_text(result, model) -> None:
    print(f"model: {model.name}; parameter: {result.parameter}"
          + (f"; fixed: {dict(result.overrides)}" if result.overrides else ""))
    for value, response, seconds, resumed in zip(result.values, result.responses, result.elapsed, result.resumed):
        how = "read back" if resumed else f"{seconds:.1f} s"
        print(f"{result.parameter} = {value}: {len(response.branches)} branches ({how}); {response.message}")
        for b in response.branches:
            lam = b.mesh_frequency
            pds = ", ".join(f"{p.mesh_frequency:.4f}" for p in b.period_doublings())
            folds = ", ".join(f"{p.mesh_frequency:.4f}" for p in b.folds())
            print(f"  {b.period_multiple}T, {len(b)} points, Lambda in [{lam.min():.4f}, {lam.max():.4f}]"
                  + (f"; period-doublings {pds}" if pds else "") + (f"; folds {folds}" if folds else ""))
    if not result.success:
        print(f"warning: {result.message}", file=sys.stderr)


def _plot(result, model, path) -> None:
    from ..plotting.study import plot_study

    save_coordinate_panels(
        path, lambda ax, i, legend: plot_study(result, ax=ax, coordinate=i, legend=legend),
        f"{model.name}: harmonic balance for several {result.parameter}", n_panels=model.n_dof)
