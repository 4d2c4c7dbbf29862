"""Two-parameter continuation of special points: stability charts in (Lambda, p).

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
are tried (:func:`_leap`); the gaps crossed are listed in the result.  The result's ``checks``
say, by shooting the exact orbit (:func:`gear_casadi.stability.shooting.shoot`) at the ends and
every codim-2 point, how far the critical multiplier of the true orbit is from +1, -1 or the
unit circle.

At a fold-flip or a 1:1 / 1:2 resonance the other curve through the point is followed by
:func:`switch_at_codim2`.  The regions between the curves of a chart (:func:`chart_cells`, cut
into bands of p) are probed for the number of their stable motions by :func:`motion_regions`
(the stable orbits of the branches through the probe, or the attractors of integration from
many initial states).  docs/charts.md has the method, the checks and the numbers.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import time
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping, Sequence

import casadi as ca
import numpy as np

from .._equality import ValueEquality
from ..errors import ConvergenceError, ParameterError
from .bracket import illinois_update
from ..model.system import MechanicalSystem
from ..progress import as_meter
from .. import fourier
from ..fourier import odd_indices
from .harmonic_balance import HarmonicBalanceFunctions, hb_functions, residual_norm
from .orbit import PeriodicOrbit, embed_coefficients, solve_orbit
from .collocation import galerkin_dm

__all__ = [
    "CHART_FORMAT",
    "CURVE_KINDS",
    "CODIM2_TYPES",
    "MOTION_COUNT_METHODS",
    "ChartCells",
    "ChartWriter",
    "Codim2Point",
    "CurveOptions",
    "ParameterMap",
    "SpecialPointCurve",
    "chart_cells",
    "chart_seeds",
    "codim2_switches",
    "continue_special_point",
    "curve_crossings",
    "curve_from_record",
    "curve_record",
    "load_chart",
    "motion_regions",
    "period_doubling_criticality",
    "resolved_jacobian",
    "stability_chart",
    "switch_at_codim2",
    "tongue_regions",
]

#: The special points a curve can follow.
CURVE_KINDS = ("fold", "period-doubling", "neimark-sacker")
#: The types of the points reported on a curve.
CODIM2_TYPES = ("boundary", "cusp", "isola", "tip", "fold-flip", "grazing", "resonance-1:1", "resonance-1:2",
                "resonance-1:3", "resonance-1:4", "generalised-period-doubling")
_RESONANCES = {"resonance-1:1": 0.0, "resonance-1:2": math.pi, "resonance-1:3": 2 * math.pi / 3,
               "resonance-1:4": math.pi / 2}


# ---------------------------------------------------------------------------
# The parameter p -> theta(p)
# ---------------------------------------------------------------------------

def _theta_entry(system: MechanicalSystem, parameter: str) -> int:
    """``"force[1]"``, ``"zeta[0,1]"``, or a size-1 name -> the flat index into theta."""
    name, _, rest = parameter.partition("[")
    sl, shape = system.layout.slice(name), system.layout.shape(name)
    if rest:
        try:
            idx = tuple(int(i) for i in rest.rstrip("]").split(","))
            return sl.start + int(np.ravel_multi_index(idx, shape))
        except (ValueError, TypeError):
            raise ParameterError(f"parameter {parameter!r}: expected an index within shape {shape}") from None
    if sl.stop - sl.start != 1:
        raise ParameterError(f"parameter {parameter!r} has shape {shape}; name one entry, e.g. {name}[0]")
    return sl.start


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
            self.index = _theta_entry(source, parameter)
        else:
            from ..model.modelfile import GearTrainModel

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
            from ..model.overrides import apply_overrides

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


# ---------------------------------------------------------------------------
# The singular matrices and their exact second derivatives (CasADi, cached)
# ---------------------------------------------------------------------------

def _embedding_matrix(n_dof: int, harmonics: int) -> np.ndarray:
    """E with ``U_2 = E U``: the eta-T series (R terms) as the 2 eta-T series (2R terms), even harmonics."""
    nc, nc2 = 2 * harmonics + 1, 4 * harmonics + 1
    E = np.zeros((n_dof * nc2, n_dof * nc))
    for i in range(n_dof):
        E[i * nc2, i * nc] = 1.0
        for r in range(1, harmonics + 1):
            E[i * nc2 + 4 * r - 1, i * nc + 2 * r - 1] = 1.0
            E[i * nc2 + 4 * r, i * nc + 2 * r] = 1.0
    return E


def resolved_jacobian(system: MechanicalSystem, harmonics: int, period_multiple: int, samples: int) -> ca.Function:
    """``(U, lam, theta) -> J`` : the harmonic-balance Jacobian with the contact resolved inside each sample cell.

    The Jacobian of the sampled residual, ``dS/dU = A (w^2 D^2 - a_v w D - a_p) E``, takes
    the dead zone's derivative g'(delta) (0 or 1) at the samples: it jumps whenever a sample
    crosses a backlash edge, and with it every test function built on it (on an orbit that
    loses contact the jumps are as large as the test function's change over the many
    cells between them, so its zeros are not those of the continuous-time problem and
    appear and vanish as p changes).  Here g' at sample q is replaced by the fraction of the
    cell ``[t_q - h/2, t_q + h/2]`` in contact, ``chi = clip(1/2 + (|delta_q| - b) / (|delta'_q| h), 0, 1)``
    (exact for a deflection linear over the cell): a continuous, piecewise-smooth function
    of U whose CasADi derivatives are exact.  On an orbit that keeps contact (or an element
    without clearance, b = 0) chi = g' and J is the harmonic-balance Jacobian itself.
    """
    return _resolved(system.acceleration, system.switching, system.element_force, system.n_dof,
                     system.layout.size, system.excitation_period, int(harmonics), int(period_multiple),
                     int(samples), system.layout, system.switching_offset)


@functools.lru_cache(maxsize=32)
def _resolved(acceleration, switching, element_force, N, n_theta, b_exc, R, eta, Q, layout, switching_offset=None):
    nc = 2 * R + 1
    n = N * nc
    U = ca.MX.sym("U", n)
    lam = ca.MX.sym("lam")
    th = ca.MX.sym("theta", n_theta)
    C = ca.reshape(U, nc, N)
    E = fourier.synthesis_matrix(R, Q)
    D = fourier.derivative_matrix(R, 1.0)
    w = lam / (eta * b_exc)
    P = ca.mtimes(ca.DM(E), C).T
    V = w * ca.mtimes(ca.DM(E @ D), C).T
    tq = (2 * np.pi * np.arange(Q) / Q)[None, :] / w
    h = 2 * np.pi / (Q * w)  # the cell width in time
    # element map Gamma (delta = Gamma p) from the switching function s = [delta_e - b_e, delta_e + b_e]
    ps = ca.SX.sym("p", N)
    ths = ca.SX.sym("theta", n_theta)
    sw = switching(ps, ths)
    Gamma = np.array(ca.evalf(ca.substitute(ca.jacobian(sw[0::2], ps), ths, ca.DM.zeros(n_theta))))
    n_el = Gamma.shape[0]  # E >= N: a train with closed loops has dependent element deflections
    sl_W, sl_b = layout.slice("stiffness_matrix"), layout.slice("backlash")
    p1 = ca.SX.sym("p", N)
    v1 = ca.SX.sym("v", N)
    t1 = ca.SX.sym("t")
    l1 = ca.SX.sym("l")
    th1 = ca.SX.sym("theta", n_theta)
    h1 = ca.SX.sym("h")
    bl = th1[sl_b]
    W = ca.reshape(th1[sl_W], n_el, N).T  # (N, E), row-major in theta
    delta = ca.mtimes(ca.DM(Gamma), p1)
    ddelta = ca.mtimes(ca.DM(Gamma), v1)
    if switching_offset is not None:  # transmission errors carried by closed loops move the dead zones
        off = switching_offset(t1, l1, th1)[0::2]
        delta = delta + off
        ddelta = ddelta + ca.jacobian(off, t1)
    # kappa_e(t) Gamma_e: the element forces' derivative in contact (g' = 1), from the dead zone
    # with backlash -1, whose g(delta) = delta + 1 has derivative 1 for every delta
    th_contact = ca.vertcat(th1[: sl_b.start], -ca.DM.ones(sl_b.stop - sl_b.start), th1[sl_b.stop:])
    pc = ca.SX.sym("pc", N)
    Kc = ca.jacobian(element_force(pc, v1, t1, l1, th_contact), pc)
    Kc = ca.substitute(Kc, pc, ca.DM.zeros(N))
    chi = []
    for e in range(n_el):
        frac = 0.5 + (ca.fabs(delta[e]) - bl[e]) / ca.fmax(ca.fabs(ddelta[e]) * h1, 1e-300)
        chi.append(ca.if_else(bl[e] > 0, ca.fmin(ca.fmax(frac, 0.0), 1.0), 1.0))
    chi = ca.vertcat(*chi)
    a1 = acceleration(p1, v1, t1, l1, th1)
    ap = -ca.mtimes(W, ca.mtimes(ca.diag(chi), Kc))
    av = ca.jacobian(a1, v1)
    local = ca.Function("resolved_sample", [p1, v1, t1, l1, th1, h1], [ca.vec(ap), ca.vec(av)])
    dadp, dadv = local.map(Q)(P, V, tq, lam, th, h)
    Wsp = ca.DM(fourier.product_spectrum_matrix(R, Q))
    G = galerkin_dm(R)  # sparse from its triplets: a dense copy is (2R+1)^2 x (4R+1)
    Dsp = ca.sparsify(ca.DM(D))
    gal_p = ca.mtimes(G, ca.mtimes(Wsp, dadp.T))
    gal_v = ca.mtimes(G, ca.mtimes(Wsp, dadv.T))
    rows = []
    for i in range(N):
        row = []
        for j in range(N):
            k = j * N + i
            blk = -ca.reshape(gal_p[:, k], nc, nc) - w * ca.mtimes(ca.reshape(gal_v[:, k], nc, nc), Dsp)
            if i == j:
                blk = blk + w**2 * ca.DM(D @ D)
            row.append(blk)
        rows.append(ca.horzcat(*row))
    J = ca.vertcat(*rows)
    return ca.Function("hb_resolved_jacobian", [U, lam, th], [J], ["coefficients", "mesh_frequency", "theta"],
                       ["jacobian"])


@functools.lru_cache(maxsize=32)
def _block_functions(jac: ca.Function, n: int, n_theta: int, embed: tuple | None):
    """The test matrix ``M(U)`` and the exact derivatives of ``w^T M v``.

    ``embed = None``: ``M = jac(U)`` (a fold).  ``embed = (n_dof, R)``: ``M = P jac(E U) P^T``,
    the odd block of the 2 eta-T Jacobian at the eta-T orbit embedded at its even harmonics
    (a period-doubling; ``jac`` is then the 2 eta-T one).  ``w^T M v`` is differentiated by
    CasADi: ``M v`` in forward mode through the sampled map, its gradient in one reverse sweep.
    """
    U = ca.MX.sym("U", n)
    lam = ca.MX.sym("lam")
    th = ca.MX.sym("theta", n_theta)
    if embed is None:
        M = jac(U, lam, th)
    else:
        n_dof, R = embed
        E = ca.sparsify(ca.DM(_embedding_matrix(n_dof, R)))
        odd = odd_indices(n_dof, 2 * R)
        Pm = np.zeros((len(odd), n_dof * (4 * R + 1)))
        Pm[np.arange(len(odd)), odd] = 1.0
        Pm = ca.sparsify(ca.DM(Pm))
        M = ca.mtimes(ca.mtimes(Pm, jac(ca.mtimes(E, U), lam, th)), Pm.T)
    m = M.shape[0]
    block = ca.Function("test_block", [U, lam, th], [M])
    v = ca.MX.sym("v", m)
    w = ca.MX.sym("w", m)
    d = ca.MX.sym("dtheta", n_theta)
    q = ca.dot(w, ca.mtimes(M, v))
    second = ca.Function("test_second", [U, lam, th, v, w, d],
                         [ca.gradient(q, U), ca.gradient(q, lam), ca.jtimes(q, th, d)])
    return block, second


@functools.lru_cache(maxsize=32)
def _hill_functions(jacobian: ca.Function, acceleration: ca.Function, n_dof: int, harmonics: int, eta: int,
                    b: int, Q: int, n_theta: int):
    """The real form of the Hill matrix J(i beta) and the exact derivatives of ``w^T J v``.

    ``J(sigma) = J_U + sigma K + sigma^2 I`` with ``K = 2 omega D - G(a_v)`` block by block:
    the variational equation for ``p = e^{sigma t} q``.  Real form of ``J(i beta) = J_U - beta^2 I
    + i beta K``: ``[[Re, -Im], [Im, Re]]`` acting on ``[q_re; q_im]``.
    """
    R = harmonics
    nc = 2 * R + 1
    n = n_dof * nc
    U = ca.MX.sym("U", n)
    lam = ca.MX.sym("lam")
    th = ca.MX.sym("theta", n_theta)
    beta = ca.MX.sym("beta")
    Es = fourier.synthesis_matrix(R, Q)
    A = fourier.analysis_matrix(R, Q)
    D = fourier.derivative_matrix(R, 1.0)
    w0 = lam / (eta * b)
    C = ca.reshape(U, nc, n_dof)
    Pq = ca.mtimes(ca.DM(Es), C).T
    Vq = w0 * ca.mtimes(ca.DM(Es @ D), C).T
    tq = (2 * np.pi * np.arange(Q) / Q)[None, :] / w0
    p1 = ca.SX.sym("p", n_dof)
    v1 = ca.SX.sym("v", n_dof)
    t1 = ca.SX.sym("t")
    l1 = ca.SX.sym("l")
    th1 = ca.SX.sym("theta", n_theta)
    a1 = acceleration(p1, v1, t1, l1, th1)
    local = ca.Function("hill_sample", [p1, v1, t1, l1, th1], [ca.vec(ca.jacobian(a1, v1))])
    dadv = local.map(Q)(Pq, Vq, tq, lam, th)  # (N*N) x Q
    rows = []
    for i in range(n_dof):
        row = []
        for j in range(n_dof):
            k = j * n_dof + i
            G = ca.mtimes(ca.mtimes(ca.DM(A), ca.diag(dadv[k, :].T)), ca.DM(Es))
            blk = -G
            if i == j:
                blk = blk + 2 * w0 * ca.DM(D)
            row.append(blk)
        rows.append(ca.horzcat(*row))
    K = ca.vertcat(*rows)
    JU = jacobian(U, lam, th)
    Re = JU - beta**2 * ca.DM.eye(n)
    Im = beta * K
    Mr = ca.vertcat(ca.horzcat(Re, -Im), ca.horzcat(Im, Re))
    block = ca.Function("hill_block", [U, lam, th, beta], [Mr])
    v = ca.MX.sym("v", 2 * n)
    wv = ca.MX.sym("w", 2 * n)
    d = ca.MX.sym("dtheta", n_theta)
    q = ca.dot(wv, ca.mtimes(Mr, v))
    second = ca.Function("hill_second", [U, lam, th, beta, v, wv, d],
                         [ca.gradient(q, U), ca.gradient(q, lam), ca.jtimes(q, th, d), ca.gradient(q, beta)])
    return block, second


class _Test:
    """The singular matrix of one kind of special point, for one harmonic-balance structure.

    ``matrix(u, lam, th, e)`` -> M (real); ``second(u, lam, th, e, v, w, dth)`` -> the
    derivatives ``(d/dU, d/dlam, d/dtheta.dth, d/de)`` of ``w^T M v`` (``e`` the extra
    unknowns: beta for a Neimark-Sacker point, none otherwise).  ``width`` is the number of
    test equations (1, or 2 for the complex bordering).  ``resolved``: build M on
    :func:`resolved_jacobian` (default; identical to the harmonic-balance Jacobian on orbits
    that keep contact) rather than on the sampled Jacobian.
    """

    def __init__(self, kind: str, system: MechanicalSystem, fns: HarmonicBalanceFunctions, resolved: bool = True):
        self.kind = kind
        self.fns = fns
        self.n = fns.n_unknowns
        nt = system.layout.size
        self.n_theta = nt
        R, eta, Q = fns.harmonics, fns.period_multiple, fns.samples

        def jac_of(R_, eta_, Q_):
            if resolved:
                return resolved_jacobian(system, R_, eta_, Q_)
            f = hb_functions(system, harmonics=R_, period_multiple=eta_, samples=Q_)
            U = ca.MX.sym("U", f.n_unknowns)
            lam = ca.MX.sym("lam")
            th = ca.MX.sym("theta", nt)
            return ca.Function("hb_jac_u", [U, lam, th], [f.jacobian(U, lam, th)[1]])

        if kind == "fold":
            self.width, self.n_extra = 1, 0
            self._block, self._second = _block_functions(jac_of(R, eta, Q), self.n, nt, None)
        elif kind == "period-doubling":
            self.width, self.n_extra = 1, 0
            self._block, self._second = _block_functions(jac_of(2 * R, 2 * eta, 2 * Q), self.n, nt,
                                                         (system.n_dof, R))
        elif kind == "neimark-sacker":
            self.width, self.n_extra = 2, 1
            self._block, self._second = _hill_functions(jac_of(R, eta, Q), system.acceleration, system.n_dof,
                                                        R, eta, fns.excitation_period, Q, nt)
        else:
            raise ParameterError(f"kind must be one of {', '.join(CURVE_KINDS)}, got {kind!r}")

    def matrix(self, u, lam, th, e, JU=None):
        if self.kind == "neimark-sacker":
            return np.array(self._block(u, lam, th, e[0]))
        return np.array(self._block(u, lam, th))

    def second(self, u, lam, th, e, v, w, dth):
        if self.kind == "neimark-sacker":
            gU, gL, gT, gB = self._second(u, lam, th, e[0], v, w, dth)
            return (np.array(gU).ravel(), float(gL), float(gT), np.array([float(gB)]))
        gU, gL, gT = self._second(u, lam, th, v, w, dth)
        return np.array(gU).ravel(), float(gL), float(gT), np.zeros(0)


def _complex_border(x: np.ndarray) -> np.ndarray:
    """Real 2m x 2 form of a complex column ``x = x_re + i x_im`` (as given, stacked [re; im])."""
    m = len(x) // 2
    xr, xi = x[:m], x[m:]
    return np.column_stack([np.concatenate([xr, xi]), np.concatenate([-xi, xr])])


def _null_vectors(M: np.ndarray, width: int):
    """Right and left (near-)null vectors of M: columns (m x width); complex structure for width 2."""
    Uv, s, Vt = np.linalg.svd(M)
    if width == 1:
        return Vt[-1][:, None], Uv[:, -1][:, None]
    # the real form of a complex matrix has its singular values in pairs; the pair's
    # subspace holds x and its multiplication by i, i.e. [x_re; x_im] and [-x_im; x_re]
    return _complex_border(Vt[-1]), _complex_border(Uv[:, -1])


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class Codim2Point(ValueEquality):
    """A point reported on a curve of special points.

    type : one of :data:`CODIM2_TYPES`.  ``boundary`` is where the curve leaves the box
        (an end of the curve), ``tip`` a turning point in p of a period-doubling or
        Neimark-Sacker curve (the tip of a tongue), ``grazing`` where the curve's orbit
        starts to open a clearance (the curve has a corner there: on one side the orbit's
        neighbourhood is linear, on the other it impacts), ``isola`` a fold curve turning in p
        without a cusp (two folds of a branch are born or die together: a closed branch, an
        isola, shrinks to a point there, or two branches touch), the others the codimension-two
        bifurcations of the module docstring.
    mesh_frequency, parameter : where it lies (``parameter`` is the value of p).
    index : it lies between curve points ``index - 1`` and ``index`` (the last point for an end).
    coefficients : the eta-T orbit there, ``(N, 2R+1)``.
    multipliers : Floquet multipliers of that orbit (bulk method), or None.
    check : shooting check of the exact orbit (:func:`_shooting_check`), or None.
    detail : type-specific numbers (e.g. ``beta_T``; a criticality coefficient).
    """

    type: str
    mesh_frequency: float
    parameter: float
    index: int
    coefficients: np.ndarray
    multipliers: np.ndarray | None = None
    check: dict | None = None
    detail: dict = field(default_factory=dict)

    def to_dict(self, parameter_name: str | None = None) -> dict[str, Any]:
        out = {"type": self.type, "mesh_frequency": float(self.mesh_frequency), "parameter": float(self.parameter),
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


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class SpecialPointCurve(ValueEquality):
    """A curve of special points in (Lambda, p), point by point.

    type : "fold", "period-doubling" or "neimark-sacker"; the curve is one of the eta-T
        orbit (``period_multiple``) with R = ``harmonics``.
    parameter : the name of p; ``values`` its values, ``mesh_frequency`` Lambda (arrays (n,)).
    coefficients : ``(n, N, 2R+1)`` eta-T orbits along the curve.
    multipliers : ``(n, 2N)`` Floquet multipliers of those orbits (bulk method), or None.
    beta_T : ``(n,)`` the angle of the critical multipliers ``exp(+-i beta T)`` of a
        Neimark-Sacker curve (None for the others).
    codim2 : the located points (:class:`Codim2Point`), in the order of the curve.
    checks : shooting checks at the two ends (dicts, see :func:`_shooting_check`).
    criticality : period-doubling curves: the criticality estimated at a few points
        (dicts with ``index``, ``mesh_frequency``, ``parameter``, ``criticality``, ``shift``).
    seed : (Lambda, p) of the special point the curve was started from.
    end : how the continuation ended ("boundary", "closed", "max-points", "min-step",
        "interrupted", "returned": back to the seed's value of p at another special point,
        "degenerate": a fold curve whose orbit stops opening a clearance -- its neighbourhood is
        linear there, where a branch cannot fold).
    gaps : (index, size) of every gap of the sampled system's curve that was crossed at a
        corner (see the module docstring); empty for an orbit that keeps contact.
    contact_loss : ``(n,)`` bool, whether the orbit at each point opens a clearance (an
        element with backlash leaves its flank); where it does not, the equations of the
        orbit's neighbourhood are linear and the harmonic-balance point is exact up to the
        (exponentially small) truncation.
    """

    type: str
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

    def points_of_type(self, kind: str) -> tuple[Codim2Point, ...]:
        return tuple(p for p in self.codim2 if p.type == kind)

    def to_dict(self, *, coefficients: bool = False) -> dict[str, Any]:
        out = {
            "type": self.type,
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


@dataclass(frozen=True)
class CurveOptions:
    """Options of the curve continuation (all keyword, immutable).

    step, min_step, max_step : arclength steps in the norm of ``[U; Lambda; p / p_scale]``.
    max_points : points per curve at most.
    tol : scaled residual norm of S (as :func:`residual_norm`) and ``|g|`` every point reaches.
    max_iter : corrector iterations per step (more: the step is halved).
    corner_step : below this step a point is accepted on a corner of the piecewise-smooth
        harmonic-balance system (see the module docstring).
    locate_tol : codim-2 points are located to this arclength (in the scaled norm).
    multipliers : compute the Floquet multipliers (bulk "product" method) at every point.
    check : shoot the exact orbit at the ends and every codim-2 point.
    certify : where that exact orbit's critical multiplier is more than 1e-6 from +1, -1 or the
        unit circle (an impacting orbit: the truncation of R shows), relocate the point on the
        exact orbit in the mesh frequency at the point's p (:mod:`gear_casadi.periodic.certify`)
        and report where, with the exact multiplier there.
    criticality : for period-doubling curves, estimate the criticality at this many points
        (ends included; 0: none).
    """

    step: float = 0.02
    min_step: float = 1e-6
    max_step: float = 0.1
    max_points: int = 2000
    tol: float = 1e-10
    max_iter: int = 8
    fast_iterations: int = 3
    growth: float = 1.5
    shrink: float = 0.5
    min_cos_angle: float = 0.9
    max_drift: float = 0.5
    corner_step: float = 1e-4
    max_jump: float = 0.02
    locate_tol: float = 1e-8
    multipliers: bool = True
    check: bool = True
    criticality: int = 5
    certify: bool = False

    def __post_init__(self):
        for name in ("step", "min_step", "max_step", "tol", "locate_tol", "max_drift", "corner_step"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(f"CurveOptions.{name} must be a positive number, got {v!r}")
        if not self.min_step <= self.step <= self.max_step:
            raise ParameterError(f"CurveOptions: need min_step <= step <= max_step, got {self.min_step!r} <= "
                                 f"{self.step!r} <= {self.max_step!r}")
        if self.max_points < 2 or self.max_iter < 1 or self.criticality < 0:
            raise ParameterError("CurveOptions: max_points >= 2, max_iter >= 1, criticality >= 0 needed")


# ---------------------------------------------------------------------------
# The augmented system
# ---------------------------------------------------------------------------

class _Augmented:
    """``F(y) = [S; g]`` with its exact Jacobian, y = [U, Lambda, p / p_scale, extra]."""

    def __init__(self, test: _Test, pmap: ParameterMap, fns: HarmonicBalanceFunctions, p_scale: float,
                 forcing_scale: float):
        self.test = test
        self.pmap = pmap
        self.fns = fns
        self.n = fns.n_unknowns
        self.ps = float(p_scale)
        self.scale = forcing_scale
        self.width = test.width
        self.n_extra = test.n_extra
        self.size = self.n + 2 + self.n_extra
        self.b = None
        self.c = None
        self._dtheta = None  # (p, dtheta/dp) at the last accepted point

    # y <-> (u, lam, p, e)
    def split(self, y):
        n = self.n
        return y[:n], float(y[n]), float(y[n + 1]) * self.ps, y[n + 2:]

    def p_of(self, y) -> float:
        return float(y[self.n + 1]) * self.ps

    def dtheta(self, p: float) -> np.ndarray:
        if self._dtheta is None:
            self._dtheta = (p, self.pmap.derivative(p))
        return self._dtheta[1]

    def accept(self, y, v, w):
        """New borders (the null vectors at the accepted point) and dtheta/dp there."""
        self.c = v / np.linalg.norm(v[:, 0])
        self.b = w / np.linalg.norm(w[:, 0])
        p = self.p_of(y)
        self._dtheta = (p, self.pmap.derivative(p))

    def init_borders(self, y):
        u, lam, p, e = self.split(y)
        th = self.pmap.theta(p)
        _, JU, _ = self.fns.evaluate(u, lam, th)
        M = self.test.matrix(u, lam, th, e, JU)
        self.c, self.b = _null_vectors(M, self.width)

    def bordered(self, M):
        k = self.width
        m = M.shape[0]
        Bm = np.zeros((m + k, m + k))
        Bm[:m, :m] = M
        Bm[:m, m:] = self.b
        Bm[m:, :m] = self.c.T
        rhs = np.zeros((m + k, k))
        rhs[m:, :] = np.eye(k)
        X = np.linalg.solve(Bm, rhs)
        Y = np.linalg.solve(Bm.T, rhs)
        v, G = X[:m], X[m:]
        w = Y[:m]
        g = G[:, 0]  # k equations (for the complex form the first column holds Re g, Im g)
        return v, w, g

    def evaluate(self, y, *, fixed_dtheta: bool = True):
        """(F, DF, info): F = [S; g] (n + width), DF its Jacobian (n + width) x size."""
        u, lam, p, e = self.split(y)
        th = self.pmap.theta(p)
        S, JU, JL = self.fns.evaluate(u, lam, th)
        dth = self.dtheta(p) * self.ps
        JT = np.array(self.fns.jacobian_theta(u, lam, th, dth)).ravel()
        M = self.test.matrix(u, lam, th, e, JU)
        v, w, g = self.bordered(M)
        n, k = self.n, self.width
        F = np.concatenate([S, g])
        DF = np.zeros((n + k, self.size))
        DF[:n, :n] = JU
        DF[:n, n] = JL
        DF[:n, n + 1] = JT
        for j in range(k):
            gU, gL, gT, gE = self.test.second(u, lam, th, e, v[:, 0], w[:, j], dth)
            DF[n + j, :n] = -gU
            DF[n + j, n] = -gL
            DF[n + j, n + 1] = -gT
            DF[n + j, n + 2:] = -gE
        info = {"S": S, "g": g, "v": v, "w": w, "JU": JU, "M": M, "theta": th}
        return F, DF, info

    def norm(self, F) -> float:
        n = self.n
        return max(residual_norm(F[:n], self.scale), float(np.max(np.abs(F[n:]))))

    def newton(self, y0, row, target, *, tol, max_iter):
        """Newton on ``[F(y); row . y - target] = 0``; returns (y, ok, iterations, info, DF)."""
        y = np.array(y0, dtype=float)
        best = None
        for it in range(max_iter + 1):
            try:
                F, DF, info = self.evaluate(y)
            except (np.linalg.LinAlgError, RuntimeError, ParameterError):
                # singular bordering, or a p the model does not accept (e.g. kappa(t) < 0)
                return y, False, it, None, None
            if not np.all(np.isfinite(F)):
                return y, False, it, None, None
            nrm = self.norm(F)
            if best is None or nrm < best[0]:
                best = (nrm, y.copy(), info, DF)
            if nrm <= tol:
                return y, True, it, info, DF
            if it == max_iter:
                break
            A = np.vstack([DF, row[None, :]])
            rhs = np.concatenate([F, [row @ y - target]])
            try:
                dy = np.linalg.solve(A, rhs)
            except np.linalg.LinAlgError:
                return y, False, it, None, None
            if not np.all(np.isfinite(dy)):
                return y, False, it, None, None
            y = y - dy
            if np.max(np.abs(dy)) < 1e-14 * (1 + np.max(np.abs(y))) and nrm < 1e3 * tol:
                return y, True, it, info, DF  # stagnated at rounding level
        return best[1], False, max_iter, best[2], best[3]

    def tangent(self, DF, t_prev):
        A = np.vstack([DF, t_prev[None, :]])
        rhs = np.zeros(self.size)
        rhs[-1] = 1.0
        try:
            t = np.linalg.solve(A, rhs)
        except np.linalg.LinAlgError:  # exactly singular (a corner of the sampled system): least squares
            t = np.linalg.lstsq(A, rhs, rcond=None)[0]
        return t / (np.linalg.norm(t) or 1.0)


# ---------------------------------------------------------------------------
# Continuation of one special point
# ---------------------------------------------------------------------------

def _initial_extra(kind, mult, fns, lam):
    """beta of a Neimark-Sacker point from its multiplier exp(i beta T)."""
    if kind != "neimark-sacker":
        return np.zeros(0)
    T = 2 * np.pi / fns.fundamental(lam)
    ang = abs(float(np.angle(mult))) if mult is not None and np.isfinite(mult) else 0.5 * np.pi
    return np.array([ang / T])


def _contact_margin(system: MechanicalSystem, coefficients, lam, theta, fns) -> float:
    """How far an eta-T orbit stays from opening a clearance (< 0: it opens one somewhere).

    Per element with backlash b > 0 the larger of ``min_t (delta - b)`` and ``min_t (-delta - b)``
    (the distance to the edge of the flank it stays on), the smallest over the elements, on
    512 samples per period; +inf for a train without backlash.
    """
    omega = fns.fundamental(lam)
    t = np.linspace(0.0, 2 * np.pi / omega, 512, endpoint=False)
    p = fourier.evaluate(np.asarray(coefficients), t, omega)
    s = np.array(system.switching.map(len(t))(p, theta))  # rows (delta_e - b_e, delta_e + b_e)
    if system.switching_offset is not None:  # errors carried by closed loops
        s = s + np.array(system.switching_offset.map(len(t))(t[None, :], lam, theta))
    b = system.layout.unpack(theta)["backlash"]
    margin = float("inf")
    for e, be in enumerate(b):
        if be <= 0:
            continue
        hi, lo = s[2 * e], s[2 * e + 1]
        margin = min(margin, max(float(np.min(hi)), float(np.min(-lo))))
    return margin


def _contact_loss(system: MechanicalSystem, coefficients, lam, theta, fns) -> bool:
    """Whether an eta-T orbit opens a clearance somewhere (an element with b > 0 leaves its flank)."""
    return _contact_margin(system, coefficients, lam, theta, fns) < 0


def _shooting_check(kind, system, coefficients, lam, theta, fns, beta_T=None, certify=False) -> dict:
    """Shoot the exact orbit near a curve point and measure its critical multiplier.

    Returns ``{"distance", "multiplier", "target", "contact_loss", "success", "method",
    "distance_plus_one", "distance_minus_one"}``: the distance of the nearest multiplier from +1
    (fold), -1 (period-doubling) or, for a Neimark-Sacker point, ``| |mu| - 1 |`` of the pair
    nearest ``exp(i beta T)``; the last two are the distances of the nearest multipliers from
    +1 and -1 whatever the curve (both matter at a fold-flip point).
    """
    from ..stability.shooting import shoot

    orbit = PeriodicOrbit(lam, fns.period_multiple, fns.excitation_period, np.asarray(coefficients), 0.0, 0, True,
                          "", fns.samples)
    loss = _contact_loss(system, coefficients, lam, theta, fns)
    with contextlib.redirect_stderr(io.StringIO()):
        sh = shoot(system, orbit.state(0.0), lam, period_multiple=fns.period_multiple, theta=theta, tol=1e-9)
    out = {"success": bool(sh.success), "contact_loss": bool(loss), "mesh_frequency": float(lam),
           "method": "shooting"}
    if sh.success:
        mu = np.asarray(sh.multipliers, dtype=complex)
    else:
        # at a fold the shooting Jacobian is singular and, where the series is not exact, the
        # exact orbit may not exist at the series' Lambda: fall back on the CVODES monodromy
        # along the series' own x(0) (not a periodic orbit of the flow; marked as such)
        from ..stability.floquet import monodromy_from_state

        with contextlib.redirect_stderr(io.StringIO()):
            fr = monodromy_from_state(system, orbit.state(0.0), lam, fns.period_multiple, theta=theta)
        if not fr.success:
            out.update(distance=float("inf"), multiplier=None)
            return out
        mu = np.asarray(fr.multipliers, dtype=complex)
        out["method"] = "monodromy along the series (shooting failed)"
    if kind == "fold":
        target = 1.0
        j = int(np.argmin(np.abs(mu - target)))
        dist = abs(mu[j] - target)
    elif kind == "period-doubling":
        target = -1.0
        j = int(np.argmin(np.abs(mu - target)))
        dist = abs(mu[j] - target)
    else:
        target = complex(np.exp(1j * (beta_T or 0.0)))
        j = int(np.argmin(np.abs(np.abs(mu) - 1.0) + np.abs(mu - target)))
        dist = abs(abs(mu[j]) - 1.0)
    out.update(distance=float(dist), multiplier=[float(mu[j].real), float(mu[j].imag)],
               distance_plus_one=float(np.min(np.abs(mu - 1.0))), distance_minus_one=float(np.min(np.abs(mu + 1.0))),
               target=[float(np.real(target)), float(np.imag(target))],
               orbit_shift=float(np.max(np.abs(sh.x0 - orbit.state(0.0)))) if sh.success else None)
    if certify and dist > CERTIFY_ABOVE:
        out.update(_certify_point(kind, system, orbit, mu, j, theta, fns))
    return out


#: A checked curve point whose exact multiplier is farther than this from its critical value is
#: relocated on the exact orbit (``CurveOptions.certify``).
CERTIFY_ABOVE = 1e-6


def _certify_point(kind, system, orbit, mu, j, theta, fns) -> dict:
    """Relocate a curve point on the exact orbit at its p (the mesh frequency moves).

    The point is posed as a special point of a two-point branch in the mesh frequency at the
    same orbit, whose multipliers straddle the critical value (so that the crossing multiplier
    is the one at position ``rank``), and certified by shooting
    (:func:`gear_casadi.periodic.certify.certify_special_point`: Newton on the CVODES flow map,
    the exact test function, +1, -1 or the unit circle).
    """
    from .branch import Branch, BranchEnd, SpecialPoint
    from .certify import CertifyOptions, certify_special_point

    lam = orbit.mesh_frequency
    mu = np.asarray(mu, dtype=complex)
    crit = mu[j]
    before, after = mu.copy(), mu.copy()
    before[mu == crit] *= 0.999 / max(abs(crit), 1e-300)
    after[mu == crit] *= 1.001 / max(abs(crit), 1e-300)
    C = np.asarray(orbit.coefficients, dtype=float)
    sp_kind = {"fold": "fold", "period-doubling": "period-doubling"}.get(kind, "neimark-sacker")
    point = SpecialPoint(kind=sp_kind, index=1, parameter=lam, mesh_frequency=lam, coefficients=C,
                         state=orbit.state(0.0), multiplier=complex(crit), eigenvector=None, cross_check=None,
                         period_multiple=fns.period_multiple)
    branch = Branch(period_multiple=fns.period_multiple, harmonics=fns.harmonics, samples=fns.samples,
                    excitation_period=fns.excitation_period, parameter="mesh_frequency",
                    parameter_values=np.array([lam, lam]), mesh_frequency=np.array([lam, lam]),
                    coefficients=np.stack([C, C]), residual_norm=np.zeros(2), multipliers=np.stack([before, after]),
                    stable=None, arclength=np.zeros(2), special_points=(point,), success=True, message="",
                    end=BranchEnd.REACHED)
    with contextlib.redirect_stderr(io.StringIO()):
        cert = certify_special_point(system, branch, point, theta=theta, options=CertifyOptions(harmonics=False))
    if not cert.success:
        return {"certification": "failed", "certification_message": cert.message}
    ex = complex(cert.multiplier)
    return {"certification": cert.method, "certified_mesh_frequency": float(cert.mesh_frequency),
            "certified_distance": abs(float(cert.mesh_frequency) - lam),
            "exact_multiplier": [ex.real, ex.imag], "certified_kind": cert.kind,
            "exact_distance": float(_certify_target(cert.kind, ex)),
            "certification_message": cert.message}


def _certify_target(kind: str, mu: complex) -> float:
    if kind in ("fold", "branch-point"):
        return abs(mu - 1.0)
    if kind == "period-doubling":
        return abs(mu + 1.0)
    return abs(abs(mu) - 1.0)


def continue_special_point(
    source,
    point,
    parameter: str,
    *,
    value: float,
    bounds: tuple[float, float],
    direction: int = 0,
    **kw,
) -> SpecialPointCurve:
    """Follow a located special point in (Lambda, p) until the curve leaves the box.

    Parameters
    ----------
    source : GearTrainModel or MechanicalSystem
        See :class:`ParameterMap` (a system takes theta entries such as ``"force[0]"``).
    point : SpecialPoint
        A fold, period-doubling or Neimark-Sacker point of an eta-T branch traced at
        ``parameter = value`` (its ``coefficients``, ``mesh_frequency``, ``kind``,
        ``period_multiple`` and ``multiplier`` are used).
    bounds : (low, high) of p;  mesh_bounds : (low, high) of Lambda.  The curve ends where it
        leaves this box (the end corrected onto the edge, a ``boundary`` point).
    direction : +1 / -1: start with p increasing / decreasing; 0: into the box from a seed on
        an edge of it, both ways (joined into one curve) from a seed inside.
    harmonics, samples : of the eta-T series (default: the seed's R; the default samples).
    overrides : fixed other study parameters (with a model).
    options : :class:`CurveOptions`.
    parameter_map : a :class:`ParameterMap` to reuse (its cache of systems).
    progress : a meter of :mod:`gear_casadi.progress`; ``label`` prefixes its text.
    stop_at : (kind, Lambda, p) of other seeds: the curve ends ("returned") when it comes
        back to one of them (e.g. the other period-doubling of a tongue at the seed's p).

    Returns
    -------
    SpecialPointCurve

    Raises
    ------
    ConvergenceError
        When the augmented system cannot be solved at the seed.
    ParameterError
        For a bad argument.
    """
    lo, hi = float(min(bounds)), float(max(bounds))
    v = float(value)
    inside = lo < v < hi and min(v - lo, hi - v) > 1e-9 * max(1.0, abs(hi - lo))
    if direction != 0 or not inside:
        return _continue_one_way(source, point, parameter, value=value, bounds=bounds, direction=direction, **kw)
    up = _continue_one_way(source, point, parameter, value=value, bounds=bounds, direction=1, **kw)
    if up.end in ("closed", "interrupted"):
        return up
    down = _continue_one_way(source, point, parameter, value=value, bounds=bounds, direction=-1, **kw)
    return _join_curves(down, up)


def _join_curves(down: SpecialPointCurve, up: SpecialPointCurve) -> SpecialPointCurve:
    """One curve from the two halves traced from the same seed: ``down`` reversed, then ``up``."""
    L = len(down)

    def flip_index(i, located):
        return (L - i) if located else (L - 1 - i)

    def cat(a, b):
        if a is None or b is None:
            return None
        return np.concatenate([np.asarray(a)[::-1], np.asarray(b)[1:]], axis=0)

    pts = [replace(q, index=max(flip_index(q.index, q.type != "boundary"), 0)) for q in down.codim2]
    pts += [replace(q, index=q.index + L - 1) for q in up.codim2]
    crit = [{**c, "index": L - 1 - c["index"]} for c in down.criticality]
    crit += [{**c, "index": c["index"] + L - 1} for c in up.criticality if c["index"] > 0]
    checks = [{**c, "index": L - 1 - c.get("index", 0)} for c in down.checks if c.get("index", 0) > 0]
    checks += [{**c, "index": c.get("index", 0) + L - 1} for c in up.checks]
    order = ["boundary", "returned", "closed", "degenerate", "max-points", "min-step", "failed", "interrupted"]
    ends = sorted((down.end, up.end), key=lambda e: order.index(e) if e in order else len(order))
    return replace(
        up, mesh_frequency=cat(down.mesh_frequency, up.mesh_frequency), values=cat(down.values, up.values),
        coefficients=cat(down.coefficients, up.coefficients), multipliers=cat(down.multipliers, up.multipliers),
        beta_T=cat(down.beta_T, up.beta_T), contact_loss=cat(down.contact_loss, up.contact_loss),
        codim2=tuple(sorted(pts, key=lambda q: q.index)), checks=tuple(checks),
        criticality=tuple(sorted(crit, key=lambda c: c["index"])),
        gaps=tuple((L - i, h) for i, h in down.gaps) + tuple((i + L - 1, h) for i, h in up.gaps),
        success=down.success and up.success, message=f"{down.message}; {up.message}", end=ends[-1],
        elapsed=down.elapsed + up.elapsed)


def _continue_one_way(
    source,
    point,
    parameter: str,
    *,
    value: float,
    bounds: tuple[float, float],
    mesh_bounds: tuple[float, float] = (0.05, 20.0),
    harmonics: int | None = None,
    samples: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    options: CurveOptions | None = None,
    direction: int = 0,
    parameter_map: ParameterMap | None = None,
    progress=None,
    label: str = "",
    stop_at: Sequence[tuple[str, float, float]] = (),
) -> SpecialPointCurve:
    """:func:`continue_special_point` in one direction (``direction`` 0: into the box)."""
    kind = getattr(point, "kind", None)
    if kind not in CURVE_KINDS:
        raise ParameterError(f"point must be a fold, period-doubling or Neimark-Sacker point, got {kind!r}")
    opts = options or CurveOptions()
    meter = as_meter(progress)
    pmap = parameter_map or ParameterMap(source, parameter, overrides)
    lo, hi = float(min(bounds)), float(max(bounds))
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ParameterError(f"bounds must be two different finite numbers, got {bounds!r}")
    llo, lhi = float(min(mesh_bounds)), float(max(mesh_bounds))
    value = float(value)
    system = pmap.system(value)
    coeffs = np.asarray(point.coefficients, dtype=float)
    R = harmonics or (coeffs.shape[1] - 1) // 2
    eta = int(point.period_multiple)
    fns = hb_functions(system, harmonics=R, period_multiple=eta, samples=samples)
    test = _Test(kind, system, fns)
    p_scale = hi - lo
    aug = _Augmented(test, pmap, fns, p_scale, system.forcing_scale)
    t_start = time.perf_counter()

    # the seed: Newton on [S; g] at fixed p (n + width equations in U, Lambda, extra)
    c0 = embed_coefficients(coeffs, R)
    lam0 = float(point.mesh_frequency)
    orbit = solve_orbit(system, lam0, initial=c0, functions=fns, tol=opts.tol)
    if not orbit.success:
        raise ConvergenceError(f"the {eta}T orbit of the {kind} point at mesh_frequency = {lam0:.6g} did not "
                               f"converge: {orbit.message}")
    extra0 = _initial_extra(kind, getattr(point, "multiplier", None), fns, lam0)
    y = np.concatenate([orbit.coefficients.ravel(), [lam0, value / p_scale], extra0])
    aug.init_borders(y)
    e_p = np.zeros(aug.size)
    e_p[aug.n + 1] = 1.0
    y, ok, _, info, DF = aug.newton(y, e_p, value / p_scale, tol=opts.tol, max_iter=opts.max_iter + 8)
    if not ok:
        # re-border at the Newton result and try once more (a poor seed location)
        aug.init_borders(y)
        y, ok, _, info, DF = aug.newton(y, e_p, value / p_scale, tol=opts.tol, max_iter=opts.max_iter + 8)
    if not ok:
        raise ConvergenceError(f"the {kind} point at mesh_frequency = {lam0:.6g}, {parameter} = {value:g} could "
                               "not be refined on the augmented system")
    aug.accept(y, info["v"], info["w"])
    # first tangent: into the box
    if direction == 0:
        direction = 1 if (hi - value) >= (value - lo) else -1
    t = aug.tangent(DF, e_p)
    if t[aug.n + 1] * direction < 0:
        t = -t

    tracker = _Tracker(kind, system, pmap, fns, aug, opts)
    tracker.add(y, t, info)
    ds = opts.step
    end, message, success = "max-points", f"stopped at max_points = {opts.max_points}", True
    box = (llo, lhi, lo, hi)
    arclength = 0.0
    try:
        while len(tracker.y) < opts.max_points:
            y_prev, t_prev = tracker.y[-1], tracker.t[-1]
            y_pred = y_prev + ds * t_prev
            y_new, ok, it, info, DF = aug.newton(y_pred, t_prev, float(t_prev @ y_pred), tol=opts.tol,
                                                 max_iter=opts.max_iter)
            if ok:
                t_new = aug.tangent(DF, t_prev)
                drift = float(np.linalg.norm(y_new - y_pred))
                cos = float(t_new @ t_prev)
                if ds > opts.corner_step and (drift > opts.max_drift * ds or cos < opts.min_cos_angle):
                    ok = False
                elif ds <= opts.corner_step:
                    # a corner of the sampled system: the test function jumps there, and the
                    # zero set with it; the point across the gap is accepted if it lies ahead
                    ahead = float((y_new - y_prev) @ t_prev)
                    ok = cos > 0 and ahead > 0 and drift <= opts.max_jump
                    if ok and drift > 5 * ds:
                        tracker.jumps.append((len(tracker.y), drift))
            if not ok:
                ds *= opts.shrink
                if ds < opts.min_step:
                    leap = _leap(aug, y_prev, t_prev, opts)
                    if leap is not None:
                        y_new, t_new, info, DF, it = leap
                        tracker.jumps.append((len(tracker.y), float(np.linalg.norm(y_new - y_prev))))
                        ds = opts.corner_step * 10
                        ok = True
                if not ok and ds < opts.min_step:
                    end, success = "min-step", False
                    message = (f"step fell below min_step = {opts.min_step:g} at mesh_frequency = "
                               f"{y_prev[aug.n]:.6g}, {parameter} = {aug.p_of(y_prev):.6g}")
                    break
                if not ok:
                    continue
            lam_new, p_new = float(y_new[aug.n]), aug.p_of(y_new)
            outside = lam_new < llo or lam_new > lhi or p_new < lo or p_new > hi
            if outside:
                hit = _onto_box(aug, y_prev, y_new, box, opts)
                if hit is not None:
                    y_new, info, DF = hit
                    t_new = aug.tangent(DF, t_prev)
            arclength += float(np.linalg.norm(y_new - y_prev))
            aug.accept(y_new, info["v"], info["w"])
            tracker.add(y_new, t_new, info)
            tracker.detect()
            meter.update(min(1.0, len(tracker.y) / opts.max_points),
                         f"{label}{kind}: Lambda = {lam_new:.4f}, {parameter} = {aug.p_of(y_new):.4g}")
            if outside:
                end = "boundary"
                message = (f"left the box at mesh_frequency = {y_new[aug.n]:.6g}, {parameter} = "
                           f"{aug.p_of(y_new):.6g}")
                tracker.boundary()
                break
            margin = tracker.tests[-1]["margin"]
            if kind == "fold" and np.isfinite(margin) and margin > 0:
                # the orbit keeps contact: its neighbourhood is linear, where a branch has no fold
                # (it is vertical, every orbit on it with a multiplier +1): beyond the grazing
                # point just located the test function vanishes identically
                end = "degenerate"
                message = (f"the fold's orbit keeps contact from mesh_frequency = {lam_new:.6g}, {parameter} = "
                           f"{p_new:.6g}: a linear neighbourhood, no fold beyond")
                break
            why = tracker.returned(stop_at, arclength)
            if why:
                end, message = why
                break
            if it <= opts.fast_iterations:
                ds = min(ds * opts.growth, opts.max_step)
    except KeyboardInterrupt:
        end, success, message = "interrupted", False, f"interrupted after {len(tracker.y)} points"
    return tracker.result(parameter, (lam0, value), success, message, end, time.perf_counter() - t_start)


def _leap(aug: _Augmented, y_prev, t_prev, opts):
    """Cross a gap of the sampled system's curve: predictor steps well beyond the corner.

    Where a time sample crosses a backlash edge the test function jumps, and with it the zero
    set: the curve of the sampled system has a gap there, which a short step cannot cross.
    Steps of 1e-3 ... 3e-2 are tried; the first whose corrector converges close to its
    predictor, with a tangent still pointing the same way, is taken.
    """
    for h in (1e-3, 3e-3, 1e-2, 3e-2):
        y_pred = y_prev + h * t_prev
        y, ok, it, info, DF = aug.newton(y_pred, t_prev, float(t_prev @ y_pred), tol=opts.tol,
                                         max_iter=opts.max_iter + 4)
        if not ok:
            continue
        t = aug.tangent(DF, t_prev)
        if np.linalg.norm(y - y_pred) <= 0.5 * h and float(t @ t_prev) > 0.5:
            return y, t, info, DF, it
    return None


def _onto_box(aug: _Augmented, y_in, y_out, box, opts):
    """Correct the first point outside the box onto the edge it crossed (Newton with that coordinate fixed)."""
    llo, lhi, lo, hi = box
    n = aug.n
    lam_in, p_in = float(y_in[n]), aug.p_of(y_in)
    lam_out, p_out = float(y_out[n]), aug.p_of(y_out)
    cands = []
    for idx, a, b, bound in ((n, lam_in, lam_out, llo), (n, lam_in, lam_out, lhi),
                             (n + 1, p_in, p_out, lo), (n + 1, p_in, p_out, hi)):
        if (a - bound) * (b - bound) < 0 or b == bound:
            frac = (bound - a) / (b - a) if b != a else 1.0
            cands.append((frac, idx, bound))
    if not cands:
        return None
    frac, idx, bound = min(cands)
    row = np.zeros(aug.size)
    row[idx] = 1.0
    target = bound if idx == n else bound / aug.ps
    guess = y_in + frac * (y_out - y_in)
    y, ok, _, info, DF = aug.newton(guess, row, target, tol=opts.tol, max_iter=opts.max_iter + 4)
    return (y, info, DF) if ok else None


class _Tracker:
    """The accepted points of one curve, its test functions and the located codim-2 points."""

    def __init__(self, kind, system, pmap, fns, aug, opts):
        self.kind = kind
        self.system = system
        self.pmap = pmap
        self.fns = fns
        self.aug = aug
        self.opts = opts
        self.y: list[np.ndarray] = []
        self.t: list[np.ndarray] = []
        self.tests: list[dict] = []
        self.mult: list = []
        self.codim2: list[Codim2Point] = []
        self.jumps: list[tuple[int, float]] = []  # (index, size) of the gaps crossed at corners
        self.loss: list[bool] = []  # whether the orbit at each point opens a clearance
        self.N = system.n_dof
        self._floquet = None
        self._other = None  # the test of the other kind (fold-flip)
        if kind == "fold":
            self._other = _Test("period-doubling", system, fns)
        elif kind == "period-doubling":
            self._other = _Test("fold", system, fns)

    # -- per point
    def floquet(self, u, lam, th):
        if not self.opts.multipliers:
            return None
        if self._floquet is None:
            from ..stability.floquet import FloquetSolver

            self._floquet = FloquetSolver(self.system, period_multiple=self.fns.period_multiple,
                                          harmonics=self.fns.harmonics, method="product")
        try:
            res = self._floquet.compute(u.reshape(self.N, -1), lam, theta=th)
        except Exception:  # noqa: BLE001 - a failed bulk computation leaves NaN, never stops a curve
            return np.full(2 * self.N, np.nan + 0j)
        return np.asarray(res.multipliers, dtype=complex)

    def test_values(self, y, t, info) -> dict:
        aug = self.aug
        u, lam, p, e = aug.split(y)
        th = info["theta"]
        out = {"t_lam": float(t[aug.n]), "t_p": float(t[aug.n + 1]),
               "margin": _contact_margin(self.pmap.system(p), u.reshape(self.N, -1), lam, th, self.fns)}
        v, w = info["v"][:, 0], info["w"][:, 0]
        if self.kind == "fold":
            gU, _, _, _ = self.aug.test.second(u, lam, th, e, v, w, np.zeros_like(th))
            out["cusp"] = float(gU @ v) / (np.linalg.norm(v) ** 2 * np.linalg.norm(w))
        if self._other is not None:
            out["other"] = float(np.linalg.slogdet(self._other.matrix(u, lam, th, e))[0])
        if self.kind == "neimark-sacker":
            T = 2 * np.pi / self.fns.fundamental(lam)
            out["beta_T"] = float(abs(e[0]) * T)
        return out

    def add(self, y, t, info):
        self.y.append(y.copy())
        self.t.append(t.copy())
        self.tests.append(self.test_values(y, t, info))
        u, lam, p, e = self.aug.split(y)
        self.mult.append(self.floquet(u, lam, info["theta"]))
        self.loss.append(bool(self.tests[-1]["margin"] < 0))

    # -- detection between the last two points
    def detect(self):
        a, b = self.tests[-2], self.tests[-1]
        i = len(self.y) - 1
        found = []
        turn_p = a["t_p"] * b["t_p"] < 0
        turn_lam = a["t_lam"] * b["t_lam"] < 0
        if self.kind == "fold":
            cusp_sign = a["cusp"] * b["cusp"] < 0
            if turn_p and (turn_lam or cusp_sign):
                found.append(("cusp", "cusp" if cusp_sign else "t_p"))
            elif turn_p and self._steady_turn(i):
                found.append(("isola", "t_p"))
        elif turn_p:
            found.append(("tip", "t_p"))
        if "other" in a and a["other"] * b["other"] < 0:
            found.append(("fold-flip", "other"))
        if np.isfinite(a["margin"]) and (a["margin"] < 0) != (b["margin"] < 0):
            found.append(("grazing", "margin"))
        if self.kind == "neimark-sacker":
            for name, target in _RESONANCES.items():
                fa, fb = a["beta_T"] - target, b["beta_T"] - target
                if fa * fb < 0 or (fb == 0.0):
                    found.append((name, name))
        for typ, key in found:
            self._locate(typ, key, i)

    def _steady_turn(self, i: int, *, points: int = 3, rise: float = 2e-3) -> bool:
        """Whether p rose (or fell) steadily over the ``points`` points before ``i`` by ``rise`` (scaled).

        A fold curve of impacting orbits wiggles in p where samples cross the backlash edges; a
        turn in p that is not preceded by a steady stretch is such a wiggle, not an isola point.
        """
        if i < points:
            return False
        p = np.array([y[self.aug.n + 1] for y in self.y[i - points:i]])
        d = np.diff(p)
        return bool((np.all(d > 0) or np.all(d < 0)) and abs(p[-1] - p[0]) > rise)

    def _steady_after(self, i: int, *, points: int = 3, rise: float = 2e-3) -> bool:
        """As :meth:`_steady_turn`, over the points from ``i`` on (True where the curve ends first)."""
        p = np.array([y[self.aug.n + 1] for y in self.y[i:i + points]])
        if len(p) < points:
            return True
        d = np.diff(p)
        return bool((np.all(d > 0) or np.all(d < 0)) and abs(p[-1] - p[0]) > rise)

    def _test_of(self, key, y, t, info):
        vals = self.test_values(y, t, info)
        if key in _RESONANCES:
            return vals["beta_T"] - _RESONANCES[key]
        if key == "other" and self.kind == "fold":
            # the bordered PD test with frozen borders: smooth, unlike the sign of a determinant
            return vals["other_smooth"] if "other_smooth" in vals else vals["other"]
        return vals[key]

    def _locate(self, typ, key, i):
        aug, opts = self.aug, self.opts
        y0, t0, y1 = self.y[i - 1], self.t[i - 1], self.y[i]
        borders = (aug.b, aug.c, aug._dtheta)
        smooth = None
        if key == "other":
            smooth = self._smooth_other(y0)

        def f_at(y, t, info):
            if smooth is not None:
                return smooth(y, info)
            return self._test_of(key, y, t, info)

        chord = float(t0 @ (y1 - y0))

        def at(s):
            # predictor on the chord between the two points (closer to the curve than the tangent)
            yp = y0 + (s / chord) * (y1 - y0) if chord != 0 else y0 + s * t0
            y, ok, _, info, DF = aug.newton(yp, t0, float(t0 @ yp), tol=opts.tol, max_iter=opts.max_iter + 4)
            if not ok:
                return None
            t = aug.tangent(DF, t0)
            return y, t, info

        a, b = 0.0, float(t0 @ (y1 - y0))
        ra = at(a)
        rb = at(b)
        if ra is None or rb is None:
            aug.b, aug.c, aug._dtheta = borders
            return
        fa, fb = f_at(*ra), f_at(*rb)
        best = rb
        side = 0
        if fa * fb > 0:
            aug.b, aug.c, aug._dtheta = borders
            best = ra if abs(fa) < abs(fb) else rb
        else:
            for _ in range(60):
                if abs(b - a) <= opts.locate_tol:
                    break
                s = (a * fb - b * fa) / (fb - fa) if fb != fa else 0.5 * (a + b)
                if not (min(a, b) < s < max(a, b)):
                    s = 0.5 * (a + b)
                r = at(s)
                if r is None:
                    s = 0.5 * (a + b)
                    r = at(s)
                    if r is None:
                        break
                best = r
                fs = f_at(*r)
                if fs == 0.0:
                    break
                a, fa, b, fb, side = illinois_update(a, fa, b, fb, s, fs, side)
        aug.b, aug.c, aug._dtheta = borders
        y, t, info = best
        self.codim2.append(self._point(typ, i, y, info))

    def _smooth_other(self, y0):
        """The bordered test of the other kind, borders frozen at y0 (a continuous sign change)."""
        aug = self.aug
        u, lam, p, e = aug.split(y0)
        th = self.pmap.theta(p)
        M0 = self._other.matrix(u, lam, th, e)
        mat = self._other.matrix
        c, b = _null_vectors(M0, 1)

        def f(y, info):
            u, lam, p, e = aug.split(y)
            M = mat(u, lam, info["theta"], e)
            m = M.shape[0]
            Bm = np.zeros((m + 1, m + 1))
            Bm[:m, :m], Bm[:m, m], Bm[m, :m] = M, b[:, 0], c[:, 0]
            rhs = np.zeros(m + 1)
            rhs[m] = 1.0
            return float(np.linalg.solve(Bm, rhs)[m])

        return f

    def _point(self, typ, index, y, info, detail=None) -> Codim2Point:
        aug = self.aug
        u, lam, p, e = aug.split(y)
        th = info["theta"]
        coeffs = u.reshape(self.N, -1).copy()
        det = dict(detail or {})
        if self.kind == "neimark-sacker":
            det["beta_T"] = float(abs(e[0]) * 2 * np.pi / self.fns.fundamental(lam))
        check = None
        if self.opts.check:
            check = _shooting_check(self.kind, self.pmap.system(p), coeffs, lam, th, self.fns,
                                    det.get("beta_T"), certify=self.opts.certify)
        return Codim2Point(type=typ, mesh_frequency=lam, parameter=p, index=index, coefficients=coeffs,
                           multipliers=self.floquet(u, lam, th), check=check, detail=det)

    def boundary(self):
        y = self.y[-1]
        u, lam, p, e = self.aug.split(y)
        info = {"theta": self.pmap.theta(p)}
        self.codim2.append(self._point("boundary", len(self.y) - 1, y, info))

    def returned(self, stop_at, arclength):
        """Back at another seed (same kind), or closed on the curve's own start."""
        aug = self.aug
        if len(self.y) < 3:
            return None
        y0, y1 = self.y[-2], self.y[-1]
        lam1, p1 = float(y1[aug.n]), aug.p_of(y1)
        lam0, p0 = float(y0[aug.n]), aug.p_of(y0)
        for kind, lam_s, p_s in stop_at:
            if kind != self.kind:
                continue
            # the seed's p lies between the last two points and Lambda agrees there
            if (p0 - p_s) * (p1 - p_s) <= 0 and p1 != p0:
                f = (p_s - p0) / (p1 - p0)
                lam_x = lam0 + f * (lam1 - lam0)
                if abs(lam_x - lam_s) < 2e-3 * max(1.0, abs(lam_s)):
                    return "returned", (f"returned to the {self.kind} point at mesh_frequency = {lam_s:.6g}, "
                                        f"{self.pmap.name} = {p_s:.6g}")
        # closed curve: back through the first point after a while
        start = self.y[0]
        d = y1 - y0
        h = float(np.linalg.norm(d))
        if arclength > 20 * self.opts.step + 3 * h and h > 0:
            wv = start - y0
            a = min(max(float(wv @ d) / (h * h), 0.0), 1.0)
            if np.linalg.norm(wv - a * d) < 0.25 * h:
                return "closed", "closed curve: returned to its start"
        return None

    def result(self, parameter, seed, success, message, end, elapsed) -> SpecialPointCurve:
        aug = self.aug
        Y = np.array(self.y)
        n = aug.n
        coeffs = Y[:, :n].reshape(len(Y), self.N, -1)
        mult = None
        if self.opts.multipliers:
            mult = np.array(self.mult, dtype=complex)
        beta_T = None
        if self.kind == "neimark-sacker":
            beta_T = np.array([tv["beta_T"] for tv in self.tests])
        checks = []
        if self.opts.check:
            for k in (0, len(Y) - 1) if len(Y) > 1 else (0,):
                u, lam, p, e = aug.split(Y[k])
                th = self.pmap.theta(p)
                bt = None if beta_T is None else float(beta_T[k])
                c = _shooting_check(self.kind, self.pmap.system(p), coeffs[k], lam, th, self.fns, bt,
                                    certify=self.opts.certify)
                c.update(index=k, parameter=p)
                checks.append(c)
        codim2 = sorted((q for q in self.codim2 if q.type != "isola" or self._steady_after(q.index)),
                        key=lambda q: q.index)
        crit: list[dict] = []
        if self.kind == "period-doubling" and self.opts.criticality > 0 and len(Y) > 1:
            crit = self._criticality()
            codim2 = sorted(codim2 + self._gpd(crit), key=lambda q: q.index)
        return SpecialPointCurve(
            type=self.kind, parameter=parameter, mesh_frequency=Y[:, n].copy(),
            values=Y[:, n + 1] * aug.ps, period_multiple=self.fns.period_multiple, harmonics=self.fns.harmonics,
            coefficients=coeffs, multipliers=mult, beta_T=beta_T, codim2=tuple(codim2), checks=tuple(checks),
            criticality=tuple(crit), seed=(float(seed[0]), float(seed[1])), success=success, message=message,
            end=end, elapsed=elapsed, gaps=tuple(self.jumps), contact_loss=np.array(self.loss, dtype=bool))

    def _criticality_at(self, i: int) -> dict:
        u, lam, p, e = self.aug.split(self.y[i])
        try:
            c = period_doubling_criticality(self.pmap.system(p), u.reshape(self.N, -1), lam, fns=self.fns)
        except (ConvergenceError, ParameterError, np.linalg.LinAlgError) as exc:
            c = {"criticality": "unknown", "message": str(exc)}
        c.update(index=int(i), mesh_frequency=float(lam), parameter=float(p))
        return c

    def _criticality(self) -> list[dict]:
        """Estimates at ``opts.criticality`` points along the curve, each change refined to adjacent points."""
        k = self.opts.criticality
        n_pts = len(self.y)
        idx = sorted(set(np.linspace(0, n_pts - 1, max(2, k)).round().astype(int).tolist()))
        est = {i: self._criticality_at(i) for i in idx}
        known = lambda c: c["criticality"] in ("supercritical", "subcritical")  # noqa: E731
        changed = True
        while changed:
            changed = False
            ks = sorted(i for i in est if known(est[i]))
            for a, b in zip(ks, ks[1:]):
                if est[a]["criticality"] != est[b]["criticality"]:
                    untried = [j for j in range(a + 1, b) if j not in est]
                    if untried:
                        mid = untried[len(untried) // 2]
                        est[mid] = self._criticality_at(mid)
                        changed = True
                        break
        return [est[i] for i in sorted(est)]

    def _gpd(self, crit) -> list[Codim2Point]:
        """A change of criticality between two adjacent estimates: a generalised period-doubling there.

        An interior estimate that disagrees with both its neighbours is taken for noise (a
        corner of the sampled 2 eta-T branch deciding its first bend) and not reported.
        """
        pts = []
        known = [c for c in crit if c["criticality"] in ("supercritical", "subcritical")]
        kinds = [c["criticality"] for c in known]
        known = [c for j, c in enumerate(known)
                 if not (0 < j < len(known) - 1 and kinds[j - 1] == kinds[j + 1] != kinds[j])]
        for c in crit:
            c["noise"] = c["criticality"] in ("supercritical", "subcritical") and c not in known
        for a, b in zip(known, known[1:]):
            if a["criticality"] != b["criticality"]:
                i = b["index"]
                u, lam, p, e = self.aug.split(self.y[i])
                info = {"theta": self.pmap.theta(p)}
                pts.append(self._point("generalised-period-doubling", i, self.y[i], info,
                                       {"between": [a["index"], b["index"]],
                                        "bracket_mesh_frequency": [a["mesh_frequency"], b["mesh_frequency"]],
                                        "bracket_parameter": [a["parameter"], b["parameter"]],
                                        "located": "between two adjacent curve points"}))
        return pts


# ---------------------------------------------------------------------------
# Criticality of a period-doubling
# ---------------------------------------------------------------------------

def period_doubling_criticality(system: MechanicalSystem, coefficients, mesh_frequency: float, *,
                                fns: HarmonicBalanceFunctions, shift_tol: float = 1e-4,
                                max_arclength: float = 1.0, max_points: int = 80) -> dict:
    """Whether the 2 eta-T branch born at a period-doubling is super- or subcritical.

    The 2 eta-T branch is followed from the (embedded) eta-T orbit along the null vector of
    the odd block until its mesh frequency has moved by ``shift_tol`` (relative) from the
    period-doubling, or for an arclength ``max_arclength`` at most.  In a train with backlash
    the new orbit keeps Lambda exactly while it keeps contact (the equations are linear
    there: the branch is vertical), and bends only once its motion opens a clearance; the
    side it bends to, compared with the side where the eta-T orbit is unstable (its
    critical multiplier at Lambda +- 1e-4 ... 1e-2), decides: supercritical when the 2 eta-T
    orbits lie on the unstable side (a small stable one is born where the eta-T one loses
    stability), subcritical otherwise, "degenerate" when the branch did not bend (a linear
    system), "unknown" when the unstable side could not be told.

    Returns ``{"criticality", "shift" (Lambda - Lambda_PD at the end, > 0 towards the unstable
    side), "unstable_side" (+1 / -1 / 0), "stable_2T" (the 2 eta-T orbit there), "amplitude"
    (norm of its odd harmonics), "arclength"}``.
    """
    from ..stability.floquet import FloquetSolver
    from .continuation import ContinuationOptions, continue_branch

    coeffs = np.asarray(coefficients, dtype=float)
    lam = float(mesh_frequency)
    R, eta = fns.harmonics, fns.period_multiple
    th = system.theta
    fns2 = hb_functions(system, harmonics=2 * R, period_multiple=2 * eta, samples=2 * fns.samples)
    c2 = embed_coefficients(coeffs, 2 * R, factor=2)
    sym = solve_orbit(system, lam, initial=c2, functions=fns2)
    if not sym.success:
        raise ConvergenceError(f"no {2 * eta}T representation at mesh_frequency = {lam:.6g}: {sym.message}")
    odd = odd_indices(system.n_dof, 2 * R)
    M = np.array(resolved_jacobian(system, 2 * R, 2 * eta, 2 * fns.samples)(sym.coefficients.ravel(), lam, th))
    _, _, vt = np.linalg.svd(M[np.ix_(odd, odd)])
    phi = np.zeros(fns2.n_unknowns + 1)
    phi[odd] = vt[-1]
    # which side of lam is the eta-T orbit unstable on: its multiplier nearest -1 at lam +- d
    solver = FloquetSolver(system, period_multiple=eta, harmonics=R, method="product")
    side = 0
    for d in (1e-4, 1e-3, 1e-2):
        mods = []
        for sgn in (+1, -1):
            o = solve_orbit(system, lam + sgn * d, initial=coeffs, functions=fns)
            if not o.success:
                mods.append(np.nan)
                continue
            m = np.asarray(solver.compute(o.coefficients, o.mesh_frequency).multipliers)
            real = m[np.abs(m.imag) < 1e-6 * np.maximum(1, np.abs(m))]
            neg = real[real.real < 0]
            mods.append(float(np.max(np.abs(neg))) if len(neg) else np.nan)
        if np.all(np.isfinite(mods)) and (mods[0] - 1.0) * (mods[1] - 1.0) < 0:
            side = 1 if mods[0] > 1.0 else -1
            break
    state = {"s": 0.0}
    tol = shift_tol * max(1.0, abs(lam))

    def bent(y, y_prev):
        state["s"] += float(np.linalg.norm(y - y_prev))
        if abs(y[-1] - lam) >= tol:
            return "bent"
        return "far enough" if state["s"] >= max_arclength else None

    opts = ContinuationOptions(step=0.01, min_step=1e-7, max_step=0.05, max_points=max_points, cross_check=False)
    br = continue_branch(system, sym, bounds=(lam - 0.5, lam + 0.5), options=opts, stability=None,
                         functions=fns2, initial_tangent=phi, stop_condition=bent)
    shift = float(br.mesh_frequency[-1] - lam)
    amp = float(np.linalg.norm(br.coefficients[-1].ravel()[odd]))
    try:
        s2 = FloquetSolver(system, period_multiple=2 * eta, harmonics=2 * R, method="product")
        m2 = s2.compute(br.coefficients[-1], float(br.mesh_frequency[-1])).multipliers
        stable2 = bool(np.max(np.abs(m2)) < 1)
    except Exception:  # noqa: BLE001 - the stability of the new orbit is information, not required
        stable2 = None
    if len(br) < 3:
        crit = "unknown"  # the 2 eta-T branch could not be followed
    elif abs(shift) < tol:
        crit = "degenerate"
    elif side == 0:
        crit = "unknown"
    else:
        crit = "supercritical" if np.sign(shift) == side else "subcritical"
    return {"criticality": crit, "shift": shift * (side if side else 1), "unstable_side": int(side),
            "stable_2T": stable2, "amplitude": amp, "arclength": float(state["s"])}


# ---------------------------------------------------------------------------
# A chart: every special point of the branch at one value, continued
# ---------------------------------------------------------------------------

def stability_chart(
    model,
    parameter: str,
    *,
    start_value: float,
    stop_value: float,
    kinds: Sequence[str] = ("fold", "period-doubling"),
    period_multiple: int = 1,
    harmonics: int = 12,
    mesh_bounds: tuple[float, float] = (0.5, 4.5),
    switch: bool = False,
    overrides: Mapping[str, Any] | None = None,
    options: CurveOptions | None = None,
    progress=None,
    on_curve: Callable[[int, SpecialPointCurve], None] | None = None,
    skip: Callable[[int], SpecialPointCurve | None] | None = None,
    seed_value: float | None = None,
) -> tuple[list[SpecialPointCurve], list]:
    """The special points of the eta-T branch at ``parameter = seed_value``, each continued in (Lambda, p).

    The branch is traced over ``mesh_bounds`` by :func:`frequency_response` (with ``switch``
    also the 2 eta-T ... branches) at ``seed_value`` (default ``start_value``), and every
    special point of a kind in ``kinds`` is followed within the box ``mesh_bounds`` x
    [start_value, stop_value] (both ways from a seed value inside it).  A seed that an
    earlier curve already passed through (e.g. the second period-doubling of a tongue) is
    not followed again.  ``on_curve(k, curve)`` is called as each curve is finished;
    ``skip(k)`` may return a stored curve k (resume), which is then used instead.

    Returns ``(curves, seeds)``: the curves and the special points they started from.
    """
    for k in kinds:
        if k not in CURVE_KINDS:
            raise ParameterError(f"kinds: expected some of {', '.join(CURVE_KINDS)}, got {k!r}")
    pmap = ParameterMap(model, parameter, overrides)
    seed_value = start_value if seed_value is None else float(seed_value)
    system = pmap.system(seed_value)
    seeds = chart_seeds(system, kinds=kinds, period_multiple=period_multiple, harmonics=harmonics,
                        mesh_bounds=mesh_bounds, switch=switch)
    curves: list[SpecialPointCurve] = []
    bounds = (start_value, stop_value)
    opts = options or CurveOptions()
    for k, sp in enumerate(seeds):
        stored = skip(k) if skip is not None else None
        if stored is None and any(_passes(c, sp, seed_value) for c in curves):
            continue
        if stored is None:
            R = harmonics * sp.period_multiple // period_multiple
            try:
                curve = continue_special_point(model, sp, parameter, value=seed_value, bounds=bounds,
                                               mesh_bounds=mesh_bounds, harmonics=R, options=opts,
                                               parameter_map=pmap, progress=progress,
                                               label=f"curve {k + 1}/{len(seeds)} ")
            except ConvergenceError as exc:
                curve = _failed_curve(sp, parameter, seed_value, R, str(exc))
        else:
            curve = stored
        curves.append(curve)
        if curve.end == "interrupted":
            break  # Ctrl-C: the curves so far are returned, the last one marked interrupted
        if on_curve is not None:
            on_curve(k, curve)
    return curves, seeds


def chart_seeds(system: MechanicalSystem, *, kinds=CURVE_KINDS, period_multiple: int = 1, harmonics: int = 12,
                mesh_bounds: tuple[float, float] = (0.5, 4.5), switch: bool = False) -> list:
    """The special points of the eta-T branch over ``mesh_bounds`` (and with ``switch`` its 2 eta-T ... branches).

    The branch is traced from the low end up; when it does not get to the high end (it
    turns back at a fold, e.g. into the hysteresis of a softening resonance whose second
    fold lies below the low end) it is traced again from the high end down, and the
    special points not already found are added.  Sorted by period multiple, then Lambda.
    """
    from .analysis import frequency_response

    lo, hi = float(min(mesh_bounds)), float(max(mesh_bounds))
    found, births = [], []
    for start, stop in ((lo, hi), (hi, lo)):
        fr = frequency_response(system, start=start, stop=stop, harmonics=harmonics,
                                period_multiple=period_multiple, switch=switch)
        births += [(q.period_multiple, q.mesh_frequency) for q in fr.special_points if q.kind == "period-doubling"]
        for p in fr.special_points:
            if p.kind not in kinds:
                continue
            if any(q.kind == p.kind and q.period_multiple == p.period_multiple
                   and abs(q.mesh_frequency - p.mesh_frequency) < 1e-3 for q in found):
                continue
            found.append(p)
        main = fr.branches[0]
        if abs(main.mesh_frequency[-1] - stop) < 1e-9 and main.success:
            break
    # A fold of a 2 eta-T branch at its parent's period-doubling is the branch's own birth seen
    # again: where the parent orbit keeps contact the new branch leaves it vertically (linear
    # equations) and only bends once it opens a clearance, so the turning of Lambda there is no
    # fold of a 2 eta-T motion to follow.
    found = [p for p in found if not (p.kind == "fold" and any(
        2 * m == p.period_multiple and abs(lam - p.mesh_frequency) < 2e-3 * max(1.0, lam) for m, lam in births))]
    return sorted(found, key=lambda p: (p.period_multiple, p.mesh_frequency))


def _passes(curve: SpecialPointCurve, sp, value) -> bool:
    """Whether ``curve`` (of the same kind and period) went through the seed ``sp`` at p = value."""
    if curve.type != sp.kind or curve.period_multiple != sp.period_multiple or len(curve) < 2:
        return False
    lam, p = curve.mesh_frequency, curve.values
    for i in range(1, len(curve)):
        if (p[i - 1] - value) * (p[i] - value) <= 0 and p[i] != p[i - 1]:
            f = (value - p[i - 1]) / (p[i] - p[i - 1])
            lx = lam[i - 1] + f * (lam[i] - lam[i - 1])
            if abs(lx - sp.mesh_frequency) < 2e-3 * max(1.0, abs(sp.mesh_frequency)) and i > 1:
                return True
    return False


#: The curve that passes through a codim-2 point of a curve of the given kind, by the point's type.
_SWITCHES = {("fold-flip", "fold"): ("period-doubling", -1.0), ("fold-flip", "period-doubling"): ("fold", 1.0),
             ("resonance-1:2", "neimark-sacker"): ("period-doubling", -1.0),
             ("resonance-1:1", "neimark-sacker"): ("fold", 1.0)}


@dataclass(frozen=True)
class _Seed:
    """A special point to start a curve from (the fields :func:`continue_special_point` reads)."""

    kind: str
    mesh_frequency: float
    coefficients: np.ndarray
    period_multiple: int
    multiplier: complex


def switch_at_codim2(source, curve: SpecialPointCurve, point: Codim2Point, *, bounds: tuple[float, float],
                     mesh_bounds: tuple[float, float], overrides: Mapping[str, Any] | None = None,
                     options: CurveOptions | None = None, parameter_map: ParameterMap | None = None,
                     progress=None) -> SpecialPointCurve:
    """The other curve through a codimension-two point of ``curve``, followed both ways from it.

    At a ``fold-flip`` of a fold curve the period-doubling curve of the same orbit passes
    (and the fold curve through one found on a period-doubling curve); at a 1:2 resonance of a
    Neimark-Sacker curve the period-doubling curve, at a 1:1 resonance the fold curve.  The
    orbit of the point is the seed (its critical multiplier -1 or +1) and the new curve is
    followed from the point's value of p both ways within ``bounds`` x ``mesh_bounds``, as
    :func:`continue_special_point` does.  A generalised period-doubling emits the fold curve of
    the 2 eta-T branch, which is not switched onto here (start a chart with ``switch``).

    Raises ParameterError for a point where no curve is known to start, ConvergenceError when
    the new curve's seed does not converge.
    """
    key = (point.type, curve.type)
    if key not in _SWITCHES:
        known = ", ".join(f"{a} of a {b} curve" for a, b in _SWITCHES)
        raise ParameterError(f"no curve to switch onto at a {point.type} point of a {curve.type} curve "
                             f"(known: {known})")
    kind, mult = _SWITCHES[key]
    seed = _Seed(kind=kind, mesh_frequency=float(point.mesh_frequency),
                 coefficients=np.asarray(point.coefficients, dtype=float), period_multiple=curve.period_multiple,
                 multiplier=complex(mult))
    pmap = parameter_map or ParameterMap(source, curve.parameter, overrides)
    lo, hi = float(min(bounds)), float(max(bounds))
    return continue_special_point(source, seed, curve.parameter, value=float(np.clip(point.parameter, lo, hi)),
                                  bounds=bounds, mesh_bounds=mesh_bounds, harmonics=curve.harmonics,
                                  options=options, parameter_map=pmap, progress=progress)


def codim2_switches(curves: Sequence[SpecialPointCurve], *, mesh_bounds: tuple[float, float],
                    value_bounds: tuple[float, float], tol: float = 2e-3) -> list[tuple[int, Codim2Point]]:
    """The codim-2 points of ``curves`` from which :func:`switch_at_codim2` would start a new curve.

    ``(curve index, point)`` for every switchable point (see :func:`switch_at_codim2`) that no
    curve of the kind it leads to (same period) passes within ``tol`` of the box (scaled norm).
    """
    sl = abs(mesh_bounds[1] - mesh_bounds[0]) or 1.0
    sp = abs(value_bounds[1] - value_bounds[0]) or 1.0
    out = []
    for k, c in enumerate(curves):
        for q in c.codim2:
            target = _SWITCHES.get((q.type, c.type))
            if target is None:
                continue
            x = np.array([q.mesh_frequency / sl, q.parameter / sp])
            near = False
            for other in curves:
                if other.type != target[0]:
                    continue
                if other.period_multiple != c.period_multiple or len(other) < 2:
                    continue
                P = np.column_stack([np.asarray(other.mesh_frequency) / sl, np.asarray(other.values) / sp])
                a, b = P[:-1], P[1:]
                d = b - a
                t = np.clip(np.einsum("ij,ij->i", x - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
                if np.min(np.linalg.norm(a + t[:, None] * d - x, axis=1)) < tol:
                    near = True
                    break
            if not near and not any(abs(q.mesh_frequency - r.mesh_frequency) < tol * sl
                                    and abs(q.parameter - r.parameter) < tol * sp for _, r in out):
                out.append((k, q))
    return out


def _failed_curve(sp, parameter, value, R, message) -> SpecialPointCurve:
    c = np.asarray(sp.coefficients, dtype=float)[None]
    return SpecialPointCurve(
        type=sp.kind, parameter=parameter, mesh_frequency=np.array([sp.mesh_frequency]), values=np.array([value]),
        period_multiple=sp.period_multiple, harmonics=R, coefficients=c, multipliers=None, beta_T=None,
        codim2=(), checks=(), criticality=(), seed=(float(sp.mesh_frequency), float(value)), success=False,
        message=message, end="failed")


# ---------------------------------------------------------------------------
# Regions: the inside of the closed curves
# ---------------------------------------------------------------------------

def _inside(poly: np.ndarray, x: float, y: float) -> bool:
    """Ray casting: whether (x, y) lies inside the closed polygon ``poly`` (k, 2)."""
    inside = False
    k = len(poly)
    for i in range(k):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % k]
        if (y1 > y) != (y2 > y):
            xc = x1 + (y - y1) * (x2 - x1) / (y2 - y1)
            if xc > x:
                inside = not inside
    return inside


def _probe_stability(pmap, curve, j, lam, value):
    """Unstable multipliers of the orbit at (lam, value), solved from the orbit of curve point j (None: failed)."""
    from ..stability.floquet import FloquetSolver

    try:
        system = pmap.system(value)
        fns = hb_functions(system, harmonics=curve.harmonics, period_multiple=curve.period_multiple)
        o = solve_orbit(system, lam, initial=curve.coefficients[j], functions=fns)
        if not o.success:
            return None
        solver = FloquetSolver(system, period_multiple=curve.period_multiple, harmonics=curve.harmonics)
        m = solver.compute(o.coefficients, o.mesh_frequency).multipliers
        return int(np.sum(np.abs(m) > 1.0))
    except (ParameterError, ConvergenceError):
        return None


def tongue_regions(curves: Sequence[SpecialPointCurve], source, parameter: str | None = None, *,
                   overrides: Mapping[str, Any] | None = None, parameter_map: ParameterMap | None = None,
                   probe: float = 2e-3) -> list[dict]:
    """The regions the period-doubling and Neimark-Sacker curves enclose, with the orbit's stability inside.

    * A curve that leaves and returns to the same edge p = const (a tongue, its two boundaries
      joined at the tip) encloses a region with that edge; the orbit is probed at one point
      just inside the curve (``probe`` of the box, in the scaled (Lambda, p) norm, off the
      middle point along the normal).
    * Two curves that both cross the box from one p edge to the other (the two boundaries of
      a tongue whose tip lies outside the box, or a strip independent of p) and are neighbours
      in Lambda enclose the strip between them; the orbit is probed half-way between them
      at the middle value of p.

    The orbit is solved at the probe from the nearest curve orbit and its multipliers counted.
    Returns one dict per region: ``curves`` (indices), ``type``, ``polygon`` ((k, 2) Lambda,
    p), ``unstable`` (multipliers outside the unit circle inside; None when the probe
    failed), ``probe`` (Lambda, p).
    """
    out = []
    spanning = []
    for k, c in enumerate(curves):
        if c.type == "fold" or len(c) < 3:
            continue
        lam, p = np.asarray(c.mesh_frequency), np.asarray(c.values)
        span = float(np.ptp(p)) or 1.0
        pmap = parameter_map or ParameterMap(source, parameter or c.parameter, overrides)
        parameter_map = pmap
        same_edge = abs(p[0] - p[-1]) <= 1e-9 * max(1.0, abs(p[0])) + 1e-12
        if not same_edge:
            if c.end == "boundary" and c.success:
                spanning.append(k)
            continue
        if len(c) < 5:
            continue
        poly = np.column_stack([lam, p])
        lspan = float(np.ptp(lam)) or 1.0
        i = int(np.argmax(np.abs(p - p[0])))  # the tip: as far from the edge as the curve goes
        i = min(max(i, 1), len(c) - 2)
        j = len(c) // 2 if abs(p[len(c) // 2] - p[0]) > 0.2 * span else i
        j = min(max(j, 1), len(c) - 2)
        d = np.array([(lam[j + 1] - lam[j - 1]) / lspan, (p[j + 1] - p[j - 1]) / span])
        nrm = np.array([-d[1], d[0]]) / (np.linalg.norm(d) or 1.0)
        q = None
        for sgn in (1.0, -1.0):
            x = lam[j] + sgn * probe * nrm[0] * lspan
            y = p[j] + sgn * probe * nrm[1] * span
            if _inside(poly, x, y):
                q = (x, y)
                break
        out.append({"curves": [k], "curve": k, "type": c.type, "polygon": poly.tolist(),
                    "unstable": None if q is None else _probe_stability(pmap, c, j, q[0], q[1]),
                    "probe": None if q is None else [float(q[0]), float(q[1])]})
    # strips between neighbouring curves that cross the whole box
    by_type: dict = {}
    for k in spanning:
        by_type.setdefault((curves[k].type, curves[k].period_multiple), []).append(k)
    for ks in by_type.values():
        ks.sort(key=lambda k: float(np.mean(curves[k].mesh_frequency)))
        for a, b in zip(ks, ks[1:]):
            ca_, cb = curves[a], curves[b]
            pa, pb = np.asarray(ca_.values), np.asarray(cb.values)
            mid = 0.5 * (min(pa.min(), pb.min()) + max(pa.max(), pb.max()))
            ia, ib = int(np.argmin(np.abs(pa - mid))), int(np.argmin(np.abs(pb - mid)))
            lam_mid = 0.5 * (ca_.mesh_frequency[ia] + cb.mesh_frequency[ib])
            xa = np.column_stack([ca_.mesh_frequency, pa])
            xb = np.column_stack([cb.mesh_frequency, pb])
            xa = xa if pa[0] <= pa[-1] else xa[::-1]  # up one curve, down the other
            xb = xb[::-1] if pb[0] <= pb[-1] else xb
            poly = np.vstack([xa, xb])
            out.append({"curves": [a, b], "curve": a, "type": ca_.type, "polygon": poly.tolist(),
                        "unstable": _probe_stability(parameter_map, ca_, ia, lam_mid, float(pa[ia])),
                        "probe": [float(lam_mid), float(pa[ia])]})
    return out


# ---------------------------------------------------------------------------
# Regions by the number of stable motions: the cells between the curves, probed
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class ChartCells(ValueEquality):
    """The box of a chart cut into cells by its curves (a raster partition).

    ``labels`` ``(ny, nx)``: 0 on the pixels a curve passes through, k = 1 ... ``count`` on
    the pixels of cell k (4-connected pixels not separated by a curve, nor by the edge of a band
    of p); pixel (i, j) is the square around ``(mesh_frequency[j], values[i])``.
    ``mesh_bounds``/``value_bounds``: the box; ``between_curves`` the same labelling without the
    bands (the regions the curves alone enclose); ``band_rows`` the first row of every band.
    """

    labels: np.ndarray
    mesh_frequency: np.ndarray
    values: np.ndarray
    mesh_bounds: tuple[float, float]
    value_bounds: tuple[float, float]
    between_curves: np.ndarray | None = None
    band_rows: tuple[int, ...] = ()

    @property
    def count(self) -> int:
        return int(self.labels.max())

    def cell_at(self, mesh_frequency: float, value: float) -> int:
        """The label of the pixel holding (Lambda, p) (0: on a curve or outside the box)."""
        ny, nx = self.labels.shape
        j = int(np.floor((mesh_frequency - self.mesh_bounds[0]) / (self.mesh_bounds[1] - self.mesh_bounds[0]) * nx))
        i = int(np.floor((value - self.value_bounds[0]) / (self.value_bounds[1] - self.value_bounds[0]) * ny))
        if not (0 <= i < ny and 0 <= j < nx):
            return 0
        return int(self.labels[i, j])

    def filled(self) -> np.ndarray:
        """``labels`` with every curve pixel given the label of its nearest cell (for shading)."""
        from scipy import ndimage

        if self.count == 0:
            return self.labels.copy()
        _, (ii, jj) = ndimage.distance_transform_edt(self.labels == 0, return_indices=True)
        return self.labels[ii, jj]


def chart_cells(curves: Sequence[SpecialPointCurve], *, mesh_bounds: tuple[float, float],
                value_bounds: tuple[float, float], resolution: tuple[int, int] = (360, 240),
                bands: int = 1) -> ChartCells:
    """Cut the box ``mesh_bounds`` x ``value_bounds`` into the cells between ``curves``.

    Every curve (of any kind and period) is drawn on a raster of ``resolution`` = (nx, ny)
    pixels, segment by segment at half-pixel spacing (an 8-connected chain, which no
    4-connected path of free pixels crosses); the free pixels are labelled by 4-connected
    components.  A curve that ends inside the box (a failed or cut-off curve) does not
    separate the cells on its two sides.  With ``bands`` > 1 the box is also cut into that many
    equal bands of p, and a region between the curves into its parts in each band (so that a
    change of the motions inside it, at a curve the chart does not follow, is seen band by band).
    """
    from scipy import ndimage

    nx, ny = int(resolution[0]), int(resolution[1])
    if nx < 4 or ny < 4:
        raise ParameterError(f"resolution: expected two integers >= 4, got {resolution!r}")
    l0, l1 = (float(x) for x in mesh_bounds)
    p0, p1 = (float(x) for x in value_bounds)
    lo_l, hi_l, lo_p, hi_p = min(l0, l1), max(l0, l1), min(p0, p1), max(p0, p1)
    if hi_l <= lo_l or hi_p <= lo_p:
        raise ParameterError(f"chart_cells: empty box {mesh_bounds!r} x {value_bounds!r}")
    blocked = np.zeros((ny, nx), dtype=bool)
    for c in curves:
        x = (np.asarray(c.mesh_frequency, dtype=float) - lo_l) / (hi_l - lo_l) * nx
        y = (np.asarray(c.values, dtype=float) - lo_p) / (hi_p - lo_p) * ny
        if len(x) == 1:
            x, y = np.r_[x, x], np.r_[y, y]
        for a in range(len(x) - 1):
            k = int(np.ceil(2.0 * max(abs(x[a + 1] - x[a]), abs(y[a + 1] - y[a])))) + 1
            if not np.isfinite(k) or k > 100 * (nx + ny):
                continue
            f = np.linspace(0.0, 1.0, k + 1)
            xs, ys = x[a] + f * (x[a + 1] - x[a]), y[a] + f * (y[a + 1] - y[a])
            j = np.clip(np.floor(xs).astype(int), 0, nx - 1)
            i = np.clip(np.floor(ys).astype(int), 0, ny - 1)
            inside = (xs >= -0.5) & (xs <= nx + 0.5) & (ys >= -0.5) & (ys <= ny + 0.5)
            blocked[i[inside], j[inside]] = True
    between, _ = ndimage.label(~blocked)  # 4-connectivity
    nb = max(1, min(int(bands), ny))
    rows = tuple(int(round(b * ny / nb)) for b in range(nb))
    labels = np.zeros_like(between)
    offset = 0
    for a, b in zip(rows, rows[1:] + (ny,)):
        part, n = ndimage.label(~blocked[a:b])
        labels[a:b] = np.where(part > 0, part + offset, 0)
        offset += n
    lam = lo_l + (np.arange(nx) + 0.5) / nx * (hi_l - lo_l)
    val = lo_p + (np.arange(ny) + 0.5) / ny * (hi_p - lo_p)
    return ChartCells(labels=labels.astype(np.int32), mesh_frequency=lam, values=val, mesh_bounds=(lo_l, hi_l),
                      value_bounds=(lo_p, hi_p), between_curves=between.astype(np.int32), band_rows=rows)


def _probe_points(cells: ChartCells, *, min_pixels: int) -> dict[int, tuple[int, int]]:
    """One probe pixel (i, j) per cell of at least ``min_pixels`` pixels, far from its boundary.

    Probes are put on a few shared rows (the middle row of every band of ``cells``) so that one
    frequency response per row serves many cells: a cell takes the pixel of those rows farthest
    from its boundary, unless the cell is much wider elsewhere (less than half its largest
    distance, or under 1.5 pixels), in which case its own farthest pixel's row is added.
    """
    from scipy import ndimage

    lab = cells.labels
    ny, _ = lab.shape
    padded = np.pad(lab > 0, 1, constant_values=False)
    dist = ndimage.distance_transform_edt(padded)[1:-1, 1:-1]
    starts = list(cells.band_rows) or [0]
    rows = sorted({min(ny - 1, (a + b) // 2) for a, b in zip(starts, starts[1:] + [ny])})
    sizes = np.bincount(lab.ravel(), minlength=cells.count + 1)
    out: dict[int, tuple[int, int]] = {}
    extra_rows: list[int] = []
    for k in range(1, cells.count + 1):
        if sizes[k] < min_pixels:
            continue
        mask = lab == k
        dk = np.where(mask, dist, 0.0)
        i_best, j_best = np.unravel_index(int(np.argmax(dk)), dk.shape)
        top = float(dk[i_best, j_best])
        best = None
        for r in rows + extra_rows:
            j = int(np.argmax(dk[r]))
            if dk[r, j] > 0 and (best is None or dk[r, j] > dk[best[0], best[1]]):
                best = (r, j)
        if best is None or dk[best] < max(1.5, 0.5 * top):
            best = (int(i_best), int(j_best))
            extra_rows.append(int(i_best))
        out[k] = best
    return out


def _motion_key(orbit: PeriodicOrbit) -> np.ndarray:
    """What tells two periodic motions apart whatever their phase: mean and Eq. (14a) r.m.s. per coordinate."""
    c = np.asarray(orbit.coefficients, dtype=float)
    return np.concatenate([c[:, 0], fourier.rms_eq14(c)])


def _hb_motions(system: MechanicalSystem, branches, mesh_frequency: float) -> list[dict]:
    """The distinct periodic orbits of ``branches`` at ``mesh_frequency``, each solved there, with its stability.

    Each crossing of Lambda by a branch is solved at Lambda from the orbit interpolated between
    the two branch points around it and its multipliers computed (bulk method); a 2 eta-T orbit
    that collapses onto an eta-T one (odd harmonics < 1e-7 of the orbit) is that orbit.  Motions
    with the same period multiple and the same means and r.m.s. (to 1e-5 relative) are one.
    """
    from ..stability.floquet import FloquetSolver

    lam = float(mesh_frequency)
    found: list[dict] = []
    fns_cache: dict = {}
    for br in branches:
        f = np.asarray(br.mesh_frequency, dtype=float)
        for a in range(len(f) - 1):
            if (f[a] - lam) * (f[a + 1] - lam) > 0 or f[a] == f[a + 1]:
                continue
            t = (lam - f[a]) / (f[a + 1] - f[a])
            guess = (1 - t) * br.coefficients[a] + t * br.coefficients[a + 1]
            key = (br.period_multiple, br.harmonics)
            if key not in fns_cache:
                fns_cache[key] = (hb_functions(system, harmonics=br.harmonics, period_multiple=br.period_multiple),
                                  FloquetSolver(system, period_multiple=br.period_multiple, harmonics=br.harmonics))
            fns, solver = fns_cache[key]
            try:
                o = solve_orbit(system, lam, initial=guess, functions=fns)
            except (ConvergenceError, ParameterError):
                continue
            if not o.success:
                continue
            m = br.period_multiple
            coeffs = np.asarray(o.coefficients, dtype=float)
            if m > 1:
                order = np.r_[0, np.repeat(np.arange(1, coeffs.shape[1] // 2 + 1), 2)]  # [c0, a1, b1, a2, ...]
                odd = order % 2 == 1
                if np.linalg.norm(coeffs[:, odd]) <= 1e-7 * max(np.linalg.norm(coeffs), 1e-300):
                    continue  # the parent orbit, found at its own crossing
            mu = np.asarray(solver.compute(o.coefficients, o.mesh_frequency).multipliers)
            k = _motion_key(o)
            if any(g["period_multiple"] == m and np.linalg.norm(g["_key"] - k) <= 1e-5 * (1 + np.linalg.norm(k))
                   for g in found):
                continue
            found.append({"period_multiple": int(m), "kind": f"{m}T", "stable": bool(np.max(np.abs(mu)) < 1.0),
                          "max_multiplier": float(np.max(np.abs(mu))), "rms": fourier.rms_eq14(coeffs).tolist(),
                          "mean": coeffs[:, 0].tolist(), "_key": k, "_orbit": o})
    return found


def _ni_motions(system: MechanicalSystem, mesh_frequency: float, hb: list[dict], *, initial_states: int,
                transient: int, record: int, max_period: int, seed: int) -> list[dict]:
    """The attractors reached by fixed-step integration from the HB orbits and random states around them."""
    from ..ni.coexistence import coexisting_motions, random_initial_states

    N = system.n_dof
    starts = [np.asarray(g["_orbit"].state(0.0), dtype=float) for g in hb]
    if starts:
        S = np.array(starts)
        lo, hi = S.min(axis=0), S.max(axis=0)
        half = np.maximum(0.5 * (hi - lo), 0.5 * np.maximum(np.abs(S).max(axis=0), 1e-3))
        centre = 0.5 * (lo + hi)
    else:
        centre, half = np.zeros(2 * N), np.ones(2 * N)
    n_random = max(0, initial_states - len(starts))
    X = list(starts)
    if n_random:
        X.extend(random_initial_states(np.column_stack([centre - 1.5 * half, centre + 1.5 * half]), n_random,
                                       seed=seed))
    res = coexisting_motions(system, mesh_frequency, np.array(X), transient=transient, record=record,
                             max_period=max_period)
    out = []
    for m in res.motions:
        if m.kind == "diverged":
            out.append({"kind": "unbounded", "period_multiple": None, "stable": False, "basin_share": m.basin_share})
            continue
        periodic = m.period_multiple is not None
        out.append({"kind": f"{m.period_multiple}T" if periodic else m.kind, "period_multiple": m.period_multiple,
                    "stable": bool(periodic), "lyapunov": float(m.lyapunov), "rms": np.asarray(m.rms).tolist(),
                    "mean": np.asarray(m.mean).tolist(), "basin_share": float(m.basin_share)})
    return out


def _frequency_response_both_ways(system: MechanicalSystem, *, harmonics: int, period_multiple: int,
                                  mesh_bounds: tuple[float, float], switch: bool, max_period_multiple: int,
                                  max_points: int = 600) -> list:
    """The branches of :func:`frequency_response` from the low end up and, if it turns back, from the high end down."""
    from .analysis import frequency_response
    from .continuation import ContinuationOptions

    # a bounded number of points per branch: the 2T branch of a train that keeps contact is
    # vertical (linear equations) and would otherwise be followed to the default limit
    opts = replace(ContinuationOptions(), max_points=max_points)
    lo, hi = float(min(mesh_bounds)), float(max(mesh_bounds))
    branches = []
    for start, stop in ((lo, hi), (hi, lo)):
        with contextlib.redirect_stderr(io.StringIO()):
            fr = frequency_response(system, start=start, stop=stop, harmonics=harmonics,
                                    period_multiple=period_multiple, switch=switch,
                                    max_period_multiple=max_period_multiple, options=opts)
        branches.extend(fr.branches)
        main = fr.branches[0]
        if abs(main.mesh_frequency[-1] - stop) < 1e-9 and main.success:
            break
    return branches


#: How the stable motions of a region are counted (see :func:`motion_regions`).
MOTION_COUNT_METHODS = ("hb", "ni")


def motion_regions(curves: Sequence[SpecialPointCurve], source, parameter: str | None = None, *,
                   mesh_bounds: tuple[float, float], value_bounds: tuple[float, float],
                   overrides: Mapping[str, Any] | None = None, parameter_map: ParameterMap | None = None,
                   method: str = "hb", harmonics: int = 12, period_multiple: int = 1, bands: int = 4,
                   max_period_multiple: int = 2,
                   resolution: tuple[int, int] = (360, 240), min_area: float = 2e-3, initial_states: int = 12,
                   transient: int = 500, record: int = 64, max_period: int = 16, seed: int = 0, progress=None
                   ) -> tuple[list[dict], ChartCells]:
    """The cells between the curves of a chart, each probed for the number of its stable periodic motions.

    The box is cut into cells by every curve and into ``bands`` equal bands of p
    (:func:`chart_cells`); in each cell of at least ``min_area`` of the box one probe point is
    chosen far from its boundary, on the middle value of p of its band where it can (one value
    shared by the cells of a band, see :func:`_probe_points`).  At each value of p the branches of the
    eta-T frequency response with ``switch`` (the branches born at its period-doublings, up to
    ``max_period_multiple``), over ``mesh_bounds`` from both ends, are traced once, and at every probe
    on that value each crossing of its Lambda is solved and its multipliers computed:

    * ``method="hb"``: the motions counted are the stable orbits of those branches; an isola (a
      branch connected to none of them) or a motion of another period is not seen;
    * ``method="ni"``: the attractors reached by fixed-step integration
      (:func:`gear_casadi.ni.coexistence.coexisting_motions`) from the states of the HB orbits and
      ``initial_states`` in all, the others random around them (``transient``, ``record``
      periods, periods up to ``max_period`` told): every periodic attractor is a stable motion,
      isolas included; quasi-periodic and chaotic attractors (and motions of longer period) are
      listed too (``aperiodic``, ``chaotic``), and counted out.

    Returns ``(regions, cells)``: one dict per cell, ``cell`` (its label in ``cells``),
    ``between_curves`` (the label of the region between the curves it is part of), ``band``
    ([low, high] p of its band), ``area`` (its share of the box), ``probe`` ([Lambda, p], None for a cell too small to
    probe), ``stable_motions`` (the number of distinct stable periodic motions; None when not
    probed), ``motions`` (their kinds, e.g. ``["1T", "2T"]``), ``attractors`` (the motions and,
    ni, the quasi-periodic or chaotic attractors: ``"aperiodic"``, ``"chaotic"``), ``unstable``
    (the kinds of the unstable orbits of the branches there), ``details`` (per motion: kind, r.m.s.
    and mean per coordinate, largest multiplier or Lyapunov exponent and basin share), ``method``.
    """
    if method not in MOTION_COUNT_METHODS:
        raise ParameterError(f"method: expected one of {', '.join(MOTION_COUNT_METHODS)}, got {method!r}")
    if not curves:
        raise ParameterError("motion_regions: no curves")
    meter = as_meter(progress)
    pmap = parameter_map or ParameterMap(source, parameter or curves[0].parameter, overrides)
    cells = chart_cells(curves, mesh_bounds=mesh_bounds, value_bounds=value_bounds, resolution=resolution,
                        bands=bands)
    min_pixels = max(4, int(min_area * cells.labels.size))
    probes = _probe_points(cells, min_pixels=min_pixels)
    sizes = np.bincount(cells.labels.ravel(), minlength=cells.count + 1)
    by_row: dict[int, list[int]] = {}
    for k, (i, _) in probes.items():
        by_row.setdefault(i, []).append(k)
    results: dict[int, dict] = {}
    done = 0
    for i, ks in sorted(by_row.items()):
        value = float(cells.values[i])
        system = pmap.system(value)
        try:
            branches = _frequency_response_both_ways(system, harmonics=harmonics, period_multiple=period_multiple,
                                                     mesh_bounds=cells.mesh_bounds, switch=True,
                                                     max_period_multiple=max(max_period_multiple, period_multiple))
        except (ConvergenceError, ParameterError) as exc:
            for k in ks:
                results[k] = {"error": str(exc)}
            continue
        for k in sorted(ks, key=lambda k: probes[k][1]):
            lam = float(cells.mesh_frequency[probes[k][1]])
            hb = _hb_motions(system, branches, lam)
            if method == "hb":
                found = [g for g in hb if g["stable"]]
            else:
                found = _ni_motions(system, lam, hb, initial_states=initial_states, transient=transient,
                                    record=record, max_period=max_period, seed=seed)
            stable = sorted((g for g in found if g["stable"]), key=lambda g: (g["period_multiple"], g["rms"][0]))
            results[k] = {
                "probe": [lam, value], "stable_motions": len(stable), "motions": [g["kind"] for g in stable],
                "attractors": [g["kind"] for g in stable] + sorted(g["kind"] for g in found if not g["stable"]
                                                                   and g["kind"] != "unbounded"),
                "unstable": sorted(g["kind"] for g in hb if not g["stable"]),
                "details": [{kk: v for kk, v in g.items() if not kk.startswith("_")} for g in found]}
            done += 1
            meter.update(done / max(1, len(probes)), f"regions: {done} of {len(probes)} probed")
    regions = []
    starts = list(cells.band_rows) + [cells.labels.shape[0]]
    edges = np.linspace(cells.value_bounds[0], cells.value_bounds[1], cells.labels.shape[0] + 1)
    for k in range(1, cells.count + 1):
        ii, jj = np.nonzero(cells.labels == k)
        b = int(np.searchsorted(starts, ii[0], side="right") - 1)
        r = {"cell": k, "between_curves": int(cells.between_curves[ii[0], jj[0]]),
             "band": [float(edges[starts[b]]), float(edges[starts[b + 1]])],
             "area": float(sizes[k] / cells.labels.size), "method": method, "probe": None,
             "stable_motions": None, "motions": [], "attractors": [], "unstable": [], "details": []}
        r.update(results.get(k, {}))
        regions.append(r)
    return regions, cells


# ---------------------------------------------------------------------------
# Storage: each curve written as soon as it is finished (CSV + JSON, atomic)
# ---------------------------------------------------------------------------

CHART_FORMAT = "gear_casadi.chart/1"


def curve_record(curve: SpecialPointCurve) -> dict:
    """Everything of a curve as JSON-ready data (:func:`curve_from_record` reads it back)."""
    d = curve.to_dict(coefficients=True)
    d["codim2_points"] = [{**q.to_dict(curve.parameter), "coefficients": np.asarray(q.coefficients).tolist()}
                          for q in curve.codim2]
    if curve.multipliers is not None:
        m = np.asarray(curve.multipliers, dtype=complex)
        d["multipliers"] = [[[float(z.real), float(z.imag)] for z in row] for row in m]
    return d


def _complex_rows(x):
    return np.array([[complex(a, b) for a, b in row] for row in x], dtype=complex)


def curve_from_record(d: Mapping[str, Any]) -> SpecialPointCurve:
    """The :class:`SpecialPointCurve` of a :func:`curve_record` (ParameterError when it is incomplete)."""
    try:
        pts = []
        for q in d["codim2_points"]:
            mult = None if "multipliers" not in q else np.array([complex(a, b) for a, b in q["multipliers"]])
            pts.append(Codim2Point(type=q["type"], mesh_frequency=float(q["mesh_frequency"]),
                                   parameter=float(q["parameter"]), index=int(q["index"]),
                                   coefficients=np.array(q["coefficients"], dtype=float), multipliers=mult,
                                   check=q.get("check"), detail=dict(q.get("detail", {}))))
        return SpecialPointCurve(
            type=d["type"], parameter=d["parameter"], mesh_frequency=np.array(d["mesh_frequency"], dtype=float),
            values=np.array(d["values"], dtype=float), period_multiple=int(d["period_multiple"]),
            harmonics=int(d["harmonics"]), coefficients=np.array(d["coefficients"], dtype=float),
            multipliers=None if "multipliers" not in d else _complex_rows(d["multipliers"]),
            beta_T=None if "beta_T" not in d else np.array(d["beta_T"], dtype=float), codim2=tuple(pts),
            checks=tuple(d.get("checks", ())), criticality=tuple(d.get("criticality", ())),
            seed=(float(d["seed"]["mesh_frequency"]), float(d["seed"]["parameter"])), success=bool(d["success"]),
            message=str(d["message"]), end=str(d["end"]), elapsed=float(d.get("elapsed", 0.0)),
            gaps=tuple((int(i), float(h)) for i, h in d.get("gaps", ())),
            contact_loss=None if "contact_loss" not in d else np.array(d["contact_loss"], dtype=bool))
    except (KeyError, TypeError, ValueError) as exc:
        raise ParameterError(f"not a curve record: {exc}") from None


def _curve_csv(curve: SpecialPointCurve) -> bytes:
    import csv

    buf = io.StringIO()
    wr = csv.writer(buf, lineterminator="\n")
    head = ["point", "mesh_frequency", curve.parameter, "max_multiplier", "contact_loss"]
    if curve.beta_T is not None:
        head.append("beta_T")
    wr.writerow(head)
    mm = (np.max(np.abs(curve.multipliers), axis=1) if curve.multipliers is not None
          else np.full(len(curve), np.nan))
    loss = curve.contact_loss if curve.contact_loss is not None else np.zeros(len(curve), dtype=bool)
    for i in range(len(curve)):
        row = [i, repr(float(curve.mesh_frequency[i])), repr(float(curve.values[i])), repr(float(mm[i])),
               int(bool(loss[i]))]
        if curve.beta_T is not None:
            row.append(repr(float(curve.beta_T[i])))
        wr.writerow(row)
    return buf.getvalue().encode()


class ChartWriter:
    """Writes the curves of a chart to a directory, each as soon as it is finished.

    Curve k goes to ``curve_<k>.csv`` (Lambda, p, largest multiplier, contact, per point) and
    ``curve_<k>.json`` (:func:`curve_record`), then the manifest ``chart.json`` is rewritten
    with both files' sizes and SHA-256 -- every file atomically (:mod:`gear_casadi.storage`),
    and a Ctrl-C between a curve's files and the manifest is held until all are written.
    ``records`` may start from the good records of an earlier run (resume).
    """

    def __init__(self, directory, *, metadata: Mapping[str, Any] | None = None,
                 records: Mapping[int, dict] | None = None):
        from pathlib import Path

        self.directory = Path(directory)
        self.metadata = dict(metadata or {})
        self.records: dict[int, dict] = dict(records or {})

    @property
    def manifest(self):
        return self.directory / "chart.json"

    def _write_manifest(self, complete: bool) -> dict:
        from ..storage import jsonable, versions
        from ..storage import atomic_write_json

        meta = {"format": CHART_FORMAT, "complete": complete,
                "curves": [self.records[k] for k in sorted(self.records)], "versions": versions()}
        meta.update({k: v for k, v in self.metadata.items() if k not in ("format", "complete", "curves")})
        return atomic_write_json(self.manifest, jsonable(meta))

    def add(self, k: int, curve: SpecialPointCurve, extra: Mapping[str, Any] | None = None):
        from ..interrupt import deferred
        from ..storage import jsonable
        from ..storage import atomic_write_bytes, atomic_write_json

        csv_bytes = _curve_csv(curve)
        with deferred():
            self.directory.mkdir(parents=True, exist_ok=True)
            csv_path = self.directory / f"curve_{k}.csv"
            json_path = self.directory / f"curve_{k}.json"
            dc = atomic_write_bytes(csv_path, csv_bytes)
            dj = atomic_write_json(json_path, jsonable(curve_record(curve)), indent=None)
            rec = {"index": int(k), "type": curve.type, "period_multiple": curve.period_multiple,
                   "seed": {"mesh_frequency": curve.seed[0], "parameter": curve.seed[1]},
                   "csv": {"file": csv_path.name, **dc}, "json": {"file": json_path.name, **dj},
                   "points": len(curve), "end": curve.end, "success": curve.success}
            if extra:
                rec.update(extra)
            self.records[int(k)] = rec
            self._write_manifest(False)
        return csv_path

    def finish(self, **metadata) -> dict:
        self.directory.mkdir(parents=True, exist_ok=True)
        self.metadata.update(metadata)
        return self._write_manifest(True)


def load_chart(directory, *, report=None) -> tuple[dict | None, dict[int, SpecialPointCurve], dict[int, dict]]:
    """Read a chart directory: ``(manifest, {k: curve}, {k: record})`` of every curve whose files are intact.

    A curve whose CSV or JSON is missing or does not match the manifest's size and SHA-256 is
    left out (and reported through ``report(text)``, by default one warning line on stderr);
    a missing or unreadable manifest gives ``(None, {}, {})``.
    """
    import json
    from pathlib import Path

    from ..storage import file_digest, report_damage

    report = report or report_damage
    d = Path(directory)
    try:
        manifest = json.loads((d / "chart.json").read_text())
        if manifest.get("format") != CHART_FORMAT:
            raise ValueError(f"format {manifest.get('format')!r}")
    except (OSError, ValueError) as exc:
        if (d / "chart.json").exists():
            report(f"{d / 'chart.json'} is damaged ({exc}); starting afresh")
        return None, {}, {}
    curves, records = {}, {}
    for rec in manifest.get("curves", []):
        try:
            k = int(rec["index"])
            for part in ("csv", "json"):
                f = d / rec[part]["file"]
                dig = file_digest(f)
                if dig["sha256"] != rec[part]["sha256"] or dig["bytes"] != rec[part]["bytes"]:
                    raise ValueError(f"{f} has {dig['bytes']} bytes and another SHA-256 than the manifest says")
            curves[k] = curve_from_record(json.loads((d / rec["json"]["file"]).read_text()))
            records[k] = rec
        except (OSError, KeyError, TypeError, ValueError, ParameterError) as exc:
            report(f"curve {rec.get('index', '?')} in {d} is damaged ({exc}); it is computed again")
    return manifest, curves, records


def curve_crossings(curve: SpecialPointCurve, value: float, source, *, overrides: Mapping[str, Any] | None = None,
                    parameter_map: ParameterMap | None = None, tol: float = 1e-10) -> list[float]:
    """The mesh frequencies where ``curve`` crosses ``parameter = value``, each solved exactly.

    Every segment of the curve that crosses the value gives a start (linear interpolation of
    its two points); the augmented system is then solved with p fixed at ``value`` (Newton,
    exact Jacobian), so the result is a point of the curve, not of its polyline.  A crossing
    whose Newton fails is left out.
    """
    pmap = parameter_map or ParameterMap(source, curve.parameter, overrides)
    system = pmap.system(value)
    fns = hb_functions(system, harmonics=curve.harmonics, period_multiple=curve.period_multiple)
    test = _Test(curve.type, system, fns)
    lam, p = np.asarray(curve.mesh_frequency), np.asarray(curve.values)
    ps = float(np.ptp(p)) or 1.0
    aug = _Augmented(test, pmap, fns, ps, system.forcing_scale)
    out = []
    for i in range(1, len(curve)):
        if (p[i - 1] - value) * (p[i] - value) > 0 or p[i] == p[i - 1]:
            continue
        f = (value - p[i - 1]) / (p[i] - p[i - 1])
        u = (1 - f) * curve.coefficients[i - 1].ravel() + f * curve.coefficients[i].ravel()
        extra = np.zeros(test.n_extra)
        if curve.beta_T is not None:
            bt = (1 - f) * curve.beta_T[i - 1] + f * curve.beta_T[i]
            extra = np.array([bt * fns.fundamental(lam[i]) / (2 * np.pi)])
        y = np.concatenate([u, [(1 - f) * lam[i - 1] + f * lam[i], value / ps], extra])
        aug.init_borders(y)
        aug._dtheta = None
        row = np.zeros(aug.size)
        row[aug.n + 1] = 1.0
        y, ok, _, _, _ = aug.newton(y, row, value / ps, tol=tol, max_iter=20)
        if ok and not any(abs(y[aug.n] - x) < 1e-9 for x in out):
            out.append(float(y[aug.n]))
    return sorted(out)
