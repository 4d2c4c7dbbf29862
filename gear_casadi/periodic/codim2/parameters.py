"""The second parameter of a chart: the map ``p -> theta(p)`` and its derivative (:class:`ParameterMap`)."""

from __future__ import annotations

from dataclasses import replace
from typing import Any, Mapping

import numpy as np

from ...errors import ParameterError
from ...model.modelfile import GearTrainModel
from ...model.overrides import apply_overrides
from ...model.system import MechanicalSystem, theta_index

__all__ = ["ParameterMap"]

class ParameterMap:
    """``p -> theta(p)`` and ``dtheta/dp`` for one named parameter.

    ``source`` is a :class:`~gear_casadi.model.modelfile.GearTrainModel` (``parameter`` any name
    :func:`~gear_casadi.model.overrides.apply_overrides` accepts; ``overrides`` fixed other
    values) or a :class:`MechanicalSystem` (``parameter`` one entry of theta, ``"force[0]"``,
    ``"zeta[1,1]"``, a size-1 name).  Every p must give a system of the same structure
    (same equations, layout and excitation period); ParameterError otherwise.
    """

    def __init__(self, source, parameter: str, overrides: Mapping[str, Any] | None = None):
        if not isinstance(parameter, str) or not parameter:
            raise ParameterError(f"parameter must be a non-empty string, got {parameter!r}")
        self.name = parameter
        self.overrides = dict(overrides or {})
        if isinstance(source, MechanicalSystem):
            if self.overrides:
                raise ParameterError("overrides need a model (GearTrainModel), not a MechanicalSystem")
            self.model = None
            self.base = source
            self.index = theta_index(source, parameter)
        else:
            if not isinstance(source, GearTrainModel):
                raise ParameterError(f"expected a GearTrainModel or MechanicalSystem, got {type(source).__name__}")
            self.model = source
            self.index = None
            self.base = None
        self._cache: dict[float, MechanicalSystem] = {}
        self._reference: MechanicalSystem | None = None
        self._affine: tuple[float, np.ndarray, np.ndarray] | None = None

    def system(self, value: float) -> MechanicalSystem:
        """The system at ``parameter = value`` (exact: the study's own map)."""
        value = float(value)
        hit = self._cache.get(value)
        if hit is not None:
            return hit
        if self.model is None:
            th = self.base.theta.copy()
            th[self.index] = value
            sys_ = replace(self.base, theta=th)
        else:
            sys_ = apply_overrides(self.model, {**self.overrides, self.name: value})
        ref = self._reference
        if ref is None:
            self._reference = sys_
        elif (sys_.acceleration is not ref.acceleration or sys_.layout != ref.layout
              or sys_.excitation_period != ref.excitation_period):
            raise ParameterError(f"parameter {self.name} = {value:g} changes the structure of the equations "
                                 "(number of harmonics, elements or excitation period); a chart needs the same "
                                 "equations at every value")
        if len(self._cache) > 256:
            self._cache.clear()
        self._cache[value] = sys_
        return sys_

    def theta(self, value: float) -> np.ndarray:
        return self.system(value).theta

    def derivative(self, value: float) -> np.ndarray:
        """``dtheta/dp`` at ``value``: central differences of :meth:`theta` (one-sided where a side is invalid)."""
        value = float(value)
        if self.model is None:
            e = np.zeros_like(self.base.theta)
            e[self.index] = 1.0
            return e
        h = 1e-6 * max(1.0, abs(value))
        try:
            return (self.theta(value + h) - self.theta(value - h)) / (2 * h)
        except ParameterError:
            return (self.theta(value + h) - self.theta(value)) / h

    def is_affine(self, lo: float, hi: float) -> bool:
        """Whether theta(p) is affine on [lo, hi] (checked at three points, to 1e-9 relative)."""
        a, b, m = self.theta(lo), self.theta(hi), self.theta(0.5 * (lo + hi))
        return bool(np.allclose(m, 0.5 * (a + b), rtol=1e-9, atol=1e-12 * (1 + np.max(np.abs(a)))))
