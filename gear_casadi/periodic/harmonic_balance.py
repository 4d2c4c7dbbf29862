"""Multi-term harmonic balance with the alternating frequency-time scheme.

Section 3 of the paper, Eqs. (7)-(13), generic in the number of degrees of
freedom.  An eta-T motion of a train whose excitation repeats every
``b = system.excitation_period`` mesh periods is written as a Fourier series
with fundamental ``omega = Lambda / (eta b)`` and R harmonics (Eq. 7; for
n = 1, harmonic r is the paper's order r/eta).  The residual is formed in the
time domain at Q samples (Eq. 11): p, p' and p'' are synthesised from the
coefficients, the model's acceleration ``a(p, p', t)`` -- dead zone and
stiffness-backlash product included, exactly, with no smoothing -- is evaluated
at every sample, and ``p'' - a`` is transformed back (Eq. 12).  This replaces
the index gymnastics of Eq. (10) and the Jacobian of Appendix A: both typeset
with index typos (``r/m`` for ``r/n``, stray i/j) that are not transcribed.

The Jacobian is exact: CasADi differentiates the model's acceleration at each
sample (automatic differentiation of the SX graph) and the chain rule through
the linear DFT maps is assembled in the MX graph, ``dS/dU = A (w^2 D^2 - da/dv w D
- da/dp) E`` block by block, each Galerkin matrix ``A diag(d) E`` gathered from
the discrete spectrum of d by product-to-sum identities (exact; O(RQ) instead
of O(R^2 Q)).  The derivative with respect to Lambda (or any entry of theta) is
one forward AD sweep.  Differentiating the whole mapped graph with
``casadi.jacobian`` gives the same matrix (checked to 1e-12 in the tests) but
costs about 10x more per evaluation at R = 12.

Samples: Q must exceed 2R for the DFT to invert; the dead zone makes g(p) a
non-band-limited signal, so Q is chosen well above that (default: the next
power of two of ``8 (R + K_max)``, at least 128) so that the aliasing of
g's high harmonics into the retained ones stays below the truncation error.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import fourier
from ..model.system import MechanicalSystem
from .._equality import ValueEquality
from ..errors import ParameterError
from ..interrupt import guard
from ..limits import check_excited, check_hb_memory, check_mesh_frequency, check_period_multiple

__all__ = [
    "HarmonicBalanceFunctions",
    "PeriodicOrbit",
    "default_samples",
    "hb_functions",
    "newton_solve",
    "solve_orbit",
]


def default_samples(harmonics: int, period_multiple: int = 1, stiffness_order: int = 1) -> int:
    """Default number Q of time samples per motion period."""
    need = 8 * (harmonics + stiffness_order * period_multiple)
    return int(max(128, 2 ** int(np.ceil(np.log2(need)))))


@dataclass(frozen=True)
class HarmonicBalanceFunctions:
    """The harmonic-balance system of one (system structure, R, eta, Q), frozen into Functions.

    * ``residual``: ``(coefficients[n], mesh_frequency, theta) -> (residual[n])``
    * ``jacobian``: same inputs ``-> (residual, jac_coefficients[n x n], jac_mesh_frequency[n])``
    * ``jacobian_theta``: same inputs plus ``direction[theta]`` -> directional derivative
      ``dS/dtheta . direction`` (continuation in a model parameter).

    ``n = N (2R + 1)``; coefficients are ordered coordinate by coordinate,
    each as ``[c0, a1, b1, ..., aR, bR]`` (see :mod:`gear_casadi.fourier`).
    """

    harmonics: int
    period_multiple: int
    samples: int
    n_dof: int
    excitation_period: int
    residual: ca.Function
    jacobian: ca.Function
    jacobian_theta: ca.Function

    @property
    def n_coefficients(self) -> int:
        return 2 * self.harmonics + 1

    @property
    def n_unknowns(self) -> int:
        return self.n_dof * self.n_coefficients

    def fundamental(self, mesh_frequency: float) -> float:
        """omega = Lambda / (eta b), the fundamental of the motion."""
        return mesh_frequency / (self.period_multiple * self.excitation_period)

    def evaluate(self, coefficients, mesh_frequency, theta):
        """numpy (residual, J_U, J_Lambda) at one point (fresh arrays)."""
        return self._evaluator(coefficients, mesh_frequency, theta)

    @functools.cached_property
    def _evaluator(self):
        return _BufferedJacobian(self.jacobian)

    @functools.cached_property
    def rootfinder(self) -> ca.Function:
        """``casadi.rootfinder('newton')`` on the residual, ``(x0, p = [Lambda; theta]) -> x``.

        The residual Function carries the exact Jacobian as its custom Jacobian,
        so CasADi's Newton uses the same matrix as :func:`newton_solve`.
        """
        n, n_theta = self.n_unknowns, self.jacobian.sparsity_in(2).numel()
        U = ca.MX.sym("coefficients", n)
        P = ca.MX.sym("p", 1 + n_theta)
        S = self.residual(U, P[0], P[1:])
        _, JU, _ = self.jacobian(U, P[0], P[1:])
        nominal = ca.MX.sym("nominal", n)
        jac = ca.Function("jac_hb_root", [U, P, nominal], [JU, ca.MX(n, 1 + n_theta)])
        fun = ca.Function("hb_root", [U, P], [S], {"custom_jacobian": jac, "jac_penalty": 0})
        return ca.rootfinder("hb_newton", "newton", fun,
                             {"abstol": 1e-13, "abstolStep": 1e-14, "max_iter": 30, "error_on_fail": False})


class _BufferedJacobian:
    """Evaluates the dense residual/Jacobian Function through preallocated buffers.

    ``Function.buffer()`` skips the DM conversions of a Python call (about a
    third of the cost per evaluation here); sparse outputs fall back to a call.
    """

    def __init__(self, fun: ca.Function):
        self.fun = fun
        self.dense = all(fun.sparsity_out(i).is_dense() for i in range(fun.n_out()))
        if self.dense:
            self.args = [np.zeros(fun.sparsity_in(i).numel()) for i in range(fun.n_in())]
            self.res = [np.zeros(fun.sparsity_out(i).shape, order="F") for i in range(fun.n_out())]
            self.buf, self.trigger = fun.buffer()
            for i, a in enumerate(self.args):
                self.buf.set_arg(i, memoryview(a))
            for i, r in enumerate(self.res):
                self.buf.set_res(i, memoryview(r.reshape(-1, order="F")))

    def __call__(self, *args):
        if not self.dense:
            out = self.fun(*args)
            return tuple(np.array(o) if o.shape[1] > 1 else np.array(o).ravel() for o in out)
        for a, v in zip(self.args, args):
            a[:] = np.ravel(v)
        self.trigger()
        return tuple(r.copy() if r.shape[1] > 1 else r[:, 0].copy() for r in self.res)


def hb_functions(
    system: MechanicalSystem, *, harmonics: int, period_multiple: int = 1, samples: int | None = None
) -> HarmonicBalanceFunctions:
    """Build (or fetch from cache) the harmonic-balance Functions for a system.

    Raises
    ------
    ParameterError
        If harmonics < 1, period_multiple not in [1, 64], samples <= 2*harmonics, or the
        system would need more memory than gear_casadi.limits.MAX_MEMORY_BYTES.
    """
    if not isinstance(harmonics, (int, np.integer)) or harmonics < 1:
        raise ParameterError(f"harmonics must be a positive integer, got {harmonics!r}")
    check_period_multiple(period_multiple)
    if samples is None:
        samples = default_samples(int(harmonics), int(period_multiple))
    if not isinstance(samples, (int, np.integer)) or samples <= 2 * harmonics:
        raise ParameterError(f"samples must be an integer > 2*harmonics = {2 * harmonics}, got {samples!r}")
    check_hb_memory(system.n_dof, int(harmonics), int(samples))
    return _build(system.acceleration, system.n_dof, system.layout.size, system.excitation_period,
                  int(harmonics), int(period_multiple), int(samples))


@functools.lru_cache(maxsize=64)
def _build(acceleration: ca.Function, N: int, n_theta: int, b: int, R: int, eta: int, Q: int):
    nc = 2 * R + 1
    n = N * nc
    U = ca.MX.sym("coefficients", n)
    lam = ca.MX.sym("mesh_frequency")
    theta = ca.MX.sym("theta", n_theta)
    C = ca.reshape(U, nc, N)  # column i holds coordinate i's coefficients

    E = fourier.synthesis_matrix(R, Q)  # Eq. (11)
    A = fourier.analysis_matrix(R, Q)  # Eq. (12)
    D = fourier.derivative_matrix(R, 1.0)
    ED, EDD = E @ D, E @ D @ D
    w = lam / (eta * b)  # fundamental of the eta-T motion
    P = ca.mtimes(E, C).T  # N x Q samples of p
    V = w * ca.mtimes(ED, C).T
    Acc = w**2 * ca.mtimes(EDD, C).T
    tq = (2 * np.pi * np.arange(Q) / Q)[None, :] / w  # t_q = q P / Q

    # Model acceleration and its exact per-sample derivatives in one mapped call.
    p1 = ca.SX.sym("p", N)
    v1 = ca.SX.sym("v", N)
    t1 = ca.SX.sym("t")
    l1 = ca.SX.sym("l")
    th1 = ca.SX.sym("theta", n_theta)
    a1 = acceleration(p1, v1, t1, l1, th1)
    local = ca.Function("hb_sample", [p1, v1, t1, l1, th1],
                        [a1, ca.vec(ca.jacobian(a1, p1)), ca.vec(ca.jacobian(a1, v1))])
    a, dadp, dadv = local.map(Q)(P, V, tq, lam, theta)

    S = ca.vec(ca.mtimes(Acc - a, A.T).T)  # residual coefficients, coordinate by coordinate
    # dS_i/dU_j = -A diag(da_i/dp_j) E - w A diag(da_i/dv_j) E D + delta_ij w^2 D^2, with
    # each Galerkin matrix A diag(d) E gathered from the 4R+1 discrete spectral sums of
    # d (fourier.galerkin_gather): exact, and O(R Q) instead of a dense O(R^2 Q) product.
    W = ca.DM(fourier.product_spectrum_matrix(R, Q))
    g_rows, g_cols, g_vals, g_shape = fourier.galerkin_gather(R)
    G_dense = np.zeros(g_shape)
    np.add.at(G_dense, (g_rows, g_cols), g_vals)
    G = ca.sparsify(ca.DM(G_dense))
    Dsp = ca.sparsify(ca.DM(D))
    spec_p = ca.mtimes(W, dadp.T)  # (4R+1) x N^2, one column per (i, j)
    spec_v = ca.mtimes(W, dadv.T)
    gal_p = ca.mtimes(G, spec_p)  # vec of each Galerkin matrix, column by column
    gal_v = ca.mtimes(G, spec_v)
    rows = []
    for i in range(N):
        row = []
        for j in range(N):
            k = j * N + i  # vec() is column-major: entry (i, j) of the N x N Jacobian
            Mp = ca.reshape(gal_p[:, k], nc, nc)
            Mv = ca.reshape(gal_v[:, k], nc, nc)
            blk = -Mp - w * ca.mtimes(Mv, Dsp)
            if i == j:
                blk = blk + w**2 * ca.DM(D @ D)
            row.append(blk)
        rows.append(ca.horzcat(*row))
    JU = ca.vertcat(*rows)
    JL = ca.jtimes(S, lam, ca.DM.ones(1))
    direction = ca.MX.sym("direction", n_theta)
    JT = ca.jtimes(S, theta, direction)

    names_in = ["coefficients", "mesh_frequency", "theta"]
    residual = ca.Function("hb_residual", [U, lam, theta], [S], names_in, ["residual"])
    jacobian = ca.Function("hb_jacobian", [U, lam, theta], [S, JU, JL], names_in,
                           ["residual", "jac_coefficients", "jac_mesh_frequency"])
    jacobian_theta = ca.Function("hb_jacobian_theta", [U, lam, theta, direction], [JT],
                                 names_in + ["direction"], ["jac_theta_direction"])
    return HarmonicBalanceFunctions(R, eta, Q, N, b, residual, jacobian, jacobian_theta)


# ---------------------------------------------------------------------------
# One orbit
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class PeriodicOrbit(ValueEquality):
    """A harmonic-balance solution at one mesh frequency.

    ``coefficients`` is ``(N, 2R+1)``; ``rms`` is Eq. (14a) (mean excluded,
    sqrt(2) times the statistical r.m.s.); ``amplitudes[i, r-1]`` is
    ``A_{r/eta}`` of coordinate i (Eq. 14b) for n = 1.
    """

    mesh_frequency: float
    period_multiple: int
    excitation_period: int
    coefficients: np.ndarray
    residual_norm: float
    iterations: int
    success: bool
    message: str
    samples: int = 0

    @property
    def harmonics(self) -> int:
        return (self.coefficients.shape[1] - 1) // 2

    @property
    def fundamental(self) -> float:
        return self.mesh_frequency / (self.period_multiple * self.excitation_period)

    @property
    def period(self) -> float:
        return 2 * np.pi / self.fundamental

    @property
    def mean(self) -> np.ndarray:
        return self.coefficients[:, 0].copy()

    @property
    def amplitudes(self) -> np.ndarray:
        return fourier.harmonic_amplitudes(self.coefficients)

    @property
    def rms(self) -> np.ndarray:
        return fourier.rms_eq14(self.coefficients)

    def state(self, t=0.0) -> np.ndarray:
        """State [p; p'] at time t (a (2N,) vector, or (2N, len(t)))."""
        p = fourier.evaluate(self.coefficients, t, self.fundamental)
        v = fourier.evaluate(self.coefficients, t, self.fundamental, derivative=1)
        return np.concatenate([p, v], axis=0)


def residual_norm(residual: np.ndarray, scale: float) -> float:
    """The scaled norm used for every convergence test: RMS of the residual coefficients / scale."""
    return float(np.sqrt(np.mean(np.square(residual))) / scale)


def newton_solve(
    fun,
    y0: np.ndarray,
    *,
    tol: float,
    max_iter: int = 25,
    step_tol: float = 1e-13,
):
    """Newton iteration ``y <- y - J(y)^-1 F(y)`` (Eq. 13) with a residual-norm test.

    ``fun(y) -> (F, J, norm)``.  Returns ``(y, norm, iterations, converged, J)``
    with J the Jacobian evaluated at the returned y.
    Converged means ``norm <= tol``; a step that increases the norm by more than
    a factor 1e3 or produces non-finite numbers stops the iteration.
    """
    y = np.array(y0, dtype=float)
    F, J, nrm = fun(y)
    it = 0
    while nrm > tol and it < max_iter:
        try:
            dy = np.linalg.solve(J, F)
        except np.linalg.LinAlgError:
            return y, nrm, it, False, J
        if not np.all(np.isfinite(dy)):
            return y, nrm, it, False, J
        y = y - dy
        it += 1
        F, J, nrm_new = fun(y)
        if not np.isfinite(nrm_new) or nrm_new > 1e3 * max(nrm, tol):
            return y, nrm_new, it, False, J
        nrm = nrm_new
        if np.max(np.abs(dy)) < step_tol * (1 + np.max(np.abs(y))) and nrm > tol:
            break
    return y, nrm, it, bool(nrm <= tol), J


def initial_coefficients(system: MechanicalSystem, harmonics: int) -> np.ndarray:
    """A start for Newton: the static configuration, no alternating part."""
    c = np.zeros((system.n_dof, 2 * harmonics + 1))
    c[:, 0] = system.static_guess
    return c


def embed_coefficients(coefficients: np.ndarray, harmonics: int, factor: int = 1) -> np.ndarray:
    """Re-express a series in a fundamental ``factor`` times lower, with ``harmonics`` terms.

    Harmonic r of the old series becomes harmonic ``factor * r``; terms beyond
    the new R are dropped, missing ones are zero.  ``factor = 2`` turns an
    eta-T orbit into its 2 eta-T representation (branch switching).
    """
    c = np.asarray(coefficients, dtype=float)
    out = np.zeros((c.shape[0], 2 * harmonics + 1))
    out[:, 0] = c[:, 0]
    R_old = (c.shape[1] - 1) // 2
    for r in range(1, R_old + 1):
        k = factor * r
        if k > harmonics:
            break
        out[:, 2 * k - 1] = c[:, 2 * r - 1]
        out[:, 2 * k] = c[:, 2 * r]
    return out


def solve_orbit(
    system: MechanicalSystem,
    mesh_frequency: float,
    *,
    harmonics: int = 12,
    period_multiple: int = 1,
    samples: int | None = None,
    initial=None,
    theta=None,
    tol: float = 1e-10,
    max_iter: int = 30,
    functions: HarmonicBalanceFunctions | None = None,
    newton: str = "numpy",
) -> PeriodicOrbit:
    """Solve the harmonic-balance equations (Eq. 9) at one mesh frequency by Newton.

    Parameters
    ----------
    initial : (N, 2R'+1) array or PeriodicOrbit, optional
        Starting coefficients (re-sized to ``harmonics``); default: the static
        configuration.
    tol : float
        Convergence threshold on the scaled residual norm (RMS of the residual
        coefficients divided by ``system.forcing_scale``).
    functions : HarmonicBalanceFunctions, optional
        Pre-built (e.g. compiled) functions; default :func:`hb_functions`.
    newton : "numpy" or "rootfinder"
        Newton iterations in numpy on the CasADi residual and Jacobian (default),
        or ``casadi.rootfinder('newton')`` on the same graph.  Both use the same
        exact Jacobian and reach the same point; the rootfinder measured about
        10x slower per solve on this system (its sparse linear algebra and call
        overhead dominate at these sizes), so continuation uses the former.

    Returns
    -------
    PeriodicOrbit
        ``success`` is False (and the coefficients are the last iterate) when
        the norm did not reach ``tol``.
    """
    mesh_frequency = check_mesh_frequency(mesh_frequency)
    check_excited(system)
    fns = functions or hb_functions(system, harmonics=harmonics, period_multiple=period_multiple, samples=samples)
    th = system.theta if theta is None else np.asarray(theta, dtype=float)
    if initial is None:
        c0 = initial_coefficients(system, fns.harmonics)
    else:
        c_init = initial.coefficients if isinstance(initial, PeriodicOrbit) else np.asarray(initial, dtype=float)
        if c_init.ndim != 2 or c_init.shape[0] != system.n_dof or c_init.shape[1] % 2 != 1:
            raise ParameterError(
                f"initial must be an (N, 2R+1) coefficient array with N = {system.n_dof}, got shape {c_init.shape}")
        c0 = embed_coefficients(c_init, fns.harmonics)
    scale = system.forcing_scale

    def fun(u):
        r, ju, _ = fns.evaluate(u, mesh_frequency, th)
        return r, ju, residual_norm(r, scale)

    if newton == "rootfinder":
        rf = fns.rootfinder
        with guard():  # a Ctrl-C inside the rootfinder stays an interruption
            u = np.array(rf(c0.ravel(), np.concatenate([[mesh_frequency], th]))).ravel()
        stats = rf.stats()
        r, _, _ = fns.evaluate(u, mesh_frequency, th)
        nrm, it = residual_norm(r, scale), int(stats.get("iter_count", 0))
        ok = bool(np.all(np.isfinite(u)) and nrm <= tol)
    elif newton == "numpy":
        u, nrm, it, ok, _ = newton_solve(fun, c0.ravel(), tol=tol, max_iter=max_iter)
    else:
        raise ParameterError(f"newton must be 'numpy' or 'rootfinder', got {newton!r}")
    msg = "converged" if ok else f"Newton did not reach the tolerance {tol:g} (residual {nrm:.3g} after {it} iterations)"
    return PeriodicOrbit(
        mesh_frequency=float(mesh_frequency), period_multiple=fns.period_multiple,
        excitation_period=fns.excitation_period, coefficients=u.reshape(system.n_dof, -1),
        residual_norm=nrm, iterations=it, success=ok, message=msg, samples=fns.samples,
    )
