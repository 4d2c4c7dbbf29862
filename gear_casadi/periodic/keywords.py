"""The keywords of earlier releases, mapped into the option objects with a DeprecationWarning.

Before the options of a frequency response came apart
(:mod:`gear_casadi.periodic.options`), the entry points took them one by one: ``samples``,
``max_harmonics``, ``target_distance``, ``compiled``, ``start_on``, ``options``, ``initial``,
``certify=True``, ``certify_options``, ``bounds=(low, high)``.  An entry point collects such
keywords in ``**deprecated`` and hands them to the ``take_*`` functions here, which warn
(:func:`gear_casadi.deprecation.warn_renamed`, pointing at the caller's line) and return the
option the keyword meant; :func:`refuse_unknown` then refuses what is left as Python would.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..deprecation import warn_renamed
from ..errors import ParameterError
from .certify import CertifyOptions
from .options import HarmonicBalanceOptions

__all__ = ["HARMONIC_BALANCE_KEYWORDS", "refuse_unknown", "take_certify", "take_harmonic_balance", "take_range",
           "take_renamed"]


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
