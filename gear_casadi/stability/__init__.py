"""Stability of periodic motions: Floquet multipliers and shooting on the exact flow map.

The modules, each with one job:

* :mod:`.multipliers` -- the result types, the one classification of multipliers and the one
  stability threshold;
* :mod:`.cvodes` -- the monodromy by CVODES sensitivities (and the CVODES fallback ladder);
* :mod:`.magnus` -- the "product" monodromy in numpy (Magnus steps, batched exponentials);
* :mod:`.product` -- the compiled "product" monodromy (one C loop per orbit);
* :mod:`.switching` -- the switching roots and smooth pieces of a Fourier-series orbit;
* :mod:`.floquet` -- the solver (:class:`FloquetSolver`, :func:`floquet_multipliers`,
  :func:`monodromy_from_state`);
* :mod:`.shooting` -- periodic orbits by Newton shooting, the flow Jacobian, orbit distances.
"""

from .cvodes import period_of
from .floquet import FloquetSolver, floquet_multipliers, monodromy_from_state
from .multipliers import (
    BRANCH_POINT,
    FOLD,
    NEIMARK_SACKER,
    PERIOD_DOUBLING,
    STABILITY_TOLERANCE,
    CriticalMultiplier,
    FloquetResult,
    StabilityChange,
    classify_crossing,
    critical_multiplier,
    crossing_distance,
    is_stable,
    multiplier_distance,
    multiplier_kind,
    n_unstable,
    stability_change,
)
from .shooting import FlowJacobian, OrbitDistance, ShootingResult, flow_jacobian, orbit_distance, shoot

__all__ = [
    "BRANCH_POINT", "CriticalMultiplier", "FOLD", "FloquetResult", "FloquetSolver", "FlowJacobian",
    "NEIMARK_SACKER", "OrbitDistance", "PERIOD_DOUBLING", "STABILITY_TOLERANCE", "ShootingResult",
    "StabilityChange", "classify_crossing", "critical_multiplier", "crossing_distance", "floquet_multipliers",
    "flow_jacobian", "is_stable", "monodromy_from_state", "multiplier_distance", "multiplier_kind", "n_unstable",
    "orbit_distance", "period_of", "shoot", "stability_change",
]
