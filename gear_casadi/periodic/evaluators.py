"""Numeric evaluators of the harmonic-balance Functions: residual and exact Jacobian into numpy buffers.

Three ways to evaluate one ``HarmonicBalanceFunctions`` (:mod:`gear_casadi.periodic.harmonic_balance`):

* :class:`AFTEvaluator` -- the solvers' path: only the model at the Q samples runs in CasADi (one
  call of ``sample_function``), the linear maps around it are BLAS products and precomputed index
  arrays in numpy, written straight into a preallocated bordered matrix; with a compiled library
  the same plan runs as one C kernel (:class:`gear_casadi.periodic.kernel.KernelBinding`);
* :class:`BufferedJacobian` -- the dense MX Jacobian Function through preallocated buffers;
* :class:`BorderedFallback` -- the bordered interface over the latter, for Functions without a
  sample function.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .. import fourier
from .collocation import expanded_samples

__all__ = ["AFTEvaluator", "BorderedFallback", "BufferedJacobian"]


class BufferedJacobian:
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


class BorderedFallback:
    """``HarmonicBalanceFunctions.bordered`` through the CasADi Jacobian Function."""

    def __init__(self, fns):
        n = fns.n_unknowns
        self.n = n
        self.fns = fns
        self.matrix = np.zeros((n + 1, n + 1), order="F")
        self.rhs = np.zeros(n + 1)

    def into(self, coefficients, mesh_frequency, theta):
        r, ju, jl = self.fns.evaluate(coefficients, mesh_frequency, theta)
        n = self.n
        self.matrix[:n, :n] = ju
        self.matrix[:n, n] = jl
        self.rhs[:n] = r
        return self.rhs[:n]


class AFTEvaluator:
    """Residual and exact Jacobian of the harmonic-balance equations, linear maps in numpy.

    The same mathematics as the MX graph of :func:`~gear_casadi.periodic.collocation.build_graphs`
    (whose Functions stay the reference; the tests check one against the other to 1e-12): p, p', p''
    synthesised at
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

    def __init__(self, fns):
        plan = fns.__dict__.get("_aft_plan")
        if plan is None:
            self._plan(fns)
            # cached on the (frozen) Functions object, as functools.cached_property does
            fns.__dict__["_aft_plan"] = {k: v for k, v in self.__dict__.items() if k not in self._OWN}
        else:
            self.__dict__.update(plan)
        self._buffers(fns)
        self.into = self._numpy_into()
        self._kernel = None
        if fns.native_library is not None:
            from .kernel import KernelBinding

            self._kernel = KernelBinding(self, fns)
            self.into = self._kernel.into

    def _buffers(self, fns) -> None:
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

    def _plan(self, fns) -> None:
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
            fn = expanded_samples(fn)  # the virtual machine runs one flat SX algorithm fastest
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

    def correct(self, y_pred: np.ndarray, t: np.ndarray, theta, *, tol: float, max_iter: int, step_tol: float,
                norm_scale: float):
        """Newton on [S(U, Lambda); t . (y - y_pred)] = 0 from y_pred, in one call of the C corrector.

        The iteration of ``problem.ContinuationProblem.correct`` (same solves, same tests); returns
        ``(y, norm, iterations, converged)`` with ``matrix`` holding [J_U, J_Lambda; t] at y, or
        None when this evaluator has no corrector (no compiled library or no scipy):
        :meth:`gear_casadi.periodic.kernel.KernelBinding.correct`.
        """
        kernel = self._kernel
        if kernel is None or not kernel.has_corrector:
            return None
        return kernel.correct(y_pred, t, theta, tol=tol, max_iter=max_iter, step_tol=step_tol,
                              norm_scale=norm_scale)

    @property
    def corrector_counts(self) -> tuple[int, int]:
        """(evaluations, LU solves) done inside the C corrector so far (0, 0 without one)."""
        return (0, 0) if self._kernel is None else self._kernel.counts

    def _numpy_into(self):
        """``into`` in numpy: a closure over this evaluator's buffers and plan (with a compiled
        library ``into`` is :meth:`gear_casadi.periodic.kernel.KernelBinding.into` instead).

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
