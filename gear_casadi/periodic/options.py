"""The options of a frequency response, apart from its problem: harmonic balance and stability.

A frequency response is a problem (a system, a range of Lambda, a period multiple) solved by
an algorithm under options, each kind in its own frozen, keyword-only object
(BifurcationKit's shape):

* :class:`HarmonicBalanceOptions` -- the Fourier series and how its first orbit is found;
* :class:`StabilityOptions` -- the Floquet method at every point;
* :class:`~gear_casadi.periodic.continuation.ContinuationOptions` -- the pseudo-arclength steps;
* :class:`~gear_casadi.periodic.certify.CertifyOptions` -- the certification of special points.

:func:`~gear_casadi.periodic.analysis.frequency_response` and
:func:`~gear_casadi.studies.run_study` take these objects and pass them on whole; they are
plain, picklable data (a study ships them to its worker processes).  The keywords of earlier
releases that map into them are read by :mod:`gear_casadi.periodic.keywords`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..errors import ParameterError
from ..stability.floquet import FloquetSolver

__all__ = ["HarmonicBalanceOptions", "STABILITY_METHODS", "START_CHOICES", "StabilityOptions", "stability_method"]

#: The named choices of ``start_on`` (besides a state vector).
START_CHOICES = ("auto", "ni", "lowest", "highest")
#: The Floquet methods a :class:`StabilityOptions` names (None: no stability).
STABILITY_METHODS = ("product", "cvodes")


def _positive_int(owner: str, name: str, v, *, none: bool = False) -> None:
    if none and v is None:
        return
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ParameterError(f"{owner}.{name} must be a positive integer{' or None' if none else ''}, got {v!r}")


@dataclass(frozen=True, kw_only=True)
class HarmonicBalanceOptions:
    """The harmonic-balance series of a frequency response and how its first orbit is found.

    harmonics : R of the eta-T series; None (the default) is
        :func:`gear_casadi.limits.default_harmonics` (12, or more where the excitation sits
        higher in the series); ``"auto"`` chooses R per branch segment by error (see
        :func:`~gear_casadi.periodic.analysis.frequency_response`).
    samples : time samples per motion period (None: the default of
        :func:`~gear_casadi.periodic.harmonic_balance.hb_functions`).
    max_harmonics : the largest R of a branch born at a period-doubling, and of ``"auto"``.
    target_distance : with ``harmonics="auto"``, the HB-vs-shooting distance to reach.
    compiled : "auto" (generated C where a compiler exists), True (C required) or False
        (CasADi's VM).
    start_on : which orbit at ``start`` begins the branch where several coexist: "auto",
        "ni", "lowest", "highest" or a state [p; p'] to integrate from
        (:func:`~gear_casadi.periodic.starts.find_orbit`).
    """

    harmonics: int | str | None = None
    samples: int | None = None
    max_harmonics: int = 48
    target_distance: float = 1e-4
    compiled: bool | str = "auto"
    start_on: Any = "auto"

    def __post_init__(self):
        h = self.harmonics
        if h is not None and h != "auto":
            if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1:
                raise ParameterError(f"harmonics must be a positive integer, 'auto' or None, got {h!r}")
        _positive_int("HarmonicBalanceOptions", "samples", self.samples, none=True)
        _positive_int("HarmonicBalanceOptions", "max_harmonics", self.max_harmonics)
        d = self.target_distance
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not (math.isfinite(d) and d > 0):
            raise ParameterError(f"target_distance must be a positive number, got {d!r}")
        if not (self.compiled is True or self.compiled is False or self.compiled == "auto"):
            raise ParameterError(f"compiled: expected True, False or 'auto', got {self.compiled!r}")
        s = self.start_on
        if isinstance(s, str):
            if s not in START_CHOICES:
                raise ParameterError(f"start_on must be one of {', '.join(START_CHOICES)} or a state, got {s!r}")
        else:
            try:
                x = np.asarray(s, dtype=float)
            except (TypeError, ValueError):
                x = None
            if x is None or x.ndim != 1 or not np.all(np.isfinite(x)):
                raise ParameterError(f"start_on must be one of {', '.join(START_CHOICES)} or a state of finite "
                                     f"numbers, got {s!r}")
            object.__setattr__(self, "start_on", tuple(float(v) for v in x))

    @property
    def auto(self) -> bool:
        """Whether R is chosen by error (``harmonics="auto"``)."""
        return self.harmonics == "auto"


@dataclass(frozen=True, kw_only=True)
class StabilityOptions:
    """The Floquet method at every point of a branch.

    method : "product" (the product of the segment propagators, the default), "cvodes"
        (the monodromy matrix integrated by CVODES), None (no stability: multipliers NaN)
        or a callable ``(coefficients, mesh_frequency, theta) -> (multipliers, vectors)``.
    """

    method: str | Callable | None = "product"

    def __post_init__(self):
        m = self.method
        if m is not None and not callable(m) and m not in STABILITY_METHODS:
            raise ParameterError(f"stability must be 'product', 'cvodes', a callable or None, got {m!r}")

    @classmethod
    def of(cls, value) -> "StabilityOptions":
        """``value`` as StabilityOptions: one already, or its ``method`` ("product", "cvodes", None, a callable)."""
        return value if isinstance(value, cls) else cls(method=value)

    @property
    def computed(self) -> bool:
        """Whether multipliers are computed at all."""
        return self.method is not None


def stability_method(system, functions, stability):
    """The multiplier function ``(coefficients, mesh_frequency, theta, vectors=True)`` of ``stability``.

    ``stability`` is a StabilityOptions or its ``method``; None gives None, a callable is
    returned as it is, "product" / "cvodes" a :class:`~gear_casadi.stability.floquet.FloquetSolver`
    for the series of ``functions``.
    """
    method = StabilityOptions.of(stability).method
    if method is None or callable(method):
        return method
    solver = FloquetSolver(system, period_multiple=functions.period_multiple, harmonics=functions.harmonics,
                           method=method, compiled=functions.compiled)

    def multipliers(coeffs, lam, th, vectors=True):
        return solver.multipliers(np.ascontiguousarray(coeffs, dtype=float), lam,
                                  np.ascontiguousarray(th, dtype=float), vectors=vectors)

    multipliers.vectors = True  # takes vectors=False (multipliers only)
    return multipliers

