"""The drawings of the paper's Figs. 3-21: each renderer takes its data and a matplotlib Figure.

The data come from :mod:`gear_casadi.paper.computations`; :mod:`gear_casadi.paper.registry`
puts computation, drawing and data files together per figure number.  Every figure is a bare
``matplotlib.figure.Figure`` (no pyplot): drawing never switches the caller's backend or keeps
figures open.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .computations import LAMBDA_RANGE, HBStudy, NIPoints, OrbitStudy, SweepStudy, branches_holding

__all__ = [
    "draw_amplitudes",
    "draw_bifurcation",
    "draw_orbit",
    "draw_response",
    "new_figure",
    "orbit_title",
    "save_png",
]


def _rms_label(i: int) -> str:
    """Axis label of the paper's r.m.s. (Eq. 14a has no factor 1/2: sqrt(2) x the statistical value)."""
    return f"$p_{i + 1}$ r.m.s. per Eq. (14a) ($\\sqrt{{2}}\\times$ statistical)"


def new_figure(figsize):
    """A bare matplotlib Figure of ``figsize`` inches."""
    from matplotlib.figure import Figure

    return Figure(figsize=figsize)


def save_png(fig, path: Path, dpi: int = 110) -> Path:
    """Write ``fig`` to ``path`` (PNG) and return the path."""
    fig.savefig(path, dpi=dpi)
    return path


def _style_legend(ax, branches, *, ni: bool, loc="upper left"):
    from matplotlib.lines import Line2D

    from ..plotting.branches import PERIOD_COLOURS

    etas = sorted({b.period_multiple for b in branches})
    handles = [Line2D([], [], color=PERIOD_COLOURS.get(e, "tab:gray"), lw=1.8, label=f"{e}T (HB)") for e in etas]
    handles += [Line2D([], [], color="0.3", lw=1.8, label="stable"),
                Line2D([], [], color="0.3", lw=0.9, ls="--", label="unstable")]
    if ni:
        handles.append(Line2D([], [], ls="none", marker="s", ms=4.5, mfc="none", mec="k", mew=0.9,
                              label="NI (CVODES)"))
    ax.legend(handles=handles, fontsize=8, loc=loc, ncol=2, framealpha=0.9)


def _visible_range(branches, quantity, coordinate, xlim) -> tuple[float, float]:
    """Smallest and largest value of the branches inside the Lambda window."""
    lo, hi = np.inf, -np.inf
    for b in branches:
        y = b.rms[:, coordinate] if quantity == "rms" else b.mean[:, coordinate]
        keep = (b.mesh_frequency >= xlim[0]) & (b.mesh_frequency <= xlim[1]) & np.isfinite(y)
        if np.any(keep):
            lo, hi = min(lo, float(np.min(y[keep]))), max(hi, float(np.max(y[keep])))
    return (lo, hi) if np.isfinite(lo) else (0.0, 1.0)


