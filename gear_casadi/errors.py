"""Exceptions raised at the boundary of gear_casadi.

Every error a user can cause derives from :class:`GearCasadiError` (a
``ValueError``), so scripts may catch one type and the CLI can turn each into a
one-line message with exit status 2.  The library reports what it did instead of what was
asked through warnings (:class:`CompilerFallbackWarning`), never by printing.
"""

from __future__ import annotations


class GearCasadiError(ValueError):
    """Base class of the errors gear_casadi raises for bad input."""


class ModelFileError(GearCasadiError):
    """A model file is unreadable or does not describe a valid gear train.

    The message always names the file, the field (as a dotted TOML path) and
    what was expected, e.g.::

        models/x.toml: gears.inertia: expected a list of 4 positive finite numbers, got [0.074, 0.0]
    """

    def __init__(self, path: str | None, field: str | None, message: str):
        self.path = path
        self.field = field
        self.detail = message
        where = path if path is not None else "<model>"
        if field:
            text = f"{where}: {field}: {message}"
        else:
            text = f"{where}: {message}"
        super().__init__(text)


class ParameterError(GearCasadiError):
    """A parameter or option passed to the API has the wrong type, shape or value."""


class ConvergenceError(RuntimeError):
    """A numerical method did not reach its stated tolerance."""


class CompilerFallbackWarning(UserWarning):
    """Generated C could not be compiled under ``compiled="auto"``: the CasADi virtual machine runs instead."""
