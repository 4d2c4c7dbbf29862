"""Families of frequency-response curves: one colour per value of a study (Figs. 22-24)."""

from __future__ import annotations

from typing import Callable, Sequence

__all__ = ["STUDY_COLOURS", "plot_study"]

#: Colours of the values of a study, in order (colour-blind safe, distinct in grey scale).
STUDY_COLOURS = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#000000", "#F0E442")

_MARKER_LABELS = ("fold", "period-doubling", "Neimark-Sacker", "branch point", "numerical integration")


def plot_study(
    result,
    *,
    ax=None,
    coordinate: int = 0,
    quantity="rms",
    period_multiples: Sequence[int] | None = None,
    select: Callable | None = None,
    colours: Sequence | None = None,
    labels: Sequence[str] | None = None,
    special_points: bool = True,
    legend: bool = True,
    legend_loc: str = "best",
):
    """Plot every value's branches in its own colour: stable solid, unstable dashed.

    Parameters
    ----------
    result : StudyResult
    coordinate, quantity : as for
        :func:`gear_casadi.plotting.branches.plot_frequency_response`
        (``"rms"`` is Eq. 14a).
    period_multiples : draw only branches of these eta (default: all).
    select : callable ``(value, branch) -> bool`` choosing the branches drawn.
    colours : one colour per value (default :data:`STUDY_COLOURS`).
    labels : one legend text per value (default ``result.labels``).
    special_points : mark folds, period-doublings, ... (red open symbols).

    The legend has one entry per value that has a branch drawn, then the two
    line styles and the special-point symbols.  Returns the axes.
    """
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    from .branches import plot_frequency_response

    if ax is None:
        _, ax = plt.subplots(figsize=(7, 4.5))
    n = len(result.values)
    colours = list(colours) if colours is not None else [STUDY_COLOURS[k % len(STUDY_COLOURS)] for k in range(n)]
    labels = list(labels) if labels is not None else list(result.labels)
    if len(colours) < n or len(labels) < n:
        raise ValueError(f"colours and labels need one entry per value ({n}), got {len(colours)} and {len(labels)}")
    value_handles = []
    for k, (value, response) in enumerate(zip(result.values, result.responses)):
        if response is None:
            continue
        drawn = [b for b in response.branches
                 if (period_multiples is None or b.period_multiple in period_multiples)
                 and (select is None or select(value, b))]
        if not drawn:
            continue
        eta = {b.period_multiple for b in drawn}
        plot_frequency_response(drawn, ax=ax, coordinate=coordinate, quantity=quantity,
                                special_points=special_points, colours={e: colours[k] for e in eta},
                                label_suffix=f", {labels[k]}", legend=False)
        value_handles.append(Line2D([], [], color=colours[k], lw=1.8, label=labels[k]))
    if legend:
        style = [Line2D([], [], color="0.3", lw=1.8, ls="-", label="stable"),
                 Line2D([], [], color="0.3", lw=0.9, ls="--", label="unstable")]
        handles, texts = ax.get_legend_handles_labels()
        markers, seen = [], set()
        for h, t in zip(handles, texts):
            if t in _MARKER_LABELS and t not in seen:
                seen.add(t)
                markers.append(h)
        ax.legend(handles=value_handles + style + markers, fontsize=8, loc=legend_loc)
    return ax
