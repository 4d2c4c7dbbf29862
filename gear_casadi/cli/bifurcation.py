"""``gear-casadi bifurcation MODEL --from A --to B --step H``: brute-force bifurcation diagram."""

from __future__ import annotations

import sys

from ..errors import ParameterError
from ..ni.fixed_step import DEFAULT_STEPS_PER_PERIOD
from ..ni.sweep import sweep
from ..progress import TextProgress
from ._common import (
    STATE_HELP, STATE_METAVAR, add_command, add_model_argument, check_outputs, check_state, coordinate_index,
    finite_float, float_list, nonnegative_int, positive_float, positive_int, print_json, read_model, save_figure,
)


def register(sub) -> None:
    p = add_command(sub, "bifurcation", run=run, help=_HELP, description=_DESCRIPTION)
    add_model_argument(p)
    p.add_argument("--from", dest="start", type=positive_float, required=True, metavar="LAMBDA",
                   help="first mesh frequency")
    p.add_argument("--to", dest="stop", type=positive_float, required=True, metavar="LAMBDA",
                   help="last mesh frequency")
    p.add_argument("--step", type=finite_float, required=True, metavar="H",
                   help="step size; the sweep runs from --from towards --to whatever its sign")
    p.add_argument("--transient", type=nonnegative_int, default=300, metavar="M",
                   help="periods discarded at every step (default 300)")
    p.add_argument("--record", type=positive_int, default=64, metavar="K",
                   help="Poincaré samples recorded at every step (default 64)")
    p.add_argument("--start", dest="initial", type=float_list(), default=None, metavar=STATE_METAVAR,
                   help=f"state at t = 0 of the first step: {STATE_HELP} (default all zeros)")
    p.add_argument("--start-on-branch", metavar="CSV", default=None,
                   help="start on a harmonic-balance orbit: a branch CSV written by `hbm --out` (its JSON "
                        "record beside it); the stable point nearest to --from is used")
    p.add_argument("--prerun", type=nonnegative_int, default=None, metavar="M",
                   help="extra periods at the first step of every chunk (default: --transient)")
    p.add_argument("--steps-per-period", type=positive_int, default=DEFAULT_STEPS_PER_PERIOD, metavar="S",
                   help=f"RK4 steps per mesh period (default {DEFAULT_STEPS_PER_PERIOD})")
    p.add_argument("--max-period", type=positive_int, default=64, metavar="ETA",
                   help="largest period multiple tried (default 64)")
    p.add_argument("--no-lyapunov", action="store_true", help="skip the Lyapunov exponents")
    p.add_argument("--json", action="store_true", help="print JSON (arrays of every step) instead of a table")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="write the bifurcation diagram (the --coordinate against Lambda)")
    p.add_argument("--coordinate", default="0", metavar="NAME",
                   help="state component plotted: a coordinate or velocity name (p1, stage2, p1') or a 0-based "
                        "index into N coordinates then N velocities (default 0, the first coordinate)")
    p.add_argument("--out", metavar="DIR", default=None,
                   help="write every finished step to DIR as it completes (NPZ records + sweep.json)")
    p.add_argument("--resume", action="store_true",
                   help="continue the interrupted sweep in --out DIR: stored steps are checked, damaged ones "
                        "recomputed (without --resume a DIR holding a sweep is refused)")
    p.add_argument("--workers", type=positive_int, default=1, metavar="K",
                   help="processes over contiguous chunks of the range (default 1: one sequential sweep)")
    p.add_argument("--progress", action="store_true", help="report every step on stderr")


