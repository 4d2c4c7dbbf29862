"""The quasi-periodic part of ``gear-casadi hbm``: branches of tori, and the tori born at Neimark-Sacker points.

* A model whose system ``is_quasi_periodic`` (meshes on incommensurate base frequencies) gets
  its branch of forced tori over ``--from`` .. ``--to`` (:func:`run_quasi_periodic`), on the
  harmonic set of ``--harmonic-set`` (default the library's, box 10 x 10).  The options of
  periodic harmonic balance alone are refused with a message naming them
  (:func:`check_quasi_periodic_options`).
* ``hbm --switch`` on a periodic model follows, after the periodic branches, the torus born at
  every located Neimark-Sacker point within the range (:func:`torus_switches`); a torus that
  fails to start is a warning and a record, and makes the exit status 1.
"""

from __future__ import annotations

import sys
from fractions import Fraction

import numpy as np

from ..errors import ConvergenceError, ParameterError
from ..interrupt import interrupted
from ._common import harmonic_set_label, largest_dynamic_factors, print_json, torus_continuation_options

__all__ = ["check_quasi_periodic_options", "print_torus_branch", "run_quasi_periodic", "torus_stability",
           "torus_switches"]


def _given(args) -> list[str]:
    """The periodic-only options given on the command line (values other than their defaults)."""
    out = []
    if args.period_multiple != 1:
        out.append("--period-multiple")
    if args.harmonics is not None:
        out.append("--harmonics")
    if args.target_distance != 1e-4:
        out.append("--target-distance")
    if args.samples is not None:
        out.append("--samples")
    if args.start_state is not None:
        out.append("--start-state")
    if args.at is not None:
        out.append("--at")
    if args.start_on is not None:
        out.append("--start-on")
    if args.switch:
        out.append("--switch")
    if not args.tori:
        out.append("--no-tori")
    if args.max_period_multiple != 4:
        out.append("--max-period-multiple")
    if args.compiled is True:
        out.append("--compiled")
    if args.stability is not None:
        out.append("--stability")
    if args.plot:
        out.append("--plot")
    return out


#: branch points integrated by ``--certify`` (spread along the branch, stable ones)
ACCURACY_POINTS = 3


def check_quasi_periodic_options(args, system) -> None:
    """Raise ParameterError naming the first option that only means something for periodic harmonic balance.

    Refused with a quasi-periodic model: --period-multiple, --harmonics, --target-distance,
    --samples, --start-state, --at, --start-on, --switch, --no-tori, --max-period-multiple,
    --compiled, --stability (Floquet; the tori's is --torus-stability) and --plot (not drawn for
    tori yet).  --certify (the default with --out) checks the tori against integration
    (:func:`gear_casadi.periodic.quasi.accuracy.torus_accuracy`); --no-certify and --vm are accepted.
    """
    given = _given(args)
    if given:
        bases = ", ".join(_label(b) for b in system.base_frequencies)
        raise ParameterError(
            f"{given[0]}: {system.name} is quasi-periodic (base frequencies {bases} times Lambda), so hbm traces its "
            "branch of tori; the option applies to periodic harmonic balance only (for tori: --harmonic-set, "
            "--from, --to, --step, --max-step, --max-points, --torus-stability, --json, --out)")


def _label(x: Fraction) -> str:
    x = Fraction(x)
    return str(x.numerator) if x.denominator == 1 else f"{x.numerator}/{x.denominator}"


def torus_stability(args):
    """The ``stability`` of the torus functions: "lyapunov", or None with ``--torus-stability none``."""
    return None if args.torus_stability == "none" else "lyapunov"


def _factor(model, system, branch):
    """The torus branch's dynamic factors as lists (None without units or element forces)."""
    factors = branch.dynamic_factors(model, system)
    return None if factors is None else {k: v.tolist() for k, v in factors.items()}


