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
   the iteration of continuation.ContinuationProblem.correct step for step: the bordered matrix and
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
