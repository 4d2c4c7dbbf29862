"""Figures: each function takes an optional matplotlib ``ax`` (or ``fig``) and returns it.

Library code never calls ``plt.show()`` and never changes global rcParams.
"""

from .bifurcation import plot_bifurcation, plot_lyapunov
from .branches import PERIOD_COLOURS, plot_frequency_response
from .charts import plot_chart, plot_curve, shade_motion_counts, shade_regions
from .orbit import plot_orbit
from .quasi import (TORUS_COLOUR, plot_torus_response, plot_torus_section, plot_torus_spectrum, section_phases,
                    torus_spectrum_lines)
from .study import STUDY_COLOURS, plot_study

__all__ = ["PERIOD_COLOURS", "STUDY_COLOURS", "TORUS_COLOUR", "plot_bifurcation", "plot_chart", "plot_curve",
           "plot_frequency_response", "plot_lyapunov", "plot_orbit", "plot_study", "plot_torus_response",
           "plot_torus_section", "plot_torus_spectrum", "section_phases", "shade_motion_counts", "shade_regions",
           "torus_spectrum_lines"]
