"""Figures of quasi-periodic motions: the frequency response of a torus branch, the spectrum of a
torus at its combination frequencies, and the stroboscopic section with the torus's invariant curves.

* :func:`plot_torus_response`: r.m.s. (or mean) of one coordinate of :class:`TorusBranch` es
  against the mesh frequency (or the branch's parameter); stable solid, unstable dashed, points
  without a stability verdict dash-dotted; folds and stability changes marked.  It draws on the
  axes it is given, so periodic branches (:func:`~gear_casadi.plotting.branches.plot_frequency_response`)
  and integration points can share them.
* :func:`plot_torus_spectrum`: the amplitude of each pair (k1, k2) of a torus at k1 w1 + k2 w2 as
  stems, the largest lines labelled "(k1, k2)", optionally with an integration's
  :class:`~gear_casadi.ni.motion.CombinationSpectrum` over them.
* :func:`plot_torus_section`: the states at t = k P (P the excitation period) of an integration
  with the torus's invariant curves: theta1 fixed at the values w1 k P takes modulo 2 pi (one for a
  forced torus whose first base is the excitation's, eta for a torus born from an eta T orbit),
  theta2 over [0, 2 pi).
"""

from __future__ import annotations

import re
from fractions import Fraction
from typing import Sequence

import numpy as np

from ..errors import ParameterError

__all__ = ["TORUS_COLOUR", "plot_torus_response", "plot_torus_section", "plot_torus_spectrum",
           "section_phases", "torus_spectrum_lines"]

#: Default colour of a torus branch (the periodic branches use PERIOD_COLOURS by period multiple).
TORUS_COLOUR = "tab:brown"
_MARKERS = {"fold": ("^", "fold"), "stability-change": ("v", "stability change")}


def _name(names: Sequence[str], i: int) -> str:
    name = names[i] if i < len(names) else f"p{i + 1}"
    return f"$p_{{{name[1:]}}}$" if re.fullmatch(r"p\d+", name) else name


def _check_index(value, n: int, what: str, names: Sequence[str] = ()) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < n:
        known = f" (one of {', '.join(names)})" if names else ""
        raise ParameterError(f"{what}: expected an integer in [0, {n - 1}]{known}, got {value!r}")
    return int(value)


def _stable_flags(branch) -> list:
    """Per point True (stable), False (unstable) or None (no verdict)."""
    if branch.stable is None:
        return [None] * len(branch)
    return [None if s is None else bool(s) for s in branch.stable]


def _interpolated(x, y, i: int, value: float) -> float:
    """y at a special point between points i - 1 and i (at a fold the value lies beyond both)."""
    if i <= 0 or i >= len(x):
        return float(y[min(max(i, 0), len(y) - 1)])
    d0, d1 = abs(value - x[i - 1]), abs(value - x[i])
    t = 0.5 if d0 + d1 == 0 else d0 / (d0 + d1)
    return float(y[i - 1] + t * (y[i] - y[i - 1]))


