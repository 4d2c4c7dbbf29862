"""The C kernel of the compiled harmonic-balance path and its ctypes binding.

The kernel's source is a package file, ``gear_casadi/periodic/_c/bordered.c``: appended to the
generated C of the sample function (:func:`bordered_source`), it does all of
``HarmonicBalanceFunctions.evaluate`` in one call -- the synthesis X^T = C syn^T of p, p'/w,
p''/w^2 at the Q samples, the generated model at every sample, the analysis of the residual and
dS/dLambda samples (Z^T A^T), the spectral sums W d of the varying Jacobian entries and the
Galerkin gathers into the bordered matrix -- the loops of the numpy evaluation
(:class:`~gear_casadi.periodic.evaluators.AFTEvaluator`), on the same plan (index arrays and
constant matrices), without a Python call per step -- and the Newton corrector of the
continuation around it (the iteration of ``problem.ContinuationProblem.correct``, LAPACK's dgesv and
BLAS's ddot called through the pointers scipy exports, :func:`lapack_pointers`).
:class:`KernelBinding` hands one evaluator's buffers and plan to both.
"""

from __future__ import annotations

import ctypes
import functools
from importlib import resources

import numpy as np

from ..native import c_function

__all__ = ["BORDERED_SYMBOL", "CORRECTOR_SYMBOL", "KernelBinding", "bordered_source", "bordered_template",
           "lapack_pointers"]

#: The exported name of the C kernel of ``HarmonicBalanceFunctions.evaluate`` in a compiled
#: library (its source: :func:`bordered_template`).
BORDERED_SYMBOL = "gear_casadi_hb_bordered"
#: The exported name of the Newton corrector on the bordered system in the same library.
CORRECTOR_SYMBOL = "gear_casadi_hb_correct"


@functools.cache
def bordered_template() -> str:
    """The C of the kernel and the corrector (``_c/bordered.c``), with the names SAMPLES, BORDERED, CORRECT."""
    return resources.files(__package__).joinpath("_c", "bordered.c").read_text(encoding="utf-8")


def bordered_source(sample_function_name: str) -> str:
    """:func:`bordered_template` calling the generated function of that name; the kernel and the
    corrector are exported as :data:`BORDERED_SYMBOL` and :data:`CORRECTOR_SYMBOL`."""
    return (f"#include <math.h>\n#define SAMPLES {sample_function_name}\n#define BORDERED {BORDERED_SYMBOL}\n"
            f"#define CORRECT {CORRECTOR_SYMBOL}\n"
            + "\n" + bordered_template() + "#undef SAMPLES\n#undef BORDERED\n#undef CORRECT\n")


_LAPACK: list = []


def lapack_pointers():
    """(dgesv, ddot) addresses of scipy's LAPACK and BLAS (the routines of the numpy path), or None."""
    if not _LAPACK:
        try:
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


