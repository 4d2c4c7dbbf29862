"""The limits gear_casadi states up front, and the checks that enforce them.

Each limit is here because past it a run is meaningless, or would exhaust the machine before
saying so: memory is estimated before anything is allocated.  Every check raises
ParameterError naming the argument, the limit and why (docs/reliability.md lists them).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ParameterError

__all__ = [
    "MAX_MEMORY_BYTES", "MAX_MESH_FREQUENCY", "MAX_PERIOD_MULTIPLE", "MAX_PERIODS", "MAX_TOLERANCE",
    "MIN_TOLERANCE", "check_excited", "check_hb_memory", "check_integration_size", "check_mesh_frequency",
    "check_period_multiple", "check_tolerance",
]

#: Mesh frequencies are in units of omega_c, near which the natural frequencies lie; a run at
#: 10^4 omega_c resolves nothing of the train (and 1e308 overflows the first sine).
MAX_MESH_FREQUENCY = 1e4
#: ... and one at 10^-4 omega_c is quasi-static, with mesh periods CVODES cannot step through
#: (1e-300 makes its first step vanish: t + h == t).
MIN_MESH_FREQUENCY = 1e-4
#: Longer periods than 64 excitation periods are not told apart from aperiodic motion by the
#: period detection, and a harmonic-balance system that long is beyond use.
MAX_PERIOD_MULTIPLE = 64
#: Mesh periods of one integration (transient plus record): about an hour of CVODES at the
#: machine's pace, beyond which a run is a mistake, not a study.
MAX_PERIODS = 10_000_000
#: Integrator tolerances: looser than 1e-3 the "steady motion" is noise (rtol = 10 gave a 1T
#: with p2 = -49820); tighter than 1e-14 is below double precision.
MAX_TOLERANCE = 1e-3
MIN_TOLERANCE = 1e-14
#: The largest allocation a single harmonic-balance or integration set-up may need.
MAX_MEMORY_BYTES = 4 << 30


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_mesh_frequency(value, name: str = "mesh_frequency") -> float:
    """A mesh frequency in [MIN_MESH_FREQUENCY, MAX_MESH_FREQUENCY], as float; ParameterError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a positive number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and 0 < x <= MAX_MESH_FREQUENCY):
        raise ParameterError(f"{name} must be in (0, {MAX_MESH_FREQUENCY:g}] (units of omega_c, near which the "
                             f"natural frequencies lie), got {value!r}")
    if x < MIN_MESH_FREQUENCY:
        raise ParameterError(f"{name} must be at least {MIN_MESH_FREQUENCY:g} (units of omega_c; below it a mesh "
                             f"period is too long to integrate), got {value!r}")
    return x


def check_period_multiple(value, name: str = "period_multiple") -> int:
    """An integer in [1, MAX_PERIOD_MULTIPLE]; ParameterError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= MAX_PERIOD_MULTIPLE:
        raise ParameterError(f"{name} must be an integer from 1 to {MAX_PERIOD_MULTIPLE} (longer periods are not "
                             f"told from aperiodic motion), got {value!r}")
    return int(value)


def check_tolerance(value, name: str) -> float:
    """An integrator tolerance in [MIN_TOLERANCE, MAX_TOLERANCE]; ParameterError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a positive number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and MIN_TOLERANCE <= x <= MAX_TOLERANCE):
        raise ParameterError(f"{name} must be in [{MIN_TOLERANCE:g}, {MAX_TOLERANCE:g}] (looser is noise, tighter is "
                             f"below double precision), got {value!r}")
    return x


def hb_memory_bytes(n_dof: int, harmonics: int, samples: int) -> float:
    """Peak memory of a harmonic-balance set-up: the dense Jacobian of N(2R+1) unknowns (a few copies:
    CasADi's output, the solver's, its LU) and the sample matrices of Q samples."""
    nc = 2 * harmonics + 1
    n = n_dof * nc
    return 8.0 * (4.0 * n * n + 6.0 * samples * nc + (4.0 * harmonics + 1) * samples + 3.0 * nc * nc)


def check_hb_memory(n_dof: int, harmonics: int, samples: int) -> None:
    """Refuse a harmonic-balance system whose memory estimate exceeds MAX_MEMORY_BYTES."""
    need = hb_memory_bytes(n_dof, harmonics, samples)
    if need > MAX_MEMORY_BYTES:
        raise ParameterError(
            f"harmonics = {harmonics} (with {samples} samples, {n_dof} coordinates) would need about {_gib(need)} "
            f"for the dense Jacobian of {n_dof * (2 * harmonics + 1)} unknowns; expected at most "
            f"{_gib(MAX_MEMORY_BYTES)}: use fewer harmonics")


def check_integration_size(periods: int, transient: int, samples_per_period: int, n_state: int) -> None:
    """Refuse an integration longer than MAX_PERIODS or whose record exceeds MAX_MEMORY_BYTES."""
    if periods + transient > MAX_PERIODS:
        raise ParameterError(f"periods + transient = {periods + transient} mesh periods; expected at most "
                             f"{MAX_PERIODS} (hours of integration): record less or in several runs")
    need = 8.0 * periods * samples_per_period * n_state * 3  # record, its copy, the analysis
    if need > MAX_MEMORY_BYTES:
        raise ParameterError(f"recording {periods} periods at {samples_per_period} samples each would need about "
                             f"{_gib(need)}; expected at most {_gib(MAX_MEMORY_BYTES)}: record fewer periods or "
                             "samples")


def check_excited(system) -> None:
    """Refuse harmonic balance on a system with no excitation at all.

    With zero mean force and no force or transmission-error harmonics, every state inside
    the backlash is an equilibrium: the periodic solution is a continuum and the Jacobian is
    singular at every frequency.
    """
    names = dict(system.layout.entries)
    if not {"force", "force_harmonics", "transmission_error_harmonics"} <= set(names):
        return
    th = np.asarray(system.theta, dtype=float)
    if any(np.any(th[system.layout.slice(k)]) for k in ("force", "force_harmonics", "transmission_error_harmonics")):
        return
    raise ParameterError(
        f"{system.name}: the model has no excitation (zero mean force and no force or transmission-error "
        "harmonics), so every state inside the backlash is an equilibrium and the harmonic-balance Jacobian is "
        "singular at every frequency; expected a load (a torque) or an excitation")
