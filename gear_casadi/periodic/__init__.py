"""Periodic motions: harmonic balance (AFT), one orbit, continuation and frequency-response analysis.

The public names of the layer; the modules hold the details: :mod:`.harmonic_balance` (the
Functions of one structure), :mod:`.collocation` (their CasADi graphs), :mod:`.evaluators` (their
numeric evaluation), :mod:`.compiled` and :mod:`.kernel` (the compiled path), :mod:`.orbit` (one
orbit), :mod:`.starts` (the first orbit), :mod:`.continuation` (one branch), :mod:`.problem` (its
bordered system), :mod:`.special_points` (its folds and stability changes), :mod:`.analysis`
(frequency responses, branch switching), :mod:`.branch` (the result types), :mod:`.certify`
(special points checked by shooting), :mod:`.codim2` (curves of special points).
"""

from .analysis import (
    FrequencyResponse,
    branch_from_orbit,
    branch_from_state,
    frequency_response,
    switch_at_period_doubling,
)
from .branch import SPECIAL_KINDS, Branch, BranchEnd, SpecialPoint
from .certify import Certification, CertifyOptions, certify_branch
from .compiled import compiled_hb_functions
from .continuation import ContinuationOptions, continue_branch
from .harmonic_balance import HarmonicBalanceFunctions, hb_functions
from .orbit import PeriodicOrbit, solve_orbit
from .starts import StartLadder

__all__ = [
    "SPECIAL_KINDS",
    "Branch",
    "BranchEnd",
    "Certification",
    "CertifyOptions",
    "ContinuationOptions",
    "FrequencyResponse",
    "HarmonicBalanceFunctions",
    "PeriodicOrbit",
    "SpecialPoint",
    "StartLadder",
    "branch_from_orbit",
    "branch_from_state",
    "certify_branch",
    "compiled_hb_functions",
    "continue_branch",
    "frequency_response",
    "hb_functions",
    "solve_orbit",
    "switch_at_period_doubling",
]
