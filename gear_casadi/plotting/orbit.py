"""The four-panel orbit figure of the paper's Figs. 9-11 and 13-21.

(a) time history over the last few mesh periods, (b) amplitude spectrum
against the order of the mesh frequency, (c) phase plane, (d) Poincaré map.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..errors import ParameterError

__all__ = ["plot_orbit"]


def _shown_periods(result, periods_shown: int | None) -> int:
    if periods_shown is not None:
        if isinstance(periods_shown, bool) or not isinstance(periods_shown, (int, np.integer)) or periods_shown < 1:
            raise ParameterError(f"periods_shown must be a positive integer, got {periods_shown!r}")
        return int(min(periods_shown, result.periods))
    if result.period_multiple is not None:
        # Several repetitions make the period visible by eye.
        return int(min(result.periods, max(8, 4 * result.analysis_periods)))
    return int(min(result.periods, 16))


def plot_orbit(result, *, fig=None, coordinate: int = 0, max_order: float = 3.0,
               periods_shown: int | None = None, edges: Sequence[float] | None = None,
               title: str | None = None):
    """Draw a simulated motion as in the paper's Figs. 9-11.

    Takes
        result: a :class:`~gear_casadi.ni.integration.SimulationResult`.
        fig: a matplotlib Figure to draw into (cleared first); None creates one.
        coordinate: index of the coordinate shown (0 = the first, e.g. p1).
        max_order: right end of the spectrum axis, in orders of the mesh
            frequency (3 shows the 1/2 and 1/4 orders of 2T and 4T motions).
        periods_shown: mesh periods in panel (a); default several periods of the
            motion (16 when aperiodic).
        edges: coordinate values marked by dashed lines, e.g. the dead-zone
            edges ``(-b1, b1)`` where the teeth lose contact; a level far
            outside the range of the data is left out.
        title: figure title; default names Lambda and the period found.

    Returns
        the Figure, with four axes (a)-(d).

    Raises
        ParameterError for a coordinate out of range or an empty result.
    """
    import matplotlib.pyplot as plt

    N = result.n_dof
    if isinstance(coordinate, bool) or not isinstance(coordinate, (int, np.integer)) or not 0 <= coordinate < N:
        raise ParameterError(f"coordinate must be an integer in [0, {N - 1}], got {coordinate!r}")
    if len(result.x) < 2:
        raise ParameterError("result holds no record to plot (the integration failed before the record)")
    if not np.isfinite(max_order) or max_order <= 0:
        raise ParameterError(f"max_order must be a positive number, got {max_order!r}")
    edges = [] if edges is None else [float(e) for e in edges]

    if fig is None:
        fig = plt.figure(figsize=(10, 7.5))
    else:
        fig.clf()
    axes = fig.subplots(2, 2)
    ax_t, ax_f, ax_p, ax_m = axes.ravel()
    name = result.state_names[coordinate]
    vname = result.state_names[N + coordinate]
    p = result.x[:, coordinate]
    v = result.x[:, N + coordinate]
    S = result.samples_per_period

    # (a) time history, Poincaré instants marked
    shown = _shown_periods(result, periods_shown)
    k0 = len(result.x) - 1 - shown * S
    tau = result.tau[k0:] - result.tau[k0]
    ax_t.plot(tau, p[k0:], lw=1.0, color="C0")
    step = S * result.excitation_period
    idx = np.arange(0, len(tau), step)
    ax_t.plot(tau[idx], p[k0:][idx], "o", ms=3.5, color="C3")
    for e in edges:
        if _within(e, p[k0:]):
            ax_t.axhline(e, color="0.5", ls="--", lw=0.8)
    ax_t.set_xlabel("t / T (mesh periods, last %d recorded)" % shown)
    ax_t.set_ylabel(f"{name}(t)")
    ax_t.set_title("(a) time history (dots: Poincaré section)", loc="left", fontsize=10)

    # (b) spectrum: A_{r/eta} of Eq. (14b) against r/eta, mean excluded
    keep = result.orders <= max_order + 1e-12
    orders, amps = result.orders[keep], result.amplitudes[coordinate, keep]
    if len(orders):
        ax_f.vlines(orders, 0.0, amps, color="C0", lw=1.2)
        if len(orders) <= 48:  # markers only where lines are discrete, not for a broadband record
            ax_f.plot(orders, amps, "o", ms=2.5, color="C0")
        # Label the largest few lines with their order so 1/2, 1/4 read off directly.
        top = np.argsort(amps)[::-1][:4]
        for i in top:
            if amps[i] > 0.05 * amps.max():
                ax_f.annotate(_order_label(orders[i]), (orders[i], amps[i]), textcoords="offset points",
                              xytext=(2, 3), fontsize=8)
    ax_f.set_xlim(0.0, max_order)
    ax_f.set_ylim(bottom=0.0)
    ax_f.set_xlabel("order of the mesh frequency (harmonic frequency / Λ)")
    ax_f.set_ylabel(f"amplitude A of {name} (Eq. 14b)")
    window = (f"over one period ({result.analysis_periods} T)" if result.period_multiple is not None
              else f"over the whole record ({result.analysis_periods} T)")
    ax_f.set_title(f"(b) spectrum {window}", loc="left", fontsize=10)

    # (c) phase plane over the whole record
    ax_p.plot(p, v, lw=0.7, color="C0")
    for e in edges:
        if _within(e, p):
            ax_p.axvline(e, color="0.5", ls="--", lw=0.8)
    ax_p.set_xlabel(name)
    ax_p.set_ylabel(f"{vname} = d{name}/dt")
    ax_p.set_title("(c) phase plane", loc="left", fontsize=10)

    # (d) Poincaré map
    ax_m.plot(result.poincare[:, coordinate], result.poincare[:, N + coordinate], "o", ms=3.5, color="C3")
    for e in edges:
        if _within(e, result.poincare[:, coordinate]):
            ax_m.axvline(e, color="0.5", ls="--", lw=0.8)
    ax_m.set_xlabel(name)
    ax_m.set_ylabel(vname)
    ax_m.set_title(f"(d) Poincaré map, t = k·{result.excitation_period}T, {len(result.poincare)} points",
                   loc="left", fontsize=10)
    ax_m.ticklabel_format(useOffset=False)

    if title is None:
        if not result.success:
            what = f"integration failed: {result.message}"
        elif result.period_multiple is not None:
            what = f"{result.period_multiple}T motion"
            if result.excitation_period > 1:
                what += f" (period {result.analysis_periods} mesh periods)"
        else:
            kind = getattr(result, "motion", "") or "aperiodic"
            what = f"{kind}: no period ≤ {result.max_period_multiple} found"
            if kind == "quasi-periodic" and np.isfinite(result.rotation_number):
                what += f", rotation number {result.rotation_number:.6g}"
        rms = ", ".join(f"{n} {r:.4g}" for n, r in zip(result.state_names[:N], result.rms))
        title = f"Λ = {result.mesh_frequency:g}: {what}\nEq. (14a) r.m.s. (√2 × statistical): {rms}"
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


def _within(e: float, values: np.ndarray) -> bool:
    """Whether a marked level is near enough to the data to draw without squashing it."""
    lo, hi = float(np.min(values)), float(np.max(values))
    pad = max(hi - lo, 1e-12)
    return lo - pad <= e <= hi + pad


def _order_label(order: float) -> str:
    from fractions import Fraction

    f = Fraction(float(order)).limit_denominator(64)
    return str(f.numerator) if f.denominator == 1 else f"{f.numerator}/{f.denominator}"