def start_on_branch(csv_path: str, mesh_frequency: float):
    """State x(0) of the stable orbit of a saved branch nearest to ``mesh_frequency``."""
    import json
    from pathlib import Path

    import numpy as np

    from ..results import load_branch

    path = Path(csv_path)
    index = path.with_name("branch.json")
    if not path.is_file() or not index.is_file():
        raise ParameterError(f"--start-on-branch: expected a branch CSV written by `hbm --out` with branch.json "
                             f"beside it, got {csv_path!r}")
    try:
        records = {r["file"]: r for r in json.loads(index.read_text())["branches"]}
    except (ValueError, KeyError, TypeError) as exc:  # a damaged branch.json: say which, not a traceback
        raise ParameterError(f"--start-on-branch: {index} is not a readable branch manifest "
                             f"({type(exc).__name__}); expected the branch.json `hbm --out` writes") from None
    if path.name not in records:
        raise ParameterError(f"--start-on-branch: {path.name} is not listed in {index}")
    branch = load_branch(path, records[path.name])
    if branch.stable is None:
        raise ParameterError(f"--start-on-branch: {csv_path} was traced without stability; trace it with "
                             "--stability product or cvodes to start on a stable point")
    stable = np.flatnonzero(branch.stable)
    if stable.size == 0:
        raise ParameterError(f"--start-on-branch: {csv_path} has no stable point to start on")
    k = int(stable[np.argmin(np.abs(branch.mesh_frequency[stable] - mesh_frequency))])
    lam = float(branch.mesh_frequency[k])
    if abs(lam - mesh_frequency) > 0.05:
        raise ParameterError(f"--start-on-branch: the stable point of {csv_path} nearest to --from "
                             f"{mesh_frequency:g} is at {lam:.4g}; start the sweep there")
    print(f"starting on the {branch.period_multiple}T orbit at mesh frequency {lam:.6g} of {csv_path}",
          file=sys.stderr)
    return branch.orbit(k).state(0.0)


def run(args) -> int:
    if args.resume and args.out is None:
        raise ParameterError("--resume needs --out DIR (the directory of the sweep to continue)")
    # a path that cannot be written, or a used --out without --resume, fails before any computing
    check_outputs(out=args.out, plot=args.plot, resume=args.resume, holds=("sweep.json", "a sweep"))
    model = read_model(args)
    system = model.system()
    if args.start_on_branch is not None:
        if args.initial is not None:
            raise ParameterError("--start and --start-on-branch exclude each other; give one")
        args.initial = list(start_on_branch(args.start_on_branch, args.start))
    check_state("--start", args.initial, system)
    coordinate = coordinate_index("--coordinate", args.coordinate, system.state_names)
    if args.step == 0:
        raise ParameterError("--step: expected a non-zero step size, got 0")
    step = abs(args.step) if args.stop >= args.start else -abs(args.step)
    # one line per finished step (a log of the sweep), closed here: the sweep does not close meters
    meter = TextProgress(lines=True) if args.progress else None
    try:
        result = sweep(
            system, start=args.start, stop=args.stop, step=step, initial_state=args.initial,
            transient=args.transient, record=args.record, steps_per_period=args.steps_per_period,
            lyapunov=not args.no_lyapunov, max_period_multiple=args.max_period, out_dir=args.out, resume=args.resume,
            workers=args.workers, prerun=args.prerun, progress=meter,
            metadata={"model": model.name, "model_file": model.source},
        )
    finally:
        if meter is not None:
            meter.close()
    if args.plot:
        _plot(result, args.plot, coordinate, model.name)
    if args.json:
        out = {"model": model.name, "source": model.source}
        out.update(result.to_dict())
        print_json(out)
        return 0
    print(f"{'Lambda':>9}  {'motion':>14}  {'lyapunov':>10}  {'per mesh period':>15}")
    for lam, kind, ly, lyp in zip(result.mesh_frequency, result.labels(), result.lyapunov,
                                  result.lyapunov_per_mesh_period):
        print(f"{lam:9.5g}  {kind:>14}  {ly:10.4g}  {lyp:15.4g}")
    print(f"{len(result.mesh_frequency)} steps in {result.seconds:.2f} s", file=sys.stderr)
    return 0


def _plot(result, path, coordinate, title):
    from matplotlib.figure import Figure

    from ..plotting.bifurcation import plot_bifurcation, plot_lyapunov

    fig = Figure(figsize=(7.5, 6.0), constrained_layout=True)
    ax1, ax2 = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1]})
    plot_bifurcation(result, ax=ax1, coordinate=coordinate)
    ax1.set_title(title)
    ax1.set_xlabel("")
    if result.options.get("lyapunov", True):
        plot_lyapunov(result, ax=ax2)
        ax2.set_ylabel("Lyapunov exp.")
    save_figure(fig, path)


#: The sub-command's help line and description.
_HELP = "sweep the mesh frequency by numerical integration: Poincaré samples, period, Lyapunov exponent"
_DESCRIPTION = (
    "Step Lambda from --from to --to, each step starting from the previous final state; "
    "discard --transient periods, record --record Poincaré samples, classify the period "
    "multiple and the largest Lyapunov exponent (as the paper's Figs. 8, 12, 17)."
)
