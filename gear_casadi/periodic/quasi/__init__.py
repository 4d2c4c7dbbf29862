"""Quasi-periodic motions: two-frequency harmonic sets, the harmonic balance of a torus, its stability."""

from .balance import QuasiPeriodicBalance, Torus
from .harmonics import HARMONIC_SET_KINDS, HarmonicSet, HypertimeGrid
from .stability import StabilityCrossing, TorusStability, stability_crossings, torus_stability

__all__ = ["HARMONIC_SET_KINDS", "HarmonicSet", "HypertimeGrid", "QuasiPeriodicBalance", "StabilityCrossing",
           "Torus", "TorusStability", "stability_crossings", "torus_stability"]
