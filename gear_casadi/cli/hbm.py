"""``gear-casadi hbm MODEL``: harmonic-balance frequency response with stability.

A periodic model gets its branches of nT orbits (Floquet stability); a quasi-periodic one
(meshes on incommensurate base frequencies) its branch of tori (:mod:`.tori`).  With
``--switch`` the tori born at the Neimark-Sacker points of the periodic branches are followed too.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace

import numpy as np

from ._common import (HARMONIC_SET_SPELLINGS, STATE_HELP, STATE_METAVAR, add_continuation_arguments,
                      add_model_argument, largest_dynamic_factors, branch_dynamic_factors, check_outputs, check_state, continuation_options,
                      float_list, harmonic_set, harmonic_set_label, positive_float, positive_int, print_json,
                      read_model, save_coordinate_panels, stability_options)


def harmonics_count(text: str):
    """``--harmonics``: a positive integer, or ``auto`` (R chosen per branch by error)."""
    if text.strip().lower() == "auto":
        return "auto"
    return positive_int(text)


def start_choice(text: str):
    """``--start-on``: lowest, highest, ni, auto, or a state (comma-separated numbers)."""
    word = text.strip().lower()
    if word in ("lowest", "highest", "ni", "auto"):
        return word
    try:
        return float_list()(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(
            f"expected lowest, highest, ni, auto or a state ({STATE_HELP}), got {text!r}") from None


def register(sub) -> None:
    p = sub.add_parser("hbm", help="harmonic-balance branches of nT motions with Floquet stability")
    add_model_argument(p)
    p.add_argument("--period-multiple", type=positive_int, default=1, metavar="ETA",
                   help="eta of the eta-T motion to start with (default 1)")
    p.add_argument("--harmonics", type=harmonics_count, default=None, metavar="R",
                   help="harmonics R of Lambda/eta per coordinate, or 'auto': R per branch chosen so that the HB "
                        "orbits lie within --target-distance of the shot exact orbits (default 12, raised to 4 "
                        "times the highest excitation harmonic where the excitation sits higher in the series, "
                        "e.g. 248 of Lambda/62 on a train whose excitation repeats every 62 mesh periods, and "
                        "said so; a count below an excitation frequency is refused)")
    p.add_argument("--target-distance", type=positive_float, default=1e-4, metavar="D",
                   help="with --harmonics auto: largest distance max_t |x_HB - x_shoot| accepted at the "
                        "sample points of a branch (default 1e-4)")
    p.add_argument("--samples", type=positive_int, default=None, metavar="Q",
                   help="time samples per motion period (default: next power of two of 8(R + eta), >= 128)")
    p.add_argument("--from", dest="start", type=positive_float, default=0.5, metavar="LAMBDA",
                   help="mesh frequency to start at (default 0.5)")
    p.add_argument("--to", dest="stop", type=positive_float, default=4.5, metavar="LAMBDA",
                   help="mesh frequency to continue towards (default 4.5)")
    p.add_argument("--start-state", type=float_list(), default=None, metavar=STATE_METAVAR,
                   help=f"reach the branch by integrating from this state ({STATE_HELP}) at --at, then trace "
                        "it both ways within [--from, --to] (isolated branches such as 3T islands)")
    p.add_argument("--at", type=positive_float, default=None, metavar="LAMBDA",
                   help="mesh frequency of the --start-state integration")
    p.add_argument("--start-on", type=start_choice, default=None, metavar="lowest|highest|ni|auto|STATE",
                   help="which orbit at --from starts the branch where several coexist: 'ni' (default) the one "
                        "integration from rest reaches, 'lowest' / 'highest' the smallest / largest r.m.s. of "
                        "those the starts find, 'auto' the first start that converges (Newton from the static "
                        f"configuration first), or STATE the one integration from that state reaches ({STATE_HELP}); "
                        "given with --period-multiple ETA > 1, the ETA-T orbit is sought at --from directly "
                        "(e.g. a rattle 2T seeded by integration) instead of through the 1T period-doublings")
    p.add_argument("--switch", action="store_true",
                   help="also follow every branch born at a period-doubling (1T -> 2T -> 4T ...), and the branch "
                        "of tori born at every Neimark-Sacker point within [--from, --to] (a torus that fails to "
                        "start is a warning, and the exit status is 1)")
    p.add_argument("--tori", action=argparse.BooleanOptionalAction, default=True,
                   help="with --switch, follow the tori born at the Neimark-Sacker points (default; --no-tori: the "
                        "periodic branches only)")
    p.add_argument("--harmonic-set", type=harmonic_set, default=None, metavar="SET",
                   help=f"the 2-D harmonic set of quasi-periodic branches: {HARMONIC_SET_SPELLINGS} (default: "
                        "box:10x10 for a model with incommensurate meshes; for the tori of --switch a box of the "
                        "orbit's harmonics, at most 6 eta, by 4)")
    p.add_argument("--max-period-multiple", type=positive_int, default=4, metavar="ETA",
                   help="deepest period multiple followed with --switch (default 4)")
    add_continuation_arguments(p, max_points=20000, max_points_help="points per branch at most",
                               stability_help="Floquet method at every point of a periodic branch (default: product "
                                              "over smooth segments; none: no stability, so no special points and "
                                              "no switches)", stability_default=None)
    p.add_argument("--torus-stability", choices=("lyapunov", "none"), default="lyapunov",
                   help="stability of every torus of a quasi-periodic branch: lyapunov (default), the largest "
                        "Lyapunov exponents of the torus's variational equation at every point, about 10-20 times "
                        "the cost of the torus itself; none: the tori alone")
    p.add_argument("--vm", dest="compiled", action="store_const", const=False, default="auto",
                   help="evaluate the equations in CasADi's virtual machine (default: as generated C, gcc, cached, "
                        "where a compiler exists)")
    p.add_argument("--compiled", dest="compiled", action="store_const", const=True,
                   help="require generated C (an error without a working compiler); C is the default already, "
                        "so this flag only forces it (kept for one release)")
    p.add_argument("--json", action="store_true",
                   help="print the branches as JSON on stdout (per coordinate rms and mean, per mesh the "
                        "dynamic factor at every point)")
    p.add_argument("--out", metavar="DIR",
                   help="write each branch to DIR as soon as it is finished (branch_K.csv, listed in branch.json); "
                        "the branch files of an earlier run in DIR are replaced")
    p.add_argument("--plot", metavar="FILE",
                   help="write the frequency-response figure (PNG, one panel per coordinate)")
    p.add_argument("--certify", action=argparse.BooleanOptionalAction, default=None,
                   help="relocate every special point on the exact orbit (shooting on the CVODES flow map) and "
                        "report the certified Lambda, the exact multiplier and the distance from the HB location "
                        "(default: on with --out, off otherwise; --no-certify turns it off)")
    p.add_argument("--progress", action="store_true", help="show a progress meter on stderr")
    p.set_defaults(run=run)


def run(args) -> int:
    from ..progress import TextProgress
    from ..limits import resolve_harmonics
    from ..periodic.branch import BranchEnd
    from ..results.store import BranchWriter

    # a path that cannot be written fails now, not after the computation
    check_outputs(out=args.out, plot=args.plot)
    model = read_model(args)
    system = model.system()
    if system.is_quasi_periodic:
        from .tori import run_quasi_periodic

        progress = TextProgress() if args.progress else None
        try:
            return run_quasi_periodic(model, system, args, traced=_traced_call, progress=progress)
        finally:
            if progress is not None:
                progress.close()
    from ..errors import ParameterError

    if args.harmonic_set is not None and not (args.switch and args.tori):
        raise ParameterError(f"--harmonic-set: chooses the harmonic set of quasi-periodic branches; {model.name} is "
                             "periodic (one base frequency): give --switch (without --no-tori) to follow the tori born at its "
                             "Neimark-Sacker points, or leave --harmonic-set out")
    args.stability = args.stability or "product"
    notes = []
    if args.harmonics != "auto":
        # the 1T series from the static configuration, or the eta-T series through --start-state
        eta = args.period_multiple if args.start_state is not None else 1
        args.harmonics, note = resolve_harmonics(system, args.harmonics, eta, "--harmonics")
        if note:
            notes.append(note)  # in the text and the JSON
    opts = continuation_options(args)
    step = opts.step
    if args.certify is None:
        args.certify = bool(args.out)
    meta = {"model": {"name": model.name, "source": model.source, "form": model.form},
            "options": {"period_multiple": args.period_multiple, "harmonics": args.harmonics,
                        "samples": args.samples, "from": args.start, "to": args.stop, "switch": args.switch,
                        "max_period_multiple": args.max_period_multiple, "step": step,
                        "max_step": args.max_step, "stability": args.stability,
                        "compiled": args.compiled, "certify": args.certify,
                        **({"harmonic_set": harmonic_set_label(args.harmonic_set)} if args.harmonic_set else {}),
                        **({"tori": args.tori, "torus_stability": args.torus_stability} if args.switch else {}),
                        "start_on": "ni" if args.start_on is None else args.start_on,
                        **({"target_distance": args.target_distance} if args.harmonics == "auto" else {})},
            **({"notes": notes} if notes else {})}
    # largest mesh force over each orbit / static mesh force (None for a dimensionless model),
    # per branch as it is finished: (branch, factor) pairs, matched by identity below
    computed: list[tuple[object, dict | None]] = []
    # every branch is written as soon as it is finished (an earlier run in --out is replaced
    # when the first one is), so a kill keeps every finished branch
    writer = BranchWriter(args.out, metadata=meta) if args.out else None

    def on_branch(branch) -> None:
        factor = branch_dynamic_factors(model, system, [branch])[0]
        computed.append((branch, factor))
        if writer is not None:
            path = writer.add(branch, {"dynamic_factor": factor})
            print(f"wrote {path}", file=sys.stderr)

    progress = TextProgress() if args.progress else None
    try:
        fr, sigint = _traced(model, system, args, opts, progress, on_branch)
    finally:
        if progress is not None:
            progress.close()

    def factor_of(branch):
        for seen, factor in computed:
            if seen is branch:
                return factor
        return branch_dynamic_factors(model, system, [branch])[0]

    factors = [factor_of(b) for b in fr.branches]
    stopped = sigint or _interrupted_branch(fr)
    tori, switches, torus_factors = [], None, []
    if args.switch and args.tori and not stopped:
        from .tori import torus_switches

        def on_torus(torus) -> None:
            factor = torus.dynamic_factors(model, system)
            factor = None if factor is None else {k: v.tolist() for k, v in factor.items()}
            torus_factors.append(factor)
            if writer is not None:
                print(f"wrote {writer.add(torus, {'dynamic_factor': factor})}", file=sys.stderr)

        progress = TextProgress() if args.progress else None
        try:
            (tori, switches), sigint = _traced_call(torus_switches, system, fr.branches, args, progress=progress,
                                                    on_torus=on_torus)
        finally:
            if progress is not None:
                progress.close()
        stopped = sigint or any(str(t.end) == "interrupted" for t in tori)
        first = len(fr.branches)  # the tori follow the periodic branches in the output and the files
        for s in switches:
            if s["branch"] is not None:
                s["branch"] += first
        failed = [f"no torus started at the Neimark-Sacker point of branch {s['parent_branch']} at Lambda = "
                  f"{s['mesh_frequency']:.6f} ({s['error']})" for s in switches if not s["started"]]
        failed += [f"the torus from the Neimark-Sacker point at Lambda = {s['mesh_frequency']:.6f} (branch "
                   f"{s['branch']}) ended short ({tori[s['branch'] - first].end}): "
                   f"{tori[s['branch'] - first].message}" for s in switches if s["started"] and not s["success"]]
        if failed:
            fr = replace(fr, success=False, message="; ".join(([] if fr.success else [fr.message]) + failed))
    # a branch that ended anywhere but a bound it was asked for, its parent or its own start
    # (e.g. at max_points) is short of the request even when the library calls it a success
    short = [f"branch {k} ended short ({b.end}): {b.message}" for k, b in enumerate(fr.branches)
             if b.success and not BranchEnd(b.end).complete]
    if short:
        fr = replace(fr, success=False, message="; ".join(([] if fr.success else [fr.message]) + short))
    if writer is not None and not stopped:  # an interrupted run's manifest stays incomplete
        writer.finish(success=fr.success, message=fr.message,
                      **({} if switches is None else {"torus_switches": switches}))
        print(f"wrote {writer.manifest}", file=sys.stderr)
    if args.plot:
        _plot(fr, model, args.plot)
    if args.json:
        print_json({**meta, "success": fr.success, "message": fr.message,
                    "branches": [{"kind": "periodic", **b.summary(), "dynamic_factor": f}
                                 for b, f in zip(fr.branches, factors)]
                                + [{**t.summary(), "dynamic_factor": f} for t, f in zip(tori, torus_factors)],
                    **({} if switches is None else {"torus_switches": switches})})
    else:
        _print_text(fr, model, factors, notes)
        if switches is not None:
            from .tori import print_torus_branch

            for k, (t, f) in enumerate(zip(tori, torus_factors)):
                print_torus_branch(len(fr.branches) + k, t, f)
            if not switches:
                print("no Neimark-Sacker point within the range: no torus to follow")
    if stopped:  # what was finished is written above; Ctrl-C cut the work short
        print(f"interrupted: {fr.message}", file=sys.stderr)
        return 130
    if not fr.success:
        # where and why the analysis ended short, in the JSON case too (the branches found are kept)
        print(f"numerical failure: {fr.message}", file=sys.stderr)
    return 0 if fr.success else 1


def _traced(*args):
    """``(_analyse(*args), whether a SIGINT arrived during it)`` (see :func:`_traced_call`)."""
    return _traced_call(_analyse, *args)


def _traced_call(func, *args, **kwargs):
    """``(func(*args, **kwargs), whether a SIGINT arrived during it)``.

    The analysis keeps what it finished when interrupted and returns it; the guard around it
    records the signal wherever it landed (the guards inside share the record), so that the
    command can exit 130 without reading messages.  A SIGINT before anything was finished
    propagates (KeyboardInterrupt: exit 130).
    """
    from ..interrupt import guard

    done = []
    try:
        with guard():
            done.append(func(*args, **kwargs))
    except KeyboardInterrupt:
        if not done:
            raise
        return done[0], True
    return done[0], False


def _interrupted_branch(fr) -> bool:
    """A branch ended INTERRUPTED, or the measurement of its accuracy was."""
    from ..periodic.branch import BranchEnd

    return any(b.end == BranchEnd.INTERRUPTED or bool((b.accuracy or {}).get("interrupted")) for b in fr.branches)


def _analyse(model, system, args, opts, progress, on_branch=None):
    """The FrequencyResponse the options ask for, traced on ``system`` (the model's).

    ``on_branch(branch)`` is called with every branch of the result as soon as it is finished.
    """
    from ..periodic.analysis import FrequencyResponse, branch_from_state, frequency_response
    from ..periodic.certify import CertifyOptions
    from ..periodic.options import HarmonicBalanceOptions
    from ..errors import ParameterError
    from ..limits import check_period_multiple

    stability = stability_options(args)
    eta = check_period_multiple(args.period_multiple, "--period-multiple")
    check_period_multiple(args.max_period_multiple, "--max-period-multiple")
    certify = CertifyOptions() if getattr(args, "certify", False) else None
    if args.start_state is not None:
        if args.start_on is not None:
            raise ParameterError("--start-on picks the orbit at --from; with --start-state the branch is reached "
                                 "by integrating from that state at --at: give one of the two")
        if args.harmonics == "auto":
            raise ParameterError("--harmonics auto applies to branches traced from the static configuration; "
                                 "give a number with --start-state")
        if args.at is None:
            raise ParameterError("--start-state needs --at LAMBDA, the mesh frequency to integrate at")
        check_state("--start-state", args.start_state, system)
        lo, hi = min(args.start, args.stop), max(args.start, args.stop)
        if not lo <= args.at <= hi:
            raise ParameterError(f"--at {args.at:g} must lie within [--from, --to] = [{lo:g}, {hi:g}]")
        br = branch_from_state(system, args.start_state, args.at, period_multiple=eta, start=lo, stop=hi,
                               harmonics=args.harmonics, continuation=opts, stability=stability,
                               progress=progress, compiled=args.compiled, certify=certify)
        if on_branch is not None:
            on_branch(br)
        return FrequencyResponse((br,), br.success, br.message)
    if args.at is not None:
        raise ParameterError("--at only applies with --start-state")
    start_on = "ni" if args.start_on is None else args.start_on
    if not isinstance(start_on, str):
        check_state("--start-on", start_on, system)
    hb = HarmonicBalanceOptions(harmonics=args.harmonics, samples=args.samples, compiled=args.compiled,
                                start_on=start_on, target_distance=args.target_distance)
    if eta > 1 and args.start_on is None and eta & (eta - 1) == 0:
        # 2^k T branches are born at period-doublings of the 1T branch: follow them there
        def kept(branch):  # only the branches the result keeps are reported
            if on_branch is not None and (args.switch or branch.period_multiple == eta):
                on_branch(branch)

        fr = frequency_response(system, start=args.start, stop=args.stop, switch=True, max_period_multiple=eta,
                                harmonic_balance=hb, continuation=opts, stability=stability, certify=certify,
                                progress=progress, on_branch=kept)
        if not args.switch:
            keep = tuple(b for b in fr.branches if b.period_multiple == eta)
            fr = FrequencyResponse(keep, fr.success, fr.message)
        return fr
    if eta > 1 and args.start_on is None:
        raise ParameterError(f"--period-multiple {eta}: {eta}T motions are not reached from the static "
                             "configuration or by period-doubling; give --start-on (e.g. ni: the {eta}T motion "
                             "integration from rest reaches at --from) or --start-state and --at (an initial "
                             "state that integrates to a {eta}T motion)".replace("{eta}", str(eta)))
    return frequency_response(system, start=args.start, stop=args.stop, period_multiple=eta, switch=args.switch,
                              max_period_multiple=args.max_period_multiple, harmonic_balance=hb, continuation=opts,
                              stability=stability, certify=certify, progress=progress, on_branch=on_branch)


def _print_text(fr, model, factors, notes=()) -> None:
    print(f"model: {model.name}")
    for note in notes:
        print(f"note: {note}")
    for k, (b, factor) in enumerate(zip(fr.branches, factors)):
        lam = b.mesh_frequency
        print(f"branch {k}: {b.period_multiple}T, {len(b)} points, Lambda in [{lam.min():.4f}, {lam.max():.4f}], "
              f"{b.elapsed:.2f} s, {b.message}")
        if b.origin:
            print(f"  origin: {b.origin}")
        if b.start_method:
            print(f"  first orbit found by: {b.start_method}")
        known = bool(np.all(np.isfinite(b.max_multiplier)))
        unstable = b.stability_intervals(stable=False, exact=True) if known else []
        if not known:
            print("  stability not computed")
        elif unstable:
            print("  unstable along the branch: " + ", ".join(f"({a:.4f}, {c:.4f})" for a, c in unstable))
        line = largest_dynamic_factors(factor, lam) if factor else None
        if line:
            print(line)
        if b.accuracy is not None and b.accuracy.get("distance") is not None:
            acc = b.accuracy
            verdict = f"{'within' if acc['reached'] else 'NOT within'} the target {acc['target']:.2g}"
            if acc.get("segments"):
                print(f"  harmonics chosen by error per segment: HB-vs-shooting distance {acc['distance']:.2g} "
                      f"({verdict}; R = {acc['tried'][0][0]} first gave {acc['tried'][0][1]:.2g})")
                for seg in acc["segments"]:
                    lo, hi = seg["parameter"]
                    d = seg["distance"]
                    print(f"    R = {seg['harmonics']:3d} from {b.parameter} = {lo:.4f} to {hi:.4f} "
                          f"(points {seg['rows'][0]}-{seg['rows'][1]}): distance "
                          + ("unknown" if d is None else f"{d:.2g}"))
            else:
                print(f"  harmonics R = {b.harmonics} chosen by error: HB-vs-shooting distance {acc['distance']:.2g} "
                      f"({verdict}; tried " + ", ".join(f"R = {r}: {d:.2g}" for r, d in acc["tried"]) + ")")
        for p in b.special_points:
            print("  " + _special_line(p, b.parameter))


def _multiplier_text(mu: complex) -> str:
    if abs(mu.imag) > 5e-7:
        return f"mu = {mu.real:.6f}{mu.imag:+.6f}i, |mu| = {abs(mu):.6f}"
    return f"mu = {mu.real:+.6f}"


def _special_line(p, parameter: str = "mesh_frequency") -> str:
    """One special point: certified (exact location, exact multiplier, distance, method) or the HB one."""
    name = "Lambda" if parameter == "mesh_frequency" else parameter
    if p.certified:
        other = "" if p.certified_kind in (None, p.kind) else f"; on the exact orbit a {p.certified_kind}"
        line = (f"{p.kind:16s} {name} = {p.certified_value:.6f}  {_multiplier_text(p.exact_multiplier)}  "
                f"(exact, {p.certification}; HB {p.value:.6f}, distance {p.distance:.1e}{other})")
        mu, kind = p.exact_multiplier, p.certified_kind or p.kind
        target = -1.0 if kind == "period-doubling" else 1.0
        off = abs(abs(mu) - 1.0) if kind == "neimark-sacker" else abs(mu - target)
        if off > 1e-5 or p.certification != "shooting":
            line += f"\n    {p.certification_message}"  # why the multiplier is not at its critical value
        return line
    check = "" if p.cross_check is None else f", CVODES check {p.cross_check:.1e}"
    why = ("not certified" if p.certification is None
           else f"certification failed: {p.certification_message}")
    return f"{p.kind:16s} {name} = {p.value:.5f}  |mu| = {abs(p.multiplier):.4f}{check}  (HB, {why})"


def _plot(fr, model, path) -> None:
    from ..plotting.branches import plot_frequency_response

    what = f"R = {fr.branches[0].harmonics}"
    if any(b.accuracy is not None for b in fr.branches):
        used = sorted({b.harmonics_at(i) for b in fr.branches for i in range(len(b))})
        what = (f"R = {used[0]} to {used[-1]}" if len(used) > 1 else f"R = {used[0]}") + ", chosen by error"
    save_coordinate_panels(
        path, lambda ax, i, legend: plot_frequency_response(fr.branches, ax=ax, coordinate=i, legend=legend),
        f"{model.name}: harmonic balance, {what}", n_panels=model.n_dof)
