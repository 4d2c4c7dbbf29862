"""Quasi-periodic motions: two-frequency harmonic sets, the harmonic balance of a torus, its stability."""

from .accuracy import HarmonicSetChoice, TorusAccuracy, TorusPointAccuracy, choose_harmonic_set, torus_accuracy
from .analysis import (DEFAULT_FORCED_SET, TorusStabilityOptions, solve_torus, tori_from_neimark_sacker, torus_at,
                       torus_branch)
from .balance import QuasiPeriodicBalance, Torus
from .branch import TORUS_SPECIAL_KINDS, TorusBranch, TorusSpecialPoint
from .continuation import TorusContinuationOptions
from .problem import TorusProblem
from .harmonics import HARMONIC_SET_KINDS, HarmonicSet, HypertimeGrid
from .stability import StabilityCrossing, TorusStability, stability_crossings, torus_stability

__all__ = ["HarmonicSetChoice", "TorusAccuracy", "TorusPointAccuracy", "choose_harmonic_set", "torus_accuracy",
           "DEFAULT_FORCED_SET", "TORUS_SPECIAL_KINDS", "TorusBranch", "TorusContinuationOptions", "TorusProblem",
           "TorusSpecialPoint", "TorusStabilityOptions", "solve_torus", "tori_from_neimark_sacker", "torus_at",
           "torus_branch",
           "HARMONIC_SET_KINDS", "HarmonicSet", "HypertimeGrid", "QuasiPeriodicBalance", "StabilityCrossing",
           "Torus", "TorusStability", "stability_crossings", "torus_stability"]
