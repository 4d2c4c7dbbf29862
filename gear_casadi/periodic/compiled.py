"""Harmonic-balance functions compiled to C, for any solver that takes HarmonicBalanceFunctions.

The residual and Jacobian graphs of :func:`~gear_casadi.periodic.harmonic_balance.hb_functions`
are generated to C, compiled once per structure (:mod:`gear_casadi.native` keys the cache by
the generated source) and loaded with ``casadi.external``.  The library takes Lambda and theta
as inputs, so models that differ in parameter values only share it.

The same library carries :data:`BORDERED_SOURCE`, a C kernel that does all of
``HarmonicBalanceFunctions.evaluate`` in one call: the synthesis X^T = C syn^T of p, p'/w,
p''/w^2 at the Q samples, the generated model at every sample, the analysis of the residual and
dS/dLambda samples (Z^T A^T), the spectral sums W d of the varying Jacobian entries and the
Galerkin gathers into the bordered matrix -- the loops of the numpy evaluation, on the same
plan (index arrays and constant matrices), without a Python call per step -- and the Newton
corrector of the continuation around it (the iteration of ``continuation._Problem.correct``,
LAPACK's dgesv and BLAS's ddot called through the pointers scipy exports).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Sequence

from ..errors import ParameterError
from ..model.system import MechanicalSystem
from ..native import DEFAULT_CFLAGS, CompilerError, compile_functions
from .harmonic_balance import BORDERED_SYMBOL, CORRECTOR_SYMBOL, HarmonicBalanceFunctions, hb_functions

__all__ = ["BORDERED_SOURCE", "compiled_hb_functions"]


BORDERED_SOURCE = r"""
/* The harmonic-balance residual, dS/dU and dS/dLambda of one orbit, written into the bordered
   matrix: the linear maps around the generated sample function SAMPLES (module docstring). */
#include <string.h>

enum { D_N, D_NC, D_Q, D_N_UNKNOWNS, D_NZ, D_NP, D_NV, D_NS, D_NU, D_NFLAT, D_NUW, D_FULL, D_HAS_U,
       D_SZ_ARG, D_SZ_RES, D_COUNT };
enum { R_SYNT, R_AT, R_WT, R_FLAT_L, R_COEF_V1, R_COEF_V2, R_U, R_THETA, R_X, R_Z, R_UNIFORM, R_MATRIX,
       R_RHS, R_SC, R_SV, R_RJ, R_PARAMS, R_WORK, R_LAM, R_ROW, R_COUNT };
enum { I_P_ROWS, I_V_ROWS, I_ORIGIN_P, I_ORIGIN_V, I_FLAT_POS, I_UNI_W, I_IWORK, I_COUNT };
/* one pattern for every Galerkin block, in column-major order of the block: entry k sits at
   offset[k] from the block's first entry and takes columns col1[k], col2[k] of its row's sums */
enum { P_COL1, P_COL2, P_OFFSET, P_V_COL1, P_V_COL2, P_COUNT };

#if defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) && defined(__linux__)
#define GC_VECTOR __attribute__((optimize("O3"), target_clones("avx2", "default")))
#elif defined(__GNUC__) && !defined(__clang__)
#define GC_VECTOR __attribute__((optimize("O3")))
#else
#define GC_VECTOR
#endif

/* out[r * out_ld + c] = sum_k x[row(r) + k * x_k] b[k * cols + c] for r < rows, c < cols, where
   row(r) = offsets[r] (or r * x_row without offsets).  The sum runs over k in order (nothing is
   reassociated, so every instruction set rounds alike), four columns to a vector (GCC/clang
   vector extensions).  A small b is read in column blocks summed in registers; a large one is
   streamed once, row by row (k outermost), while the rows x cols sums stay in cache. */
