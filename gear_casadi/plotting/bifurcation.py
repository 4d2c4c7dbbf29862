"""Bifurcation diagrams from numerical sweeps (the paper's Figs. 8, 12 and 17)."""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError

__all__ = ["plot_bifurcation", "plot_lyapunov"]


def _axes(ax):
    if ax is not None:
        return ax
    from matplotlib.figure import Figure

    # A bare Figure (no pyplot) keeps library calls free of global state.
    return Figure(figsize=(7.0, 4.2)).add_subplot()


def plot_bifurcation(result, *, ax=None, coordinate: int = 0, markersize: float = 1.0, color: str = "k"):
    """Poincare samples of one state component against Lambda, as small dots.

    Takes a :class:`~gear_casadi.ni.sweep.SweepResult`, an optional matplotlib
    ``ax`` and the state component (index into ``state_names``: N coordinates
    then N velocities; default 0, the first coordinate).  Returns the axes.
    Raises ParameterError for a coordinate out of range.
    """
    poincare = np.asarray(result.poincare)
    n_state = poincare.shape[2] if poincare.ndim == 3 else 0
    if isinstance(coordinate, bool) or not isinstance(coordinate, (int, np.integer)) or not 0 <= coordinate < n_state:
        raise ParameterError(f"coordinate must be an integer in [0, {n_state - 1}], got {coordinate!r}")
    ax = _axes(ax)
    lam = np.repeat(np.asarray(result.mesh_frequency, dtype=float), poincare.shape[1])
    ax.plot(lam, poincare[:, :, coordinate].ravel(), linestyle="none", marker=".", markersize=markersize,
            color=color, rasterized=True)
    name = result.state_names[coordinate] if getattr(result, "state_names", None) else f"x{coordinate}"
    ax.set_xlabel(r"mesh frequency $\Lambda$")
    ax.set_ylabel(f"{name} at t = kP (Poincaré section)")
    if lam.size:
        lo, hi = float(np.min(lam)), float(np.max(lam))
        pad = 0.01 * (hi - lo) if hi > lo else 0.05
        ax.set_xlim(lo - pad, hi + pad)
    return ax


def plot_lyapunov(result, *, ax=None, per_mesh_period: bool = False, color: str = "C0"):
    """Largest Lyapunov exponent of each sweep step against Lambda (zero line dashed).

    Takes a sweep result and an optional ``ax``; ``per_mesh_period`` selects the
    unit (per mesh period instead of per unit dimensionless time).  Returns the axes.
    """
    ax = _axes(ax)
    lam = np.asarray(result.mesh_frequency, dtype=float)
    y = result.lyapunov_per_mesh_period if per_mesh_period else np.asarray(result.lyapunov, dtype=float)
    ax.plot(lam, y, color=color, linewidth=0.8)
    ax.axhline(0.0, color="0.5", linestyle="--", linewidth=0.7)
    ax.set_xlabel(r"mesh frequency $\Lambda$")
    ax.set_ylabel(r"largest Lyapunov exponent" + (" per mesh period" if per_mesh_period else " per unit time t"))
    return ax
