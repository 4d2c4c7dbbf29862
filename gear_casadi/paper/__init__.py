"""The reference paper's figures (Al-shyyab & Kahraman 2005, Figs. 3-24), recomputed.

:func:`figure` draws one by number (:data:`FIGURES`); the computations behind Figs. 3-21 (cached
per process) are :func:`harmonic_balance_study`, :func:`ni_points`, :func:`bifurcation_sweep` and
:func:`orbit_study`.  Modules: ``computations`` (what is computed, and the cache), ``figures``
(the drawings), ``records`` (the data files), ``registry`` (figure number -> computation and
drawing), ``study_figures`` (Figs. 22-24, parameter studies), ``base`` (the baseline model, the
output folder, the resolutions).
"""

from .base import BASELINE, DEFAULT_OUT, DISK_INERTIA, FigureResult, Resolution, resolution
from .computations import (
    ISLAND_MESH_FREQUENCY,
    ORBIT_FIGURES,
    HBStudy,
    NIPoints,
    OrbitStudy,
    SweepStudy,
    bifurcation_sweep,
    clear_cache,
    harmonic_balance_study,
    model_and_system,
    ni_points,
    orbit_study,
)
from .registry import FIGURES, available_figures, figure
from .study_figures import STUDY_FIGURES

__all__ = [
    "BASELINE",
    "DEFAULT_OUT",
    "DISK_INERTIA",
    "FIGURES",
    "FigureResult",
    "HBStudy",
    "ISLAND_MESH_FREQUENCY",
    "NIPoints",
    "ORBIT_FIGURES",
    "OrbitStudy",
    "Resolution",
    "STUDY_FIGURES",
    "SweepStudy",
    "available_figures",
    "bifurcation_sweep",
    "clear_cache",
    "figure",
    "harmonic_balance_study",
    "model_and_system",
    "ni_points",
    "orbit_study",
    "resolution",
]
