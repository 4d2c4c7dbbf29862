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

The solvers evaluate the same mathematics through :meth:`HarmonicBalanceFunctions.evaluate`
(``_AFTEvaluator``): only the model at the Q samples runs in CasADi (one call of
``sample_function``: compiled C or the virtual machine), the linear maps around it --
synthesis, analysis, the spectral sums and the gathers of the Galerkin blocks -- are BLAS
products and precomputed index arrays in numpy, written straight into a preallocated bordered
matrix (:meth:`HarmonicBalanceFunctions.bordered`).  dS/dLambda comes from the per-sample
derivative at fixed phase (one forward sweep), and entries of da/dp, da/dv that do not vary
over the orbit (linear springs and dampers) give ``d I`` and ``d D`` directly.  The MX
Functions stay the reference (the tests compare both to 1e-13) and serve every other caller;
at R = 12 an evaluation costs about 0.4x the generated C of the MX graph (compiled) and 0.25x
its virtual-machine run.  In the virtual machine the maps run as a closure over the evaluator's
buffers (:meth:`_AFTEvaluator._numpy_into`; the residual and dS/dLambda written by their products
straight into the bordered system): about 55 us an evaluation at R = 12, 31 us of which the
model at the 128 samples.  With compiled functions
(:func:`~gear_casadi.periodic.compiled.compiled_hb_functions`) the same plan runs as one C
kernel around the generated model (``compiled.BORDERED_SOURCE``: the products as vectorised
loops, the Galerkin gathers by one block pattern): 15-18 us instead of 35-45 us at R = 12, and
the continuation's whole Newton corrector (:meth:`_AFTEvaluator.correct`: evaluations, LAPACK
solves through scipy's exported dgesv, the tests of ``continuation._Problem.correct``) is one
call of the same library.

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

from .. import fourier
from ..model.system import MechanicalSystem
from .._equality import ValueEquality
from ..errors import ParameterError
from ..interrupt import guard
from ..limits import (check_excited, check_hb_memory, check_mesh_frequency, check_period_multiple,
                      resolve_harmonics)

__all__ = [
    "HarmonicBalanceFunctions",
    "PeriodicOrbit",
    "default_samples",
    "hb_functions",
    "newton_solve",
    "solve_orbit",
]


#: The exported name of the C kernel of :meth:`HarmonicBalanceFunctions.evaluate` in a compiled
#: library (its source: ``gear_casadi.periodic.compiled.BORDERED_SOURCE``).
BORDERED_SYMBOL = "gear_casadi_hb_bordered"
#: The exported name of the Newton corrector on the bordered system in the same library.
CORRECTOR_SYMBOL = "gear_casadi_hb_correct"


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
    #: the model at every sample, ``(X[N x 3Q], mesh_frequency, theta) -> (Z, U)`` (see
    #: :func:`_sample_function`); :meth:`evaluate` does the linear maps around it in numpy
    sample_function: ca.Function | None = None
    sample_layout: tuple = ()
    #: True for :func:`~gear_casadi.periodic.compiled.compiled_hb_functions` (solvers built
    #: alongside, e.g. the Floquet multipliers of the continuation, then compile theirs too)
    compiled: bool = False
    #: the shared library whose C kernel does the whole :meth:`evaluate` (synthesis, the model at
    #: the samples, analysis and Galerkin gathers) in one call (compiled functions only)
    native_library: str | None = None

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
        if self.sample_function is not None:
            return _AFTEvaluator(self)
        return _BufferedJacobian(self.jacobian)

    def bordered(self):
        """An evaluator that writes [J_U, J_Lambda] into a preallocated bordered matrix.

        ``ev = fns.bordered(); r = ev.into(u, Lambda, theta)`` fills ``ev.matrix[:n, :n]``
        with J_U and ``ev.matrix[:n, n]`` with J_Lambda (row n is the caller's) and
        returns the residual (a view of ``ev.rhs[:n]``).  Each call of ``bordered()`` has
        its own buffers; values are those of :meth:`evaluate`.
        """
        if self.sample_function is not None:
            return _AFTEvaluator(self)
        return _BorderedFallback(self)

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


class _BorderedFallback:
    """:meth:`HarmonicBalanceFunctions.bordered` through the CasADi Jacobian Function."""

    def __init__(self, fns: HarmonicBalanceFunctions):
        n = fns.n_unknowns
        self.n = n
        self.fns = fns
        self.matrix = np.zeros((n + 1, n + 1), order="F")
        self.rhs = np.zeros(n + 1)

    def into(self, coefficients, mesh_frequency, theta):
        r, ju, jl = self.fns._evaluator(coefficients, mesh_frequency, theta)
        n = self.n
        self.matrix[:n, :n] = ju
        self.matrix[:n, n] = jl
        self.rhs[:n] = r
        return self.rhs[:n]


_LAPACK: list = []