def draw_response(fig, hb: HBStudy, ni: NIPoints, *, number: int, quantity: str, xlim=None) -> dict:
    """Figs. 3-5 on ``fig``: ``quantity`` ("rms" or "mean") of p1, p2 on the HB branches with the NI squares.

    ``xlim`` the Lambda window (default the whole range).  Returns the NI motions drawn off scale,
    per coordinate (``{"p1": [(Lambda, value), ...]}``).
    """
    from ..plotting.branches import plot_frequency_response

    axes = fig.subplots(2, 1, sharex=True)
    xl = xlim or LAMBDA_RANGE
    off_scale: dict = {}
    for i, ax in enumerate(axes):
        pts = [p for p in ni.points(quantity, i) if xl[0] <= p[0] <= xl[1]]
        plot_frequency_response(hb.branches, ax=ax, coordinate=i, quantity=quantity, ni_points=pts,
                                special_points=False, legend=False)
        ax.set_ylabel(_rms_label(i) if quantity == "rms" else f"mean of $p_{i + 1}$")
        ax.set_title(f"({'ab'[i]}) $p_{i + 1}$", loc="left", fontsize=10)
        ax.set_xlim(*xl)
        if i < len(axes) - 1:
            ax.set_xlabel("")
        # The axes follow the HB curves: coexistence searches also find motions far larger than any
        # drawn branch (double-sided impacts, r.m.s. ~ 3 at 1.35); they are counted, not drawn.
        lo_y, hi_y = _visible_range(hb.branches, quantity, i, xl)
        pad = 0.08 * (hi_y - lo_y) if hi_y > lo_y else 0.05
        y0 = 0.0 if quantity == "rms" else lo_y - pad
        ax.set_ylim(y0, hi_y + pad)
        off = [p for p in pts if not (y0 <= p[1] <= hi_y + pad)]
        if off:
            worst = max(off, key=lambda p: abs(p[1]))
            ax.annotate(f"{len(off)} NI motion{'s' if len(off) > 1 else ''} off scale "
                        f"({worst[1]:.3g} at Λ = {worst[0]:g}: double-sided impacts)", (0.99, 0.98), xycoords="axes fraction",
                        ha="right", va="top", fontsize=7.5, color="0.3")
            off_scale[f"p{i + 1}"] = off
    _style_legend(axes[0], hb.branches, ni=True, loc="best")
    what = {"rms": "r.m.s. (Eq. 14a)", "mean": "mean components"}[quantity]
    zoom = f", enlarged {xl[0]} ≤ Λ ≤ {xl[1]}" if xlim else ""
    fig.suptitle(f"Fig. {number}: {what} of 1T, 2T, 3T motions{zoom}\nHB R = {hb.harmonics} (1T), "
                 f"{2 * hb.harmonics} (2T), {3 * hb.harmonics} (3T); squares: NI", fontsize=10)
    axes[1].set_xlabel(r"mesh frequency $\Lambda$")
    fig.tight_layout()
    return off_scale


def draw_amplitudes(fig, hb: HBStudy, *, number: int, coordinate: int) -> None:
    """Figs. 6-7 on ``fig``: A_{1/3}, A_{1/2} and A_1 (Eq. 14b) of p_{coordinate + 1} on the HB branches."""
    from ..plotting.branches import plot_frequency_response

    axes = fig.subplots(3, 1, sharex=True)
    orders = ((1, 3), (1, 2), (1, 1))
    for ax, (num, den), tag in zip(axes, orders, "abc"):
        order = num / den
        # only branches whose series holds this order (r = order * eta must be a whole harmonic)
        shown = branches_holding(hb.branches, order)
        plot_frequency_response(shown, ax=ax, coordinate=coordinate, quantity=("amplitude", order),
                                special_points=False, legend=False)
        label = f"A_{{{num}/{den}}}" if den > 1 else "A_1"
        ax.set_ylabel(f"${label}^{{({coordinate + 1})}}$ (Eq. 14b)")
        ax.set_title(f"({tag}) ${label}^{{({coordinate + 1})}}$: order {num}/{den} of $p_{coordinate + 1}$"
                     if den > 1 else f"({tag}) $A_1^{{({coordinate + 1})}}$: order 1 of $p_{coordinate + 1}$",
                     loc="left", fontsize=10)
        ax.set_xlim(*LAMBDA_RANGE)
        ax.set_ylim(bottom=0.0)
        if tag != "c":
            ax.set_xlabel("")
        if shown:
            _style_legend(ax, shown, ni=False, loc="upper right")
    axes[-1].set_xlabel(r"mesh frequency $\Lambda$")
    fig.suptitle(f"Fig. {number}: harmonic amplitudes of $p_{coordinate + 1}$ (HB; stable solid, unstable dashed)",
                 fontsize=10)
    fig.tight_layout()


