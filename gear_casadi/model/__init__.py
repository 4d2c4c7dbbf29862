"""The model layer: model files and their validation, the gear-train topology, the reductions to
dimensionless form and the equations of motion frozen into CasADi functions."""

from .catalogue import ShippedModel, shipped_model_path, shipped_models
from .excitation import ExcitationBases, excitation_bases
from .declaration import Carrier, Coupling, Gear, GearTrain, Mesh, PlanetaryStage, Planets, Shaft, StageGear, StageMesh
from .forces import dynamic_factors, element_deflections, element_forces
from .modelfile import GearTrainModel, load_model, parse_model
from .overrides import apply_overrides
from .parameters import DimensionalParameters, DimensionlessParameters, SystemParameters
from .rotations import natural_modes, shaft_rotations
from .system import MechanicalSystem, ParameterLayout, as_system, build_system, theta_index, two_mesh_system

__all__ = [
    "Carrier", "Coupling", "DimensionalParameters", "DimensionlessParameters", "ExcitationBases", "Gear", "GearTrain",
    "GearTrainModel", "MechanicalSystem", "Mesh", "ParameterLayout", "PlanetaryStage", "Planets", "Shaft",
    "ShippedModel", "StageGear", "StageMesh", "SystemParameters", "apply_overrides", "as_system", "build_system",
    "dynamic_factors", "element_deflections", "element_forces", "excitation_bases", "load_model", "natural_modes",
    "parse_model", "shaft_rotations", "shipped_model_path", "shipped_models", "theta_index", "two_mesh_system",
]