def _lapack_pointers():
    """(dgesv, ddot) addresses of scipy's LAPACK and BLAS (the routines of the numpy path), or None."""
    if not _LAPACK:
        try:
            import ctypes

            import scipy.linalg.cython_blas as blas
            import scipy.linalg.cython_lapack as lapack

            get_name = ctypes.pythonapi.PyCapsule_GetName
            get_name.restype, get_name.argtypes = ctypes.c_char_p, [ctypes.py_object]
            get_pointer = ctypes.pythonapi.PyCapsule_GetPointer
            get_pointer.restype, get_pointer.argtypes = ctypes.c_void_p, [ctypes.py_object, ctypes.c_char_p]
            pointers = []
            for module, name in ((lapack, "dgesv"), (blas, "ddot")):
                capsule = module.__pyx_capi__[name]
                pointers.append(get_pointer(capsule, get_name(capsule)))
            _LAPACK.append(tuple(pointers) if all(pointers) else None)
        except (ImportError, AttributeError, KeyError, ValueError):  # scipy is optional
            _LAPACK.append(None)
    return _LAPACK[0]


class _AFTEvaluator:
    """Residual and exact Jacobian of the harmonic-balance equations, linear maps in numpy.

    The same mathematics as the MX graph of :func:`_build` (whose Functions stay the
    reference; the tests check one against the other to 1e-12): p, p', p'' synthesised at
    the Q samples (one matrix product), the model and its derivatives at every sample in
    one call of ``sample_function`` (compiled C, or CasADi's virtual machine), then

    * residual and dS/dLambda: one product with the analysis matrix A^T;
    * dS/dU: each Galerkin matrix ``A diag(d) E`` gathered from the 4R+1 discrete spectral
      sums of d (:func:`fourier.galerkin_gather`: two terms per entry), the sums from one
      product with the spectrum matrix; entries of da/dp, da/dv that do not vary over the
      orbit (linear springs and dampers) give ``d I`` and ``d D`` directly.

    Dense products go to BLAS and every gather is a precomputed index array: an evaluation
    costs a fraction of the generated C of the MX graph at these sizes.  ``into`` writes
    [J_U, J_Lambda] into ``matrix`` ((n+1) x (n+1), column-major; row n is the caller's) and the
    residual into ``rhs[:n]``.
    """

    # the buffers of one evaluator; everything else is a read-only plan shared per Functions
    _OWN = ("X", "XT", "lam", "theta", "Z", "U", "buf", "trigger", "params", "matrix", "rhs", "_flat", "_blocks")

    def __init__(self, fns: HarmonicBalanceFunctions):
        plan = fns.__dict__.get("_aft_plan")
        if plan is None:
            self._plan(fns)
            # cached on the (frozen) Functions object, as functools.cached_property does
            fns.__dict__["_aft_plan"] = {k: v for k, v in self.__dict__.items() if k not in self._OWN}
        else:
            self.__dict__.update(plan)
        self._buffers(fns)
        self.into = self._numpy_into()
        if fns.native_library is not None:
            self._native_setup(fns)

    def _buffers(self, fns: HarmonicBalanceFunctions) -> None:
        N, nc, n, Q = self.N, self.nc, self.n, fns.samples
        fn = self.fn
        # CasADi buffers: X (N x 3Q, column-major) is a (3Q, N) C array, Z ((2N+m) x Q) a (Q, 2N+m) one
        self.X = np.zeros((3 * Q, N))
        self.XT = self.X.T
        self.lam = np.zeros(1)
        self.theta = np.zeros(max(1, fn.nnz_in(2)))
        self.Z = np.zeros((Q, 2 * N + self.m))
        self.U = np.zeros(max(1, self.n_uniform))
        self.buf, self.trigger = fn.buffer()
        for i, arr in enumerate((self.X, self.lam, self.theta)):
            if fn.nnz_in(i):
                self.buf.set_arg(i, memoryview(arr))
        self.buf.set_res(0, memoryview(self.Z.reshape(-1)))
        if fn.nnz_out(1):
            self.buf.set_res(1, memoryview(self.U))
        self.params = np.zeros(1 + self.n_uniform)
        self.matrix = np.zeros((n + 1, n + 1), order="F")  # column-major: LAPACK takes it as is
        self.rhs = np.zeros(n + 1)
        self._flat = self.matrix.reshape(-1, order="F")
        if not np.shares_memory(self._flat, self.matrix):
            raise AssertionError("the bordered matrix must be one column-major block")
        it, stride = self.matrix.itemsize, n + 1
        self._blocks = np.lib.stride_tricks.as_strided(  # J_U by blocks: [i, :, j, :] is block (i, j)
            self.matrix, shape=(N, nc, N, nc), strides=(nc * it, it, nc * stride * it, stride * it))

    def _plan(self, fns: HarmonicBalanceFunctions) -> None:
        """Index arrays and constant matrices of the evaluation (read-only, shared)."""
        N, R, Q = fns.n_dof, fns.harmonics, fns.samples
        nc = 2 * R + 1
        n = N * nc
        ns = 4 * R + 1  # spectral sums C_0..C_2R, S_1..S_2R
        self.N, self.nc, self.n = N, nc, n
        self.eta_b = float(fns.period_multiple * fns.excitation_period)
        lay = dict(fns.sample_layout)
        var, uni = lay["varying"], lay["uniform"]
        fn = fns.sample_function
        if not fn.is_a("External"):
            fn = _expanded_samples(fn)  # the virtual machine runs one flat SX algorithm fastest
        self.fn = fn
        E = fourier.synthesis_matrix(R, Q)
        D = fourier.derivative_matrix(R, 1.0)
        syn = np.empty((Q, 3, nc))
        syn[:, 0], syn[:, 1], syn[:, 2] = E, E @ D, E @ D @ D
        # column 3q + k of X^T = C syn^T: derivative k at sample q (X's column order)
        self.synT = np.ascontiguousarray(syn.reshape(3 * Q, nc).T)
        self.AT = np.ascontiguousarray(fourier.analysis_matrix(R, Q).T)
        self.n_uniform = len(uni)

        # Galerkin gather: entry (r, s) of A diag(d) E = c1 spec[i1] + c2 spec[i2] (row-major k = r nc + s)
        rows, cols, vals, _ = fourier.galerkin_gather(R)
        i1, i2 = np.zeros(nc * nc, int), np.zeros(nc * nc, int)
        c1, c2 = np.zeros(nc * nc), np.zeros(nc * nc)
        count = np.zeros(nc * nc, int)
        for pos, c, v in zip(rows, cols, vals):
            col, row = divmod(int(pos), nc)
            k = row * nc + col
            if count[k] == 0:
                i1[k], c1[k] = c, v
            else:
                if count[k] != 1:
                    raise AssertionError("a Galerkin entry with more than two spectral terms")
                i2[k], c2[k] = c, v
            count[k] += 1
        # (Gal D)[r, s] = dfac(s) Gal[r, partner(s)]  (D[2q-1, 2q] = q, D[2q, 2q-1] = -q)
        partner, dfac = np.zeros(nc, int), np.zeros(nc)
        for q in range(1, R + 1):
            partner[2 * q], dfac[2 * q] = 2 * q - 1, q
            partner[2 * q - 1], dfac[2 * q - 1] = 2 * q, -q
        rr, ss = np.divmod(np.arange(nc * nc), nc)
        kv = rr * nc + partner[ss]
        stride = n + 1

        def at(row, col):  # flat position of entry (row, col) of the column-major ``matrix``
            return col * stride + row

        blk = at(rr, ss)  # block (0, 0)
        self.m = len(var)
        p_rows = [k for k, e in enumerate(var) if e[0] == "p"]
        v_rows = [k for k, e in enumerate(var) if e[0] == "v"]
        self.p_rows, self.v_rows = np.array(p_rows, int), np.array(v_rows, int)
        # da/dp entries: the block is -Gal(d).  Every coefficient is +-1 or +-2 (a single term
        # 2 C_k or 2 S_k), so the spectrum matrix is laid out as [W^T, -W^T, 0]: one product
        # gives both signs, and an entry is the sum of two plain takes (+-2: the same one twice).
        Wt = fourier.product_spectrum_matrix(R, Q).T
        width = 2 * ns + 1
        self.WT_ext = np.ascontiguousarray(np.hstack([Wt, -Wt, np.zeros((Q, 1))]))

        def column(c, g):  # the column holding -c * spec[g] for c = +-1
            return (0 if -c > 0 else ns) + g

        col1, col2 = np.empty(nc * nc, int), np.empty(nc * nc, int)
        for k in range(nc * nc):
            if c2[k] != 0.0:
                if abs(c1[k]) != 1.0 or abs(c2[k]) != 1.0:
                    raise AssertionError("unexpected Galerkin coefficients")
                col1[k], col2[k] = column(c1[k], i1[k]), column(c2[k], i2[k])
            elif abs(c1[k]) == 2.0:
                col1[k] = col2[k] = column(c1[k] / 2.0, i1[k])
            elif abs(c1[k]) == 1.0:
                col1[k], col2[k] = column(c1[k], i1[k]), width - 1
            elif c1[k] == 0.0:
                col1[k] = col2[k] = width - 1
            else:
                raise AssertionError("unexpected Galerkin coefficients")
        self.take_p1 = np.concatenate([a * width + col1 for a in range(len(p_rows))]) if p_rows else None
        self.take_p2 = np.concatenate([a * width + col2 for a in range(len(p_rows))]) if p_rows else None
        self.pos_p = (np.concatenate([at(var[k][1] * nc, var[k][2] * nc) + blk for k in p_rows])
                      if p_rows else None)
        # da/dv entries: the block is -w Gal(d) D: plain spectrum, coefficients c dfac
        self.WT = np.ascontiguousarray(Wt)
        if v_rows:
            self.take_v1 = np.concatenate([a * ns + i1[kv] for a in range(len(v_rows))])
            self.take_v2 = np.concatenate([a * ns + i2[kv] for a in range(len(v_rows))])
            self.coef_v1 = np.tile(-c1[kv] * dfac[ss], len(v_rows))
            self.coef_v2 = np.tile(-c2[kv] * dfac[ss], len(v_rows))
            self.pos_v = np.concatenate([at(var[k][1] * nc, var[k][2] * nc) + blk for k in v_rows])
        # every block written by the da/dp gathers (no zeroing needed): the usual case
        self.full_cover = bool(p_rows) and len(np.unique(self.pos_p)) == n * n

        # entries that do not depend on U: w^2 D^2 on the diagonal blocks, -d I, -w d D
        terms: dict[int, dict[int, float]] = {}

        def add(pos, par, coef):
            entry = terms.setdefault(int(pos), {})
            entry[par] = entry.get(par, 0.0) + coef

        DD = D @ D
        for i in range(N):
            for r in range(nc):
                if DD[r, r] != 0.0:
                    add(at(i * nc + r, i * nc + r), 0, DD[r, r])
        for u, (kind, i, j) in enumerate(uni):
            for r in range(nc):
                if kind == "p":
                    add(at(i * nc + r, j * nc + r), 1 + u, -1.0)
                else:
                    for s_ in range(nc):
                        if D[r, s_] != 0.0:
                            add(at(i * nc + r, j * nc + s_), 1 + u, -D[r, s_])
        self.uni_w = 1 + np.array([u for u, e in enumerate(uni) if e[0] == "v"], dtype=int)
        self.flat_pos = np.array(sorted(terms), dtype=int)
        self.flat_L = np.zeros((len(self.flat_pos), 1 + len(uni)))
        for a, pos in enumerate(self.flat_pos):
            for par, coef in terms[int(pos)].items():
                self.flat_L[a, par] = coef

    def _native_setup(self, fns: HarmonicBalanceFunctions) -> None:
        """Bind ``into`` to the C kernel of ``fns.native_library`` (same plan, same buffers).

        The kernel (``gear_casadi.periodic.compiled.BORDERED_SOURCE``) runs the linear maps of
        ``into`` as loops around the generated sample function, in one call.  It takes
        four arrays, in the order of its enums: sizes, addresses of the float arrays, of the
        (int64) index arrays and of the (int32) block patterns.
        """
        import ctypes

        from ..native import c_function

        # kernel(sizes, reals, indices, patterns, Lambda, eta b) -> 0, nonzero when the sample function failed
        kernel = c_function(fns.native_library, BORDERED_SYMBOL, ctypes.c_int,
                            [ctypes.c_void_p] * 4 + [ctypes.c_double] * 2)
        N, nc, n, Q = self.N, self.nc, self.n, fns.samples
        ns = 4 * fns.harmonics + 1
        fn = self.fn
        n_p, n_v = len(self.p_rows), len(self.v_rows)
        keep = []  # every array whose address the kernel holds

        def real(a):
            a = np.ascontiguousarray(a, dtype=float)
            if a.size == 0:
                a = np.zeros(1)
            keep.append(a)
            return a.ctypes.data

        def index(a):
            a = np.ascontiguousarray(np.asarray(a if a is not None else [], dtype=np.int64).reshape(-1))
            if a.size == 0:
                a = np.zeros(1, np.int64)
            keep.append(a)
            return a.ctypes.data

        # the gathers of every Galerkin block follow one pattern (built so in _plan): entry k of
        # block a is flat[origin_a + offset[k]] = sums_a[col1[k]] + sums_a[col2[k]]; ordered
        # column-major, the writes are contiguous
        nb = nc * nc
        stride = n + 1
        rr, ss = np.divmod(np.arange(nb), nc)
        offset = ss * stride + rr
        order = np.argsort(offset, kind="stable")
        width = 2 * ns + 1

        def pattern(take, pos, rows, row_width, *coefs):
            if not rows:
                return None, None, [None] * len(coefs)
            take, pos = np.asarray(take).reshape(rows, nb), np.asarray(pos).reshape(rows, nb)
            cols = take[0].copy()
            origins = pos[:, 0] - offset[0]
            if (np.any(take != cols + row_width * np.arange(rows)[:, None])
                    or np.any(pos != origins[:, None] + offset)):
                raise AssertionError("the Galerkin gathers do not share one pattern")
            return cols[order], origins, [np.asarray(c).reshape(rows, nb)[0][order] for c in coefs]

        col1, origin_p, _ = pattern(self.take_p1, self.pos_p, n_p, width)
        col2, _, _ = pattern(self.take_p2, self.pos_p, n_p, width)
        if n_v:
            v_col1, origin_v, (coef_v1, coef_v2) = pattern(self.take_v1, self.pos_v, n_v, ns,
                                                          self.coef_v1, self.coef_v2)
            v_col2, _, _ = pattern(self.take_v2, self.pos_v, n_v, ns)
        else:
            v_col1 = v_col2 = origin_v = coef_v1 = coef_v2 = None

        def small(a):
            a = np.ascontiguousarray(np.asarray(a if a is not None else [0]), dtype=np.int32)
            keep.append(a)
            return a.ctypes.data

        self._u = np.zeros(n)
        dims = np.array([N, nc, Q, n, 2 * N + self.m, n_p, n_v, ns, self.n_uniform, len(self.flat_pos),
                         len(self.uni_w), int(self.full_cover), int(fn.nnz_out(1) > 0), fn.sz_arg(), fn.sz_res()],
                        dtype=np.int64)
        none = np.zeros(0)
        reals = np.array([
            real(self.synT), real(np.ascontiguousarray(self.AT)), real(self.WT), real(self.flat_L),
            real(coef_v1 if n_v else none), real(coef_v2 if n_v else none),
            self._u.ctypes.data, self.theta.ctypes.data, self.X.ctypes.data, self.Z.ctypes.data,
            self.U.ctypes.data, self.matrix.ctypes.data, self.rhs.ctypes.data,
            real(np.zeros(max(1, n_p) * (2 * ns + 1))), real(np.zeros(max(1, n_v) * ns)),
            real(np.zeros(2 * N * nc)), self.params.ctypes.data, real(np.zeros(max(1, fn.sz_w()))),
            real(np.zeros(1)), real(np.zeros(N * 3 * Q)),
        ], dtype=np.uint64)
        indices = np.array([
            index(self.p_rows), index(self.v_rows), index(origin_p), index(origin_v), index(self.flat_pos),
            index(self.uni_w), index(np.zeros(max(1, fn.sz_iw()))),
        ], dtype=np.uint64)
        patterns = np.array([small(col1), small(col2), small(offset[order]), small(v_col1), small(v_col2)],
                            dtype=np.uint64)
        keep += [dims, reals, indices, patterns]
        self._native_keep = keep
        self._native_args = (dims.ctypes.data, reals.ctypes.data, indices.ctypes.data, patterns.ctypes.data)
        self._native = kernel
        self._residual = self.rhs[:n]
        self.into = self._into_native
        self._corrector = None
        lapack = _lapack_pointers()
        if lapack is not None:
            self._corrector = c_function(
                fns.native_library, CORRECTOR_SYMBOL, ctypes.c_int,
                [ctypes.c_void_p] * 4 + [ctypes.c_double] + [ctypes.c_void_p] * 3
                + [ctypes.c_double, ctypes.c_longlong, ctypes.c_double, ctypes.c_double] + [ctypes.c_void_p] * 5)
            self._y = np.zeros(n + 1)
            self._y_pred = np.zeros(n + 1)
            self._t = np.zeros(n + 1)
            self._corrector_vectors = (self._y.ctypes.data, self._y_pred.ctypes.data, self._t.ctypes.data)
            self._dy = np.zeros(n + 1)
            self._pivots = np.zeros(n + 1, np.int32)
            self._out = np.zeros(5)  # [norm, iterations, converged, evaluations, solves]
            self._corrector_args = (lapack[0], lapack[1], self._pivots.ctypes.data, self._dy.ctypes.data,
                                    self._out.ctypes.data)

    def correct(self, y_pred: np.ndarray, t: np.ndarray, theta, *, tol: float, max_iter: int, step_tol: float,
                norm_scale: float):
        """Newton on [S(U, Lambda); t . (y - y_pred)] = 0 from y_pred, in one call of the C corrector.

        The iteration of ``continuation._Problem.correct`` (same solves, same tests); returns
        ``(y, norm, iterations, converged)`` with ``matrix`` holding [J_U, J_Lambda; t] at y, or
        None when this evaluator has no corrector (no compiled library or no scipy).
        """
        if getattr(self, "_corrector", None) is None:
            return None
        self.theta[:] = theta
        self._y_pred[:] = y_pred  # into buffers whose addresses the call takes
        self._t[:] = t
        d, r, i, p = self._native_args
        if self._corrector(d, r, i, p, self.eta_b, *self._corrector_vectors, float(tol), int(max_iter),
                           float(step_tol), float(norm_scale), *self._corrector_args) != 0:
            raise RuntimeError("evaluation of the harmonic-balance sample function failed")
        out = self._out
        return self._y.copy(), float(out[0]), int(out[1]), bool(out[2])

    @property
    def corrector_counts(self) -> tuple[int, int]:
        """(evaluations, LU solves) done inside the C corrector so far (0, 0 without one)."""
        out = getattr(self, "_out", None)
        return (0, 0) if out is None else (int(out[3]), int(out[4]))

    def _into_native(self, coefficients, mesh_frequency, theta):
        """``into`` in one call of the C kernel."""
        try:
            self._u[:] = coefficients  # the continuation passes a flat vector
        except ValueError:
            self._u[:] = np.reshape(coefficients, -1)
        self.theta[:] = theta
        d, r, i, p = self._native_args
        if self._native(d, r, i, p, float(mesh_frequency), self.eta_b) != 0:
            raise RuntimeError("evaluation of the harmonic-balance sample function failed")
        return self._residual

    def _numpy_into(self):
        """``into`` in numpy: a closure over this evaluator's buffers and plan (with a compiled
        library ``into`` is :meth:`_into_native` instead).

        Called once per evaluation of the corrector: every array, view and bound method is bound
        beforehand, the residual and dS/dLambda are written by their products into ``rhs`` and
        the matrix's last column (no copies), and the few parameters of the constant entries are
        formed in plain Python -- the same values as the method, a few microseconds less per
        evaluation at R = 12.
        """
        N, n, nc = self.N, self.n, self.nc
        matmul = np.matmul
        synT, XT, lam_buf, theta_buf = self.synT, self.XT, self.lam, self.theta
        trigger, ret = self.trigger, self.buf.ret
        Z, AT, eta_b = self.Z, self.AT, self.eta_b
        flat, blocks = self._flat, self._blocks
        full_cover = self.full_cover
        # residual and dS/dLambda straight into rhs[:n] and the matrix's contiguous column n
        ZS, ZL = Z[:, :N].T, Z[:, N: 2 * N].T
        r, jl = self.rhs[:n], self.matrix[:n, n]
        r_rows, jl_rows = r.reshape(N, nc), jl.reshape(N, nc)
        if not (np.shares_memory(r_rows, self.rhs) and np.shares_memory(jl_rows, self.matrix)):
            raise AssertionError("the residual and the last column must be views")
        p_rows, v_rows = self.p_rows, self.v_rows
        if self.pos_p is not None:
            take_p1, take_p2, pos_p, WT_ext = self.take_p1, self.take_p2, self.pos_p, self.WT_ext
            ZP = Z[:, 2 * N + p_rows[0]: 2 * N + p_rows[-1] + 1].T if self._p_contiguous else None
            SC = np.empty((len(p_rows), WT_ext.shape[1]))
            sc = SC.reshape(-1)
        if v_rows.size:
            take_v1, take_v2, coef_v1, coef_v2, pos_v, WT = (self.take_v1, self.take_v2, self.coef_v1,
                                                              self.coef_v2, self.pos_v, self.WT)
        U, flat_pos, flat_L = self.U, self.flat_pos, self.flat_L
        # params = [w^2, U (times w for the entries of da/dv)], built in Python from U's values
        scaled = [False] * self.n_uniform
        for u in self.uni_w.tolist():
            scaled[u - 1] = True
        scaled = tuple(scaled)

        def into(coefficients, mesh_frequency, theta):
            """Fill ``matrix[:n, :n+1]`` with [J_U, J_Lambda]; return the residual (``rhs[:n]``)."""
            try:  # the continuation passes a flat ndarray
                C = coefficients.reshape(N, nc)
            except AttributeError:
                C = np.reshape(coefficients, (N, nc))
            matmul(C, synT, out=XT)
            lam = float(mesh_frequency)
            lam_buf[0] = lam
            theta_buf[:] = theta
            trigger()
            if ret() != 0:
                raise RuntimeError("evaluation of the harmonic-balance sample function failed")
            matmul(ZS, AT, out=r_rows)  # residual
            matmul(ZL, AT, out=jl_rows)  # dS/dLambda
            w = lam / eta_b
            if not full_cover:
                blocks[...] = 0.0
            if pos_p is not None:
                matmul(ZP if ZP is not None else Z[:, 2 * N + p_rows].T, WT_ext, out=SC)
                vals = sc.take(take_p1)
                vals += sc.take(take_p2)
                flat[pos_p] = vals
            if v_rows.size:
                sv = matmul(Z[:, 2 * N + v_rows].T, WT).reshape(-1)
                flat[pos_v] += w * (sv.take(take_v1) * coef_v1 + sv.take(take_v2) * coef_v2)
            params = [w * w]
            if scaled:
                params += [u * w if v else u for u, v in zip(U.tolist(), scaled)]
            flat[flat_pos] += matmul(flat_L, params)
            return r

        return into

    @functools.cached_property
    def _p_contiguous(self) -> bool:
        return bool(self.p_rows.size) and bool(np.all(np.diff(self.p_rows) == 1))

    def __call__(self, coefficients, mesh_frequency, theta):
        r = self.into(coefficients, mesh_frequency, theta)
        n = self.n
        return r.copy(), self.matrix[:n, :n].copy(), self.matrix[:n, n].copy()


