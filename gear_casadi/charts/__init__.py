"""Stability charts in (Lambda, p): the curves of special points of a branch, the regions between them, storage.

:mod:`.chart` (the seeds and curves of a chart, :func:`stability_chart`), :mod:`.regions`
(the cells between the curves and the motions in each), :mod:`.store` (each curve written
as soon as it is finished, and read back).  The continuation of one curve is
:mod:`gear_casadi.periodic.codim2`.
"""

from __future__ import annotations

from .chart import COUNT_MOTIONS, ChartCurves, chart_curves, chart_regions, chart_seeds, stability_chart
from .regions import MOTION_COUNT_METHODS, ChartCells, chart_cells, motion_regions, tongue_regions
from .store import CHART_FORMAT, ChartWriter, curve_from_record, curve_record, load_chart, resumable

__all__ = [
    "CHART_FORMAT",
    "COUNT_MOTIONS",
    "MOTION_COUNT_METHODS",
    "ChartCells",
    "ChartCurves",
    "ChartWriter",
    "chart_cells",
    "chart_curves",
    "chart_regions",
    "chart_seeds",
    "curve_from_record",
    "curve_record",
    "load_chart",
    "motion_regions",
    "resumable",
    "stability_chart",
    "tongue_regions",
]
