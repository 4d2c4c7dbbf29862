"""``gear-casadi simulate MODEL --mesh-frequency L``: numerical integration of one motion."""

from __future__ import annotations

import sys

import numpy as np

from ..ni.integration import (
    DEFAULT_ATOL, DEFAULT_PERIODS, DEFAULT_RTOL, DEFAULT_SAMPLES_PER_PERIOD, DEFAULT_SECTION_PERIODS, DEFAULT_TRANSIENT,
    METHODS,
    MIN_RECORD_EXCITATION_PERIODS, default_record, simulate,
)
from ..ni.integration import SETTLE_FACTOR
from ..ni.periodicity import PeriodStatus
from ..progress import TextProgress
from ._common import (
    STATE_HELP, STATE_METAVAR, add_model_argument, check_outputs, check_state, contact_summary, coordinate_backlash,
    coordinate_index, float_list, nonnegative_int, positive_float, positive_int, print_json, read_model,
    save_figure,
)

# Harmonics listed in the output, in orders of the mesh frequency.
_MAX_ORDER = 4.0
def register(sub) -> None:
    p = sub.add_parser(
        "simulate",
        help="integrate the equations of motion with CVODES at one mesh frequency",
        description="Integrate from rest (or --initial), discard a transient, detect the period on the "
                    "Poincaré section and report mean, Eq. (14a) r.m.s. and harmonic amplitudes.",
    )
    add_model_argument(p)
    p.add_argument("--mesh-frequency", "-L", type=positive_float, required=True, metavar="LAMBDA",
                   help="dimensionless mesh frequency Lambda")
    p.add_argument("--periods", type=positive_int, default=None, metavar="N",
                   help=f"mesh periods recorded after the transient, a multiple of the excitation period (default "
                        f"{DEFAULT_PERIODS}, rounded up to whole excitation periods, at least "
                        f"{MIN_RECORD_EXCITATION_PERIODS} of them)")
    p.add_argument("--transient", type=nonnegative_int, default=None, metavar="M",
                   help=f"mesh periods integrated and discarded first, a multiple of the excitation period "
                        f"(default {DEFAULT_TRANSIENT}, rounded up to whole excitation periods)")
    p.add_argument("--initial", type=float_list(), default=None, metavar=STATE_METAVAR,
                   help=f"initial state [p; p']: {STATE_HELP} (default rest, all zeros)")
    p.add_argument("--samples-per-period", type=positive_int, default=DEFAULT_SAMPLES_PER_PERIOD, metavar="S",
                   help=f"record samples per mesh period (default {DEFAULT_SAMPLES_PER_PERIOD})")
    p.add_argument("--max-period", type=positive_int, default=64, metavar="ETA",
                   help="largest period multiple tried by the period detection (default 64)")
    p.add_argument("--max-transient", type=nonnegative_int, default=None, metavar="M",
                   help="longest transient while the Poincaré samples still converge: the record is counted as "
                        "transient and integrated again until the motion settles, up to M mesh periods; a "
                        f"motion not settled by then exits 1 (default {SETTLE_FACTOR} x --transient)")
    p.add_argument("--section-periods", type=nonnegative_int, default=DEFAULT_SECTION_PERIODS, metavar="K",
                   help="for a motion without a period, excitation periods of the section and Lyapunov exponent "
                        f"integrated on to tell quasi-periodic from chaotic (default {DEFAULT_SECTION_PERIODS}; "
                        "0: skip)")
    p.add_argument("--rtol", type=positive_float, default=DEFAULT_RTOL, help=f"CVODES rtol (default {DEFAULT_RTOL:g})")
    p.add_argument("--atol", type=positive_float, default=DEFAULT_ATOL, help=f"CVODES atol (default {DEFAULT_ATOL:g})")
    p.add_argument("--method", choices=METHODS, default="adams", help="CVODES multistep method (default adams)")
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.add_argument("--plot", metavar="FILE", default=None,
                   help="write the four-panel orbit figure (time history, spectrum, phase plane, Poincaré map)")
    p.add_argument("--coordinate", default=None, metavar="NAME",
                   help="coordinate shown in the figure, by name (or 0-based index; default the first)")
    p.add_argument("--progress", action="store_true", help="report progress on stderr")
    p.set_defaults(run=run)


def summary(model, result, system=None) -> dict:
    """The JSON document ``simulate --json`` prints.

    Takes the model, the SimulationResult and the system integrated (default
    ``model.system()``).  Besides ``result.to_dict``: ``coordinates`` (names; ``mean`` and
    ``rms`` are lists in this order), ``min`` and ``max`` per coordinate, per element
    (``elements``) ``contact_loss`` and ``back_contact``, and ``dynamic_factor``
    ``{mesh: largest mesh force / static mesh force}`` over the recorded samples (None for
    a dimensionless model, a failed integration or a motion not settled).
    """
    out = {"model": model.name, "source": model.source}
    out.update(result.to_dict(max_order=_MAX_ORDER))
    N = result.n_dof
    out["coordinates"] = list(result.state_names[:N])
    out["dynamic_factor"] = None
    if len(result.x):
        p = result.x[:, :N]
        out.update({"min": p.min(axis=0).tolist(), "max": p.max(axis=0).tolist()})
        system = model.system() if system is None else system
        out.update(contact_summary(model, result.x, times=result.t, mesh_frequency=result.mesh_frequency,
                                   system=system))
        if result.success and result.period_status != PeriodStatus.NOT_SETTLED and len(result.x) >= 2:
            from ..model.forces import dynamic_factors

            system = model.system() if system is None else system
            # every recorded sample lies on the steady motion (the transient was discarded)
            out["dynamic_factor"] = dynamic_factors(model, system, result.t, result.x, result.mesh_frequency)
    out.update(shaft_harmonics(model, result, system))
    return out


