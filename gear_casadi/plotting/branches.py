"""Frequency-response curves of harmonic-balance branches (the paper's Figs. 3-7, 22-24)."""

from __future__ import annotations

import re
from typing import Iterable, Sequence

import numpy as np

from ..errors import ParameterError
from .. import fourier

__all__ = ["plot_frequency_response", "PERIOD_COLOURS"]

PERIOD_COLOURS = {1: "black", 2: "tab:blue", 3: "tab:red", 4: "tab:green", 6: "tab:purple", 8: "tab:orange"}
_MARKERS = {"fold": ("^", "fold"), "period-doubling": ("o", "period-doubling"),
            "neimark-sacker": ("D", "Neimark-Sacker"), "branch-point": ("s", "branch point")}


def _coordinate_label(branch, coordinate: int) -> tuple[str, str]:
    """(name as drawn, the index in amplitude superscripts) of one coordinate of a branch.

    The paper's p1, p2 ... keep their TeX form ($p_1$); any other coordinate name (a mesh or
    coupling of a topology model: "stage1", "pinion-idler") is drawn as written.
    """
    names = tuple(getattr(branch, "coordinate_names", ()) or ())
    name = names[coordinate] if coordinate < len(names) else f"p{coordinate + 1}"
    if re.fullmatch(r"p\d+", name):
        return f"$p_{{{name[1:]}}}$", name[1:]
    return name, name


def _check_coordinate(branch, coordinate) -> None:
    n = branch.coefficients.shape[1]
    if isinstance(coordinate, bool) or not isinstance(coordinate, (int, np.integer)) or not 0 <= coordinate < n:
        raise ParameterError(f"coordinate: expected an integer in [0, {n - 1}] (one of "
                             f"{', '.join(branch.coordinate_names)}), got {coordinate!r}")


def _quantity(branch, quantity, coordinate):
    _check_coordinate(branch, coordinate)
    name, index = _coordinate_label(branch, coordinate)
    if quantity == "rms":
        # a long coordinate name (stage1.sun-planet1) on a line of its own
        sep = "\n" if len(name) > 10 and not name.startswith("$") else " "
        return branch.rms[:, coordinate], f"{name}{sep}r.m.s. (Eq. 14a, $\\sqrt{{2}}\\times$ statistical)"
    if quantity == "mean":
        return branch.mean[:, coordinate], f"mean of {name}"
    if isinstance(quantity, tuple) and quantity[0] == "amplitude":
        # A_{order} with order = r / eta: harmonic r = order * eta * b of the branch's series
        order = quantity[1]
        r = order * branch.period_multiple * branch.excitation_period
        k = int(round(r))
        if name.startswith("$"):
            label = f"$A^{{({index})}}_{{{_order_text(order)}}}$"
        else:
            label = f"$A_{{{_order_text(order)}}}$ of {name}"
        if abs(r - k) > 1e-9 or k < 1 or k > branch.harmonics:
            return np.full(len(branch), np.nan), label
        return branch.amplitudes[:, coordinate, k - 1], label
    raise ValueError(f"quantity must be 'rms', 'mean' or ('amplitude', order), got {quantity!r}")


def _value_at(point, quantity, coordinate, fallback):
    """The plotted quantity at a located special point, from its own coefficients."""
    if quantity == "rms":
        return fourier.rms_eq14(point.coefficients)[coordinate]
    if quantity == "mean":
        return point.coefficients[coordinate, 0]
    return fallback


def _order_text(order) -> str:
    from fractions import Fraction

    f = Fraction(order).limit_denominator(64)
    return str(f.numerator) if f.denominator == 1 else f"{f.numerator}/{f.denominator}"