#if defined(__GNUC__)
typedef casadi_real gc_v4 __attribute__((vector_size(4 * sizeof(casadi_real))));
#endif
GC_VECTOR static void gc_products(casadi_int rows, casadi_int cols, casadi_int depth, const casadi_real* x,
                                   casadi_int x_row, const casadi_int* offsets, casadi_int x_k,
                                   const casadi_real* b, casadi_real* out, casadi_int out_ld) {
  casadi_int r, c, k;
  if (depth * cols <= 12288) {
    /* b fits in cache (<= 96 kB): eight columns at a time summed in registers over k */
    for (r = 0; r < rows; ++r) {
      const casadi_real* xr = x + (offsets ? offsets[r] : r * x_row);
      casadi_real* o = out + r * out_ld;
      c = 0;
#if defined(__GNUC__)
      for (; c + 8 <= cols; c += 8) {
        gc_v4 acc0 = {0, 0, 0, 0}, acc1 = {0, 0, 0, 0}, b0, b1;
        for (k = 0; k < depth; ++k) {
          const casadi_real xv = xr[k * x_k];
          const gc_v4 xb = {xv, xv, xv, xv};
          memcpy(&b0, b + k * cols + c, sizeof b0);
          memcpy(&b1, b + k * cols + c + 4, sizeof b1);
          acc0 += xb * b0;
          acc1 += xb * b1;
        }
        memcpy(o + c, &acc0, sizeof acc0);
        memcpy(o + c + 4, &acc1, sizeof acc1);
      }
#endif
      for (; c < cols; ++c) {
        casadi_real acc = 0.0;
        for (k = 0; k < depth; ++k) acc += xr[k * x_k] * b[k * cols + c];
        o[c] = acc;
      }
    }
    return;
  }
  for (r = 0; r < rows; ++r)
    for (c = 0; c < cols; ++c) out[r * out_ld + c] = 0.0;
  for (k = 0; k < depth; ++k) {
    const casadi_real* bk = b + k * cols;
    for (r = 0; r < rows; ++r) {
      const casadi_real xv = x[(offsets ? offsets[r] : r * x_row) + k * x_k];
      casadi_real* o = out + r * out_ld;
      c = 0;
#if defined(__GNUC__)
      {
        const gc_v4 xb = {xv, xv, xv, xv};
        for (; c + 4 <= cols; c += 4) {
          gc_v4 bv, ov;
          memcpy(&bv, bk + c, sizeof bv);
          memcpy(&ov, o + c, sizeof ov);
          ov += xb * bv;
          memcpy(o + c, &ov, sizeof ov);
        }
      }
#endif
      for (; c < cols; ++c) o[c] += xv * bk[c];
    }
  }
}

