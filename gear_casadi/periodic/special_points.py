"""Special points on a branch: detection, location and the records of them.

Between two accepted points of a run, :func:`detect` looks for a fold (the tangent's parameter
component changes sign) and a change of stability (:func:`~gear_casadi.stability.multipliers.classify_crossing`),
locates each by regula falsi (Illinois) on the arclength to ``|Delta Lambda| <= locate_tol``,
cross-checks a stability change against the exact orbit's multipliers (:func:`exact_multipliers`)
and records it as a :class:`~gear_casadi.periodic.branch.SpecialPoint`;
:func:`merge_fold_clusters` reduces the zig-zags of a piecewise-smooth branch to the folds that count.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np

from ..stability.multipliers import BRACKET_REAL_TOLERANCE, BRANCH_POINT, classify_crossing, multiplier_distance, \
    multiplier_kind, n_unstable
from ..stability.shooting import shoot
from .bracket import falsi_point, illinois_update, try_point
from .branch import SpecialPoint
from .orbit import PeriodicOrbit

__all__ = ["call_stability", "detect", "exact_multipliers", "merge_fold_clusters"]


def call_stability(stab, coeffs, lam, th, vectors):
    """(multipliers, eigenvectors or None) from a stability method (a user's callable takes three arguments)."""
    if getattr(stab, "vectors", False):
        return stab(coeffs, lam, th, vectors=vectors)
    return stab(coeffs, lam, th)


def detect(prob, opts, pts_y, pts_t, pts_mult, pts_vec, stab, cvodes, specials, fns, N):
    """Look for a fold and a stability change between the last two points; locate them."""
    y0, y1 = pts_y[-2], pts_y[-1]
    t0, t1 = pts_t[-2], pts_t[-1]
    fold = t0[-1] * t1[-1] < 0
    if fold:
        sp = _locate(prob, opts, y0, t0, y1, lambda y, t, m: t[-1], stab, t0[-1], t1[-1],
                     test_needs_stability=False, test_needs_tangent=True)
        y_sp, t_sp, m_sp, vec_sp = sp
        mu, v = _nearest(m_sp, vec_sp, 1.0)
        specials.append(_special("fold", len(pts_y) - 1, prob, y_sp, mu, v, None, fns, N))
    m0, m1 = pts_mult[-2], pts_mult[-1]
    if m0 is None or m1 is None:
        return
    crossing = classify_crossing(m0, m1)
    if crossing is None:
        return
    kind, mu_cross = crossing
    if kind == BRANCH_POINT and fold:
        return  # the +1 crossing is the fold already recorded
    rank = max(n_unstable(m0), n_unstable(m1)) - 1

    def test(y, t, m):
        # the rank-th largest modulus minus one: continuous along the branch, and its
        # sign changes exactly where the count of unstable multipliers does (also
        # where a real pair turns complex inside the bracket)
        return float(np.sort(np.abs(np.asarray(m)))[::-1][rank]) - 1.0

    y_sp, t_sp, m_sp, vec_sp = _locate(prob, opts, y0, t0, y1, test, stab, test(y0, t0, m0), test(y1, t1, m1))
    mu, v = _nearest(m_sp, vec_sp, mu_cross)
    if abs(abs(mu) - 1.0) < 0.05:  # the located multiplier, with the tolerance of classify_crossing
        kind = multiplier_kind(mu, real_tol=BRACKET_REAL_TOLERANCE, plus_one=BRANCH_POINT)
    check = None
    if cvodes is not None and m_sp is not None:
        mc = cvodes(y_sp)
        check = float(multiplier_distance(m_sp, mc)) if mc is not None else float("inf")
    specials.append(_special(kind, len(pts_y) - 1, prob, y_sp, mu, v, check, fns, N))


def _nearest(m, vec, target):
    if m is None:
        return complex("nan"), None
    j = int(np.argmin(np.abs(np.asarray(m) - target)))
    return complex(m[j]), (None if vec is None else np.asarray(vec)[:, j])


def _locate(prob, opts, y0, t0, y1, test, stab, f0, f1, *, test_needs_stability=True, test_needs_tangent=False):
    """Locate the sign change of a continuous ``test(y, t, m)`` between two accepted points.

    Regula falsi with the Illinois modification in the arclength along the
    previous tangent (superlinear, and it keeps a bracket), falling back to
    bisection where the corrector fails; ``f0`` and ``f1`` are the test's values
    at the two points.  Stops when the bracket is narrower than ``locate_tol``
    in the parameter.  Returns ``(y, t, multipliers, eigenvectors)`` at the last
    point evaluated (inside the final bracket); multipliers are computed at every
    step only when the test needs them, otherwise once at the end.  The tangent is
    computed only for a test that needs it (otherwise the returned one is t0).
    """
    N = prob.system.n_dof

    def multipliers(y, vectors=True):
        if stab is None:
            return None, None
        u, lam, th = prob.split(y)
        return call_stability(stab, u.reshape(N, -1), lam, th, vectors)

    def at(s):
        y, nrm, it, ok, J = prob.correct(y0 + s * t0, t0, tol=opts.tol, max_iter=opts.max_iter + 4)
        if not ok:
            return None
        m, vec = multipliers(y, vectors=False) if test_needs_stability else (None, None)
        return y, (prob.tangent(y, t0, J) if test_needs_tangent else t0), m, vec

    a, b = 0.0, float(t0 @ (y1 - y0))
    fa, fb = float(f0), float(f1)
    lam_a, lam_b = y0[-1], y1[-1]
    best, side = None, 0
    for _ in range(40):
        if best is not None and abs(lam_a - lam_b) <= opts.locate_tol:
            break
        s, r = try_point(at, falsi_point(a, fa, b, fb), a, b)
        if r is None:
            break
        best = r
        fs = float(test(r[0], r[1], r[2]))
        if fs == 0.0:
            break
        a, fa, b, fb, side = illinois_update(a, fa, b, fb, s, fs, side)
        if side == -1:
            lam_b = r[0][-1]
        else:
            lam_a = r[0][-1]
        if abs(b - a) < 1e-12:
            break
    if best is None:
        best = at(b) or (y1, t0, None, None)
    if not test_needs_stability or best[2] is None or best[3] is None:
        # the eigenvectors at the located point (the same monodromy: the solver keeps the last one)
        best = (best[0], best[1]) + tuple(multipliers(best[0]))
    return best


def _special(kind, index, prob, y, mu, vec, check, fns, N):
    u, lam, th = prob.split(y)
    coeffs = u.reshape(N, -1)
    orbit = PeriodicOrbit(lam, fns.period_multiple, fns.excitation_period, coeffs, 0.0, 0, True, "", fns.samples)
    return SpecialPoint(
        kind=kind, index=index, value=float(y[-1]), mesh_frequency=float(lam),
        coefficients=coeffs, state=orbit.state(0.0), multiplier=complex(mu),
        eigenvector=None if vec is None else np.asarray(vec), cross_check=check,
        period_multiple=fns.period_multiple,
    )


def exact_multipliers(system, prob, fns):
    """Multipliers of the exact periodic orbit near a harmonic-balance point, for cross-checks.

    Shooting (Newton on the CVODES flow map, from x(0) of the series) removes the
    truncation error of the series; the multipliers then come from the CVODES
    monodromy of the exact orbit.  An unstable orbit integrated straight from the
    series' x(0) would drift away from it over a long period, so the monodromy is
    not taken along that drifting trajectory.  Returns None when shooting fails.
    """
    N = system.n_dof

    def method(y):
        u, lam, th = prob.split(y)
        orbit = PeriodicOrbit(lam, fns.period_multiple, fns.excitation_period, u.reshape(N, -1), 0.0, 0, True, "")
        # 1e-8 sits above the flow map's own noise on long periods; the multipliers
        # of an orbit closed to 1e-8 are far more accurate than the difference checked
        # a failing CVODES run makes CasADi dump the integrator's inputs on stderr; the
        # failure is already reported as an infinite check, so that dump is held back
        with contextlib.redirect_stderr(io.StringIO()):
            sh = shoot(system, orbit.state(0.0), lam, period_multiple=fns.period_multiple, theta=th, tol=1e-8)
        return np.asarray(sh.multipliers) if sh.success else None

    return method


def merge_fold_clusters(specials, arc, distance):
    """Replace each cluster of nearby folds by its middle one (odd count) or nothing (even)."""
    folds = [p for p in specials if p.kind == "fold"]
    others = [p for p in specials if p.kind != "fold"]
    kept, cluster = [], []
    for p in folds:
        if cluster and arc[min(p.index, len(arc) - 1)] - arc[min(cluster[-1].index, len(arc) - 1)] > distance:
            if len(cluster) % 2 == 1:
                kept.append(cluster[len(cluster) // 2])
            cluster = []
        cluster.append(p)
    if cluster and len(cluster) % 2 == 1:
        kept.append(cluster[len(cluster) // 2])
    return sorted(kept + others, key=lambda p: p.index)
