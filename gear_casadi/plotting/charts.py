"""Stability charts: curves of special points in (Lambda, p) and their codimension-two points.

Every function takes an optional matplotlib ``ax`` and returns it; nothing here computes
(the curves come from :mod:`gear_casadi.periodic.codim2` and :func:`gear_casadi.charts.stability_chart`,
the regions from :func:`gear_casadi.charts.motion_regions` -- the cells between the curves and the
number of stable motions in each -- or :func:`gear_casadi.charts.tongue_regions`).
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

from ..deprecation import renamed_keywords

__all__ = ["CURVE_STYLES", "CODIM2_MARKERS", "MOTION_COUNT_COLOURS", "SUBHARMONIC_COLOURS", "motion_label",
           "plot_chart", "plot_curve", "shade_motion_counts", "shade_regions"]

#: Line colour and label of each kind of curve.
CURVE_STYLES = {"fold": ("tab:blue", "fold (mu = +1)"), "period-doubling": ("tab:red", "period-doubling (mu = -1)"),
                "neimark-sacker": ("tab:green", "Neimark-Sacker (|mu| = 1)")}
#: Colours of the curves of 2T, 4T ... motions (the 1T ones are those of CURVE_STYLES).
SUBHARMONIC_COLOURS = {2: {"fold": "tab:cyan", "period-doubling": "tab:purple", "neimark-sacker": "olive"},
                       4: {"fold": "steelblue", "period-doubling": "tab:brown", "neimark-sacker": "darkolivegreen"}}
#: Marker, colour and label of each kind of codim-2 point (the box edge is not marked).
CODIM2_MARKERS = {
    "cusp": ("v", "black", "cusp"),
    "isola": ("d", "teal", "isola appears or vanishes"),
    "tip": ("^", "black", "tongue tip"),
    "fold-flip": ("X", "purple", "fold-flip"),
    "generalised-period-doubling": ("P", "darkorange", "generalised PD"),
    "grazing": ("o", "grey", "grazing (contact loss begins)"),
    "resonance-1:1": ("s", "green", "1:1 resonance"),
    "resonance-1:2": ("D", "green", "1:2 resonance"),
    "resonance-1:3": ("h", "green", "1:3 resonance"),
    "resonance-1:4": ("*", "green", "1:4 resonance"),
}


#: Fill colour of a region by its number of stable periodic motions (a sequential map; 3 stands for 3 or more).
MOTION_COUNT_COLOURS = {0: "#fde0c5", 1: "#e0f0f8", 2: "#8fc1e0", 3: "#3f7fbf"}
_COUNT_LABELS = {0: "0 stable periodic motions (quasi-periodic, chaotic or none)", 1: "1 stable motion",
                 2: "2 stable motions (coexistence)", 3: "3 or more (coexistence)"}


def motion_label(motions: Sequence[str]) -> str:
    """The motions of a region in short: ``["1T", "1T", "2T"]`` -> ``"2x1T+2T"``, ``[]`` -> ``"none"``.

    ``"chaotic"`` is written ``chaos``, ``"quasi-periodic"`` ``QP`` and ``"aperiodic"`` (no period,
    no closed section curve, exponent <= 0) ``?``.
    """
    if not motions:
        return "none"
    parts = []
    names = {"chaotic": "chaos", "quasi-periodic": "QP", "aperiodic": "?"}
    for kind in sorted(set(motions), key=lambda k: (int(k[:-1]) if k[:-1].isdigit() else 10**6, k)):
        if kind in names:
            parts.append(names[kind])
            continue
        n = list(motions).count(kind)
        parts.append(f"{n}x{kind}" if n > 1 else kind)
    return "+".join(parts)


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
    c, default = CURVE_STYLES.get(curve.kind, ("grey", curve.kind))
    if curve.period_multiple > 1:
        c = SUBHARMONIC_COLOURS.get(curve.period_multiple, {}).get(curve.kind, "grey")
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
            style = CODIM2_MARKERS.get(q.kind)
            if style is None:
                continue
            m, mc, name = style
            ax.plot([q.mesh_frequency], [q.value], m, color=mc, ms=7, mfc="white" if m in "^v" else mc,
                    mew=1.4, ls="none", label=None if name in seen else name, zorder=5)
            seen.add(name)
    return ax


def shade_regions(regions: Iterable[dict], ax=None, *, colour="tab:red", alpha=0.15, label="1T unstable"):
    """Fill the regions of :func:`~gear_casadi.charts.tongue_regions` whose orbit is unstable.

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