GC_VECTOR CASADI_SYMBOL_EXPORT int BORDERED(const casadi_int* dim, casadi_real* const* r, casadi_int* const* ix,
                                            const int* const* pat, casadi_real lam, casadi_real eta_b) {
  const casadi_int N = dim[D_N], nc = dim[D_NC], Q = dim[D_Q], n = dim[D_N_UNKNOWNS], nz = dim[D_NZ];
  const casadi_int np_ = dim[D_NP], nv = dim[D_NV], ns = dim[D_NS], nu = dim[D_NU];
  const casadi_int q3 = 3 * Q, width = 2 * ns + 1, stride = n + 1;
  const casadi_real w = lam / eta_b;
  casadi_real *X = r[R_X], *Z = r[R_Z], *M = r[R_MATRIX], *RJ = r[R_RJ];
  casadi_int i, k, q, c, a;
  /* synthesis: X^T (N x 3Q) = C (N x nc) synT (nc x 3Q); X is CasADi's column-major N x 3Q input */
  gc_products(N, q3, nc, r[R_U], nc, 0, 1, r[R_SYNT], r[R_ROW], q3);
  for (i = 0; i < N; ++i)
    for (q = 0; q < q3; ++q) X[q * N + i] = r[R_ROW][i * q3 + q];
  /* the model at every sample */
  r[R_LAM][0] = lam;
  {
    const casadi_real* arg[dim[D_SZ_ARG]];
    casadi_real* res[dim[D_SZ_RES]];
    arg[0] = X; arg[1] = r[R_LAM]; arg[2] = r[R_THETA];
    res[0] = Z; res[1] = dim[D_HAS_U] ? r[R_UNIFORM] : 0;
    if (SAMPLES(arg, res, ix[I_IWORK], r[R_WORK], 0)) return 1;
  }
  /* analysis of rows 0..2N-1 of Z (residual, dS/dLambda): RJ (2N x nc) = Z^T A^T */
  gc_products(2 * N, nc, Q, Z, 1, 0, nz, r[R_AT], RJ, nc);
  if (!dim[D_FULL])
    for (c = 0; c < n; ++c) memset(M + c * stride, 0, n * sizeof(casadi_real));
  /* da/dp entries: spectral sums [W d, -W d, 0] per row, every block entry the sum of two takes */
  if (np_) {
    casadi_real* sc = r[R_SC];
    const casadi_int nblock = nc * nc;
    gc_products(np_, ns, Q, Z + 2 * N, 0, ix[I_P_ROWS], nz, r[R_WT], sc, width);
    for (a = 0; a < np_; ++a) sc[a * width + 2 * ns] = 0.0;
    for (a = 0; a < np_; ++a)
      for (c = 0; c < ns; ++c) sc[a * width + ns + c] = -sc[a * width + c];
    {
      const int *c1 = pat[P_COL1], *c2 = pat[P_COL2], *off = pat[P_OFFSET];
      for (a = 0; a < np_; ++a) {
        const casadi_real* s = sc + a * width;
        casadi_real* blk = M + ix[I_ORIGIN_P][a];
        for (k = 0; k < nblock; ++k) blk[off[k]] = s[c1[k]] + s[c2[k]];
      }
    }
  }
  /* da/dv entries: the block is -w Gal(d) D */
  if (nv) {
    casadi_real* sv = r[R_SV];
    const casadi_int nblock = nc * nc;
    gc_products(nv, ns, Q, Z + 2 * N, 0, ix[I_V_ROWS], nz, r[R_WT], sv, ns);
    {
      const int *t1 = pat[P_V_COL1], *t2 = pat[P_V_COL2], *off = pat[P_OFFSET];
      const casadi_real *c1 = r[R_COEF_V1], *c2 = r[R_COEF_V2];
      for (a = 0; a < nv; ++a) {
        const casadi_real* s = sv + a * ns;
        casadi_real* blk = M + ix[I_ORIGIN_V][a];
        for (k = 0; k < nblock; ++k) blk[off[k]] += w * (s[t1[k]] * c1[k] + s[t2[k]] * c2[k]);
      }
    }
  }
  /* entries that do not depend on U: flat_L [w^2, uniform entries (times w for da/dv)] */
  {
    casadi_real* p = r[R_PARAMS];
    const casadi_real* L = r[R_FLAT_L];
    const casadi_int np1 = 1 + nu, *fpos = ix[I_FLAT_POS];
    p[0] = w * w;
    for (a = 0; a < nu; ++a) p[1 + a] = r[R_UNIFORM][a];
    for (a = 0; a < dim[D_NUW]; ++a) p[ix[I_UNI_W][a]] *= w;
    for (k = 0; k < dim[D_NFLAT]; ++k) {
      casadi_real s = 0.0;
      for (a = 0; a < np1; ++a) s += L[k * np1 + a] * p[a];
      M[fpos[k]] += s;
    }
  }
  /* dS/dLambda into column n, the residual into rhs */
  for (a = 0; a < n; ++a) {
    M[n * stride + a] = RJ[N * nc + a];
    r[R_RHS][a] = RJ[a];
  }
  return 0;
}


/* The Newton corrector of the pseudo-arclength continuation on the bordered system
       [S(U, Lambda); t . (y - y_pred)] = 0,   y = [U; Lambda],
   the iteration of continuation._Problem.correct step for step: the bordered matrix and
   right-hand side from BORDERED plus the row t, LAPACK's dgesv and BLAS's ddot through the
   pointers scipy exports (the routines the numpy path calls), the same tests in the same order.
   out = [norm, iterations, converged, evaluations so far, solves so far] (the last two are
   running counts); M holds [J_U, J_Lambda; t] at the returned y. */
typedef void (*gc_dgesv_t)(int*, int*, casadi_real*, int*, int*, casadi_real*, int*, int*);
typedef casadi_real (*gc_ddot_t)(int*, casadi_real*, int*, casadi_real*, int*);

