"""What every figure shares: the baseline model, the default output folder, FigureResult, the resolutions.

Kept apart so that :mod:`gear_casadi.paper.computations`, :mod:`gear_casadi.paper.study_figures`
and :mod:`gear_casadi.paper.registry` use them without importing one another.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from .._equality import ValueEquality
from ..model.catalogue import shipped_model_path

__all__ = ["BASELINE", "DEFAULT_OUT", "DISK_INERTIA", "FigureResult", "Resolution", "resolution"]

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


@dataclass(frozen=True)
class Resolution:
    """Settings of one resolution (:func:`resolution` gives the full and the fast one).

    harmonics : R of the 1T series; 2T branches get 2R, the 3T island 3R.
    hb_max_step : largest arclength step of the continuation.
    ni_step : spacing of the Lambda values at which NI is started on the HB branches.
    ni_transient, ni_periods : mesh periods discarded and recorded there (CVODES).
    grid_points : initial states per state component of the coexistence searches.
    coexistence_transient : periods discarded in the coexistence searches.
    sweep_step_8, sweep_step_12 : |Delta Lambda| of the Fig. 8 and of the Figs. 12/17 sweeps.
    sweep_transient, sweep_record : Poincare periods discarded and recorded per sweep step.
    prerun_3t : extra periods at the first step of the Fig. 17 sweep.
    orbit_transient, orbit_periods : mesh periods discarded and recorded by the orbit figures.
    lyapunov_transient, lyapunov_periods : periods of the orbit figures' Lyapunov exponent.
    certify : relocate the special points of the HB branches on the exact orbit
        (:mod:`gear_casadi.periodic.certify`); their summaries then give the certified
        Lambda, the exact multiplier and the distance from the HB location.
    """

    name: str
    harmonics: int
    hb_max_step: float
    ni_step: float
    ni_transient: int
    ni_periods: int
    grid_points: tuple[int, int, int, int]
    coexistence_transient: int
    sweep_step_8: float
    sweep_step_12: float
    sweep_transient: int
    sweep_record: int
    prerun_3t: int
    orbit_transient: int
    orbit_periods: int
    lyapunov_transient: int
    lyapunov_periods: int
    certify: bool = True

    def as_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


_FULL = Resolution(
    name="full", harmonics=12, hb_max_step=0.05, ni_step=0.1, ni_transient=300, ni_periods=64,
    grid_points=(7, 5, 5, 3), coexistence_transient=1000, sweep_step_8=0.005, sweep_step_12=0.0025,
    sweep_transient=300, sweep_record=64, prerun_3t=1000, orbit_transient=2000, orbit_periods=512,
    lyapunov_transient=1000, lyapunov_periods=4000,
)
_FAST = Resolution(
    name="fast", harmonics=6, hb_max_step=0.1, ni_step=0.5, ni_transient=150, ni_periods=32,
    grid_points=(3, 3, 3, 2), coexistence_transient=400, sweep_step_8=0.01, sweep_step_12=0.005,
    sweep_transient=150, sweep_record=32, prerun_3t=300, orbit_transient=300, orbit_periods=96,
    lyapunov_transient=100, lyapunov_periods=400,
)


def resolution(fast: bool = False) -> Resolution:
    """The settings of the fast (CI) or the full resolution."""
    return _FAST if fast else _FULL
