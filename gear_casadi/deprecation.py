"""Old names that keep working for one release, with a DeprecationWarning naming the new one.

The vocabulary of the API is in docs/results.md ("One vocabulary"); a name that was
renamed to it stays accepted through these helpers:

* :func:`renamed_keywords` for keyword arguments of a function or method;
* :func:`renamed_attribute` for a read-only attribute of a result type.

The warning points at the caller's line (``stacklevel``), says which release removes
the old name (:data:`REMOVED_IN`) and is raised once per call site by Python's default
filters.
"""

from __future__ import annotations

import functools
import warnings
from typing import Callable, TypeVar

from .errors import ParameterError

__all__ = ["REMOVED_IN", "moved_names", "renamed_attribute", "renamed_keywords", "warn_renamed"]

#: The release that drops the names deprecated in this one.
REMOVED_IN = "0.6"

F = TypeVar("F", bound=Callable)


def warn_renamed(where: str, old: str, new: str, *, stacklevel: int = 3) -> None:
    """Warn that ``old`` (of ``where``) is now called ``new``."""
    warnings.warn(f"{where}: {old!r} is deprecated, use {new!r} (the old name goes in {REMOVED_IN})",
                  DeprecationWarning, stacklevel=stacklevel)


def renamed_keywords(**old_to_new: str) -> Callable[[F], F]:
    """A decorator that accepts each old keyword name for its new one, with a DeprecationWarning.

    ``@renamed_keywords(x0_guess="initial_state")`` lets ``f(x0_guess=...)`` call
    ``f(initial_state=...)``.  Giving both names is a ParameterError.
    """

    def decorate(fn: F) -> F:
        where = fn.__qualname__.removesuffix(".__init__")

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            for old, new in old_to_new.items():
                if old in kwargs:
                    if new in kwargs:
                        raise ParameterError(f"{where}: give {new!r} only (not also its old name {old!r})")
                    warn_renamed(where, old, new)
                    kwargs[new] = kwargs.pop(old)
            return fn(*args, **kwargs)

        wrapper.__renamed_keywords__ = dict(old_to_new)
        return wrapper  # type: ignore[return-value]

    return decorate


def renamed_attribute(new: str, old: str) -> property:
    """A read-only property ``old`` that returns ``self.<new>`` with a DeprecationWarning."""

    def get(self):
        warn_renamed(type(self).__name__, old, new)
        return getattr(self, new)

    get.__doc__ = f"Deprecated name of :attr:`{new}` (goes in {REMOVED_IN})."
    return property(get)


def moved_names(module: str, names: dict[str, str]):
    """A module ``__getattr__`` that serves names which moved to other modules, with a DeprecationWarning.

    ``names`` maps each old public name of ``module`` to the module that now defines it
    (``{"solve_orbit": "gear_casadi.periodic.orbit"}``), so ``from module import name``
    keeps working for one release.
    """
    import importlib

    def __getattr__(name: str):
        if name in names:
            warn_renamed(module, f"{module}.{name}", f"{names[name]}.{name}")
            return getattr(importlib.import_module(names[name]), name)
        raise AttributeError(f"module {module!r} has no attribute {name!r}")

    return __getattr__
