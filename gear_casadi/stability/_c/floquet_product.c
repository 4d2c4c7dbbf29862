
#include <math.h>
static casadi_int gc_bucket(casadi_int k) {  /* bucket_steps: 2^j or 1.5 2^j, at least MIN_STEPS */
  casadi_int j = 0, p;
  if (k < GC_MIN_STEPS) k = GC_MIN_STEPS;
  while ((k >> (j + 1)) > 0) ++j;
  p = (casadi_int) 1 << j;
  if (p >= k) return p;
  if (3 * (p >> 1) >= k) return 3 * (p >> 1);
  return 2 * p;
}

/* status in out[2]: 0 done, 1 the numpy kernels must do it, 2 more than cap steps (out[0]),
   3 an allocation allocate_steps's fast rule does not cover; out[0], out[1] the steps and squarings */
CASADI_SYMBOL_EXPORT int gear_casadi_floquet_product(
    casadi_int n, casadi_int m, const casadi_real* edges, const casadi_real* lengths, casadi_int K,
    casadi_int adapt, casadi_int s, casadi_real P, casadi_real omega, casadi_real lam, const casadi_real* c,
    const casadi_real* theta, casadi_int cap, casadi_real* u, casadi_real* acc_a, casadi_real* acc_b,
    casadi_int* ks, casadi_int* iw, casadi_real* w, casadi_int* out, casadi_real* M) {
  const casadi_real g0 = 0.5 - sqrt(15.0) / 10.0, g2 = 0.5 + sqrt(15.0) / 10.0;
  casadi_int k_changes = 0, s_changes = 0, i, j, q;
  casadi_real omega_buf[1], lam_buf[1], *acc = acc_a;
  omega_buf[0] = omega;
  lam_buf[0] = lam;
  for (;;) {
    casadi_int done, sum = 0, imax = 0, chunk_index;
    if (K > cap) { out[0] = K; out[1] = s; out[2] = 2; return 0; }
    if (m == 1) {
      ks[0] = K;
    } else {
      casadi_real tot = 0.0;
      if (m >= 8) { out[0] = K; out[1] = s; out[2] = 3; return 0; }
      for (i = 0; i < m; ++i) tot += lengths[i];
      for (i = 0; i < m; ++i) {
        casadi_real v = nearbyint((casadi_real) K * lengths[i] / tot);  /* round half to even */
        ks[i] = v < 1.0 ? 1 : (casadi_int) v;
        sum += ks[i];
        if (lengths[i] > lengths[imax]) imax = i;
      }
      ks[imax] += K - sum;
      if (ks[imax] < 1) { out[0] = K; out[1] = s; out[2] = 3; return 0; }
    }
    for (i = 0, q = 0; i < m; ++i) {
      const casadi_real hph = lengths[i] / (casadi_real) ks[i];
      for (j = 0; j < ks[i]; ++j, ++q) {
        const casadi_real start = edges[i] + (casadi_real) j * hph;
        u[4 * q] = start + hph * g0;
        u[4 * q + 1] = start + hph * 0.5;
        u[4 * q + 2] = start + hph * g2;
        u[4 * q + 3] = hph / omega;
      }
    }
    for (i = 0; i < n * n + 2; ++i) acc_a[i] = 0.0;
    for (i = 0; i < n; ++i) acc_a[i * n + i] = 1.0;
    acc = acc_a;
    for (done = 0, chunk_index = 0; chunk_index < 3; ++chunk_index) {
      const casadi_int chunk = chunk_index == 0 ? 64 : chunk_index == 1 ? 8 : 1;
      while (K - done >= chunk) {
        const casadi_real* arg[GC_SZ_ARG];
        casadi_real* res[GC_SZ_RES];
        casadi_real* next = acc == acc_a ? acc_b : acc_a;
        arg[0] = acc; arg[1] = u + 4 * done; arg[2] = c; arg[3] = omega_buf; arg[4] = lam_buf; arg[5] = theta;
        res[0] = next;
        if (GC_FOLD_CALL(chunk, s, arg, res, iw, w)) return 1;
        acc = next;
        done += chunk;
      }
    }
    if (adapt && k_changes < 2) {  /* the step rule h max(rho, Lambda) <= STEP_RATE */
      const casadi_real rho = sqrt(acc[n * n]);
      const casadi_real need_d = ceil(P * (rho >= lam ? rho : lam) / GC_STEP_RATE);
      /* clamped before the cast (a period near infinity; NaN too): Python refuses above its limit */
      casadi_int need = need_d < 1e12 ? (casadi_int) need_d : (casadi_int) 1e12;
      if (need < 2 * m) need = 2 * m;
      need = gc_bucket(need);
      if (need > K || 2 * need <= K) { K = need; ++k_changes; continue; }
    }
    {
      const casadi_real norm = acc[n * n + 1];
      casadi_int need_s = 0;
      if (!isfinite(norm)) { out[0] = K; out[1] = s; out[2] = 1; return 0; }
      if (norm > 0.5) {
        need_s = (casadi_int) ceil(log2(norm / 0.5));
        if (need_s < 0) need_s = 0;
      }
      if (need_s > GC_MAX_SQUARINGS || s_changes > 2) { out[0] = K; out[1] = s; out[2] = 1; return 0; }
      if (need_s != s) { s = need_s; ++s_changes; continue; }
    }
    break;
  }
  for (i = 0; i < n; ++i)
    for (j = 0; j < n; ++j) M[i * n + j] = acc[j * n + i];  /* acc holds vec(M) column-major */
  out[0] = K; out[1] = s; out[2] = 0;
  return 0;
}