static casadi_real gc_bordered_norm(const casadi_int* dim, casadi_real* const* r, casadi_int* const* ix,
                                    const int* const* pat, casadi_real eta_b, const casadi_real* y,
                                    const casadi_real* t, casadi_real t_pred, casadi_real norm_scale,
                                    gc_ddot_t ddot, int* fail) {
  const casadi_int n = dim[D_N_UNKNOWNS], stride = n + 1;
  casadi_real *M = r[R_MATRIX], *F = r[R_RHS];
  casadi_int j;
  int size = (int) n, size1 = (int) (n + 1), one = 1;
  memcpy(r[R_U], y, n * sizeof(casadi_real));
  if (BORDERED(dim, r, ix, pat, y[n], eta_b)) { *fail = 1; return 0.0; }
  for (j = 0; j < n + 1; ++j) M[j * stride + n] = t[j];
  F[n] = ddot(&size1, (casadi_real*) t, &one, (casadi_real*) y, &one) - t_pred;
  return sqrt(ddot(&size, F, &one, F, &one)) / norm_scale;
}

CASADI_SYMBOL_EXPORT int CORRECT(const casadi_int* dim, casadi_real* const* r, casadi_int* const* ix,
                                 const int* const* pat, casadi_real eta_b, casadi_real* y,
                                 const casadi_real* y_pred, const casadi_real* t, casadi_real tol,
                                 casadi_int max_iter, casadi_real step_tol, casadi_real norm_scale,
                                 void* dgesv_ptr, void* ddot_ptr, int* ipiv, casadi_real* dy, casadi_real* out) {
  const casadi_int n = dim[D_N_UNKNOWNS];
  gc_dgesv_t dgesv = (gc_dgesv_t) dgesv_ptr;
  gc_ddot_t ddot = (gc_ddot_t) ddot_ptr;
  casadi_real *M = r[R_MATRIX], *F = r[R_RHS];
  int size1 = (int) (n + 1), one = 1, info = 0, fail = 0;
  const casadi_real root_n1 = sqrt((casadi_real) (n + 1));
  casadi_real t_pred, nrm, nrm_new, dd;
  casadi_int it = 0, j;
  out[3] += 1.0;  /* evaluations and solves, counted for the cost breakdown */
  t_pred = ddot(&size1, (casadi_real*) t, &one, (casadi_real*) y_pred, &one);
  memcpy(y, y_pred, (n + 1) * sizeof(casadi_real));
  out[2] = 0.0;
  nrm = gc_bordered_norm(dim, r, ix, pat, eta_b, y, t, t_pred, norm_scale, ddot, &fail);
  if (fail) return 1;
  while (nrm > tol && it < max_iter) {
    dgesv(&size1, &one, M, &size1, ipiv, F, &size1, &info);  /* F becomes dy */
    out[4] += 1.0;
    dd = info == 0 ? ddot(&size1, F, &one, F, &one) : NAN;
    if (!isfinite(dd)) { out[0] = nrm; out[1] = (casadi_real) it; return 0; }
    for (j = 0; j < n + 1; ++j) { y[j] -= F[j]; dy[j] = F[j]; }
    ++it;
    out[3] += 1.0;
    nrm_new = gc_bordered_norm(dim, r, ix, pat, eta_b, y, t, t_pred, norm_scale, ddot, &fail);
    if (fail) return 1;
    if (!isfinite(nrm_new) || nrm_new > 1e3 * (nrm > tol ? nrm : tol)) {
      out[0] = nrm_new; out[1] = (casadi_real) it; return 0;
    }
    nrm = nrm_new;
    /* stagnation above the tolerance: max|dy| < step_tol (1 + max|y|), ruled out cheaply first */
    if (nrm > tol && sqrt(dd) / root_n1 < step_tol * (1.0 + sqrt(ddot(&size1, y, &one, y, &one)))) {
      casadi_real dmax = 0.0, ymax = 0.0;
      for (j = 0; j < n + 1; ++j) {
        if (fabs(dy[j]) > dmax) dmax = fabs(dy[j]);
        if (fabs(y[j]) > ymax) ymax = fabs(y[j]);
      }
      if (dmax < step_tol * (1.0 + ymax)) break;
    }
  }
  out[0] = nrm;
  out[1] = (casadi_real) it;
  out[2] = nrm <= tol ? 1.0 : 0.0;
  return 0;
}
"""


def bordered_source(sample_function_name: str) -> str:
    """:data:`BORDERED_SOURCE` calling the generated function of that name; the kernel and the
    corrector are exported as ``harmonic_balance.BORDERED_SYMBOL`` and ``CORRECTOR_SYMBOL``."""
    return (f"#include <math.h>\n#define SAMPLES {sample_function_name}\n#define BORDERED {BORDERED_SYMBOL}\n"
            f"#define CORRECT {CORRECTOR_SYMBOL}\n"
            + BORDERED_SOURCE + "#undef SAMPLES\n#undef BORDERED\n#undef CORRECT\n")


# Within one process the same in-memory functions map to the same library: skip
# regenerating the source (tens of ms) just to find the cache entry again.
_LOADED: dict = {}


def _positive_int(value, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ParameterError(f"{name}: expected a positive integer, got {value!r}")
    return value


#: ``compiled="auto"`` compiles a harmonic-balance series only up to this many samples x
#: coefficients (Q (2R+1)): the DFT tables are written into the C source, and gcc took 2 s at
#: R = 24 (Q = 256), 17 s at R = 96 (Q = 1024) and minutes on the 310 MB source of R = 248
#: (Q = 3968, a train whose excitation repeats every 62 mesh periods).  Past it "auto" keeps the VM.
AUTO_COMPILE_MAX_SIZE = 1 << 18


def compiled_hb_functions(
    system: MechanicalSystem,
    *,
    harmonics: int,
    period_multiple: int,
    samples: int | None = None,
    cache_dir=None,
    compiler: str | None = None,
    cflags: Sequence[str] = DEFAULT_CFLAGS,
    hb: HarmonicBalanceFunctions | None = None,
) -> HarmonicBalanceFunctions:
    """A copy of the harmonic-balance functions with ``residual`` and ``jacobian`` compiled.

    Takes the system; ``harmonics``, ``period_multiple``, ``samples`` as for ``hb_functions``;
    ``cache_dir``, ``compiler``, ``cflags`` as for :func:`gear_casadi.native.compile_functions`;
    ``hb``, in-memory functions already built (then the three sizes are theirs).  Returns the
    functions object with the compiled residual, Jacobian and sample function (same inputs and
    outputs, no derivatives).  Raises ParameterError for bad arguments, CompilerError if compiling fails.
    """
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system: expected a MechanicalSystem, got {type(system).__name__}")
    if hb is None:
        R = _positive_int(harmonics, "harmonics")
        eta = _positive_int(period_multiple, "period_multiple")
        if samples is not None and _positive_int(samples, "samples") <= 2 * R:
            raise ParameterError(f"samples: expected more than 2*harmonics = {2 * R}, got {samples}")
        hb = hb_functions(system, harmonics=R, period_multiple=eta, samples=samples)
    key = (id(hb), str(Path(cache_dir).resolve()) if cache_dir is not None else None, compiler, tuple(cflags))
    hit = _LOADED.get(key)
    if hit is not None and hit[0] is hb and hit[2].is_file():
        return hit[1]
    functions = {"residual": hb.residual, "jacobian": hb.jacobian}
    extra = ""
    if hb.sample_function is not None:
        functions["sample_function"] = hb.sample_function  # what evaluate() runs (the model at the samples)
        extra = bordered_source(hb.sample_function.name())  # and the linear maps around it
    try:
        loaded, library = compile_functions(functions, stem="hb", cache_dir=cache_dir, compiler=compiler,
                                            cflags=cflags, extra_source=extra)
    except CompilerError:
        if not extra:
            raise
        # a compiler that rejects the kernel (e.g. no target_clones): the generated functions alone,
        # with the linear maps in numpy as for the virtual machine
        extra = ""
        loaded, library = compile_functions(functions, stem="hb", cache_dir=cache_dir, compiler=compiler,
                                            cflags=cflags)
    compiled = dataclasses.replace(hb, **loaded, compiled=True, native_library=str(library) if extra else None)
    _LOADED[key] = (hb, compiled, library)  # hb kept alive so its id is not reused
    return compiled
