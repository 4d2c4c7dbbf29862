"""gear_casadi: non-linear dynamics of gear trains on CasADi.

Declarative model files (:func:`load_model`) or trains declared in Python (:class:`GearTrain`),
the equations of motion derived as CasADi
graphs (:mod:`gear_casadi.model.system`), numerical integration with CVODES
(:func:`simulate`), harmonic balance with continuation and Floquet stability
(:mod:`gear_casadi.periodic`, :mod:`gear_casadi.stability`).
"""

import os as _os

# The dense linear algebra of the solvers is on matrices of at most a few hundred rows,
# where OpenBLAS threads only contend: a 195 x 195 solve took 0.3 ms single-threaded and
# 5-57 ms threaded on a busy 2-core machine.  An explicit user setting wins, and this has
# no effect when numpy was imported before gear_casadi.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .errors import ConvergenceError, GearCasadiError, ModelFileError, ParameterError
from .model.modelfile import GearTrainModel, load_model, parse_model
from .model.declaration import (
    Carrier, Coupling, Gear, GearTrain, Mesh, PlanetaryStage, Planets, Shaft, StageGear, StageMesh,
)
from .model.catalogue import shipped_model_path, shipped_models
from .model.system import MechanicalSystem, build_system, two_mesh_system
from .periodic.orbit import PeriodicOrbit, solve_orbit
from .periodic.harmonic_balance import hb_functions
from .periodic.continuation import ContinuationOptions, continue_branch
from .periodic.analysis import FrequencyResponse, branch_from_orbit, frequency_response, switch_at_period_doubling
from .ni.integration import SimulationResult, simulate
from .results import Branch, BranchEnd, SpecialPoint, load_branch, save_branches

from ._version import __version__

__all__ = [
    "Branch", "BranchEnd", "Carrier", "ContinuationOptions", "Coupling", "Gear", "GearTrain", "Mesh", "PlanetaryStage",
    "Planets", "Shaft", "StageGear", "StageMesh", "build_system",
    "shipped_model_path", "shipped_models", "ConvergenceError", "FrequencyResponse", "GearCasadiError",
    "GearTrainModel", "MechanicalSystem", "ModelFileError", "ParameterError", "PeriodicOrbit",
    "SimulationResult", "SpecialPoint", "branch_from_orbit", "continue_branch", "frequency_response",
    "hb_functions", "load_branch", "load_model", "parse_model", "save_branches", "simulate",
    "solve_orbit", "switch_at_period_doubling", "two_mesh_system", "__version__",
]