def draw_bifurcation(fig, study: SweepStudy, *, marks, caption: str) -> None:
    """Figs. 8, 12, 17 on ``fig``: the Poincare samples of ``study`` over Lambda and the Lyapunov exponent.

    ``marks`` the orbit figures on the sweep, ``(number, Lambda, motion)``; ``caption`` the first
    line of the title.
    """
    from ..plotting.bifurcation import plot_bifurcation, plot_lyapunov

    r = study.result
    ax, axl = fig.subplots(2, 1, sharex=True, gridspec_kw={"height_ratios": [3, 1.3]})
    plot_bifurcation(r, ax=ax, coordinate=0, markersize=0.8)
    plot_lyapunov(r, ax=axl)
    ax.set_xlabel("")
    ax.set_ylabel(r"$p_1(kP)$ (Poincaré section, $P$ = mesh period)")
    axl.set_ylabel("largest Lyapunov\nexponent per unit t", fontsize=9)
    lo, hi = float(r.mesh_frequency.min()), float(r.mesh_frequency.max())
    last, lift = None, 0
    for n, lam, kind in sorted(marks, key=lambda m: m[1]):
        for a in (ax, axl):
            a.axvline(lam, color="tab:red", lw=0.6, ls=":")
        # neighbours closer than 3 % of the axis get staggered labels
        lift = 9 - lift if last is not None and lam - last < 0.03 * (hi - lo) else 0
        last = lam
        ax.annotate(f"{n}", (lam, 1.0), xycoords=("data", "axes fraction"), xytext=(0, 2 + lift),
                    textcoords="offset points", fontsize=7.5, color="tab:red", ha="center", va="bottom")
    pad = 0.01 * (hi - lo)
    ax.set_xlim(lo - pad, hi + pad)
    finite = r.lyapunov[np.isfinite(r.lyapunov)]
    if finite.size:
        top = float(np.percentile(np.abs(finite), 99.5))
        axl.set_ylim(-1.1 * top, 1.1 * top)
    step = abs(float(r.options.get("step", 0)) if "step" in r.options else
               float(np.median(np.abs(np.diff(r.mesh_frequency)))))
    fig.suptitle(f"{caption}\nNI (fixed-step RK4), ΔΛ = {step:g}, {r.options['transient']} + "
                 f"{r.options['record']} periods per step; red numbers: the orbit figures\n{study.start_label}",
                 fontsize=9)
    fig.tight_layout()


def orbit_title(number: int, o: OrbitStudy, paper: str, model_name: str | None = None) -> str:
    """The title of an orbit figure: Lambda, the paper's motion and the one found, period, exponent, r.m.s."""
    sim, ly = o.simulation, o.lyapunov
    found = f"{sim.period_multiple}T" if sim.period_multiple else f"no period ≤ {sim.max_period_multiple}"
    rms = ", ".join(f"{n} {v:.4g}" for n, v in zip(sim.state_names[: sim.n_dof], sim.rms))
    who = f" [{model_name}]" if model_name else ""
    return (f"Fig. {number}{who}: Λ = {o.mesh_frequency:g}; paper: {paper}; found: {o.kind}\n"
            f"period: {found}; largest Lyapunov exponent λ₁ = {ly.exponent:+.4f} per unit t "
            f"({ly.per_mesh_period:+.3f} per mesh period, {ly.periods} periods)\n"
            f"r.m.s. per Eq. (14a) (√2 × statistical): {rms}")


def draw_orbit(fig, o: OrbitStudy, title: str, system) -> None:
    """Figs. 9-11, 13-16, 18-21 on ``fig``: (a) p1 against t/T, (b) spectrum, (c) phase plane, (d) Poincare map."""
    from ..plotting.orbit import plot_orbit

    b = float(system.theta[system.layout.slice("backlash")][0]) if "backlash" in dict(system.layout.entries) else 1.0
    plot_orbit(o.simulation, fig=fig, coordinate=0, max_order=3.0, edges=(-b, b), title=title)
    if o.simulation.period_multiple is None:
        # a long aperiodic record: fine lines and small dots show the attractor's structure
        ax_p, ax_m = fig.axes[2], fig.axes[3]
        for line in ax_p.lines[:1]:
            line.set_linewidth(0.15)
        for line in ax_m.lines[:1]:
            line.set_markersize(1.2)
