/* The RK4 loops in C around the generated steps (appended to their library): one call runs all the
   periods of a sweep step, the inputs set once, a table column per step.  GC_FS_N (state size),
   GC_FS_M (steps per Poincare period), GC_FS_P (rows of a table column) and GC_FS_U (steps per call
   of the generated function) are defined before it, so
   the loops are specialised to the model.  The tangent is renormalised after every period as
   fs_tan1 does (CasADi's norm_2: the square root of the dot product summed in order), so the
   results are those of the virtual machine's map1 / tan1 to the last bit.  Returns 0, or 1 when a
   generated function fails, 2 when out of memory. */
#include <math.h>
#include <stdlib.h>

/* the work arrays of a generated function: one allocation per call of a loop */
typedef struct { const casadi_real** arg; casadi_real** res; casadi_int* iw; casadi_real* w; } gc_fs_mem;

static int gc_fs_alloc(gc_fs_mem* m, casadi_int sz_arg, casadi_int sz_res, casadi_int sz_iw, casadi_int sz_w) {
  m->arg = (const casadi_real**)malloc((sz_arg + 1) * sizeof(*m->arg));
  m->res = (casadi_real**)malloc((sz_res + 1) * sizeof(*m->res));
  m->iw = (casadi_int*)malloc((sz_iw + 1) * sizeof(*m->iw));
  m->w = (casadi_real*)malloc((sz_w + 1) * sizeof(*m->w));
  return m->arg && m->res && m->iw && m->w;
}

static void gc_fs_free(gc_fs_mem* m) {
  free((void*)m->arg); free(m->res); free(m->iw); free(m->w);
}

/* the work arrays of the step function whose sizes ``work`` gives; 0 when out of memory (nothing kept) */
static int gc_fs_open(gc_fs_mem* m, int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*)) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w;
  work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  if (gc_fs_alloc(m, sz_arg, sz_res, sz_iw, sz_w)) return 1;
  gc_fs_free(m);
  return 0;
}

/* the table (GC_FS_M rows of GC_FS_P: the tabulated values at the stage times tau_k, tau_k + h/2,
   tau_k + h of step k) and the constants of one run, from fs_stage_values at stage_times (all
   first stages, then all second, then all third) and fs_constants */
CASADI_SYMBOL_EXPORT int gc_fs_tables(casadi_real lam, const casadi_real* theta, const casadi_real* stage_times,
                                      casadi_real* table, casadi_real* constants) {
  gc_fs_mem m;
  casadi_int sz_arg, sz_res, sz_iw, sz_w, a1, r1, i1, w1, k, st, i;
  const casadi_int n_p = GC_FS_P / 3;
  casadi_real* values;
  int flag;
  fs_stage_values_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  fs_constants_work(&a1, &r1, &i1, &w1);
  if (a1 > sz_arg) sz_arg = a1;
  if (r1 > sz_res) sz_res = r1;
  if (i1 > sz_iw) sz_iw = i1;
  if (w1 > sz_w) sz_w = w1;
  values = (casadi_real*)malloc((3 * GC_FS_M * n_p + 1) * sizeof(*values));
  if (!values || !gc_fs_alloc(&m, sz_arg, sz_res, sz_iw, sz_w)) {
    free(values);
    gc_fs_free(&m);
    return 2;
  }
  m.arg[0] = stage_times; m.arg[1] = &lam; m.arg[2] = theta; m.res[0] = values;
  flag = fs_stage_values(m.arg, m.res, m.iw, m.w, 0) ? 1 : 0;
  m.arg[0] = &lam; m.arg[1] = theta; m.res[0] = constants;
  if (!flag) flag = fs_constants(m.arg, m.res, m.iw, m.w, 0) ? 1 : 0;
  for (k = 0; k < GC_FS_M; ++k)
    for (st = 0; st < 3; ++st)
      for (i = 0; i < n_p; ++i) table[k * GC_FS_P + st * n_p + i] = values[(st * GC_FS_M + k) * n_p + i];
  free(values);
  gc_fs_free(&m);
  return flag;
}

