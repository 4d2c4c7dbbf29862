"""Stability charts: curves of special points in (Lambda, p) and their codimension-two points.

Every function takes an optional matplotlib ``ax`` and returns it; nothing here computes
(the curves come from :mod:`gear_casadi.periodic.codim2`, the regions from
:func:`gear_casadi.periodic.codim2.tongue_regions`).
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

__all__ = ["CURVE_STYLES", "CODIM2_MARKERS", "SUBHARMONIC_COLOURS", "plot_chart", "plot_curve", "shade_regions"]

#: Line colour and label of each kind of curve.
CURVE_STYLES = {"fold": ("tab:blue", "fold (mu = +1)"), "period-doubling": ("tab:red", "period-doubling (mu = -1)"),
                "neimark-sacker": ("tab:green", "Neimark-Sacker (|mu| = 1)")}
#: Colours of the curves of 2T, 4T ... motions (the 1T ones are those of CURVE_STYLES).
SUBHARMONIC_COLOURS = {2: {"fold": "tab:cyan", "period-doubling": "tab:purple", "neimark-sacker": "olive"},
                       4: {"fold": "steelblue", "period-doubling": "tab:brown", "neimark-sacker": "darkolivegreen"}}
#: Marker, colour and label of each type of codim-2 point (the box edge is not marked).
CODIM2_MARKERS = {
    "cusp": ("v", "black", "cusp"),
    "tip": ("^", "black", "tongue tip"),
    "fold-flip": ("X", "purple", "fold-flip"),
    "generalised-period-doubling": ("P", "darkorange", "generalised PD"),
    "grazing": ("o", "grey", "grazing (contact loss begins)"),
    "resonance-1:1": ("s", "green", "1:1 resonance"),
    "resonance-1:2": ("D", "green", "1:2 resonance"),
    "resonance-1:3": ("h", "green", "1:3 resonance"),
    "resonance-1:4": ("*", "green", "1:4 resonance"),
}


def _axes(ax):
    if ax is None:
        import matplotlib.pyplot as plt

        _, ax = plt.subplots(figsize=(7.5, 5.0))
    return ax


def _label(parameter: str) -> str:
    return {"stiffness_amplitude": r"stiffness amplitude $\kappa_2^{(1)} = \kappa_2^{(2)}$",
            "damping_ratio": r"damping ratio $\zeta$",
            "load.input_torque": r"input torque $T_1$ (N m)"}.get(parameter, parameter)


def plot_curve(curve, ax=None, *, colour=None, label=None, codim2: bool = True, seen: set | None = None,
               contact: bool = True):
    """One curve in (Lambda, p): solid where its orbit keeps contact, dashed where it opens a clearance.

    ``curve`` is a :class:`~gear_casadi.periodic.codim2.SpecialPointCurve`; ``seen`` collects the
    legend labels already used (so that a family of curves has one entry per kind).
    """
    ax = _axes(ax)
    seen = set() if seen is None else seen
    c, default = CURVE_STYLES.get(curve.type, ("grey", curve.type))
    if curve.period_multiple > 1:
        c = SUBHARMONIC_COLOURS.get(curve.period_multiple, {}).get(curve.type, "grey")
    c = colour or c
    text = label or (f"{default} of {curve.period_multiple}T" if curve.period_multiple > 1 else default)
    lam, p = np.asarray(curve.mesh_frequency), np.asarray(curve.values)
    loss = getattr(curve, "contact_loss", None)
    if contact and loss is not None and len(loss) == len(lam) and np.any(loss):
        loss = np.asarray(loss, dtype=bool)
        keep = np.where(loss, np.nan, p)
        lose = p.copy()
        # dashed stretches overlap the solid ones by one point, so the curve stays joined
        mask = loss | np.r_[loss[1:], False] | np.r_[False, loss[:-1]]
        lose[~mask] = np.nan
        ax.plot(lam, keep, "-", color=c, lw=1.6, label=None if text in seen else text)
        ax.plot(lam, lose, "--", color=c, lw=1.3)
    else:
        ax.plot(lam, p, "-", color=c, lw=1.6, label=None if text in seen else text)
    seen.add(text)
    if codim2:
        for q in curve.codim2:
            style = CODIM2_MARKERS.get(q.type)
            if style is None:
                continue
            m, mc, name = style
            ax.plot([q.mesh_frequency], [q.parameter], m, color=mc, ms=7, mfc="white" if m in "^v" else mc,
                    mew=1.4, ls="none", label=None if name in seen else name, zorder=5)
            seen.add(name)
    return ax


def shade_regions(regions: Iterable[dict], ax=None, *, colour="tab:red", alpha=0.15, label="1T unstable"):
    """Fill the regions of :func:`~gear_casadi.periodic.codim2.tongue_regions` whose orbit is unstable.

    Each region is a dict with ``polygon`` ((k, 2) Lambda, p) and ``unstable`` (the number of
    multipliers outside the unit circle inside it); those with ``unstable > 0`` are filled.
    """
    ax = _axes(ax)
    first = True
    for r in regions:
        if not r.get("unstable"):
            continue
        poly = np.asarray(r["polygon"], dtype=float)
        ax.fill(poly[:, 0], poly[:, 1], color=colour, alpha=alpha, lw=0, label=label if first else None)
        first = False
    return ax


def plot_chart(curves: Sequence, ax=None, *, regions: Iterable[dict] | None = None, parameter_label=None,
               title=None, legend: bool = True, mesh_bounds=None, value_bounds=None, marks: dict | None = None):
    """A stability chart: every curve, its codim-2 points, the unstable regions shaded.

    ``marks``: ``{label: Lambda}`` vertical guides (e.g. ``{"2 omega_n1": 1.921}``).
    """
    ax = _axes(ax)
    if regions is not None:
        shade_regions(regions, ax)
    seen: set = set()
    for c in curves:
        plot_curve(c, ax, seen=seen)
    if marks:
        for text, x in marks.items():
            ax.axvline(x, color="grey", lw=0.8, ls=":")
            ax.annotate(text, (x, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -12),
                        textcoords="offset points", fontsize=8, color="grey", rotation=90, va="top")
    name = curves[0].parameter if curves else ""
    ax.set_xlabel(r"mesh frequency $\Lambda$")
    ax.set_ylabel(parameter_label or _label(name))
    if mesh_bounds is not None:
        ax.set_xlim(*sorted(mesh_bounds))
    if value_bounds is not None:
        lo, hi = sorted(value_bounds)
        pad = 0.02 * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad)
    if title:
        ax.set_title(title)
    if legend:
        ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.25)
    return ax