def shade_motion_counts(regions: Sequence[dict], cells, ax=None, *, alpha: float = 0.75, annotate: float = 0.01,
                        legend_handles: list | None = None):
    """Fill every cell of a chart by the number of stable periodic motions found in it.

    ``regions`` and ``cells`` are what :func:`~gear_casadi.charts.motion_regions`
    returns; the pixels of the curves take the colour of the nearest cell, a cell that was not
    probed stays white.  Cells of at least ``annotate`` of the box are labelled with their motions
    (:func:`motion_label`) at the probe point.  ``legend_handles``, a list, receives one patch per
    count shown.
    """
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch

    ax = _axes(ax)
    count = {int(r["cell"]): r.get("stable_motions") for r in regions}
    labels = cells.filled()
    value = np.full(labels.shape, np.nan)
    for k, n in count.items():
        if n is not None:
            value[labels == k] = min(int(n), 3)
    cmap = ListedColormap([MOTION_COUNT_COLOURS[k] for k in range(4)])
    (l0, l1), (p0, p1) = cells.mesh_frequency_range, cells.value_range
    ax.imshow(np.ma.masked_invalid(value), origin="lower", extent=(l0, l1, p0, p1), aspect="auto", cmap=cmap,
              vmin=-0.5, vmax=3.5, alpha=alpha, interpolation="nearest", zorder=0)
    shown = sorted({min(int(n), 3) for n in count.values() if n is not None})
    if legend_handles is not None:
        legend_handles.extend(Patch(facecolor=MOTION_COUNT_COLOURS[k], alpha=alpha, label=_COUNT_LABELS[k])
                              for k in shown)
    placed: list[tuple[float, float, float]] = []  # (left, right, y) of every label, in axes fractions
    for r in sorted(regions, key=lambda r: -r.get("area", 0.0)):
        if r.get("probe") is None or r.get("stable_motions") is None or r.get("area", 0.0) < annotate:
            continue
        text = motion_label(r.get("attractors") or r.get("motions", []))
        x = (r["probe"][0] - l0) / (l1 - l0)
        y = (r["probe"][1] - p0) / (p1 - p0)
        width = 0.009 * len(text) + 0.01  # roughly, at fontsize 7 on the chart's axes
        ha = "left" if x < width / 2 + 0.01 else "right" if x > 1 - width / 2 - 0.01 else "center"  # inside
        left = {"left": x, "right": x - width, "center": x - width / 2}[ha]
        if any(left < b and a < left + width and abs(y - c) < 0.04 for a, b, c in placed):
            continue  # a label of a larger region is there already
        placed.append((left, left + width, y))
        ax.annotate(text, tuple(r["probe"]), fontsize=7, ha=ha, va="center", color="black", zorder=4)
    return ax


@renamed_keywords(mesh_bounds="mesh_frequency_range", value_bounds="value_range")
def plot_chart(curves: Sequence, ax=None, *, regions: Iterable[dict] | None = None, parameter_label=None,
               title=None, legend: bool = True, mesh_frequency_range=None, value_range=None, marks: dict | None = None,
               motion_regions: Sequence[dict] | None = None, cells=None, value_marks: dict | None = None):
    """A stability chart: every curve, its codim-2 points, the regions shaded.

    With ``motion_regions`` and ``cells`` (:func:`~gear_casadi.charts.motion_regions`)
    every cell is filled by its number of stable motions (:func:`shade_motion_counts`); otherwise
    the unstable ``regions`` of :func:`~gear_casadi.charts.tongue_regions` are.
    ``marks``: ``{label: Lambda}`` vertical guides (e.g. ``{"2 omega_n1": 1.921}``); ``value_marks``:
    ``{label: p}`` horizontal ones.  ``mesh_frequency_range``, ``value_range``: the limits of the
    axes (deprecated names ``mesh_bounds``, ``value_bounds``).
    """
    ax = _axes(ax)
    handles: list = []
    if motion_regions is not None and cells is not None:
        shade_motion_counts(motion_regions, cells, ax, legend_handles=handles)
    elif regions is not None:
        shade_regions(regions, ax)
    seen: set = set()
    for c in curves:
        plot_curve(c, ax, seen=seen)
    if marks:
        for text, x in marks.items():
            ax.axvline(x, color="grey", lw=0.8, ls=":")
            ax.annotate(text, (x, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -12),
                        textcoords="offset points", fontsize=8, color="grey", rotation=90, va="top")
    if value_marks:
        for text, y in value_marks.items():
            ax.axhline(y, color="grey", lw=0.8, ls=":")
            ax.annotate(text, (1.0, y), xycoords=("axes fraction", "data"), xytext=(-2, 2),
                        textcoords="offset points", fontsize=8, color="grey", ha="right", va="bottom")
    name = curves[0].parameter if curves else ""
    ax.set_xlabel(r"mesh frequency $\Lambda$")
    ax.set_ylabel(parameter_label or _label(name))
    if mesh_frequency_range is not None:
        ax.set_xlim(*sorted(mesh_frequency_range))
    if value_range is not None:
        lo, hi = sorted(value_range)
        pad = 0.02 * (hi - lo)
        ax.set_ylim(lo - pad, hi + pad)
    if title:
        ax.set_title(title)
    if legend:
        lines, texts = ax.get_legend_handles_labels()
        where = ({"loc": "upper left", "bbox_to_anchor": (1.01, 1.0), "borderaxespad": 0.0} if handles
                 else {"loc": "best"})
        ax.legend(handles=lines + handles, labels=texts + [h.get_label() for h in handles], fontsize=7, **where)
    ax.grid(alpha=0.25)
    return ax