/* one Poincare period from buffer `cur` of (z0, z1): GC_FS_M / GC_FS_U calls of the generated `step`,
   the buffers swapped after each (`cur` then names the end state's); 1 when `step` fails, else 0 */
static int gc_fs_period(gc_fs_mem* m, int (*step)(const casadi_real**, casadi_real**, casadi_int*, casadi_real*, int),
                        casadi_real* z0, casadi_real* z1, const casadi_real* table, casadi_int* cur) {
  casadi_real* z[2];
  casadi_int j;
  int flag = 0;
  z[0] = z0; z[1] = z1;
  for (j = 0; j < GC_FS_M && !flag; j += GC_FS_U) {
    m->arg[0] = z[*cur]; m->arg[1] = table + j * GC_FS_P; m->res[0] = z[1 - *cur];
    flag = step(m->arg, m->res, m->iw, m->w, 0) ? 1 : 0;
    *cur = 1 - *cur;
  }
  return flag;
}

/* states[k * N ...] = the state after Poincare period k + 1 (k < periods) from x0 */
CASADI_SYMBOL_EXPORT int gc_fs_advance(const casadi_real* x0, casadi_real lam, const casadi_real* theta,
                                       const casadi_real* table, const casadi_real* constants,
                                       casadi_int periods, casadi_real* states) {
  gc_fs_mem m;
  casadi_real x[2][GC_FS_N];
  casadi_int k, i, cur = 0;
  int flag = 0;
  if (!gc_fs_open(&m, fs_steps_work)) return 2;
  for (i = 0; i < GC_FS_N; ++i) x[0][i] = x0[i];
  m.arg[2] = constants; m.arg[3] = &lam; m.arg[4] = theta;
  for (k = 0; k < periods && !flag; ++k) {
    flag = gc_fs_period(&m, fs_steps, x[0], x[1], table, &cur);
    for (i = 0; i < GC_FS_N; ++i) states[k * GC_FS_N + i] = x[cur][i];
  }
  gc_fs_free(&m);
  return flag;
}

/* the same with the tangent: growth[k] the log of its growth over period k + 1 (then renormalised),
   w_end the unit tangent at the end */
CASADI_SYMBOL_EXPORT int gc_fs_advance_tangent(const casadi_real* x0, const casadi_real* w0, casadi_real lam,
                                               const casadi_real* theta, const casadi_real* table,
                                               const casadi_real* constants, casadi_int periods,
                                               casadi_real* states, casadi_real* growth, casadi_real* w_end) {
  gc_fs_mem m;
  casadi_real z[2][2 * GC_FS_N], r, g;
  casadi_int k, i, cur = 0;
  int flag = 0;
  if (!gc_fs_open(&m, fs_stepsw_work)) return 2;
  for (i = 0; i < GC_FS_N; ++i) {
    z[0][i] = x0[i];
    z[0][GC_FS_N + i] = w0[i];
  }
  m.arg[2] = constants; m.arg[3] = &lam; m.arg[4] = theta;
  for (k = 0; k < periods && !flag; ++k) {
    flag = gc_fs_period(&m, fs_stepsw, z[0], z[1], table, &cur);
    r = 0;
    for (i = 0; i < GC_FS_N; ++i) r += z[cur][GC_FS_N + i] * z[cur][GC_FS_N + i];
    g = sqrt(r);
    for (i = 0; i < GC_FS_N; ++i) {
      states[k * GC_FS_N + i] = z[cur][i];
      z[cur][GC_FS_N + i] = z[cur][GC_FS_N + i] / g;
    }
    growth[k] = log(g);
  }
  for (i = 0; i < GC_FS_N; ++i) w_end[i] = z[cur][GC_FS_N + i];
  gc_fs_free(&m);
  return flag;
}
