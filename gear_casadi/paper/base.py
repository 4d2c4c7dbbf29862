"""What every figure function shares: the baseline model, the default output folder, FigureResult.

Kept apart from :mod:`gear_casadi.paper.figures` so that
:mod:`gear_casadi.paper.study_figures` can use them and ``figures`` can register
the study figures without either module importing the other.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .._equality import ValueEquality
from ..model.catalogue import shipped_model_path

__all__ = ["BASELINE", "DEFAULT_OUT", "DISK_INERTIA", "FigureResult"]

#: The baseline model of docs/model.md (omega_c = 9874 rad/s, zeta_ij of Eq. 4j-m, f2 > 0).
BASELINE = shipped_model_path("al_shyyab_2005")
#: The disk-inertia reading (docs/model.md): I = m r^2 / 2 from Table 1's masses, omega_c = omega_bar_11.
DISK_INERTIA = shipped_model_path("al_shyyab_2005_disk_inertia")
DEFAULT_OUT = "out/figures"


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class FigureResult(ValueEquality):
    """What a figure function wrote.

    ``path_png`` the figure; ``data_paths`` every data file (CSV/NPZ/JSON) and
    any companion PNG; ``summary`` the figure's numbers (JSON-ready, also
    written to ``figure_NN/summary.json`` by Figs. 3-21 and to
    ``figure_NN.json`` by Figs. 22-24); ``seconds`` the wall time.
    """

    number: int
    path_png: Path
    data_paths: tuple[Path, ...]
    summary: dict
    seconds: float = 0.0
