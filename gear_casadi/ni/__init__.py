"""Numerical integration: CVODES and fixed-step integrators, period detection, Lyapunov exponents,
the classification of motions (periodic, quasi-periodic, chaotic), coexisting motions and brute-force
bifurcation sweeps."""

from .coexistence import CoexistenceResult, SteadyMotion, coexisting_motions, grid_initial_states, random_initial_states
from .fixed_step import FixedStepIntegrator, TangentRun, fixed_step_integrator
from .integration import SimulationResult, default_record, flow_map, simulate, trajectory_map
from .motion import (
    CombinationSpectrum, ForcedCurve, Motion, MotionClassification, SectionCurves, classify_motion,
    combination_spectrum, forced_curve, section_curves, section_rotation,
)
from .lyapunov import LyapunovResult, cvodes_poincare_samples, exponent_from_growth, largest_lyapunov_exponent
from .periodicity import PeriodDetection, detect_period_multiple
from .sweep import (
    SweepPoint, SweepResult, classify_poincare, load_sweep, mesh_frequency_grid, motion_label, section_label, sweep,
)

__all__ = [
    "CombinationSpectrum", "ForcedCurve", "Motion", "MotionClassification", "SectionCurves", "classify_motion",
    "combination_spectrum", "forced_curve", "section_curves", "section_label", "section_rotation",
    "CoexistenceResult", "FixedStepIntegrator", "LyapunovResult", "PeriodDetection", "SimulationResult", "SteadyMotion",
    "SweepPoint", "SweepResult", "TangentRun", "classify_poincare", "coexisting_motions", "cvodes_poincare_samples",
    "default_record", "detect_period_multiple", "exponent_from_growth", "fixed_step_integrator", "flow_map",
    "grid_initial_states", "largest_lyapunov_exponent", "load_sweep", "mesh_frequency_grid", "motion_label",
    "random_initial_states", "simulate", "sweep", "trajectory_map",
]