def plot_torus_response(branches, *, ax=None, coordinate: int = 0, quantity: str = "rms",
                        ni_points: Sequence[tuple[float, float]] | None = None, special_points: bool = True,
                        colour: str | None = None, label: str | None = None, ni_label: str = "numerical integration",
                        legend: bool = True):
    """Plot torus branches against the mesh frequency (or their parameter).

    Takes one :class:`~gear_casadi.periodic.quasi.branch.TorusBranch` or an iterable of them;
    ``coordinate`` (index into ``coordinate_names``); ``quantity`` "rms" (Eq. 14a over the torus)
    or "mean"; ``ni_points`` (parameter, value) pairs from integration, drawn as open squares;
    ``colour`` (default :data:`TORUS_COLOUR`) and ``label`` (default "torus (HB)", or
    "torus from ηT (HB)" for a torus born at a Neimark-Sacker point) of the branch line.
    Stable runs are solid, unstable dashed, points without a verdict (``stable`` None)
    dash-dotted and thin; folds (^) and stability changes (v) are marked.
    Returns the axes.  Raises ParameterError for a coordinate or quantity the branches do not have.
    """
    import matplotlib.pyplot as plt

    from ..periodic.quasi.branch import TorusBranch

    if isinstance(branches, TorusBranch):
        branches = [branches]
    branches = list(branches)
    for br in branches:
        if not isinstance(br, TorusBranch):
            raise ParameterError(f"branches: expected TorusBranch results, got {type(br).__name__}")
    if quantity not in ("rms", "mean"):
        raise ParameterError(f"quantity: expected 'rms' or 'mean', got {quantity!r}")
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4.5))
    seen = {h.get_label() for h in ax.get_lines()}
    ylabel = None
    for br in branches:
        c = _check_index(coordinate, br.n_dof, "coordinate", br.coordinate_names)
        name = _name(br.coordinate_names, c)
        y = (br.rms if quantity == "rms" else br.mean)[:, c]
        ylabel = (f"{name} r.m.s. (Eq. 14a over the torus)" if quantity == "rms" else f"mean of {name}")
        x = np.asarray(br.mesh_frequency if br.parameter == "mesh_frequency" else br.parameter_values, dtype=float)
        lab = label or (f"torus from {br.period_multiple}T (HB)" if br.free_frequency else "torus (HB)")
        col = colour or TORUS_COLOUR
        flags = _stable_flags(br)
        # the stability changes are inserted where they lie, so that the style changes there
        at = {}
        for p in br.special_points:
            if p.kind == "stability-change" and 0 < p.index < len(br):
                at.setdefault(p.index, []).append(p)
        xs, ys, st = [], [], []
        for i in range(len(br)):
            for p in at.get(i, []):
                xs.append(p.value), ys.append(_interpolated(x, y, i, p.value)), st.append("boundary")
            xs.append(x[i]), ys.append(y[i]), st.append(flags[i])
        seg = []
        for k in range(len(xs) - 1):
            a, b = st[k], st[k + 1]
            if a == "boundary":
                a = b
            if b == "boundary":
                b = a
            seg.append(a if a == b else (None if a is None or b is None else False))
        k = 0
        first = True
        while k < len(seg):
            end = k
            while end + 1 < len(seg) and seg[end + 1] == seg[k]:
                end += 1
            s = seg[k]
            style = {True: dict(lw=1.8, ls="-"), False: dict(lw=1.0, ls="--"), None: dict(lw=1.0, ls="-.")}[s]
            ax.plot(xs[k:end + 2], ys[k:end + 2], color=col, solid_capstyle="butt",
                    label=lab if first and lab not in seen else None, **style)
            first = False
            k = end + 1
        if len(xs) == 1:
            ax.plot(xs, ys, "o", color=col, ms=3, label=lab if lab not in seen else None)
        seen.add(lab)
        if special_points:
            for p in br.special_points:
                if p.kind not in _MARKERS:
                    continue
                m, text = _MARKERS[p.kind]
                ax.plot([p.value], [_interpolated(x, y, p.index, p.value)], m, ms=5, mfc="white", mec="tab:red",
                        mew=1.2, zorder=5, label=text if text not in seen else None)
                seen.add(text)
    if ni_points is not None and len(ni_points):
        pts = np.asarray(ni_points, dtype=float).reshape(-1, 2)
        ax.plot(pts[:, 0], pts[:, 1], "s", ms=4.5, mfc="none", mec="k", mew=0.9,
                label=ni_label if ni_label not in seen else None, zorder=6)
    if not ax.get_xlabel():
        par = branches[0].parameter if branches else "mesh_frequency"
        ax.set_xlabel(r"mesh frequency $\Lambda$" if par == "mesh_frequency" else par)
    if ylabel and not ax.get_ylabel():
        ax.set_ylabel(ylabel)
    if legend:
        ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return ax


def torus_spectrum_lines(torus, *, coordinate: int = 0, mesh_frequency: float | None = None):
    """The lines of one coordinate of a torus: (pairs (L, 2), frequencies (L,), amplitudes (L,)).

    The frequency of pair (k1, k2) is |k1 w1 + k2 w2|, divided by ``mesh_frequency`` when it is given
    (then in multiples of the mesh frequency, as an integration's spectrum), its amplitude |X| =
    sqrt(a^2 + b^2).  Ordered by frequency.  Raises ParameterError for a coordinate out of range or a
    mesh frequency that is not positive.
    """
    C = np.asarray(torus.coefficients, dtype=float)
    c = _check_index(coordinate, C.shape[0], "coordinate")
    pairs = np.array(torus.harmonic_set.pairs, dtype=int).reshape(-1, 2)
    f = np.asarray(torus.harmonic_set.frequencies(*torus.base_frequencies), dtype=float)
    if mesh_frequency is not None:
        if not (np.isfinite(mesh_frequency) and mesh_frequency > 0):
            raise ParameterError(f"mesh_frequency: expected a positive number, got {mesh_frequency!r}")
        f = f / float(mesh_frequency)
    flip = f < 0
    pairs[flip] *= -1
    f = np.abs(f)
    amp = np.hypot(C[c, 1::2], C[c, 2::2])
    order = np.argsort(f, kind="stable")
    return pairs[order], f[order], amp[order]


