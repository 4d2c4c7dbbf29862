"""Quasi-periodic motions: two-frequency harmonic sets and the harmonic balance of a torus."""

from .balance import QuasiPeriodicBalance, Torus
from .harmonics import HARMONIC_SET_KINDS, HarmonicSet, HypertimeGrid

__all__ = ["HARMONIC_SET_KINDS", "HarmonicSet", "HypertimeGrid", "QuasiPeriodicBalance", "Torus"]
