"""The test functions of special points: the matrices singular at a fold, period-doubling or Neimark-Sacker point.

The fold matrix (the harmonic-balance Jacobian, :func:`resolved_jacobian` with the contact
resolved in each sample cell), the odd block of the 2 eta-T Jacobian (period-doubling) and the
real form of the Hill matrix ``J(i beta)`` (Neimark-Sacker), each with the exact CasADi
derivatives of ``w^T M v`` (:class:`CriticalMatrix`), and the null vectors that border them.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ... import fourier
from ...errors import ParameterError
from ...fourier import odd_indices
from ...model.system import MechanicalSystem
from ..harmonic_balance import HarmonicBalanceFunctions, hb_functions
from ..collocation import galerkin_dm
from .curve import CURVE_KINDS

__all__ = ["CriticalMatrix", "null_vectors", "resolved_jacobian"]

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


class CriticalMatrix:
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


def null_vectors(M: np.ndarray, width: int):
    """Right and left (near-)null vectors of M: columns (m x width); complex structure for width 2."""
    Uv, s, Vt = np.linalg.svd(M)
    if width == 1:
        return Vt[-1][:, None], Uv[:, -1][:, None]
    # the real form of a complex matrix has its singular values in pairs; the pair's
    # subspace holds x and its multiplication by i, i.e. [x_re; x_im] and [-x_im; x_re]
    return _complex_border(Vt[-1]), _complex_border(Uv[:, -1])