def plot_torus_spectrum(torus, *, ax=None, coordinate: int = 0, mesh_frequency: float | None = None,
                        ni_spectrum=None, labels: int = 8, floor: float = 1e-6, log: bool = True,
                        max_frequency: float | None = None, title: str | None = None):
    """Draw the amplitude of every pair (k1, k2) of a torus at its frequency as stems.

    Takes a :class:`~gear_casadi.periodic.quasi.balance.Torus` (or ``TorusBranch.torus(i)``);
    ``coordinate``; ``mesh_frequency``: the frequency axis is then in multiples of it (needed to
    overlay an integration), else in the torus's time units; ``ni_spectrum``: a
    :class:`~gear_casadi.ni.motion.CombinationSpectrum` (``simulate(...).spectrum``, frequencies in
    multiples of the mesh frequency) drawn as open circles on top; ``labels``: how many of the
    largest lines are labelled "(k1, k2)"; ``floor``: lines below ``floor`` times the largest are
    left out (on a log axis); ``max_frequency``: right end of the axis.
    Returns the axes.  Raises ParameterError for a bad coordinate, or an integration spectrum
    without the mesh frequency.
    """
    import matplotlib.pyplot as plt

    if ni_spectrum is not None and mesh_frequency is None:
        raise ParameterError("mesh_frequency: needed to draw the integration's spectrum (its frequencies are "
                             "multiples of the mesh frequency) over the torus's")
    if isinstance(labels, bool) or not isinstance(labels, (int, np.integer)) or labels < 0:
        raise ParameterError(f"labels: expected an integer >= 0, got {labels!r}")
    pairs, f, amp = torus_spectrum_lines(torus, coordinate=coordinate, mesh_frequency=mesh_frequency)
    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4))
    top = float(np.max(amp)) if amp.size else 0.0
    keep = amp > floor * top if top > 0 else np.zeros(amp.size, dtype=bool)
    if max_frequency is not None:
        keep &= f <= max_frequency
    base = floor * top if log and top > 0 else 0.0
    ax.vlines(f[keep], base, amp[keep], color="tab:blue", lw=1.2, label="harmonic balance (torus)")
    ax.plot(f[keep], amp[keep], "o", ms=3, color="tab:blue")
    if ni_spectrum is not None:
        c = _check_index(coordinate, ni_spectrum.amplitudes.shape[0], "coordinate")
        fn, an = np.asarray(ni_spectrum.frequencies), np.asarray(ni_spectrum.amplitudes[c])
        sel = an > floor * top if top > 0 else np.ones(an.size, dtype=bool)
        if max_frequency is not None:
            sel &= fn <= max_frequency
        ax.plot(fn[sel], an[sel], "o", ms=6, mfc="none", mec="tab:red", mew=1.0, ls="none",
                label="numerical integration", zorder=4)
    idx = np.flatnonzero(keep)
    for j in idx[np.argsort(amp[idx])[::-1][:labels]]:
        ax.annotate(f"({pairs[j, 0]}, {pairs[j, 1]})", (f[j], amp[j]), xytext=(0, 4), textcoords="offset points",
                    ha="center", va="bottom", fontsize=7, rotation=90 if len(idx) > 40 else 0)
    if log and top > 0:
        ax.set_yscale("log")
        ax.set_ylim(floor * top, top * 6)
    ax.set_xlim(0, max_frequency if max_frequency is not None else (float(f[keep].max()) * 1.05 if keep.any() else 1))
    ax.set_xlabel("frequency / mesh frequency $\\Lambda$" if mesh_frequency is not None else "frequency")
    ax.set_ylabel("amplitude at $k_1\\omega_1 + k_2\\omega_2$")
    if title is not None:
        ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(alpha=0.3)
    return ax