def run_quasi_periodic(model, system, args, *, traced, progress=None) -> int:
    """``hbm`` on a quasi-periodic model: the branch of forced tori, printed and stored; returns the exit status.

    ``traced(func, *args)`` runs ``func`` and returns ``(result, interrupted)`` (Ctrl-C keeps what
    was traced).  Exit 0 when the branch reached ``--to``; 1 when it ended short (where and why on
    stderr); 130 after Ctrl-C (the finished branch is written, the manifest left incomplete).
    """
    from ..periodic.quasi.analysis import DEFAULT_FORCED_SET, torus_branch
    from ..results.store import BranchWriter

    check_quasi_periodic_options(args, system)
    hset = args.harmonic_set or DEFAULT_FORCED_SET
    opts = torus_continuation_options(args)
    stability = torus_stability(args)
    meta = {"model": {"name": model.name, "source": model.source, "form": model.form},
            "kind": "quasi-periodic",
            "base_frequencies": [_label(b) for b in system.base_frequencies],
            "options": {"harmonic_set": harmonic_set_label(hset), "from": args.start, "to": args.stop,
                        "step": opts.step, "max_step": opts.max_step, "max_points": opts.max_points,
                        "torus_stability": "lyapunov" if stability else "none"}}
    writer = BranchWriter(args.out, metadata=meta) if args.out else None

    def compute():
        return torus_branch(system, start=args.start, stop=args.stop, harmonic_set=hset, continuation=opts,
                            stability=stability, progress=progress)

    branch, stopped = traced(compute)
    check = args.certify if args.certify is not None else bool(args.out)
    if check and not stopped and len(branch):
        from dataclasses import replace

        from ..periodic.quasi.accuracy import torus_accuracy

        try:
            accuracy, stopped = traced(torus_accuracy, system, branch, points=ACCURACY_POINTS)
        except KeyboardInterrupt:  # the branch is kept and written; its accuracy was not measured
            accuracy, stopped = None, True
        if accuracy is not None:
            branch = replace(branch, accuracy={**accuracy.to_dict(), **({"interrupted": True} if stopped else {})})
        elif stopped:
            branch = replace(branch, accuracy={"interrupted": True, "points": [], "unmeasured": ["interrupted"]})
    factor = _factor(model, system, branch) if len(branch) else None
    if writer is not None and len(branch):
        print(f"wrote {writer.add(branch, {'dynamic_factor': factor})}", file=sys.stderr)
    stopped = stopped or str(branch.end) == "interrupted"
    if writer is not None and not stopped:
        writer.finish(success=branch.success, message=branch.message)
        print(f"wrote {writer.manifest}", file=sys.stderr)
    if args.json:
        print_json({**meta, "success": branch.success, "message": branch.message,
                    "branches": [{**branch.summary(), "dynamic_factor": factor}]})
    else:
        print(f"model: {model.name}")
        print_torus_branch(0, branch, factor)
    if stopped:
        print(f"interrupted: {branch.message}", file=sys.stderr)
        return 130
    if not branch.success:
        print(f"numerical failure: the branch of tori ended short ({branch.end}): {branch.message}", file=sys.stderr)
        return 1
    return 0


def torus_switches(system, branches, args, *, progress=None, on_torus=None):
    """The tori born at the Neimark-Sacker points of ``branches`` whose orbit lies within [--from, --to].

    Each is traced by :func:`gear_casadi.tori_from_neimark_sacker` over the run's range, on
    ``--harmonic-set`` (default: the library's, from the orbit's harmonics).  ``on_torus(branch)``
    is called with each as soon as it is finished.  Returns ``(tori, switches)``: the TorusBranch
    list and one record per point: ``parent_branch`` (index in ``branches``), ``period_multiple``,
    ``mesh_frequency``, ``multiplier`` ([re, im]), ``started``, ``branch`` (index in ``tori`` or
    None; hbm shifts it to the index among all the branches it reports), ``success`` and ``error``
    (why it did not start, or None).
    """
    from ..periodic.quasi.analysis import tori_from_neimark_sacker

    lo, hi = sorted((args.start, args.stop))
    opts = torus_continuation_options(args)
    tori, switches = [], []
    for k, parent in enumerate(branches):
        for point in parent.neimark_sackers():
            if not lo <= point.mesh_frequency <= hi:
                continue
            rec = {"parent_branch": k, "period_multiple": int(point.period_multiple),
                   "mesh_frequency": float(point.mesh_frequency),
                   "multiplier": [float(point.multiplier.real), float(point.multiplier.imag)],
                   "started": False, "branch": None, "success": False, "error": None}
            try:
                tb = tori_from_neimark_sacker(system, point, start=lo, stop=hi, harmonic_set=args.harmonic_set,
                                              continuation=opts, stability=torus_stability(args), progress=progress)
            except KeyboardInterrupt:  # keep the tori finished so far (the caller's guard reports the signal)
                return tori, switches
            except (ConvergenceError, ParameterError, np.linalg.LinAlgError) as exc:
                rec["error"] = f"{type(exc).__name__}: {exc}"
                print(f"warning: no torus started at the Neimark-Sacker point of branch {k} "
                      f"({point.period_multiple}T) at Lambda = {point.mesh_frequency:.6f}: {exc}", file=sys.stderr)
                switches.append(rec)
                continue
            rec.update(started=True, branch=len(tori), success=bool(tb.success))
            tori.append(tb)
            switches.append(rec)
            if on_torus is not None:
                on_torus(tb)
            if str(tb.end) == "interrupted" or interrupted():
                return tori, switches
    return tori, switches