class KernelBinding:
    """One evaluator's buffers and plan handed to the C kernel of ``fns.native_library``.

    The kernel runs the linear maps of the numpy ``into`` as loops around the generated sample
    function, in one call (:meth:`into`: the same values, the same buffers).  It takes four
    arrays, in the order of its enums: sizes, addresses of the float arrays, of the (int64) index
    arrays and of the (int32) block patterns.  With scipy's LAPACK (:func:`lapack_pointers`)
    the library's Newton corrector is bound too (:meth:`correct`; ``has_corrector``).
    """

    def __init__(self, ev, fns):
        # kernel(sizes, reals, indices, patterns, Lambda, eta b) -> 0, nonzero when the sample function failed
        kernel = c_function(fns.native_library, BORDERED_SYMBOL, ctypes.c_int,
                            [ctypes.c_void_p] * 4 + [ctypes.c_double] * 2)
        N, nc, n, Q = ev.N, ev.nc, ev.n, fns.samples
        ns = 4 * fns.harmonics + 1
        fn = ev.fn
        n_p, n_v = len(ev.p_rows), len(ev.v_rows)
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

        # the gathers of every Galerkin block follow one pattern (built so in AFTEvaluator._plan): entry k of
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

        col1, origin_p, _ = pattern(ev.take_p1, ev.pos_p, n_p, width)
        col2, _, _ = pattern(ev.take_p2, ev.pos_p, n_p, width)
        if n_v:
            v_col1, origin_v, (coef_v1, coef_v2) = pattern(ev.take_v1, ev.pos_v, n_v, ns,
                                                          ev.coef_v1, ev.coef_v2)
            v_col2, _, _ = pattern(ev.take_v2, ev.pos_v, n_v, ns)
        else:
            v_col1 = v_col2 = origin_v = coef_v1 = coef_v2 = None

        def small(a):
            a = np.ascontiguousarray(np.asarray(a if a is not None else [0]), dtype=np.int32)
            keep.append(a)
            return a.ctypes.data

        self._u = np.zeros(n)
        self._theta, self._eta_b = ev.theta, ev.eta_b
        dims = np.array([N, nc, Q, n, 2 * N + ev.m, n_p, n_v, ns, ev.n_uniform, len(ev.flat_pos),
                         len(ev.uni_w), int(ev.full_cover), int(fn.nnz_out(1) > 0), fn.sz_arg(), fn.sz_res()],
                        dtype=np.int64)
        none = np.zeros(0)
        reals = np.array([
            real(ev.synT), real(np.ascontiguousarray(ev.AT)), real(ev.WT), real(ev.flat_L),
            real(coef_v1 if n_v else none), real(coef_v2 if n_v else none),
            self._u.ctypes.data, ev.theta.ctypes.data, ev.X.ctypes.data, ev.Z.ctypes.data,
            ev.U.ctypes.data, ev.matrix.ctypes.data, ev.rhs.ctypes.data,
            real(np.zeros(max(1, n_p) * (2 * ns + 1))), real(np.zeros(max(1, n_v) * ns)),
            real(np.zeros(2 * N * nc)), ev.params.ctypes.data, real(np.zeros(max(1, fn.sz_w()))),
            real(np.zeros(1)), real(np.zeros(N * 3 * Q)),
        ], dtype=np.uint64)
        indices = np.array([
            index(ev.p_rows), index(ev.v_rows), index(origin_p), index(origin_v), index(ev.flat_pos),
            index(ev.uni_w), index(np.zeros(max(1, fn.sz_iw()))),
        ], dtype=np.uint64)
        patterns = np.array([small(col1), small(col2), small(offset[order]), small(v_col1), small(v_col2)],
                            dtype=np.uint64)
        keep += [dims, reals, indices, patterns]
        self._native_keep = keep
        self._native_args = (dims.ctypes.data, reals.ctypes.data, indices.ctypes.data, patterns.ctypes.data)
        self._native = kernel
        self._residual = ev.rhs[:n]
        self._corrector = None
        lapack = lapack_pointers()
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

    @property
    def has_corrector(self) -> bool:
        """Whether the library's Newton corrector is bound (scipy's LAPACK was found)."""
        return self._corrector is not None

    def correct(self, y_pred: np.ndarray, t: np.ndarray, theta, *, tol: float, max_iter: int, step_tol: float,
                norm_scale: float):
        """Newton on [S(U, Lambda); t . (y - y_pred)] = 0 from y_pred, in one call of the C corrector.

        The iteration of ``problem.ContinuationProblem.correct`` (same solves, same tests); returns
        ``(y, norm, iterations, converged)`` with the evaluator's ``matrix`` holding [J_U, J_Lambda; t]
        at y.  Needs :attr:`has_corrector`.
        """
        self._theta[:] = theta
        self._y_pred[:] = y_pred  # into buffers whose addresses the call takes
        self._t[:] = t
        d, r, i, p = self._native_args
        if self._corrector(d, r, i, p, self._eta_b, *self._corrector_vectors, float(tol), int(max_iter),
                           float(step_tol), float(norm_scale), *self._corrector_args) != 0:
            raise RuntimeError("evaluation of the harmonic-balance sample function failed")
        out = self._out
        return self._y.copy(), float(out[0]), int(out[1]), bool(out[2])

    @property
    def counts(self) -> tuple[int, int]:
        """(evaluations, LU solves) done inside the C corrector so far (0, 0 without one)."""
        out = getattr(self, "_out", None)
        return (0, 0) if out is None else (int(out[3]), int(out[4]))

    def into(self, coefficients, mesh_frequency, theta):
        """The evaluator's ``into`` in one call of the C kernel."""
        try:
            self._u[:] = coefficients  # the continuation passes a flat vector
        except ValueError:
            self._u[:] = np.reshape(coefficients, -1)
        self._theta[:] = theta
        d, r, i, p = self._native_args
        if self._native(d, r, i, p, float(mesh_frequency), self._eta_b) != 0:
            raise RuntimeError("evaluation of the harmonic-balance sample function failed")
        return self._residual