def section_phases(torus, *, mesh_frequency: float, excitation_period: int = 1, max_curves: int = 64) -> np.ndarray:
    """The values theta1 = w1 k P modulo 2 pi (P = 2 pi excitation_period / mesh_frequency) at the section instants.

    w1 P / 2 pi is a rational j / eta for the tori of a train (1 for a forced torus whose first base is
    the reference mesh's, 1/eta for a torus born from an eta T orbit): the eta phases 2 pi j / eta.
    Raises ParameterError when it is not a fraction with a denominator up to ``max_curves`` (theta1
    then fills the circle: the section is no set of curves).
    """
    if not (np.isfinite(mesh_frequency) and mesh_frequency > 0):
        raise ParameterError(f"mesh_frequency: expected a positive number, got {mesh_frequency!r}")
    if isinstance(excitation_period, bool) or not isinstance(excitation_period, (int, np.integer)) or excitation_period < 1:
        raise ParameterError(f"excitation_period: expected an integer >= 1, got {excitation_period!r}")
    r = float(torus.base_frequencies[0]) * excitation_period / float(mesh_frequency)
    q = Fraction(r).limit_denominator(max_curves)
    if abs(float(q) - r) > 1e-9 * max(1.0, abs(r)):
        raise ParameterError(f"torus: its first frequency is {r:.9g} times the section's, not a fraction with a "
                             f"denominator up to {max_curves}; the section at the excitation period is no set of curves")
    eta = q.denominator
    return 2.0 * np.pi * np.arange(eta) / eta


def plot_torus_section(torus, *, mesh_frequency: float, excitation_period: int = 1, ni_section=None,
                       state: tuple[int, int] | None = None, ax=None, points: int = 400,
                       state_names: Sequence[str] | None = None, title: str | None = None):
    """The stroboscopic section: integration points at t = k P with the torus's invariant curves over them.

    Takes a :class:`~gear_casadi.periodic.quasi.balance.Torus`; ``mesh_frequency`` and
    ``excitation_period`` (mesh periods of the section period P, ``SimulationResult.excitation_period``);
    ``ni_section`` (K, 2 n) states [p; v] at t = k P (``simulate(...).section``); ``state`` the two
    state indices drawn (default (0, n): p1 against its velocity); ``points`` per curve.
    The curves are theta1 = :func:`section_phases`, theta2 over [0, 2 pi), mapped by ``Torus.state_at``.
    Returns the axes.  Raises ParameterError for state indices out of range or a section of the
    wrong width.
    """
    import matplotlib.pyplot as plt

    n = int(np.asarray(torus.coefficients).shape[0])
    i, j = (0, n) if state is None else state
    i = _check_index(i, 2 * n, "state")
    j = _check_index(j, 2 * n, "state")
    names = list(state_names) if state_names is not None else ([f"p{k + 1}" for k in range(n)]
                                                               + [f"p{k + 1}'" for k in range(n)])
    phases = section_phases(torus, mesh_frequency=mesh_frequency, excitation_period=excitation_period)
    if ax is None:
        _, ax = plt.subplots(figsize=(5.5, 5))
    if ni_section is not None:
        S = np.asarray(ni_section, dtype=float)
        if S.ndim != 2 or S.shape[1] != 2 * n:
            raise ParameterError(f"ni_section: expected states of shape (K, {2 * n}), got {S.shape}")
        ax.plot(S[:, i], S[:, j], ".", ms=2.5, color="k", label=f"numerical integration ({len(S)} points)",
                zorder=3)
    theta2 = np.linspace(0.0, 2.0 * np.pi, int(points) + 1)
    for k, t1 in enumerate(phases):
        p, v = torus.state_at(np.full_like(theta2, t1), theta2)
        X = np.concatenate([p, v], axis=0)
        ax.plot(X[i], X[j], "-", color="tab:red", lw=1.1, alpha=0.85, zorder=4,
                label=(f"harmonic balance: invariant curve{'s' if len(phases) > 1 else ''} "
                       f"$\\theta_1 = 2\\pi j/{len(phases)}$" if len(phases) > 1 else
                       "harmonic balance: invariant curve") if k == 0 else None)
    ax.set_xlabel(_label(names[i]))
    ax.set_ylabel(_label(names[j]))
    if title is not None:
        ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3)
    return ax


def _label(name: str) -> str:
    m = re.fullmatch(r"p(\d+)('?)", name)
    return f"$p_{{{m.group(1)}}}{m.group(2)}$" if m else name
