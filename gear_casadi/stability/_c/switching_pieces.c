
#include <math.h>
/* D: n_switch x nc rows of the switching series (S C with s0 added to the mean), G: n_switch x grid
   their values on the grid (D E_T, from BLAS as in the numpy path).  Writes the sorted roots (phases in [0, 2 pi)),
   their number, the piece edges and lengths; returns the number of pieces, or -1 if there are
   more than cap roots. */
CASADI_SYMBOL_EXPORT casadi_int gear_casadi_switching_pieces(
    casadi_int n_switch, casadi_int nc, casadi_int grid, casadi_int max_newton, casadi_int cap,
    const casadi_real* D, const casadi_real* G, casadi_real* roots, casadi_real* edges,
    casadi_real* lengths, casadi_int* n_roots) {
  const casadi_real two_pi = 2.0 * 3.14159265358979323846, h = two_pi / (casadi_real) grid;
  const casadi_int R = (nc - 1) / 2;
  casadi_int i, q, k, r, it, count = 0, m, kept;
  for (i = 0; i < n_switch; ++i) {
    const casadi_real *g = G + i * grid, *d = D + i * nc;
    for (q = 0; q < grid; ++q) {
      const casadi_int next = (q + 1) % grid;
      casadi_real a, b, fa, fb, x;
      if ((g[q] >= 0.0) == (g[next] >= 0.0)) continue;
      if (count == cap) return -1;
      a = q * h;
      b = a + h;
      fa = g[q];
      fb = g[next];
      /* safeguarded Newton from the secant of the bracket (_root_functions) */
      x = a - fa * (b - a) / (fb - fa);
      for (it = 0; it < max_newton; ++it) {
        const casadi_real c1 = cos(x), s1 = sin(x);
        casadi_real cr = c1, sr = s1, f = d[0], df = 0.0, xn, t;
        int left;
        for (r = 1; r <= R; ++r) {
          f = f + d[2 * r - 1] * cr + d[2 * r] * sr;
          df = df + r * (d[2 * r] * cr - d[2 * r - 1] * sr);
          t = cr * c1 - sr * s1;
          sr = sr * c1 + cr * s1;
          cr = t;
        }
        left = (f > 0.0) == (fa > 0.0);
        if (left) { a = x; fa = f; } else { b = x; }
        xn = x - f / df;
        x = (xn >= a && xn <= b) ? xn : 0.5 * (a + b);
      }
      /* np.mod: the remainder with the divisor's sign */
      x = fmod(x, two_pi);
      if (x != 0.0 && x < 0.0) x += two_pi;
      roots[count++] = x;
    }
  }
  *n_roots = count;
  for (i = 1; i < count; ++i) { /* insertion sort: a few roots */
    const casadi_real v = roots[i];
    for (k = i - 1; k >= 0 && roots[k] > v; --k) roots[k + 1] = roots[k];
    roots[k + 1] = v;
  }
  /* smooth_pieces: [0, roots, 2 pi], pieces shorter than 1e-12 dropped */
  if (count == 0) {
    edges[0] = 0.0; edges[1] = two_pi; lengths[0] = two_pi;
    return 1;
  }
  edges[0] = 0.0;
  for (i = 0; i < count; ++i) edges[i + 1] = roots[i];
  edges[count + 1] = two_pi;
  m = count + 1;
  for (i = 0; i < m; ++i) lengths[i] = edges[i + 1] - edges[i];
  for (i = 0, kept = 0; i < m; ++i) kept += lengths[i] > 1e-12;
  if (kept != m) {
    casadi_int j = 0;
    for (i = 0; i < m; ++i)
      if (lengths[i] > 1e-12) edges[j++] = edges[i];
    edges[j] = two_pi;
    edges[0] = 0.0;
    m = j;
    for (i = 0; i < m; ++i) lengths[i] = edges[i + 1] - edges[i];
  }
  return m;
}
