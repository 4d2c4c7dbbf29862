"""gear_casadi: non-linear dynamics of gear trains on CasADi.

Declarative model files (:func:`load_model`), the paper's equations as CasADi
graphs (:mod:`gear_casadi.equations`), numerical integration with CVODES
(:func:`simulate`), harmonic balance with continuation and Floquet stability
(:mod:`gear_casadi.harmonic_balance`, :mod:`gear_casadi.continuation`).
"""

from .errors import ConvergenceError, GearCasadiError, ModelFileError, ParameterError
from .modelfile import GearTrainModel, load_model, parse_model
from .equations import MechanicalSystem, two_mesh_system

__version__ = "0.1.0"

__all__ = [
    "ConvergenceError", "GearCasadiError", "GearTrainModel", "MechanicalSystem",
    "ModelFileError", "ParameterError", "load_model", "parse_model", "two_mesh_system",
    "__version__",
]