@functools.lru_cache(maxsize=16)
def _expanded_samples(fn: ca.Function) -> ca.Function:
    """The mapped sample Function as one flat SX algorithm, common subexpressions shared.

    For the virtual machine: evaluating Q copies of the model in one SX instruction list
    (subexpressions of the parameters shared between samples) runs about twice as fast as
    the Map of a per-sample Function.  Same operations, same results.
    """
    ex = fn.expand()
    ins = ex.sx_in()
    outs = ca.cse(ex.call(ins))
    return ca.Function(fn.name(), ins, outs, fn.name_in(), fn.name_out())


def _sample_function(acceleration: ca.Function, N: int, n_theta: int, b: int, eta: int, Q: int):
    """The model at the Q samples of one orbit, for :class:`_AFTEvaluator`.

    ``(X, mesh_frequency, theta) -> (Z, U)``.  X (N x 3Q) holds, for every sample q, the
    columns [p, p'/w, p''/w^2] (coefficients synthesised with unit fundamental); Z
    ((2N + m) x Q) holds per sample the residual samples ``p'' - a``, the samples of
    dS/dLambda before analysis, ``2 p''/Lambda - (da/dv p')/Lambda + t (da/dt)/Lambda - da/dLambda``
    (Lambda enters through w = Lambda/(eta b) in p', p'' and t_q = phi_q/w, and directly),
    and the m entries of da/dp, da/dv that vary over the orbit; U the entries that do not
    (no dependence on p, p', t: linear springs and dampers), at sample 0.  Structural zeros
    are left out.  Returns (Function, layout) with layout
    ``(("varying", ((kind, i, j), ...)), ("uniform", (...)))``, kind "p" or "v".
    """
    p1, v1, t1 = ca.SX.sym("p", N), ca.SX.sym("v", N), ca.SX.sym("t")
    l1, th1 = ca.SX.sym("mesh_frequency"), ca.SX.sym("theta", n_theta)
    a1 = acceleration(p1, v1, t1, l1, th1)
    Jp, Jv = ca.jacobian(a1, p1), ca.jacobian(a1, v1)
    moving = ca.vertcat(p1, v1, t1)
    var, uni = [], []
    for kind, Jx in (("p", Jp), ("v", Jv)):
        for j in range(N):
            for i in range(N):
                if not Jx.sparsity().has_nz(i, j):
                    continue
                e = Jx[i, j]
                if e.is_zero():
                    continue
                (var if ca.depends_on(e, moving) else uni).append((kind, i, j))
    # Lambda moves the samples' times t_q = phi_q / w (w = Lambda / (eta b)) and enters directly:
    # the derivative at fixed phase, -t/Lambda da/dt + da/dLambda, is one forward sweep
    dphase = ca.jtimes(a1, ca.vertcat(t1, l1), ca.vertcat(-t1 / l1, 1.0))
    model = ca.Function("hb_model", [p1, v1, t1, l1, th1], [a1, Jp, Jv, dphase])
    x = ca.SX.sym("x", N, 3)  # [p, p'/w, p''/w^2] at one sample
    phi = ca.SX.sym("phi")
    w = l1 / (eta * b)
    p, v, acc = x[:, 0], w * x[:, 1], (w * w) * x[:, 2]
    t = phi / w
    a, jp, jv, dphase = model(p, v, t, l1, th1)
    res = acc - a
    # dS/dLambda: d(acc)/dLambda = 2 acc/Lambda, dv/dLambda = v/Lambda, and a at fixed phase
    jl = (2.0 * acc - ca.mtimes(jv, v)) / l1 - dphase
    pick = {"p": jp, "v": jv}
    zvar = [pick[k][i, j] for k, i, j in var]
    z = ca.vertcat(res, jl, *zvar)
    local = ca.Function("hb_sample_z", [x, phi, l1, th1], [z])
    uvals = [pick[k][i, j] for k, i, j in uni]
    ufun = ca.Function("hb_sample_u", [x, phi, l1, th1], [ca.vertcat(*uvals) if uvals else ca.SX(0, 1)])
    X = ca.MX.sym("x", N, 3 * Q)
    L = ca.MX.sym("mesh_frequency")
    TH = ca.MX.sym("theta", n_theta)
    phis = ca.DM(2 * np.pi * np.arange(Q).reshape(1, Q) / Q)
    Z = local.map(Q)(X, phis, L, TH)
    U = ufun(X[:, :3], 0.0, L, TH)
    fn = ca.Function("hb_samples", [X, L, TH], [Z, U], ["x", "mesh_frequency", "theta"], ["z", "u"])
    return fn, (("varying", tuple(var)), ("uniform", tuple(uni)))


