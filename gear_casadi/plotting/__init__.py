"""Figures: each function takes an optional matplotlib ``ax`` (or ``fig``) and returns it.

Library code never calls ``plt.show()`` and never changes global rcParams.
"""

from .bifurcation import plot_bifurcation, plot_lyapunov
from .branches import PERIOD_COLOURS, plot_frequency_response
from .charts import plot_chart, plot_curve, shade_motion_counts, shade_regions
from .orbit import plot_orbit
from .study import STUDY_COLOURS, plot_study

__all__ = ["PERIOD_COLOURS", "STUDY_COLOURS", "plot_bifurcation", "plot_chart", "plot_curve", "plot_frequency_response",
           "plot_lyapunov", "plot_orbit", "plot_study", "shade_motion_counts", "shade_regions"]