def _intervals(values: np.ndarray, flags) -> list[tuple[float, float]]:
    """(first, last) parameter values of the runs of consecutive points whose flag is True."""
    out, start = [], None
    for i, f in enumerate(flags):
        if f and start is None:
            start = i
        if not f and start is not None:
            out.append((float(values[start]), float(values[i - 1])))
            start = None
    if start is not None:
        out.append((float(values[start]), float(values[-1])))
    return out


def print_torus_branch(k: int, b, factor) -> None:
    """The text lines of quasi-periodic branch ``k``: points, range, base frequencies, stability, special points."""
    name = "Lambda" if b.parameter == "mesh_frequency" else b.parameter
    vals = b.parameter_values
    hs = b.harmonic_set
    if not len(b):
        print(f"branch {k}: quasi-periodic, 0 points, {b.message}")
        return
    print(f"branch {k}: quasi-periodic, {len(b)} points, {name} in [{vals.min():.4f}, {vals.max():.4f}], "
          f"{b.elapsed:.2f} s, {b.message}")
    if b.origin:
        print(f"  origin: {b.origin}")
    print(f"  harmonic set: {hs.kind} of orders {hs.orders[0]}x{hs.orders[1]} ({hs.size} coefficients per "
          f"coordinate), grid {b.grid[0]}x{b.grid[1]}")
    lam = b.mesh_frequency
    ratio = b.base_frequencies / lam[:, None]
    if b.free_frequency:
        print(f"  base frequencies: w1 = {ratio[0, 0]:.6g} Lambda, w2 (the torus's own) from {b.base_frequencies[0, 1]:.6g}"
              f" to {b.base_frequencies[-1, 1]:.6g} (w2/w1 from {ratio[0, 1] / ratio[0, 0]:.6f} to "
              f"{ratio[-1, 1] / ratio[-1, 0]:.6f})")
    else:
        print(f"  base frequencies: w1 = {ratio[0, 0]:.6g} Lambda, w2 = {ratio[0, 1]:.6g} Lambda")
    if b.stable is None:
        print("  stability not computed")
    else:
        unstable = _intervals(vals, [s is False for s in b.stable])
        neutral = sum(1 for s in b.stable if s is None)
        if unstable:
            print("  unstable along the branch: " + ", ".join(f"({a:.4f}, {c:.4f})" for a, c in unstable))
        if neutral:
            print(f"  stability undecided (an exponent within its error of zero, or not computed) at {neutral} points")
    if b.accuracy is not None:
        acc = b.accuracy
        where = ", ".join(f"{q['mesh_frequency']:.4f}" for q in acc.get("points", []))
        if where and acc.get("rms_error") is not None and acc.get("mean_error") is not None:
            print(f"  against integration ({acc.get('periods')} mesh periods at Lambda = {where}): r.m.s. within "
                  f"{acc.get('rms_error'):.2g}, mean within {acc.get('mean_error'):.2g} (relative)")
        for why in acc.get("unmeasured", []):
            print(f"  not checked against integration: {why}")
    line = largest_dynamic_factors(factor, lam) if factor else None
    if line:
        print(line)
    for p in b.special_points:
        print(f"  {p.kind:16s} {name} = {p.value:.5f}  (torus HB)")