def hb_functions(
    system: MechanicalSystem, *, harmonics: int | None, period_multiple: int = 1, samples: int | None = None
) -> HarmonicBalanceFunctions:
    """Build (or fetch from cache) the harmonic-balance Functions for a system.

    ``harmonics=None``: :func:`gear_casadi.limits.default_harmonics` (12, or more on a train whose
    excitation sits higher in the series).

    Raises
    ------
    ParameterError
        If harmonics < 1 or below an excitation frequency of the system
        (:func:`gear_casadi.limits.check_harmonics`), period_multiple not in [1, 64],
        samples <= 2*harmonics, or the system would need more memory than
        gear_casadi.limits.MAX_MEMORY_BYTES.
    """
    check_period_multiple(period_multiple)
    harmonics, _ = resolve_harmonics(system, harmonics, period_multiple)
    if samples is None:
        samples = default_samples(int(harmonics), int(period_multiple))
        # meshes delayed by 1/m of a period (sequentially phased planets): a grid that the
        # delays map onto itself, so that the sampled dead zone keeps the motions' symmetry
        unit = int(getattr(system, "sample_multiple", 1)) * int(period_multiple) * int(system.excitation_period)
        if unit > 1 and samples % unit:
            samples = unit * 2 ** max(0, int(np.ceil(np.log2(samples / unit))))
    if not isinstance(samples, (int, np.integer)) or samples <= 2 * harmonics:
        raise ParameterError(f"samples must be an integer > 2*harmonics = {2 * harmonics}, got {samples!r}")
    check_hb_memory(system.n_dof, int(harmonics), int(samples),
                    model_instructions=system.acceleration.n_instructions())
    return _build(system.acceleration, system.n_dof, system.layout.size, system.excitation_period,
                  int(harmonics), int(period_multiple), int(samples))