def plot_frequency_response(
    branches: Iterable,
    *,
    ax=None,
    coordinate: int = 0,
    quantity="rms",
    ni_points: Sequence[tuple[float, float]] | None = None,
    special_points: bool = True,
    colours: dict | None = None,
    label_suffix: str = "",
    legend: bool = True,
):
    """Plot branches against the mesh frequency: stable solid, unstable dashed.

    A branch traced without stability (``stable`` None) is drawn solid throughout.

    Parameters
    ----------
    branches : iterable of Branch (a FrequencyResponse's ``branches``)
    coordinate : index of the coordinate drawn (0 = the first); the axis is labelled
        with its name (``Branch.coordinate_names``).
    quantity : "rms" (Eq. 14a), "mean", or ("amplitude", order) with order
        r/eta as in Figs. 6-7 (e.g. ("amplitude", 0.5) for A_{1/2}).
    ni_points : (mesh_frequency, value) pairs from numerical integration,
        drawn as open squares (Fig. 3).
    Returns the axes.  Raises ParameterError for a coordinate the branches do not have.
    """
    import matplotlib.pyplot as plt

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4.5))
    colours = {**PERIOD_COLOURS, **(colours or {})}
    seen_labels = set()
    ylabel = None
    for br in branches:
        x = np.asarray(br.mesh_frequency if br.parameter == "mesh_frequency" else br.parameter_values)
        y, ylabel = _quantity(br, quantity, coordinate)
        colour = colours.get(br.period_multiple, "tab:gray")
        # without stability (stable is None) every point is drawn solid
        have_stability = br.stable is not None
        stable = np.asarray(br.stable, dtype=bool) if have_stability else np.ones(len(br), dtype=bool)
        label = f"{br.period_multiple}T{label_suffix}"
        # Insert the located special points into the curve, so that a change of
        # style happens where stability changes and not at the next branch point.
        sp_at = {}
        for p in br.special_points:
            sp_at.setdefault(p.index, []).append(p)
        xs, ys, st = [], [], []
        for i in range(len(x)):
            for p in sp_at.get(i, []):
                if 0 < i and p.kind != "fold":
                    xs.append(p.mesh_frequency if br.parameter == "mesh_frequency" else p.value)
                    ys.append(_value_at(p, quantity, coordinate, y[i]))
                    st.append(None)  # a boundary: belongs to both neighbouring runs
            xs.append(x[i])
            ys.append(y[i])
            st.append(bool(stable[i]) or not have_stability)
        # one line per run of segments of the same stability (a dashed run drawn segment by
        # segment restarts its dash pattern at every point and looks solid where points are dense)
        seg = []
        for k in range(len(xs) - 1):
            s0 = st[k] if st[k] is not None else st[k + 1]
            seg.append(bool(s0) if s0 is not None else True)
        k = 0
        while k < len(seg):
            end = k
            while end + 1 < len(seg) and seg[end + 1] == seg[k]:
                end += 1
            is_stable = seg[k]
            ax.plot(xs[k:end + 2], ys[k:end + 2], color=colour, lw=1.8 if is_stable else 0.9,
                    ls="-" if is_stable else "--", solid_capstyle="butt",
                    label=label if label not in seen_labels else None)
            seen_labels.add(label)
            k = end + 1
        if special_points:
            for p in br.special_points:
                if p.kind not in _MARKERS:
                    continue
                j = min(max(p.index, 0), len(x) - 1)
                val = _value_at(p, quantity, coordinate, y[j])
                xv = p.mesh_frequency if br.parameter == "mesh_frequency" else p.value
                m, text = _MARKERS[p.kind]
                lab = text if text not in seen_labels else None
                seen_labels.add(text)
                ax.plot([xv], [val], m, ms=5, mfc="white", mec="tab:red", mew=1.2, label=lab, zorder=5)
    if ni_points is not None and len(ni_points):
        pts = np.asarray(ni_points, dtype=float)
        ax.plot(pts[:, 0], pts[:, 1], "s", ms=4.5, mfc="none", mec="k", mew=0.9,
                label="numerical integration", zorder=6)
    ax.set_xlabel(r"mesh frequency $\Lambda$")
    if ylabel:
        ax.set_ylabel(ylabel)
    if legend:
        ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return ax
