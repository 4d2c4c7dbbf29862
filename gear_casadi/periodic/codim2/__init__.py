"""Two-parameter continuation of special points: curves of folds, period-doublings, Neimark-Sacker points in (Lambda, p).

A fold, period-doubling or Neimark-Sacker point located on an eta-T
harmonic-balance branch (:func:`~gear_casadi.periodic.analysis.frequency_response`)
is followed in two parameters, the mesh frequency Lambda and any model parameter
p a study can vary (:func:`gear_casadi.model.overrides.apply_overrides`), by
pseudo-arclength continuation of a *minimally augmented* system:

    y = [U (n), Lambda, p],     F(y) = [ S(U, Lambda, theta(p)) ]  = 0,
                                       [ g(U, Lambda, theta(p)) ]

plus the arclength condition.  ``S`` is the harmonic-balance residual
(:func:`~gear_casadi.periodic.harmonic_balance.hb_functions`) and ``g`` the
scalar that vanishes where a matrix ``M`` is singular, from the bordered system

    [ M    b ] [ v ]   [ 0 ]          [ M^T  c ] [ w ]   [ 0 ]
    [ c^T  0 ] [ g ] = [ 1 ],         [ b^T  0 ] [ h ] = [ 1 ]      (h = g),

with b, c the left and right null vectors of M at the previous point.  Its
derivative is ``dg/dy = -w^T (dM/dy) v``, and ``w^T (dM/dy) v`` is the gradient of
the scalar ``w^T M(U, Lambda, theta) v`` -- a second derivative of the residual that
CasADi gives exactly (forward mode ``jtimes`` for ``M v``, one reverse sweep for the
gradient), built once per structure and cached.  The Jacobian of the augmented system
is therefore exact in U and Lambda; in p it is exact up to ``dtheta/dp``, which comes
from central differences of the map ``p -> apply_overrides(model, {parameter: p}).theta``
at every accepted point (theta itself is that map, exactly, at every Newton iterate).
Every study parameter of the package (torques, damping, stiffness amplitude, mesh
stiffness, ...) enters theta affinely, so the differences are exact to rounding.

* fold: ``M = dS/dU`` (a multiplier +1 of the eta-T orbit);
* period-doubling: the 2 eta-T harmonic-balance system with 2R harmonics (and twice
  the samples, so that the embedded orbit solves it exactly), evaluated at the eta-T
  coefficients embedded at its even harmonics.  Its Jacobian is block diagonal between
  even and odd harmonics (a time shift by one eta-T period flips the odd ones) and the
  odd block ``M = J_odd`` is singular exactly where a multiplier is -1;
* Neimark-Sacker: the Hill matrix ``J(sigma) = J_U + sigma K + sigma^2 I`` at
  ``sigma = i beta``, from the variational equation of ``p'' = a(p, p', t)`` for
  ``p = e^{sigma t} q``: ``q'' + 2 sigma q' + sigma^2 q - a_p q - a_v (q' + sigma q) = 0``,
  so ``K = 2 omega D - G(a_v)`` (``G`` the Galerkin matrix of the samples); complex
  bordering, real and imaginary parts of g as two equations, beta a further unknown.

Along every curve the codimension-two points are detected and located (regula falsi on
the arclength): where the curve leaves the box (``boundary``), ``cusp`` (a fold curve
whose Lambda and p both turn: the projected curve has a cusp), ``tip`` (a
period-doubling or Neimark-Sacker curve turning in p: the tip of an instability tongue),
``fold-flip`` (a fold curve crossing a period-doubling curve, or vice versa: the other
test function changes sign), and on Neimark-Sacker curves the strong resonances 1:1,
1:2, 1:3, 1:4 (beta T = 0, pi, 2 pi/3, pi/2).  The criticality of a period-doubling is
estimated by following the 2 eta-T branch born there a short way
(:func:`period_doubling_criticality`); a change of criticality between two points of the
curve is reported as ``generalised-period-doubling``.

Orbits that lose contact: the sampled dead zone makes the harmonic-balance Jacobian jump
whenever a time sample crosses a backlash edge, so a test function built on it is a
saw-tooth whose zeros are sampling artefacts (and the folds of the sampled branch are corners
where dS/dU is never singular).  The test matrices are therefore built on
:func:`resolved_jacobian`, which resolves the contact inside each sample's cell (continuous in
U, exact CasADi derivatives, identical to dS/dU on orbits that keep contact); S itself is the
package's residual, unchanged.  Where a gap of the curve remains at a corner, steps beyond it
are tried; the gaps crossed are listed in the result.  The result's ``checks``
say, by shooting the exact orbit (:func:`gear_casadi.stability.shooting.shoot`) at the ends and
every codim-2 point, how far the critical multiplier of the true orbit is from +1, -1 or the
unit circle.

At a fold-flip or a 1:1 / 1:2 resonance the other curve through the point is followed by
:func:`switch_at_codim2`.  A chart of many curves, the regions between them and their storage
are :mod:`gear_casadi.charts`.  docs/charts.md has the method, the checks and the numbers.

The modules: :mod:`.parameters` (the map p -> theta), :mod:`.testfunctions` (the singular
matrices and their derivatives), :mod:`.augmented` (the augmented system), :mod:`.curve`
(the results and :class:`CurveOptions`), :mod:`.checks` (the exact orbit at a curve point),
:mod:`.criticality` (of a period-doubling), :mod:`.tracker` (the continuation of a curve and the
switches at its codim-2 points).
"""

from __future__ import annotations

from ...deprecation import warn_renamed
from .checks import CERTIFY_ABOVE
from .criticality import period_doubling_criticality
from .curve import CODIM2_KINDS, CURVE_KINDS, Codim2Point, CurveOptions, SpecialPointCurve
from .parameters import ParameterMap
from .testfunctions import resolved_jacobian
from .tracker import codim2_switches, continue_special_point, curve_crossings, switch_at_codim2

__all__ = [
    "CERTIFY_ABOVE",
    "CODIM2_KINDS",
    "CURVE_KINDS",
    "Codim2Point",
    "CurveOptions",
    "ParameterMap",
    "SpecialPointCurve",
    "codim2_switches",
    "continue_special_point",
    "curve_crossings",
    "period_doubling_criticality",
    "resolved_jacobian",
    "switch_at_codim2",
]


def __getattr__(name: str):
    """``CODIM2_TYPES``: the deprecated name of :data:`CODIM2_KINDS`."""
    if name == "CODIM2_TYPES":
        warn_renamed("gear_casadi.periodic.codim2", "CODIM2_TYPES", "CODIM2_KINDS")
        return CODIM2_KINDS
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