def galerkin_dm(harmonics: int) -> ca.DM:
    """The map G of :func:`fourier.galerkin_gather` as a sparse CasADi matrix.

    Built from its triplets: G has (2R+1)^2 rows and 4R+1 columns but about two entries a
    row, and a dense copy (about 0.8 GB at R = 186, several times that while CasADi converts
    it) was the peak memory of a harmonic-balance set-up.
    """
    rows, cols, vals, (n_rows, n_cols) = fourier.galerkin_gather(harmonics)
    rows, cols, vals = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64), np.asarray(vals)
    # column-major keys: the order of a CasADi matrix's nonzeros; duplicates add up, as np.add.at
    key, inverse = np.unique(cols * n_rows + rows, return_inverse=True)
    total = np.bincount(inverse.ravel(), weights=vals, minlength=len(key))
    keep = total != 0.0
    c, r = np.divmod(key[keep], n_rows)
    return ca.DM(ca.Sparsity.triplet(int(n_rows), int(n_cols), r.tolist(), c.tolist()), total[keep].tolist())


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
    G = galerkin_dm(R)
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
    samples_fn, layout = _sample_function(acceleration, N, n_theta, b, eta, Q)
    return HarmonicBalanceFunctions(R, eta, Q, N, b, residual, jacobian, jacobian_theta, samples_fn, layout)


