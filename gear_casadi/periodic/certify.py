"""Special points certified on the exact periodic orbit.

The continuation locates folds, period-doublings and Neimark-Sacker points on
the *truncated* harmonic-balance (HB) series, to ``locate_tol`` in the
parameter of that series: with R = 12 and contact loss the located value is
off from the true one by up to 1e-3 (the truncation error), and the printed
multiplier nearest +-1 of the series at a located fold is not 1.
:func:`certify_special_points` relocates every special point on the exact
orbit.

Shooting (the method used wherever it converges)
    The exact eta-T orbits near the point form a curve of the augmented
    shooting system ``G(x0, q) = phi_P(x0; q) - x0 = 0`` in the state at t = 0
    and the continuation parameter q (Lambda, which also sets the period
    ``P = 2 pi eta b / Lambda``, or one entry of theta); its Jacobian
    ``[M - I, d phi / d q]`` comes from the variational equation integrated with
    the state by CVODES (:func:`gear_casadi.stability.shooting.flow_jacobian`).  The HB state and
    parameter at the located point are projected onto the curve by Gauss-Newton
    with minimum-norm steps (which works at a fold, where the fixed-parameter
    Newton of :func:`~gear_casadi.stability.shooting.shoot` has no solution on
    one side); the curve is then parametrised by the arclength ``s`` along its
    tangent there, every point solved by bordered Newton on
    ``[G; t . (y - y0) - s] = 0``, which stays regular through the fold.  Along
    it the exact test function of the kind is followed to its zero by secant
    steps until the zero is bracketed, then by Illinois regula falsi:

    * fold and branch point: ``sign(det(M - I)) min_j |mu_j - 1|``.  It vanishes
      where a multiplier of the exact orbit is +1, which on the curve is the
      fold of the shooting branch itself (``d q / d s = 0``) -- not a fold of
      the HB branch;
    * period-doubling: ``sign(det(M + I)) min_j |mu_j + 1|``;
    * Neimark-Sacker: ``|mu_k| - 1`` with ``mu_k`` the multiplier of the
      crossing rank (moduli sorted, the rank taken from the HB branch), a
      continuous function whose zero puts the complex pair on the unit circle.

    The location stops when the test function is below ``multiplier_tol``
    (default 1e-7, a little above the noise of the multipliers of the longest orbits) or
    the bracket is below ``s_tol``; the exact multiplier
    reported is the eigenvalue of the CVODES monodromy at the final orbit.

Growing R (where shooting fails, e.g. orbits so unstable that Newton on the flow map diverges)
    The point is located again by a short continuation of the HB branch across
    it at 2R, 4R, ... harmonics (``locate_tol`` = settle / 20), until two
    successive locations differ by less than ``settle`` (1e-5) or R would
    exceed ``max_harmonics``.

Failures are results, never exceptions or printed text: a CVODES run of the flow Jacobian that
fails (its error test at a kink of the right-hand side, on a grazing orbit) is retried on other
settings (:func:`~gear_casadi.stability.cvodes.fallback_settings`); an orbit that still cannot
be evaluated ends that Newton iteration, and a point shooting cannot certify falls back on
growing R or is certified ``"failed"`` with the reason.

Each :class:`~gear_casadi.results.SpecialPoint` keeps its HB location and gets
``certified_value``, ``certified_mesh_frequency``, ``exact_multiplier``,
``exact_state``, ``distance = |parameter - certified_value|``,
``certification`` (``"shooting"``, ``"harmonics R=<R>"`` or ``"failed"``) and
``certification_message``.  docs/stability.md has the baseline's numbers.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, is_dataclass, replace

import numpy as np

from .._equality import ValueEquality
from ..errors import ParameterError
from .bracket import illinois_update
from ..model.system import MechanicalSystem, as_system, theta_index
from .branch import Branch, SpecialPoint
from ..stability.multipliers import BRANCH_POINT, LOCATED_REAL_TOLERANCE, multiplier_kind, n_unstable
from ..stability.shooting import FLOW_TOL, SHOOTING_TOL, flow_jacobian

__all__ = ["Certification", "CertifyOptions", "branch_distance", "certify_branch", "certify_special_point",
           "certify_special_points"]

_PLUS_ONE = ("fold", "branch-point")


@dataclass(frozen=True)
class CertifyOptions:
    """Settings of the certification (all keyword, immutable).

    tol : periodicity residual ``max |phi_P(x0) - x0|`` every exact orbit reaches ...
    noise_tol : ... or this one where Newton stagnates (the noise of the flow map
        over long periods of unstable orbits, ~1e-8 for the baseline's 4T orbits).
    flow_tol, integrator : CVODES tolerance and method of the flow map and its
        variational equation (BDF: measured the more accurate of the two).
    multiplier_tol : the location stops when the test function (the distance of
        the critical multiplier from +-1 or from the unit circle) is below this.
    s_tol : ... or when the bracket along the exact branch is shorter than this.
    step : first step along the exact branch from the projected HB point.
    search : farthest excursion along the exact branch (in the Euclidean norm of
        ``(x0, q)``) before giving up.
    max_orbits : exact orbits (flow maps with their Jacobian) per point at most.
    max_iter : Newton iterations per exact orbit.
    max_state_change : an exact orbit whose x(0) lies farther than this from the
        HB orbit's is another orbit, not this one (the certification fails).
    harmonics : fall back on growing R where shooting fails.
    max_harmonics, settle : the largest R tried and the change of the located
        parameter at which growing R stops.
    """

    tol: float = SHOOTING_TOL
    noise_tol: float = 1e-7
    flow_tol: float = FLOW_TOL
    integrator: str = "bdf"
    multiplier_tol: float = 1e-7
    s_tol: float = 1e-9
    step: float = 1e-3
    search: float = 0.3
    max_orbits: int = 40
    max_iter: int = 15
    max_state_change: float = 0.2
    harmonics: bool = True
    max_harmonics: int = 96
    settle: float = 1e-5

    def __post_init__(self):
        for name in ("tol", "noise_tol", "flow_tol", "multiplier_tol", "s_tol", "step", "search", "max_state_change",
                     "settle"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
                raise ParameterError(f"CertifyOptions.{name} must be a positive number, got {v!r}")
        for name in ("max_orbits", "max_iter", "max_harmonics"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ParameterError(f"CertifyOptions.{name} must be a positive integer, got {v!r}")
        if self.integrator not in ("adams", "bdf"):
            raise ParameterError(f"CertifyOptions.integrator must be 'adams' or 'bdf', got {self.integrator!r}")


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class Certification(ValueEquality):
    """Where one special point lies on the exact orbit.

    method : ``"shooting"``, ``"harmonics R=<R>"`` or ``"failed"``.
    kind : the kind of the point on the exact orbit (read off its critical multiplier;
        may differ from the HB kind, e.g. a "branch-point" of the HB bulk multipliers
        that is a period-doubling of the exact orbit).
    parameter, mesh_frequency : the certified location (NaN after a failure).
    multiplier : the critical multiplier of the exact orbit there.
    multipliers : all of them (modulus descending).
    state : x(0) of the exact orbit (None when not known).
    distance : ``|parameter_HB - parameter|``.
    orbits : exact orbits computed (flow maps with their Jacobian).
    seconds : wall time.
    """

    method: str
    kind: str
    parameter: float
    mesh_frequency: float
    multiplier: complex
    multipliers: np.ndarray
    state: np.ndarray | None
    distance: float
    message: str
    orbits: int
    seconds: float

    @property
    def success(self) -> bool:
        return self.method != "failed"


def _sorted(mu) -> np.ndarray:
    mu = np.asarray(mu, dtype=complex)
    return mu[np.argsort(-np.abs(mu), kind="stable")]


def _test_value(kind: str, mu: np.ndarray, rank: int) -> float:
    """The exact test function at multipliers ``mu`` (continuous, zero at the bifurcation).

    A fold: ``sign(det(M - I)) min_j |mu_j - 1|``.  A stability change of any kind:
    ``|mu_rank| - 1`` with the moduli sorted descending (rank = the position of the
    crossing multiplier), whose zero is a multiplier on the unit circle -- at +1, at -1
    or a complex pair, whichever the exact orbit has (the kind is read off afterwards).
    """
    if kind == "fold":
        d = mu - 1.0
        det = float(np.real(np.prod(d)))
        return math.copysign(float(np.min(np.abs(d))), det) if det != 0.0 else 0.0
    return float(np.abs(_sorted(mu))[rank] - 1.0)


def _critical(kind: str, mu: np.ndarray, rank: int) -> tuple[str, complex]:
    """The exact kind and the critical multiplier (imaginary part >= 0) at a located zero."""
    if kind == "fold":
        return "fold", complex(mu[int(np.argmin(np.abs(mu - 1.0)))])
    m = complex(_sorted(mu)[rank])
    m = m.conjugate() if m.imag < 0 else m
    return multiplier_kind(m, real_tol=LOCATED_REAL_TOLERANCE, plus_one=BRANCH_POINT), m


def _target_distance(kind: str, mu: complex) -> float:
    """How far the critical multiplier is from where it must be (+1, -1, the unit circle)."""
    if kind in _PLUS_ONE:
        return abs(mu - 1.0)
    if kind == "period-doubling":
        return abs(mu + 1.0)
    return abs(abs(mu) - 1.0)


def _fmt(mu: complex) -> str:
    return f"{mu.real:.6g}" if abs(mu.imag) < 5e-7 else f"{mu.real:.6g}{mu.imag:+.6g}i"


def _rank(branch: Branch, point: SpecialPoint) -> int:
    """The position (moduli sorted descending) of the multiplier that crosses at a NS point."""
    i = min(max(point.index, 1), len(branch) - 1)
    m0, m1 = branch.multipliers[i - 1], branch.multipliers[i]
    if not (np.all(np.isfinite(m0)) and np.all(np.isfinite(m1))):
        return 0
    return max(n_unstable(m0), n_unstable(m1), 1) - 1


def _theta_index(system: MechanicalSystem, parameter: str) -> int | None:
    """None for a branch in the mesh frequency, else :func:`~gear_casadi.model.system.theta_index`."""
    return None if parameter == "mesh_frequency" else theta_index(system, parameter)


class _Curve:
    """The exact eta-T orbits near one point: ``G(x0, q) = phi_P(x0; q) - x0 = 0``, y = [x0; q]."""

    def __init__(self, system: MechanicalSystem, eta: int, index: int | None, theta: np.ndarray, lam: float,
                 opts: CertifyOptions):
        self.system, self.eta, self.index, self.theta, self.lam, self.opts = system, eta, index, theta, lam, opts
        self.n = system.n_state
        self.orbits = 0

    def split(self, y):
        q = float(y[-1])
        if self.index is None:
            return y[:-1], q, self.theta
        th = self.theta.copy()
        th[self.index] = q
        return y[:-1], self.lam, th

    def evaluate(self, y):
        x, lam, th = self.split(y)
        if not (np.all(np.isfinite(y)) and lam > 0):
            return None
        self.orbits += 1
        # a failing CVODES run is retried with other settings and, failing those, reported quietly
        fj = flow_jacobian(self.system, x, lam, period_multiple=self.eta, theta=th,
                           parameter_index=self.index, flow_tol=self.opts.flow_tol,
                           method=self.opts.integrator)
        if not fj.success or not (np.all(np.isfinite(fj.monodromy)) and np.all(np.isfinite(fj.xf))):
            return None
        G = fj.xf - x
        J = np.hstack([fj.monodromy - np.eye(self.n), fj.parameter_derivative[:, None]])
        return G, J, fj.monodromy

    def newton(self, y, border=None):
        """An exact orbit near y: min-norm Gauss-Newton (border None) or bordered Newton.

        ``border = (normal, offset)`` adds ``normal . y = offset``.  Returns
        ``(y, J, M)`` with J and M evaluated at the returned y, or None.
        """
        opts = self.opts
        y = np.array(y, dtype=float)
        ev = self.evaluate(y)
        r_prev = math.inf
        for it in range(opts.max_iter + 1):
            if ev is None:
                return None
            G, J, M = ev
            r = float(np.max(np.abs(G)))
            c = 0.0 if border is None else abs(float(border[0] @ y) - border[1])
            # converged, or stagnating at the noise of the flow map (long periods, unstable orbits)
            closed = r <= opts.tol or (r <= opts.noise_tol and r > 0.5 * r_prev)
            if closed and c <= 1e-12 * (1.0 + (abs(border[1]) if border is not None else 0.0)):
                return y, J, M
            r_prev = r
            if it == opts.max_iter:
                return None
            if border is None:
                dy = np.linalg.lstsq(J, -G, rcond=None)[0]
            else:
                A = np.vstack([J, border[0][None, :]])
                rhs = np.concatenate([-G, [border[1] - float(border[0] @ y)]])
                try:
                    dy = np.linalg.solve(A, rhs)
                except np.linalg.LinAlgError:
                    return None
            if not np.all(np.isfinite(dy)):
                return None
            # damped: a step that makes the residual much worse is halved (at most 4 times)
            lam_step = 1.0
            for _ in range(5):
                trial = y + lam_step * dy
                ev_t = self.evaluate(trial)
                if ev_t is not None and float(np.max(np.abs(ev_t[0]))) <= max(10.0 * r, opts.tol):
                    break
                lam_step *= 0.5
            else:
                return None
            y, ev = trial, ev_t
        return None

    @staticmethod
    def tangent(J) -> np.ndarray:
        _, _, vt = np.linalg.svd(J)
        t = vt[-1]
        return t / np.linalg.norm(t)


def _failed(point: SpecialPoint, message: str, orbits: int, t0: float) -> Certification:
    n = len(point.state)
    return Certification("failed", point.kind, math.nan, math.nan, complex(math.nan, math.nan),
                         np.full(n, np.nan + 0j), None, math.nan, message, orbits, time.perf_counter() - t0)


def _by_shooting(system, branch: Branch, point: SpecialPoint, index, theta, opts, t0) -> Certification:
    kind = point.kind
    rank = 0 if kind == "fold" else _rank(branch, point)
    lam_fixed = float(point.mesh_frequency)
    curve = _Curve(system, branch.period_multiple, index, theta, lam_fixed, opts)
    y_hb = np.concatenate([np.asarray(point.state, dtype=float), [float(point.value)]])
    start = curve.newton(y_hb)
    if start is None:
        return _failed(point, "shooting: no exact orbit near the HB orbit (Newton on the flow map did not "
                              "converge)", curve.orbits, t0)
    y0, J0, M0 = start
    t = curve.tangent(J0)
    s0 = float(t @ y0)
    pts: dict[float, tuple] = {}

    def record(s, r):
        mu = np.linalg.eigvals(r[2])
        pts[s] = (r[0], mu, _test_value(kind, mu, rank))
        return pts[s][2]

    def f(s):
        if s in pts:
            return pts[s][2]
        near = sorted(pts, key=lambda a: abs(a - s))
        if len(near) >= 2 and near[0] != near[1]:
            # secant predictor through the two nearest exact orbits (second order)
            a, b = near[0], near[1]
            guess = pts[a][0] + (s - a) / (b - a) * (pts[b][0] - pts[a][0])
        else:
            guess = pts[near[0]][0] + (s - near[0]) * t
        if curve.orbits >= opts.max_orbits:
            budget["spent"] = True
            return None
        r = curve.newton(guess, (t, s0 + s))
        if r is None:
            return None
        return record(s, r)

    budget = {"spent": False}

    fa = record(0.0, start)
    a = 0.0
    message = ""
    jump = None
    if abs(fa) > opts.multiplier_tol:
        # where the HB neighbours of the point (between which the HB test changed sign) lie along
        # the exact branch: the secant search stays near them, and they bracket the zero when
        # the search runs off (e.g. towards another zero, or across a jump it cannot see)
        i = min(max(point.index, 1), len(branch) - 1)
        neighbours = []
        for j in (i - 1, i):
            y_j = np.concatenate([branch.orbit(j).state(0.0), [float(branch.parameter_values[j])]])
            s_j = float(t @ (y_j - y0))
            if opts.s_tol < abs(s_j) <= opts.search:
                neighbours.append(s_j)
        window = 1.5 * max((abs(v) for v in neighbours), default=opts.search)

        def from_neighbours(sign_a):
            """The nearest HB neighbour where the exact test has the other sign, or None."""
            found = None
            for s_j in sorted(neighbours, key=abs):
                f_j = f(s_j)
                if f_j is not None and np.sign(f_j) != sign_a:
                    found = (s_j, f_j)
                    break
            return found

        # secant steps (growing at most 4x) from the projected point until the zero is bracketed
        b = opts.step if fa > 0 else -opts.step
        fb = f(b)
        if fb is None:
            b, fb = -b, f(-b)
        if fb is None:
            return _failed(point, "shooting: the exact branch could not be followed from the projected HB "
                                  "point", curve.orbits, t0)
        shrinking, steps, confined = 0, 0, bool(neighbours)
        while np.sign(fa) == np.sign(fb) and abs(fb) > opts.multiplier_tol:
            # a test function that keeps shrinking by a steady factor without changing sign
            # has a double zero (a junction where the branch ends on another one, the
            # multiplier touching +-1): the doubled secant step converges there
            shrinking = shrinking + 1 if 0.0 < fb / fa < 0.8 else 0
            m = 2.0 if shrinking >= 3 else 1.0
            s = b - m * fb * (b - a) / (fb - fa) if fb != fa else b + (b - a)
            lim = 4.0 * abs(b - a)
            if not math.isfinite(s) or abs(s - b) > lim:
                s = b + math.copysign(lim, (s - b) if math.isfinite(s) and s != b else (b - a))
            steps += 1
            if confined and (abs(s) > window or steps > 6):
                confined = False
                got = from_neighbours(np.sign(fa))
                if got is not None:
                    a, fa, (b, fb) = 0.0, pts[0.0][2], got
                    break
            if abs(s - b) < opts.s_tol:
                message = "; the test function touches zero without changing sign (a junction)"
                break
            if abs(s) > opts.search:
                return _failed(point, f"shooting: the exact test function did not change sign within "
                                      f"{opts.search:g} of the HB point along the exact branch", curve.orbits, t0)
            fs = f(s)
            if fs is None:
                if budget["spent"] and min(abs(v[2]) for v in pts.values()) < 1e-4:
                    message = (f"; stopped at {opts.max_orbits} orbits approaching a zero the test function does "
                               "not cross (a junction)")
                    break
                why = (f"{opts.max_orbits} orbits spent" if budget["spent"] else f"Newton failed at s = {s:.3g}")
                return _failed(point, f"shooting: the exact branch could not be followed ({why})", curve.orbits, t0)
            a, fa, b, fb = b, fb, s, fs
        # Illinois regula falsi in the bracket
        side = 0
        while (abs(b - a) > opts.s_tol and min(abs(pts[a][2]), abs(pts[b][2])) > opts.multiplier_tol
               and np.sign(fa) != np.sign(fb)):
            if abs(b - a) < 1e-7 and min(abs(pts[a][2]), abs(pts[b][2])) > 1e3 * opts.multiplier_tol:
                break  # the test function jumps across zero: a non-smooth crossing (reported below)
            s = (a * fb - b * fa) / (fb - fa) if fb != fa else 0.5 * (a + b)
            if not (min(a, b) < s < max(a, b)):
                s = 0.5 * (a + b)
            fs = f(s)
            if fs is None and not budget["spent"]:
                s = 0.5 * (a + b)
                fs = f(s)
            if fs is None:
                message = (f"; stopped at {opts.max_orbits} orbits with the bracket {abs(b - a):.2g} wide (the "
                           "test function is noisy here: a singular or non-smooth point)" if budget["spent"]
                           else "; Newton failed inside the bracket")
                break
            a, fa, b, fb, side = illinois_update(a, fa, b, fb, s, fs, side)
        if (np.sign(pts[a][2]) != np.sign(pts[b][2]) and abs(b - a) <= 1e-7
                and min(abs(pts[a][2]), abs(pts[b][2])) > 1e3 * opts.multiplier_tol):
            jump = (a, b)
    best = min(pts, key=lambda k: abs(pts[k][2]))
    y, mu, fv = pts[best]
    x, lam, th = curve.split(y)
    exact_kind, crit = _critical(kind, mu, rank)
    moved = float(np.max(np.abs(x - np.asarray(point.state, dtype=float))))
    if moved > opts.max_state_change:
        return _failed(point, f"shooting: the exact orbit found lies {moved:.3g} from the HB orbit in x(0) "
                              "(another orbit)", curve.orbits, t0)
    off = _target_distance(exact_kind, crit)
    what = {"fold": "fold of the shooting branch (multiplier +1)", "branch-point": "multiplier +1",
            "period-doubling": "multiplier -1", "neimark-sacker": "complex pair on the unit circle"}[exact_kind]
    if exact_kind != kind:
        message += f"; the exact orbit has a {exact_kind} here, the HB bulk multipliers a {kind}"
    if jump is not None:
        # the bracket shrank onto a jump of the test function: a non-smooth crossing (an orbit
        # grazing a backlash edge), where no multiplier of the exact orbit equals the critical value
        m_a, m_b = (_critical(kind, pts[k][1], rank)[1] for k in jump)
        what = f"non-smooth {exact_kind} of the shooting branch (a grazing orbit)"
        message += (f"; the critical multiplier jumps from {_fmt(m_a)} to {_fmt(m_b)} across the located point, "
                    f"located to {abs(jump[1] - jump[0]):.0e} along the branch")
    elif off > 100.0 * opts.multiplier_tol:
        message += f"; the critical multiplier is {off:.2g} from its critical value"
    q = float(y[-1])
    return Certification(
        "shooting", exact_kind, q, float(lam), crit, _sorted(mu), x.copy(), abs(float(point.value) - q),
        f"exact {what}: {curve.orbits} orbits by Newton on the CVODES flow map{message}",
        curve.orbits, time.perf_counter() - t0)


def _same_kind(a: str, b: str) -> bool:
    """Folds match folds; stability changes match stability changes (the HB may misname their kind)."""
    return (a == "fold") == (b == "fold")


def _by_harmonics(system, branch: Branch, point: SpecialPoint, theta, opts, t0, why) -> Certification:
    """Locate the point again on the HB series at 2R, 4R, ... until it settles."""
    from .continuation import ContinuationOptions, continue_branch
    from .orbit import embed_coefficients, solve_orbit
    from .harmonic_balance import hb_functions

    if branch.parameter != "mesh_frequency":
        return _failed(point, f"{why}; growing R is done for branches in the mesh frequency only", 0, t0)
    n = len(branch)
    i = min(max(point.index, 1), n - 1)
    ia, ib = max(i - 2, 0), min(i + 1, n - 1)
    lam_a, lam_b = float(branch.mesh_frequency[ia]), float(branch.mesh_frequency[ib])
    stability = {"cvodes": "cvodes", "none": None}.get(branch.stability_method, "product")
    previous = float(point.value)
    R = branch.harmonics
    tried = []
    found, settled = None, False
    while 2 * R <= opts.max_harmonics:
        R *= 2
        fns = hb_functions(system, harmonics=R, period_multiple=branch.period_multiple)
        start = solve_orbit(system, lam_a, initial_coefficients=branch.coefficients[ia], functions=fns, theta=theta)
        if not start.success:
            tried.append(f"R={R}: no orbit")
            break
        ya = np.concatenate([start.coefficients.ravel(), [lam_a]])
        yb = np.concatenate([embed_coefficients(branch.coefficients[ib], R).ravel(), [lam_b]])
        chord = float(np.linalg.norm(yb - ya))
        if chord == 0.0:
            break
        copts = ContinuationOptions(step=chord / 8, max_step=chord / 4, min_step=min(1e-6, chord / 1e4),
                                    max_points=60, locate_tol=opts.settle / 20, cross_check=False,
                                    corner_step=min(1e-3, chord / 8))
        travelled = {"s": 0.0}

        def far_enough(y, y_prev):
            travelled["s"] += float(np.linalg.norm(y - y_prev))
            return "passed the point" if travelled["s"] > 2.0 * chord else None

        lo, hi = min(lam_a, lam_b) - 0.05, max(lam_a, lam_b) + 0.05
        br = continue_branch(system, start, bounds=(max(lo, 1e-3), hi), theta=theta, options=copts,
                             stability=stability, functions=fns, initial_tangent=yb - ya, stop_condition=far_enough)
        cands = [p for p in br.special_points if _same_kind(p.kind, point.kind)]
        if not cands:
            tried.append(f"R={R}: not found")
            break
        same = [p for p in cands if p.kind == point.kind] or cands
        p = min(same, key=lambda p: abs(p.value - previous))
        tried.append(f"R={R}: {p.value:.7f}")
        settled = abs(p.value - previous) < opts.settle
        found, previous = (R, p), p.value
        if settled:
            break
    if found is None:
        return _failed(point, f"{why}; growing R: {', '.join(tried) or 'nothing tried'}", 0, t0)
    R, p = found
    note = "" if settled else f" (not settled to {opts.settle:g} up to R = {R})"
    mu = complex(p.multiplier)
    return Certification(
        f"harmonics R={R}", p.kind, float(p.value), float(p.mesh_frequency), mu, np.array([mu]),
        np.asarray(p.state),
        abs(float(point.value) - float(p.value)),
        f"{why}; located on the HB series at growing R: {', '.join(tried)}{note}; the multiplier is the "
        f"series' at R = {R}", 0, time.perf_counter() - t0)


def certify_special_point(system, branch: Branch, point: SpecialPoint, *, theta=None,
                          options: CertifyOptions | None = None) -> Certification:
    """Relocate one special point of ``branch`` on the exact orbit (see the module docstring).

    Takes the system (or model) the branch was traced on, the branch, one of its special
    points, the parameter vector of the branch (default ``system.theta``; for a branch in
    a model parameter, the other entries) and :class:`CertifyOptions`.  Returns a
    :class:`Certification`; a failure is ``method == "failed"``, not an exception.
    Raises ParameterError for bad arguments.
    """
    system = as_system(system)
    opts = options or CertifyOptions()
    if not isinstance(point, SpecialPoint):
        raise ParameterError(f"point must be a SpecialPoint, got {type(point).__name__}")
    if point.kind not in ("fold", "branch-point", "period-doubling", "neimark-sacker"):
        raise ParameterError(f"point: unknown kind {point.kind!r}")
    th = np.array(system.theta if theta is None else theta, dtype=float).ravel()
    if th.size != system.layout.size:
        raise ParameterError(f"theta must have {system.layout.size} entries, got {th.size}")
    index = _theta_index(system, branch.parameter)
    t0 = time.perf_counter()
    cert = _by_shooting(system, branch, point, index, th, opts, t0)
    if cert.success or not opts.harmonics:
        return cert
    fallback = _by_harmonics(system, branch, point, th, opts, t0, cert.message)
    return replace(fallback, orbits=cert.orbits + fallback.orbits)


def _certified_point(point: SpecialPoint, cert: Certification) -> SpecialPoint:
    if not cert.success:
        return replace(point, certified_value=None, certified_mesh_frequency=None, certified_kind=None,
                       exact_multiplier=None, exact_state=None, distance=None, certification="failed",
                       certification_message=cert.message)
    return replace(point, certified_value=cert.parameter, certified_mesh_frequency=cert.mesh_frequency,
                   certified_kind=cert.kind, exact_multiplier=complex(cert.multiplier), exact_state=cert.state,
                   distance=cert.distance, certification=cert.method, certification_message=cert.message)


def _note_coincident(points: list[SpecialPoint], tol: float = 1e-6) -> list[SpecialPoint]:
    """Say so where two HB points certify to one exact point.

    The HB bulk multipliers are not the derivative of the HB system, so near an HB fold
    they cross +1 a little off it and the continuation records a "branch-point" there;
    on the exact orbit both are the one fold.
    """
    out = list(points)
    for i, p in enumerate(points):
        if not p.certified or p.kind == "fold":
            continue
        for j, q in enumerate(points):
            if (j != i and q.certified and q.kind == "fold" and p.certified_kind in _PLUS_ONE
                    and abs(q.certified_value - p.certified_value) <= tol):
                out[i] = replace(out[i], certified_kind="fold", certification_message=(
                    f"{p.certification_message}; the same exact point as the fold certified at "
                    f"{q.certified_value:.7g} (HB fold at {q.value:.6g}): the HB {p.kind} is that fold seen "
                    "by the bulk multipliers off the HB fold"))
                break
    return out


def certify_branch(branch: Branch, system, *, theta=None, options: CertifyOptions | None = None) -> Branch:
    """The branch with every special point certified (:func:`certify_special_point`)."""
    if not isinstance(branch, Branch):
        raise ParameterError(f"branch must be a Branch, got {type(branch).__name__}")
    system = as_system(system)
    pts = [_certified_point(p, certify_special_point(system, branch, p, theta=theta, options=options))
           for p in branch.special_points]
    return replace(branch, special_points=tuple(_note_coincident(pts)))


def certify_special_points(branch_or_response, system, *, theta=None, options: CertifyOptions | None = None):
    """Certify the special points of a Branch, a FrequencyResponse or a sequence of branches.

    Returns an object of the same kind whose special points carry the certified location,
    the exact multiplier, the distance from the HB location and the method (see
    :class:`~gear_casadi.results.SpecialPoint`).  ``system`` is the MechanicalSystem (or
    model) the branches were traced on.
    """
    system = as_system(system)
    if isinstance(branch_or_response, Branch):
        return certify_branch(branch_or_response, system, theta=theta, options=options)
    # a FrequencyResponse (not imported: analysis.py imports this module)
    if is_dataclass(branch_or_response) and isinstance(getattr(branch_or_response, "branches", None), tuple):
        return replace(branch_or_response, branches=tuple(
            certify_branch(b, system, theta=theta, options=options) for b in branch_or_response.branches))
    if isinstance(branch_or_response, (list, tuple)):
        return type(branch_or_response)(certify_branch(b, system, theta=theta, options=options)
                                        for b in branch_or_response)
    raise ParameterError(f"expected a Branch, a FrequencyResponse or a sequence of branches, got "
                         f"{type(branch_or_response).__name__}")


#: A branch point with a multiplier this close to +1 is not shot by :func:`branch_distance`.
NEAR_ONE = 1e-3


def branch_distance(system, branch: Branch, *, points: int = 8, theta=None, samples: int = 1024) -> dict:
    """How far the HB orbits of a branch lie from the exact orbits, at ``points`` branch points.

    The points are spread evenly in arclength (both ends included).  At each, the orbit
    is shot from the series' x(0) and both are compared over one period at ``samples``
    times (:func:`gear_casadi.stability.shooting.orbit_distance`, all 2N states, in the
    model's dimensionless units).  A point with a multiplier within :data:`NEAR_ONE` of +1
    (a fold, or the start of a branch born at a period-doubling, where the period map has
    +1 and the exact orbit is not isolated: shooting there drifts or fails) is replaced by
    the nearest point in arclength that has none, when the branch has one.  Returns ``{"distance": the largest (NaN when no orbit
    could be shot), "samples": [[point index, parameter, distance or None], ...], "unmeasured": [why each
    None, ...], "measure": ...}``: a distance over the measured points only when "unmeasured" is not empty.
    """
    from ..stability.shooting import orbit_distance

    system = as_system(system)
    if isinstance(points, bool) or not isinstance(points, int) or points < 1:
        raise ParameterError(f"points must be a positive integer, got {points!r}")
    th = np.array(system.theta if theta is None else theta, dtype=float).ravel()
    index = _theta_index(system, branch.parameter)
    n = len(branch)
    arc = np.asarray(branch.arclength, dtype=float)
    targets = np.linspace(arc[0], arc[-1], min(points, n))
    picked = [int(np.argmin(np.abs(arc - a))) for a in targets]
    mu = np.asarray(branch.multipliers)
    if mu.ndim == 2 and mu.shape[1] and np.all(np.isfinite(mu)):
        shootable = np.min(np.abs(mu - 1.0), axis=1) >= NEAR_ONE
        if shootable.any():
            order = np.flatnonzero(shootable)
            picked = [i if shootable[i] else int(order[np.argmin(np.abs(arc[order] - arc[i]))]) for i in picked]
    picked = sorted(set(picked))
    out, worst, unmeasured = [], -math.inf, []
    for i in picked:
        thi = th.copy()
        if index is not None:
            thi[index] = branch.parameter_values[i]
        d = orbit_distance(system, branch.coefficients[i], float(branch.mesh_frequency[i]),
                           branch.period_multiple, theta=thi, samples=samples)
        value = d.absolute if d.success else None
        out.append([i, float(branch.parameter_values[i]), value])
        if value is not None:
            worst = max(worst, value)
        else:
            unmeasured.append(f"point {i}: {d.message}")
    return {"distance": worst if math.isfinite(worst) else math.nan, "samples": out, "unmeasured": unmeasured,
            "measure": f"max over t and all {system.n_state} states of |x_HB(t) - x_shoot(t)| (one period, "
                       f"{samples} times) at {len(picked)} branch points spread in arclength"}
