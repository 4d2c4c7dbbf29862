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
plain, picklable data (a study ships them to its worker processes).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable

import numpy as np

from ..deprecation import warn_renamed
from ..errors import ParameterError
from ..stability.floquet import FloquetSolver
from .starts import START_CHOICES

__all__ = [
    "HARMONIC_BALANCE_KEYWORDS",
    "HarmonicBalanceOptions",
    "STABILITY_METHODS",
    "StabilityOptions",
    "refuse_unknown",
    "stability_method",
    "take_certify",
    "take_harmonic_balance",
    "take_range",
    "take_renamed",
]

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


#: The keywords of :class:`HarmonicBalanceOptions` that entry points took one by one before
#: (accepted for one release with a DeprecationWarning).
HARMONIC_BALANCE_KEYWORDS = ("samples", "max_harmonics", "target_distance", "compiled", "start_on")


def take_harmonic_balance(where: str, harmonic_balance, harmonics, legacy: dict, *,
                          stacklevel: int = 4) -> HarmonicBalanceOptions:
    """The HarmonicBalanceOptions of a call: ``harmonic_balance`` (default HarmonicBalanceOptions()),
    its ``harmonics`` set by the convenience keyword, and the deprecated keywords of
    :data:`HARMONIC_BALANCE_KEYWORDS` popped from ``legacy`` (each with a DeprecationWarning)."""
    if harmonic_balance is not None and not isinstance(harmonic_balance, HarmonicBalanceOptions):
        raise ParameterError(f"{where}: harmonic_balance must be a HarmonicBalanceOptions, "
                             f"got {type(harmonic_balance).__name__}")
    changes = {}
    for name in HARMONIC_BALANCE_KEYWORDS:
        if name in legacy:
            if harmonic_balance is not None:
                raise ParameterError(f"{where}: give {name} in harmonic_balance only (not also as a keyword)")
            warn_renamed(where, name, f"harmonic_balance=HarmonicBalanceOptions({name}=...)", stacklevel=stacklevel)
            changes[name] = legacy.pop(name)
    hb = harmonic_balance if harmonic_balance is not None else HarmonicBalanceOptions()
    if harmonics is not None:
        if hb.harmonics is not None and hb.harmonics != harmonics:
            raise ParameterError(f"{where}: harmonics={harmonics!r} and harmonic_balance.harmonics="
                                 f"{hb.harmonics!r} differ; give it once")
        changes["harmonics"] = harmonics
    return replace(hb, **changes) if changes else hb


def take_certify(where: str, certify, legacy: dict, *, stacklevel: int = 4):
    """The CertifyOptions of a call (None: no certification) from ``certify`` and the deprecated
    ``certify=True/False`` and ``certify_options=`` (popped from ``legacy``, with a DeprecationWarning)."""
    from .certify import CertifyOptions

    extra = legacy.pop("certify_options", None) if "certify_options" in legacy else None
    if extra is not None:
        warn_renamed(where, "certify_options", "certify", stacklevel=stacklevel)
    if isinstance(certify, (bool, np.bool_)):
        warn_renamed(where, f"certify={bool(certify)}", "certify=CertifyOptions()" if certify else "certify=None",
                     stacklevel=stacklevel)
        return (extra or CertifyOptions()) if certify else None
    if certify is not None and not isinstance(certify, CertifyOptions):
        raise ParameterError(f"{where}: certify must be a CertifyOptions or None, got {certify!r}")
    if certify is not None and extra is not None:
        raise ParameterError(f"{where}: give certify only (not also certify_options)")
    return certify


def take_renamed(where: str, legacy: dict, old: str, new: str, value, *, stacklevel: int = 4):
    """``value``, or the deprecated keyword ``old`` popped from ``legacy`` (with a DeprecationWarning)."""
    if old not in legacy:
        return value
    if value is not None:
        raise ParameterError(f"{where}: give {new!r} only (not also its old name {old!r})")
    warn_renamed(where, old, new, stacklevel=stacklevel)
    return legacy.pop(old)


def refuse_unknown(where: str, legacy: dict) -> None:
    """TypeError, as Python raises it, for keywords left in ``legacy``."""
    if legacy:
        raise TypeError(f"{where}() got an unexpected keyword argument {next(iter(legacy))!r}")


def take_range(where: str, start, stop, legacy: dict, *, required: bool = True, stacklevel: int = 4):
    """``(low, high)`` of ``start`` and ``stop``, or of the deprecated ``bounds=(low, high)`` popped from
    ``legacy`` (with a DeprecationWarning); None when neither is given and ``required`` is False."""
    if "bounds" in legacy:
        bounds = legacy.pop("bounds")
        if start is not None or stop is not None:
            raise ParameterError(f"{where}: give start and stop only (not also their old form bounds)")
        warn_renamed(where, "bounds", "start, stop", stacklevel=stacklevel)
        if bounds is None:
            return None if not required else take_range(where, None, None, {}, stacklevel=stacklevel + 1)
        try:
            start, stop = bounds
        except (TypeError, ValueError):
            raise ParameterError(f"{where}: bounds must be (low, high), got {bounds!r}") from None
    if start is None and stop is None and not required:
        return None
    if start is None or stop is None:
        raise ParameterError(f"{where}: give both start and stop (the range of mesh_frequency)")
    return (min(start, stop), max(start, stop))