# ---------------------------------------------------------------------------
# One orbit
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class PeriodicOrbit(ValueEquality):
    """A harmonic-balance solution at one mesh frequency.

    ``coefficients`` is ``(N, 2R+1)``; ``rms`` is Eq. (14a) (mean excluded,
    sqrt(2) times the statistical r.m.s.); ``amplitudes[i, r-1]`` is
    ``A_{r/eta}`` of coordinate i (Eq. 14b) for n = 1.  ``start_method`` is the start that
    converged (:data:`gear_casadi.periodic.starts.START_METHODS`; "" when not recorded or not
    converged).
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
    start_method: str = ""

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
    harmonics: int | None = None,
    period_multiple: int = 1,
    samples: int | None = None,
    initial=None,
    theta=None,
    tol: float = 1e-10,
    max_iter: int = 30,
    functions: HarmonicBalanceFunctions | None = None,
    newton: str = "numpy",
    start_strategy=None,
) -> PeriodicOrbit:
    """Solve the harmonic-balance equations (Eq. 9) at one mesh frequency by Newton.

    Parameters
    ----------
    harmonics : int, optional
        R; default :func:`gear_casadi.limits.default_harmonics` (12 on a train whose excitation
        repeats every mesh period).  A count below an excitation frequency is refused.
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
    start_strategy : callable, optional
        None (default): one Newton run from ``initial`` or the static configuration.
        Otherwise (``initial`` must be None) the first orbit comes from
        ``start_strategy(system, mesh_frequency, functions=..., theta=..., tol=..., max_iter=...)``,
        e.g. ``gear_casadi.periodic.starts.StartLadder(start_on="ni")``: damped Newton,
        continuation from a nearby mesh frequency, integration to the steady state,
        excitation homotopy, the orbit picked among coexisting ones by ``start_on``.

    Returns
    -------
    PeriodicOrbit
        ``success`` is False (and the coefficients are the last iterate) when
        the norm did not reach ``tol``; ``start_method`` says which start converged.

    Raises
    ------
    ConvergenceError
        From a ``start_strategy`` that found no orbit (the message names every start tried).
    """
    mesh_frequency = check_mesh_frequency(mesh_frequency)
    check_excited(system)
    fns = functions or hb_functions(system, harmonics=harmonics, period_multiple=period_multiple, samples=samples)
    th = system.theta if theta is None else np.asarray(theta, dtype=float)
    if start_strategy is not None:
        if initial is not None:
            raise ParameterError("give either initial or start_strategy, not both")
        if newton != "numpy":
            raise ParameterError(f"start_strategy needs newton='numpy', got {newton!r}")
        return start_strategy(system, mesh_frequency, functions=fns, theta=th, tol=tol, max_iter=max_iter)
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
        start_method=("newton" if initial is None else "initial") if ok else "",
    )