def shaft_harmonics(model, result, system=None) -> dict:
    """``shaft_harmonics``: per turning shaft (and planet), the amplitudes (rad) of its vibratory rotation
    about the running motion at the ``orders`` of the coordinates' ``amplitudes``, from the same
    analysis window; ``shaft_mean`` the mean rotation (rad).  Empty, with ``shaft_harmonics_note``,
    for a dimensionless model (no radii) or a record without a Fourier analysis.
    """
    from ..model.rotations import shaft_rotations
    from .. import fourier

    rot = shaft_rotations(model)
    keep = int(np.searchsorted(result.orders, _MAX_ORDER + 1e-12))
    if rot is None:
        return {"shaft_harmonics": {}, "shaft_harmonics_note": "a dimensionless model has no radii: shaft rotations "
                                                               "are not defined"}
    window = getattr(result, "analysis_periods", 0)
    Q = window * result.samples_per_period
    if not result.success or not len(result.orders) or Q < 3 or len(result.x) < Q + 1:
        return {"shaft_harmonics": {}, "shaft_harmonics_note": "no Fourier analysis of this record"}
    system = model.system() if system is None else system
    sl = slice(len(result.x) - 1 - Q, len(result.x) - 1)  # the window of the coordinates' analysis
    theta = rot.rotations(system, result.t[sl], result.x[sl], result.mesh_frequency)
    coeffs = fourier.coefficients_from_samples(theta, (Q - 1) // 2)
    amps = fourier.harmonic_amplitudes(coeffs)[:, :keep]
    return {"shaft_harmonics": {n: amps[i].tolist() for i, n in enumerate(rot.names)},
            "shaft_mean": {n: float(coeffs[i, 0]) for i, n in enumerate(rot.names)}}


def _fmt(values) -> str:
    return "  ".join(f"{v:12.6g}" for v in values)


def _order(order: float) -> str:
    from fractions import Fraction

    f = Fraction(float(order)).limit_denominator(4096)
    return str(f.numerator) if f.denominator == 1 else f"{f.numerator}/{f.denominator}"


def _text(model, result, s: dict) -> str:
    names = result.state_names[: result.n_dof]
    head = "  ".join(f"{n:>12s}" for n in names)
    lines = [
        f"model: {model.name} ({model.source})",
        f"mesh frequency Lambda = {result.mesh_frequency:g} (mesh period T = {result.mesh_period:.6g}); "
        f"transient {result.transient} T, record {result.periods} T, {result.samples_per_period} samples/T",
    ]
    if not result.success:
        lines.append(f"integration failed: {result.message}")
        return "\n".join(lines)
    if result.period_multiple is not None:
        lines.append(f"motion: {result.period_multiple}T (Poincaré mismatch {result.period_mismatch:.2g} "
                     f"<= tolerance {result.period_tolerance:.2g})")
    elif result.period_status == PeriodStatus.NOT_SETTLED:
        lines.append(f"motion: NOT SETTLED after a transient of {result.transient} T: the Poincaré samples still "
                     f"converge (mismatch x {result.period_decay:.4g} per period; smallest "
                     f"{result.period_mismatch:.2g} > tolerance {result.period_tolerance:.2g}); "
                     f"analysed over the whole record; give a longer --transient or --max-transient")
    else:
        lines.append(f"motion: {result.motion or 'aperiodic'}, no period <= {result.max_period_multiple} within "
                     f"tolerance and no convergence (smallest mismatch {result.period_mismatch:.2g} > tolerance "
                     f"{result.period_tolerance:.2g}); analysed over the whole record")
        lines += _classification_lines(result)
    lines += [
        f"{'':42s}{head}",
        f"{'mean':42s}{_fmt(result.mean)}",
        f"{'r.m.s. (Eq. 14a; sqrt(2) x statistical)':42s}{_fmt(result.rms)}",
        f"{'min':42s}{_fmt(s['min'])}",
        f"{'max':42s}{_fmt(s['max'])}",
    ]
    if coordinate_backlash(model) is not None:  # element i is coordinate i: one aligned row
        lines.append(f"{'contact loss (|p| < b somewhere)':42s}"
                     + "  ".join(f"{str(v):>12s}" for v in s["contact_loss"]))
        lines.append(f"{'back-side impacts (p < -b somewhere)':42s}"
                     + "  ".join(f"{str(v):>12s}" for v in s["back_contact"]))
    else:  # elements named apart from the coordinates (mesh1 of p1, ...), or mapped onto them
        lines.append(f"{'contact loss (|delta| < b somewhere)':42s}"
                     + ", ".join(f"{e} {v}" for e, v in zip(s["elements"], s["contact_loss"])))
        lines.append(f"{'back-side impacts (delta < -b somewhere)':42s}"
                     + ", ".join(f"{e} {v}" for e, v in zip(s["elements"], s["back_contact"])))
    if s.get("dynamic_factor"):
        lines.append(f"{'dynamic factor (max mesh force / static)':42s}"
                     + ", ".join(f"{k} {v:.4g}" for k, v in s["dynamic_factor"].items()))
    amps = result.amplitudes
    keep = [i for i, o in enumerate(result.orders) if o <= _MAX_ORDER + 1e-12]
    if keep:
        top = float(np.max(amps[:, keep])) if amps.size else 0.0
        shown = [i for i in keep if np.max(amps[:, i]) > 1e-3 * top][:16]
        lines.append("harmonic amplitudes A (Eq. 14b), by order of the mesh frequency:")
        for i in shown:
            lines.append(f"{'  order ' + _order(result.orders[i]):42s}{_fmt(amps[:, i])}")
    if result.period_multiple is not None:
        pts = result.poincare[-result.period_multiple:]
        lines.append(f"Poincaré points ({', '.join(result.state_names)}):")
        lines += [f"{'':42s}{_fmt(pt)}" for pt in pts]
    lines.append(f"CVODES steps: {result.n_steps}")
    return "\n".join(lines)


def _classification_lines(result) -> list[str]:
    """How a motion without a period was classified: section, exponent, rotation number, frequencies, lines."""
    lines = [f"  why: {result.motion_reason}"]
    if np.isfinite(result.lyapunov):
        lines.append(f"  largest Lyapunov exponent {result.lyapunov:.4g} +- {result.lyapunov_error:.2g} per unit time "
                     f"(chaotic above {result.lyapunov_threshold:.3g})")
    if result.motion == "quasi-periodic":
        lines.append(f"  section on {result.section_curves} closed curve(s); rotation number "
                     f"{result.rotation_number:.8g} +- {result.rotation_error:.2g} per {result.section_curves} "
                     f"excitation period(s); torus {result.torus or 'of unknown kind'}")
        lines.append("  base frequencies (x Lambda): " + ", ".join(f"{f:.8g}" for f in result.base_frequencies))
    sp = result.spectrum
    if sp is not None and sp.amplitudes.size:
        top = float(np.max(sp.amplitudes))
        shown = [i for i in np.argsort(-np.max(sp.amplitudes, axis=0)) if np.max(sp.amplitudes[:, i]) > 1e-3 * top][:12]
        lines.append("  spectrum at k1 w1 + k2 w2 (amplitude per coordinate):")
        for i in sorted(shown, key=lambda i: sp.frequencies[i]):
            k1, k2 = sp.pairs[i]
            lines.append(f"{f'    ({k1}, {k2}) at {sp.frequencies[i]:.6g} x Lambda':42s}{_fmt(sp.amplitudes[:, i])}")
    return lines


def run(args) -> int:
    check_outputs(plot=args.plot)  # an unwritable --plot fails before the integration
    model = read_model(args)
    system = model.system()
    check_state("--initial", args.initial, system)
    periods, transient = default_record(system.excitation_period)
    if args.periods is not None:
        periods = args.periods
    if args.transient is not None:
        transient = args.transient
    coordinate = 0
    if args.coordinate is not None:
        coordinate = coordinate_index("--coordinate", args.coordinate, system.coordinate_names)
    meter = TextProgress() if args.progress else None
    try:
        result = simulate(
            system, args.mesh_frequency, periods=periods, transient=transient, initial_state=args.initial,
            samples_per_period=args.samples_per_period, max_period_multiple=args.max_period, rtol=args.rtol,
            atol=args.atol, method=args.method, progress=meter, max_transient=args.max_transient,
            section_periods=args.section_periods,
        )
    finally:
        if meter is not None:
            meter.close()
    s = summary(model, result, system)
    if args.json:
        print_json(s)
    else:
        print(_text(model, result, s))
    if args.plot and len(result.x) >= 2:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        from ..plotting.orbit import plot_orbit

        b = coordinate_backlash(model)
        # dashed lines at the dead-zone edges, where the coordinate is an element with a clearance
        edges = (-b[coordinate], b[coordinate]) if b is not None and b[coordinate] > 0 else None
        fig = plot_orbit(result, coordinate=coordinate, edges=edges)
        save_figure(fig, args.plot)
        plt.close(fig)
    if not result.success:
        print(f"numerical failure: {result.message}", file=sys.stderr)
        return 1
    if result.period_status == PeriodStatus.NOT_SETTLED:
        # no period can be trusted: the answer is "integrate longer", not a motion
        print(f"numerical failure: {result.message}", file=sys.stderr)
        return 1
    return 0
