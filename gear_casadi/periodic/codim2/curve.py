"""The results and options of a two-parameter continuation: curves of special points and the points on them.

:class:`SpecialPointCurve` (a fold, period-doubling or Neimark-Sacker curve in (Lambda, p)),
:class:`Codim2Point` (a codimension-two or boundary point located on it), :class:`CurveOptions`
(the continuation options of a curve: :class:`~gear_casadi.periodic.continuation.ContinuationOptions`
with the defaults of a curve and its own fields), and the helpers that read a curve.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..._equality import ValueEquality
from ...deprecation import renamed_attribute, renamed_keywords, warn_renamed
from ...errors import ParameterError
from ..continuation import ContinuationOptions

__all__ = ["CODIM2_KINDS", "CURVE_KINDS", "Codim2Point", "CurveOptions", "SpecialPointCurve", "failed_curve",
           "passes_through"]

#: The special points a curve can follow.
CURVE_KINDS = ("fold", "period-doubling", "neimark-sacker")
#: The kinds of the points reported on a curve.
CODIM2_KINDS = ("boundary", "cusp", "isola", "tip", "fold-flip", "grazing", "resonance-1:1", "resonance-1:2",
                "resonance-1:3", "resonance-1:4", "generalised-period-doubling")


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class Codim2Point(ValueEquality):
    """A point reported on a curve of special points.

    kind : one of :data:`CODIM2_KINDS`.  ``boundary`` is where the curve leaves the box
        (an end of the curve), ``tip`` a turning point in p of a period-doubling or
        Neimark-Sacker curve (the tip of a tongue), ``grazing`` where the curve's orbit
        starts to open a clearance (the curve has a corner there: on one side the orbit's
        neighbourhood is linear, on the other it impacts), ``isola`` a fold curve turning in p
        without a cusp (two folds of a branch are born or die together: a closed branch, an
        isola, shrinks to a point there, or two branches touch), the others the codimension-two
        bifurcations of the package docstring (:mod:`gear_casadi.periodic.codim2`).
    mesh_frequency, value : where it lies (``value`` is the value of p; ``parameter`` its deprecated name).
    index : it lies between curve points ``index - 1`` and ``index`` (the last point for an end).
    coefficients : the eta-T orbit there, ``(N, 2R+1)``.
    multipliers : Floquet multipliers of that orbit (bulk method), or None.
    check : shooting check of the exact orbit (:func:`~gear_casadi.periodic.codim2.checks.shooting_check`), or None.
    detail : kind-specific numbers (e.g. ``beta_T``; a criticality coefficient).
    The old names ``type`` and ``parameter`` (the number) keep working, as keywords and attributes,
    with a DeprecationWarning.
    """

    kind: str
    mesh_frequency: float
    value: float
    index: int
    coefficients: np.ndarray
    multipliers: np.ndarray | None = None
    check: dict | None = None
    detail: dict = field(default_factory=dict)

    def to_dict(self, parameter_name: str | None = None) -> dict[str, Any]:
        out = {"type": self.kind, "mesh_frequency": float(self.mesh_frequency), "parameter": float(self.value),
               "index": int(self.index)}
        if parameter_name is not None:
            out["parameter_name"] = parameter_name
        if self.multipliers is not None:
            m = np.asarray(self.multipliers, dtype=complex)
            out["multipliers"] = [[float(z.real), float(z.imag)] for z in m]
        if self.check is not None:
            out["check"] = self.check
        if self.detail:
            out["detail"] = self.detail
        return out


Codim2Point.type = renamed_attribute("kind", "type")
Codim2Point.parameter = renamed_attribute("value", "parameter")
Codim2Point.__init__ = renamed_keywords(type="kind", parameter="value")(Codim2Point.__init__)


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class SpecialPointCurve(ValueEquality):
    """A curve of special points in (Lambda, p), point by point.

    kind : "fold", "period-doubling" or "neimark-sacker"; the curve is one of the eta-T
        orbit (``period_multiple``) with R = ``harmonics``.
    parameter : the name of p; ``values`` its values, ``mesh_frequency`` Lambda (arrays (n,)).
    coefficients : ``(n, N, 2R+1)`` eta-T orbits along the curve.
    multipliers : ``(n, 2N)`` Floquet multipliers of those orbits (bulk method), or None.
    beta_T : ``(n,)`` the angle of the critical multipliers ``exp(+-i beta T)`` of a
        Neimark-Sacker curve (None for the others).
    codim2 : the located points (:class:`Codim2Point`), in the order of the curve.
    checks : shooting checks at the two ends (dicts, see :func:`~gear_casadi.periodic.codim2.checks.shooting_check`).
    criticality : period-doubling curves: the criticality estimated at a few points
        (dicts with ``index``, ``mesh_frequency``, ``parameter``, ``criticality``, ``shift``).
    seed : (Lambda, p) of the special point the curve was started from.
    end : how the continuation ended ("boundary", "closed", "max-points", "min-step",
        "interrupted", "returned": back to the seed's value of p at another special point,
        "degenerate": a fold curve whose orbit stops opening a clearance -- its neighbourhood is
        linear there, where a branch cannot fold).
    gaps : (index, size) of every gap of the sampled system's curve that was crossed at a
        corner (see the package docstring); empty for an orbit that keeps contact.
    contact_loss : ``(n,)`` bool, whether the orbit at each point opens a clearance (an
        element with backlash leaves its flank); where it does not, the equations of the
        orbit's neighbourhood are linear and the harmonic-balance point is exact up to the
        (exponentially small) truncation.

    The old name ``type`` keeps working, as a keyword and an attribute, with a DeprecationWarning.
    """

    kind: str
    parameter: str
    mesh_frequency: np.ndarray
    values: np.ndarray
    period_multiple: int
    harmonics: int
    coefficients: np.ndarray
    multipliers: np.ndarray | None
    beta_T: np.ndarray | None
    codim2: tuple[Codim2Point, ...]
    checks: tuple[dict, ...]
    criticality: tuple[dict, ...]
    seed: tuple[float, float]
    success: bool
    message: str
    end: str
    elapsed: float = 0.0
    gaps: tuple[tuple[int, float], ...] = ()
    contact_loss: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.values)

    def points_of_kind(self, kind: str) -> tuple[Codim2Point, ...]:
        """The located points of one kind (one of :data:`CODIM2_KINDS`), in the order of the curve."""
        return tuple(p for p in self.codim2 if p.kind == kind)

    def points_of_type(self, kind: str) -> tuple[Codim2Point, ...]:
        """Deprecated name of :meth:`points_of_kind`."""
        warn_renamed("SpecialPointCurve", "points_of_type", "points_of_kind")
        return self.points_of_kind(kind)

    def to_dict(self, *, coefficients: bool = False) -> dict[str, Any]:
        out = {
            "type": self.kind,
            "parameter": self.parameter,
            "period_multiple": int(self.period_multiple),
            "harmonics": int(self.harmonics),
            "mesh_frequency": [float(x) for x in self.mesh_frequency],
            "values": [float(x) for x in self.values],
            "seed": {"mesh_frequency": float(self.seed[0]), "parameter": float(self.seed[1])},
            "codim2_points": [p.to_dict(self.parameter) for p in self.codim2],
            "checks": list(self.checks),
            "criticality": list(self.criticality),
            "success": bool(self.success),
            "message": self.message,
            "end": self.end,
            "elapsed": float(self.elapsed),
            "points": len(self),
            "gaps": [[int(i), float(h)] for i, h in self.gaps],
        }
        if self.contact_loss is not None:
            out["contact_loss"] = [bool(x) for x in self.contact_loss]
        if self.multipliers is not None:
            m = np.asarray(self.multipliers, dtype=complex)
            out["max_multiplier"] = [float(x) for x in np.max(np.abs(m), axis=1)]
        if self.beta_T is not None:
            out["beta_T"] = [float(x) for x in self.beta_T]
        if coefficients:
            out["coefficients"] = np.asarray(self.coefficients).tolist()
        return out


SpecialPointCurve.type = renamed_attribute("kind", "type")
SpecialPointCurve.__init__ = renamed_keywords(type="kind")(SpecialPointCurve.__init__)


@dataclass(frozen=True)
class CurveOptions(ContinuationOptions):
    """Options of the curve continuation (all keyword, immutable).

    The options of :class:`~gear_casadi.periodic.continuation.ContinuationOptions` with the
    defaults of a curve (``max_step`` 0.1, ``max_points`` 2000, ``min_cos_angle`` 0.9,
    ``corner_step`` 1e-4, ``locate_tol`` 1e-8), read as follows, and the fields of a curve.

    step, min_step, max_step : arclength steps in the norm of ``[U; Lambda; p / p_scale]``.
    max_points : points per curve at most.
    tol : scaled residual norm of S (as :func:`~gear_casadi.periodic.harmonic_balance.residual_norm`) and
        ``|g|`` every point reaches.
    max_iter : corrector iterations per step (more: the step is halved).
    corner_step : below this step a point is accepted on a corner of the piecewise-smooth
        harmonic-balance system (see the package docstring).
    locate_tol : codim-2 points are located to this arclength (in the scaled norm).
    fold_merge, cross_check : not used by a curve.
    max_jump : the largest distance a point accepted across a corner may lie from its predictor.
    multipliers : compute the Floquet multipliers (bulk "product" method) at every point.
    check : shoot the exact orbit at the ends and every codim-2 point.
    certify : where that exact orbit's critical multiplier is more than 1e-6 from +1, -1 or the
        unit circle (an impacting orbit: the truncation of R shows), relocate the point on the
        exact orbit in the mesh frequency at the point's p (:mod:`gear_casadi.periodic.certify`)
        and report where, with the exact multiplier there.
    criticality : for period-doubling curves, estimate the criticality at this many points
        (ends included; 0: none).
    """

    max_step: float = 0.1
    max_points: int = 2000
    min_cos_angle: float = 0.9
    corner_step: float = 1e-4
    locate_tol: float = 1e-8
    max_jump: float = 0.02
    multipliers: bool = True
    check: bool = True
    criticality: int = 5
    certify: bool = False

    def __post_init__(self):
        super().__post_init__()  # the steps, tolerances and counts of every continuation
        v = self.corner_step
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ParameterError(f"CurveOptions.corner_step must be a positive number, got {v!r}")
        if self.criticality < 0:
            raise ParameterError(f"CurveOptions.criticality must be >= 0, got {self.criticality!r}")


def passes_through(curve: SpecialPointCurve, sp, value) -> bool:
    """Whether ``curve`` (of the same kind and period) went through the seed ``sp`` at p = value."""
    if curve.kind != sp.kind or curve.period_multiple != sp.period_multiple or len(curve) < 2:
        return False
    lam, p = curve.mesh_frequency, curve.values
    for i in range(1, len(curve)):
        if (p[i - 1] - value) * (p[i] - value) <= 0 and p[i] != p[i - 1]:
            f = (value - p[i - 1]) / (p[i] - p[i - 1])
            lx = lam[i - 1] + f * (lam[i] - lam[i - 1])
            if abs(lx - sp.mesh_frequency) < 2e-3 * max(1.0, abs(sp.mesh_frequency)) and i > 1:
                return True
    return False


def failed_curve(sp, parameter, value, R, message) -> SpecialPointCurve:
    """The one-point curve of a seed ``sp`` whose continuation failed (``end="failed"``, ``message`` the reason)."""
    c = np.asarray(sp.coefficients, dtype=float)[None]
    return SpecialPointCurve(
        kind=sp.kind, parameter=parameter, mesh_frequency=np.array([sp.mesh_frequency]), values=np.array([value]),
        period_multiple=sp.period_multiple, harmonics=R, coefficients=c, multipliers=None, beta_T=None,
        codim2=(), checks=(), criticality=(), seed=(float(sp.mesh_frequency), float(value)), success=False,
        message=message, end="failed")
