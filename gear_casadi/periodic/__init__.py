"""Periodic motions: harmonic balance (AFT), one orbit, continuation and frequency-response analysis.

The public names of the layer; the modules hold the details: :mod:`.harmonic_balance` (the
Functions of one structure), :mod:`.collocation` (their CasADi graphs), :mod:`.evaluators` (their
numeric evaluation), :mod:`.compiled` and :mod:`.kernel` (the compiled path), :mod:`.orbit` (one
orbit), :mod:`.starts`, :mod:`.continuation`, :mod:`.analysis`, :mod:`.certify`, :mod:`.codim2`.
"""

from .compiled import compiled_hb_functions
from .harmonic_balance import HarmonicBalanceFunctions, hb_functions
from .orbit import PeriodicOrbit, solve_orbit

__all__ = ["HarmonicBalanceFunctions", "PeriodicOrbit", "compiled_hb_functions", "hb_functions", "solve_orbit"]
