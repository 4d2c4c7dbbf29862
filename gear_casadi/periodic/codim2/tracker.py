"""The continuation of a curve of special points in (Lambda, p), its codim-2 points, and the switches at them.

:func:`continue_special_point` follows a fold, period-doubling or Neimark-Sacker point by
pseudo-arclength continuation of the :class:`~gear_casadi.periodic.codim2.augmented.AugmentedSystem`,
detecting and locating the codimension-two points along the way; :func:`switch_at_codim2`
starts the other curve through a fold-flip or a 1:1 / 1:2 resonance, :func:`codim2_switches`
lists where that is still to be done, :func:`curve_crossings` solves where a curve crosses
a value of p.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np

from ...deprecation import renamed_keywords
from ...errors import ConvergenceError, ParameterError
from ...limits import check_periodic
from ...progress import as_meter
from ...stability.floquet import FloquetSolver
from ..bracket import falsi_point, illinois_update, try_point
from ..harmonic_balance import hb_functions
from ..orbit import embed_coefficients, solve_orbit
from .augmented import AugmentedSystem
from .checks import contact_margin, shooting_check
from .criticality import period_doubling_criticality
from .curve import CURVE_KINDS, Codim2Point, CurveOptions, SpecialPointCurve
from .parameters import ParameterMap
from .testfunctions import CriticalMatrix, null_vectors

__all__ = ["codim2_switches", "continue_special_point", "curve_crossings", "switch_at_codim2"]

_RESONANCES = {"resonance-1:1": 0.0, "resonance-1:2": math.pi, "resonance-1:3": 2 * math.pi / 3,
               "resonance-1:4": math.pi / 2}


def _initial_extra(kind, mult, fns, lam):
    """beta of a Neimark-Sacker point from its multiplier exp(i beta T)."""
    if kind != "neimark-sacker":
        return np.zeros(0)
    T = 2 * np.pi / fns.fundamental(lam)
    ang = abs(float(np.angle(mult))) if mult is not None and np.isfinite(mult) else 0.5 * np.pi
    return np.array([ang / T])



@renamed_keywords(bounds="value_range", mesh_bounds="mesh_frequency_range")
def continue_special_point(
    source,
    point,
    parameter: str,
    *,
    value: float,
    value_range: tuple[float, float],
    direction: int = 0,
    **kw,
) -> SpecialPointCurve:
    """Follow a located special point in (Lambda, p) until the curve leaves the box.

    Parameters
    ----------
    source : GearTrainModel or MechanicalSystem
        See :class:`ParameterMap` (a system takes theta entries such as ``"force[0]"``).
    point : SpecialPoint
        A fold, period-doubling or Neimark-Sacker point of an eta-T branch traced at
        ``parameter = value`` (its ``coefficients``, ``mesh_frequency``, ``kind``,
        ``period_multiple`` and ``multiplier`` are used).
    value_range : (low, high) of p;  mesh_frequency_range : (low, high) of Lambda (default
        (0.05, 20)).  The curve ends where it leaves this box (the end corrected onto the edge,
        a ``boundary`` point).  The old names ``bounds`` and ``mesh_bounds`` are deprecated.
    direction : +1 / -1: start with p increasing / decreasing; 0: into the box from a seed on
        an edge of it, both ways (joined into one curve) from a seed inside.
    harmonics, samples : of the eta-T series (default: the seed's R; the default samples).
    overrides : fixed other study parameters (with a model).
    options : :class:`CurveOptions`.
    parameter_map : a :class:`ParameterMap` to reuse (its cache of systems).
    progress : a meter of :mod:`gear_casadi.progress`; ``label`` prefixes its text.
    stop_at : (kind, Lambda, p) of other seeds: the curve ends ("returned") when it comes
        back to one of them (e.g. the other period-doubling of a tongue at the seed's p).

    Returns
    -------
    SpecialPointCurve

    Raises
    ------
    ConvergenceError
        When the augmented system cannot be solved at the seed.
    ParameterError
        For a bad argument.
    """
    lo, hi = float(min(value_range)), float(max(value_range))
    v = float(value)
    inside = lo < v < hi and min(v - lo, hi - v) > 1e-9 * max(1.0, abs(hi - lo))
    if direction != 0 or not inside:
        return _continue_one_way(source, point, parameter, value=value, value_range=value_range, direction=direction,
                                 **kw)
    up = _continue_one_way(source, point, parameter, value=value, value_range=value_range, direction=1, **kw)
    if up.end in ("closed", "interrupted"):
        return up
    down = _continue_one_way(source, point, parameter, value=value, value_range=value_range, direction=-1, **kw)
    return _join_curves(down, up)


def _join_curves(down: SpecialPointCurve, up: SpecialPointCurve) -> SpecialPointCurve:
    """One curve from the two halves traced from the same seed: ``down`` reversed, then ``up``."""
    L = len(down)

    def flip_index(i, located):
        return (L - i) if located else (L - 1 - i)

    def cat(a, b):
        if a is None or b is None:
            return None
        return np.concatenate([np.asarray(a)[::-1], np.asarray(b)[1:]], axis=0)

    pts = [replace(q, index=max(flip_index(q.index, q.kind != "boundary"), 0)) for q in down.codim2]
    pts += [replace(q, index=q.index + L - 1) for q in up.codim2]
    crit = [{**c, "index": L - 1 - c["index"]} for c in down.criticality]
    crit += [{**c, "index": c["index"] + L - 1} for c in up.criticality if c["index"] > 0]
    checks = [{**c, "index": L - 1 - c.get("index", 0)} for c in down.checks if c.get("index", 0) > 0]
    checks += [{**c, "index": c.get("index", 0) + L - 1} for c in up.checks]
    order = ["boundary", "returned", "closed", "degenerate", "max-points", "min-step", "failed", "interrupted"]
    ends = sorted((down.end, up.end), key=lambda e: order.index(e) if e in order else len(order))
    return replace(
        up, mesh_frequency=cat(down.mesh_frequency, up.mesh_frequency), values=cat(down.values, up.values),
        coefficients=cat(down.coefficients, up.coefficients), multipliers=cat(down.multipliers, up.multipliers),
        beta_T=cat(down.beta_T, up.beta_T), contact_loss=cat(down.contact_loss, up.contact_loss),
        codim2=tuple(sorted(pts, key=lambda q: q.index)), checks=tuple(checks),
        criticality=tuple(sorted(crit, key=lambda c: c["index"])),
        gaps=tuple((L - i, h) for i, h in down.gaps) + tuple((i + L - 1, h) for i, h in up.gaps),
        success=down.success and up.success, message=f"{down.message}; {up.message}", end=ends[-1],
        elapsed=down.elapsed + up.elapsed)


def _continue_one_way(
    source,
    point,
    parameter: str,
    *,
    value: float,
    value_range: tuple[float, float],
    mesh_frequency_range: tuple[float, float] = (0.05, 20.0),
    harmonics: int | None = None,
    samples: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    options: CurveOptions | None = None,
    direction: int = 0,
    parameter_map: ParameterMap | None = None,
    progress=None,
    label: str = "",
    stop_at: Sequence[tuple[str, float, float]] = (),
) -> SpecialPointCurve:
    """:func:`continue_special_point` in one direction (``direction`` 0: into the box)."""
    kind = getattr(point, "kind", None)
    if kind not in CURVE_KINDS:
        raise ParameterError(f"point must be a fold, period-doubling or Neimark-Sacker point, got {kind!r}")
    opts = options or CurveOptions()
    meter = as_meter(progress)
    pmap = parameter_map or ParameterMap(source, parameter, overrides)
    lo, hi = float(min(value_range)), float(max(value_range))
    if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
        raise ParameterError(f"value_range must be two different finite numbers, got {value_range!r}")
    llo, lhi = float(min(mesh_frequency_range)), float(max(mesh_frequency_range))
    value = float(value)
    system = pmap.system(value)
    check_periodic(system, "continuation of special points (codimension 2)")
    coeffs = np.asarray(point.coefficients, dtype=float)
    R = harmonics or (coeffs.shape[1] - 1) // 2
    eta = int(point.period_multiple)
    fns = hb_functions(system, harmonics=R, period_multiple=eta, samples=samples)
    test = CriticalMatrix(kind, system, fns)
    p_scale = hi - lo
    aug = AugmentedSystem(test, pmap, fns, p_scale, system.forcing_scale)
    t_start = time.perf_counter()

    # the seed: Newton on [S; g] at fixed p (n + width equations in U, Lambda, extra)
    c0 = embed_coefficients(coeffs, R)
    lam0 = float(point.mesh_frequency)
    orbit = solve_orbit(system, lam0, initial_coefficients=c0, functions=fns, tol=opts.tol)
    if not orbit.success:
        raise ConvergenceError(f"the {eta}T orbit of the {kind} point at mesh_frequency = {lam0:.6g} did not "
                               f"converge: {orbit.message}")
    extra0 = _initial_extra(kind, getattr(point, "multiplier", None), fns, lam0)
    y = np.concatenate([orbit.coefficients.ravel(), [lam0, value / p_scale], extra0])
    aug.init_borders(y)
    e_p = np.zeros(aug.size)
    e_p[aug.n + 1] = 1.0
    y, ok, _, info, DF = aug.newton(y, e_p, value / p_scale, tol=opts.tol, max_iter=opts.max_iter + 8)
    if not ok:
        # re-border at the Newton result and try once more (a poor seed location)
        aug.init_borders(y)
        y, ok, _, info, DF = aug.newton(y, e_p, value / p_scale, tol=opts.tol, max_iter=opts.max_iter + 8)
    if not ok:
        raise ConvergenceError(f"the {kind} point at mesh_frequency = {lam0:.6g}, {parameter} = {value:g} could "
                               "not be refined on the augmented system")
    aug.accept(y, info["v"], info["w"])
    # first tangent: into the box
    if direction == 0:
        direction = 1 if (hi - value) >= (value - lo) else -1
    t = aug.tangent(DF, e_p)
    if t[aug.n + 1] * direction < 0:
        t = -t

    tracker = _Tracker(kind, system, pmap, fns, aug, opts)
    tracker.add(y, t, info)
    ds = opts.step
    end, message, success = "max-points", f"stopped at max_points = {opts.max_points}", True
    box = (llo, lhi, lo, hi)
    arclength = 0.0
    try:
        while len(tracker.y) < opts.max_points:
            y_prev, t_prev = tracker.y[-1], tracker.t[-1]
            y_pred = y_prev + ds * t_prev
            y_new, ok, it, info, DF = aug.newton(y_pred, t_prev, float(t_prev @ y_pred), tol=opts.tol,
                                                 max_iter=opts.max_iter)
            if ok:
                t_new = aug.tangent(DF, t_prev)
                drift = float(np.linalg.norm(y_new - y_pred))
                cos = float(t_new @ t_prev)
                if ds > opts.corner_step and (drift > opts.max_drift * ds or cos < opts.min_cos_angle):
                    ok = False
                elif ds <= opts.corner_step:
                    # a corner of the sampled system: the test function jumps there, and the
                    # zero set with it; the point across the gap is accepted if it lies ahead
                    ahead = float((y_new - y_prev) @ t_prev)
                    ok = cos > 0 and ahead > 0 and drift <= opts.max_jump
                    if ok and drift > 5 * ds:
                        tracker.jumps.append((len(tracker.y), drift))
            if not ok:
                ds *= opts.shrink
                if ds < opts.min_step:
                    leap = _leap(aug, y_prev, t_prev, opts)
                    if leap is not None:
                        y_new, t_new, info, DF, it = leap
                        tracker.jumps.append((len(tracker.y), float(np.linalg.norm(y_new - y_prev))))
                        ds = opts.corner_step * 10
                        ok = True
                if not ok and ds < opts.min_step:
                    end, success = "min-step", False
                    message = (f"step fell below min_step = {opts.min_step:g} at mesh_frequency = "
                               f"{y_prev[aug.n]:.6g}, {parameter} = {aug.p_of(y_prev):.6g}")
                    break
                if not ok:
                    continue
            lam_new, p_new = float(y_new[aug.n]), aug.p_of(y_new)
            outside = lam_new < llo or lam_new > lhi or p_new < lo or p_new > hi
            if outside:
                hit = _onto_box(aug, y_prev, y_new, box, opts)
                if hit is not None:
                    y_new, info, DF = hit
                    t_new = aug.tangent(DF, t_prev)
            arclength += float(np.linalg.norm(y_new - y_prev))
            aug.accept(y_new, info["v"], info["w"])
            tracker.add(y_new, t_new, info)
            tracker.detect()
            meter.update(min(1.0, len(tracker.y) / opts.max_points),
                         f"{label}{kind}: Lambda = {lam_new:.4f}, {parameter} = {aug.p_of(y_new):.4g}")
            if outside:
                end = "boundary"
                message = (f"left the box at mesh_frequency = {y_new[aug.n]:.6g}, {parameter} = "
                           f"{aug.p_of(y_new):.6g}")
                tracker.boundary()
                break
            margin = tracker.tests[-1]["margin"]
            if kind == "fold" and np.isfinite(margin) and margin > 0:
                # the orbit keeps contact: its neighbourhood is linear, where a branch has no fold
                # (it is vertical, every orbit on it with a multiplier +1): beyond the grazing
                # point just located the test function vanishes identically
                end = "degenerate"
                message = (f"the fold's orbit keeps contact from mesh_frequency = {lam_new:.6g}, {parameter} = "
                           f"{p_new:.6g}: a linear neighbourhood, no fold beyond")
                break
            why = tracker.returned(stop_at, arclength)
            if why:
                end, message = why
                break
            if it <= opts.fast_iterations:
                ds = min(ds * opts.growth, opts.max_step)
    except KeyboardInterrupt:
        end, success, message = "interrupted", False, f"interrupted after {len(tracker.y)} points"
    return tracker.result(parameter, (lam0, value), success, message, end, time.perf_counter() - t_start)


def _leap(aug: AugmentedSystem, y_prev, t_prev, opts):
    """Cross a gap of the sampled system's curve: predictor steps well beyond the corner.

    Where a time sample crosses a backlash edge the test function jumps, and with it the zero
    set: the curve of the sampled system has a gap there, which a short step cannot cross.
    Steps of 1e-3 ... 3e-2 are tried; the first whose corrector converges close to its
    predictor, with a tangent still pointing the same way, is taken.
    """
    for h in (1e-3, 3e-3, 1e-2, 3e-2):
        y_pred = y_prev + h * t_prev
        y, ok, it, info, DF = aug.newton(y_pred, t_prev, float(t_prev @ y_pred), tol=opts.tol,
                                         max_iter=opts.max_iter + 4)
        if not ok:
            continue
        t = aug.tangent(DF, t_prev)
        if np.linalg.norm(y - y_pred) <= 0.5 * h and float(t @ t_prev) > 0.5:
            return y, t, info, DF, it
    return None


def _onto_box(aug: AugmentedSystem, y_in, y_out, box, opts):
    """Correct the first point outside the box onto the edge it crossed (Newton with that coordinate fixed)."""
    llo, lhi, lo, hi = box
    n = aug.n
    lam_in, p_in = float(y_in[n]), aug.p_of(y_in)
    lam_out, p_out = float(y_out[n]), aug.p_of(y_out)
    cands = []
    for idx, a, b, bound in ((n, lam_in, lam_out, llo), (n, lam_in, lam_out, lhi),
                             (n + 1, p_in, p_out, lo), (n + 1, p_in, p_out, hi)):
        if (a - bound) * (b - bound) < 0 or b == bound:
            frac = (bound - a) / (b - a) if b != a else 1.0
            cands.append((frac, idx, bound))
    if not cands:
        return None
    frac, idx, bound = min(cands)
    row = np.zeros(aug.size)
    row[idx] = 1.0
    target = bound if idx == n else bound / aug.ps
    guess = y_in + frac * (y_out - y_in)
    y, ok, _, info, DF = aug.newton(guess, row, target, tol=opts.tol, max_iter=opts.max_iter + 4)
    return (y, info, DF) if ok else None


class _Tracker:
    """The accepted points of one curve, its test functions and the located codim-2 points."""

    def __init__(self, kind, system, pmap, fns, aug, opts):
        self.kind = kind
        self.system = system
        self.pmap = pmap
        self.fns = fns
        self.aug = aug
        self.opts = opts
        self.y: list[np.ndarray] = []
        self.t: list[np.ndarray] = []
        self.tests: list[dict] = []
        self.mult: list = []
        self.codim2: list[Codim2Point] = []
        self.jumps: list[tuple[int, float]] = []  # (index, size) of the gaps crossed at corners
        self.loss: list[bool] = []  # whether the orbit at each point opens a clearance
        self.N = system.n_dof
        self._floquet = None
        self._other = None  # the test of the other kind (fold-flip)
        if kind == "fold":
            self._other = CriticalMatrix("period-doubling", system, fns)
        elif kind == "period-doubling":
            self._other = CriticalMatrix("fold", system, fns)

    # -- per point
    def floquet(self, u, lam, th):
        if not self.opts.multipliers:
            return None
        if self._floquet is None:
            self._floquet = FloquetSolver(self.system, period_multiple=self.fns.period_multiple,
                                          harmonics=self.fns.harmonics, method="product")
        try:
            res = self._floquet.compute(u.reshape(self.N, -1), lam, theta=th)
        except Exception:  # noqa: BLE001 - a failed bulk computation leaves NaN, never stops a curve
            return np.full(2 * self.N, np.nan + 0j)
        return np.asarray(res.multipliers, dtype=complex)

    def test_values(self, y, t, info) -> dict:
        aug = self.aug
        u, lam, p, e = aug.split(y)
        th = info["theta"]
        out = {"t_lam": float(t[aug.n]), "t_p": float(t[aug.n + 1]),
               "margin": contact_margin(self.pmap.system(p), u.reshape(self.N, -1), lam, th, self.fns)}
        v, w = info["v"][:, 0], info["w"][:, 0]
        if self.kind == "fold":
            gU, _, _, _ = self.aug.test.second(u, lam, th, e, v, w, np.zeros_like(th))
            out["cusp"] = float(gU @ v) / (np.linalg.norm(v) ** 2 * np.linalg.norm(w))
        if self._other is not None:
            out["other"] = float(np.linalg.slogdet(self._other.matrix(u, lam, th, e))[0])
        if self.kind == "neimark-sacker":
            T = 2 * np.pi / self.fns.fundamental(lam)
            out["beta_T"] = float(abs(e[0]) * T)
        return out

    def add(self, y, t, info):
        self.y.append(y.copy())
        self.t.append(t.copy())
        self.tests.append(self.test_values(y, t, info))
        u, lam, p, e = self.aug.split(y)
        self.mult.append(self.floquet(u, lam, info["theta"]))
        self.loss.append(bool(self.tests[-1]["margin"] < 0))

    # -- detection between the last two points
    def detect(self):
        a, b = self.tests[-2], self.tests[-1]
        i = len(self.y) - 1
        found = []
        turn_p = a["t_p"] * b["t_p"] < 0
        turn_lam = a["t_lam"] * b["t_lam"] < 0
        if self.kind == "fold":
            cusp_sign = a["cusp"] * b["cusp"] < 0
            if turn_p and (turn_lam or cusp_sign):
                found.append(("cusp", "cusp" if cusp_sign else "t_p"))
            elif turn_p and self._steady_turn(i):
                found.append(("isola", "t_p"))
        elif turn_p:
            found.append(("tip", "t_p"))
        if "other" in a and a["other"] * b["other"] < 0:
            found.append(("fold-flip", "other"))
        if np.isfinite(a["margin"]) and (a["margin"] < 0) != (b["margin"] < 0):
            found.append(("grazing", "margin"))
        if self.kind == "neimark-sacker":
            for name, target in _RESONANCES.items():
                fa, fb = a["beta_T"] - target, b["beta_T"] - target
                if fa * fb < 0 or (fb == 0.0):
                    found.append((name, name))
        for typ, key in found:
            self._locate(typ, key, i)

    def _steady_turn(self, i: int, *, points: int = 3, rise: float = 2e-3) -> bool:
        """Whether p rose (or fell) steadily over the ``points`` points before ``i`` by ``rise`` (scaled).

        A fold curve of impacting orbits wiggles in p where samples cross the backlash edges; a
        turn in p that is not preceded by a steady stretch is such a wiggle, not an isola point.
        """
        if i < points:
            return False
        p = np.array([y[self.aug.n + 1] for y in self.y[i - points:i]])
        d = np.diff(p)
        return bool((np.all(d > 0) or np.all(d < 0)) and abs(p[-1] - p[0]) > rise)

    def _steady_after(self, i: int, *, points: int = 3, rise: float = 2e-3) -> bool:
        """As :meth:`_steady_turn`, over the points from ``i`` on (True where the curve ends first)."""
        p = np.array([y[self.aug.n + 1] for y in self.y[i:i + points]])
        if len(p) < points:
            return True
        d = np.diff(p)
        return bool((np.all(d > 0) or np.all(d < 0)) and abs(p[-1] - p[0]) > rise)

    def _test_of(self, key, y, t, info):
        vals = self.test_values(y, t, info)
        if key in _RESONANCES:
            return vals["beta_T"] - _RESONANCES[key]
        if key == "other" and self.kind == "fold":
            # the bordered PD test with frozen borders: smooth, unlike the sign of a determinant
            return vals["other_smooth"] if "other_smooth" in vals else vals["other"]
        return vals[key]

    def _locate(self, typ, key, i):
        aug, opts = self.aug, self.opts
        y0, t0, y1 = self.y[i - 1], self.t[i - 1], self.y[i]
        borders = aug.borders()
        smooth = None
        if key == "other":
            smooth = self._smooth_other(y0)

        def f_at(y, t, info):
            if smooth is not None:
                return smooth(y, info)
            return self._test_of(key, y, t, info)

        chord = float(t0 @ (y1 - y0))

        def at(s):
            # predictor on the chord between the two points (closer to the curve than the tangent)
            yp = y0 + (s / chord) * (y1 - y0) if chord != 0 else y0 + s * t0
            y, ok, _, info, DF = aug.newton(yp, t0, float(t0 @ yp), tol=opts.tol, max_iter=opts.max_iter + 4)
            if not ok:
                return None
            t = aug.tangent(DF, t0)
            return y, t, info

        a, b = 0.0, float(t0 @ (y1 - y0))
        ra = at(a)
        rb = at(b)
        if ra is None or rb is None:
            aug.restore(borders)
            return
        fa, fb = f_at(*ra), f_at(*rb)
        best = rb
        side = 0
        if fa * fb > 0:
            aug.restore(borders)
            best = ra if abs(fa) < abs(fb) else rb
        else:
            for _ in range(60):
                if abs(b - a) <= opts.locate_tol:
                    break
                s, r = try_point(at, falsi_point(a, fa, b, fb), a, b)
                if r is None:
                    break
                best = r
                fs = f_at(*r)
                if fs == 0.0:
                    break
                a, fa, b, fb, side = illinois_update(a, fa, b, fb, s, fs, side)
        aug.restore(borders)
        y, t, info = best
        self.codim2.append(self._point(typ, i, y, info))

    def _smooth_other(self, y0):
        """The bordered test of the other kind, borders frozen at y0 (a continuous sign change)."""
        aug = self.aug
        u, lam, p, e = aug.split(y0)
        th = self.pmap.theta(p)
        M0 = self._other.matrix(u, lam, th, e)
        mat = self._other.matrix
        c, b = null_vectors(M0, 1)

        def f(y, info):
            u, lam, p, e = aug.split(y)
            M = mat(u, lam, info["theta"], e)
            m = M.shape[0]
            Bm = np.zeros((m + 1, m + 1))
            Bm[:m, :m], Bm[:m, m], Bm[m, :m] = M, b[:, 0], c[:, 0]
            rhs = np.zeros(m + 1)
            rhs[m] = 1.0
            return float(np.linalg.solve(Bm, rhs)[m])

        return f

    def _point(self, typ, index, y, info, detail=None) -> Codim2Point:
        aug = self.aug
        u, lam, p, e = aug.split(y)
        th = info["theta"]
        coeffs = u.reshape(self.N, -1).copy()
        det = dict(detail or {})
        if self.kind == "neimark-sacker":
            det["beta_T"] = float(abs(e[0]) * 2 * np.pi / self.fns.fundamental(lam))
        check = None
        if self.opts.check:
            check = shooting_check(self.kind, self.pmap.system(p), coeffs, lam, th, self.fns,
                                    det.get("beta_T"), certify=self.opts.certify)
        return Codim2Point(kind=typ, mesh_frequency=lam, value=p, index=index, coefficients=coeffs,
                           multipliers=self.floquet(u, lam, th), check=check, detail=det)

    def boundary(self):
        y = self.y[-1]
        u, lam, p, e = self.aug.split(y)
        info = {"theta": self.pmap.theta(p)}
        self.codim2.append(self._point("boundary", len(self.y) - 1, y, info))

    def returned(self, stop_at, arclength):
        """Back at another seed (same kind), or closed on the curve's own start."""
        aug = self.aug
        if len(self.y) < 3:
            return None
        y0, y1 = self.y[-2], self.y[-1]
        lam1, p1 = float(y1[aug.n]), aug.p_of(y1)
        lam0, p0 = float(y0[aug.n]), aug.p_of(y0)
        for kind, lam_s, p_s in stop_at:
            if kind != self.kind:
                continue
            # the seed's p lies between the last two points and Lambda agrees there
            if (p0 - p_s) * (p1 - p_s) <= 0 and p1 != p0:
                f = (p_s - p0) / (p1 - p0)
                lam_x = lam0 + f * (lam1 - lam0)
                if abs(lam_x - lam_s) < 2e-3 * max(1.0, abs(lam_s)):
                    return "returned", (f"returned to the {self.kind} point at mesh_frequency = {lam_s:.6g}, "
                                        f"{self.pmap.name} = {p_s:.6g}")
        # closed curve: back through the first point after a while
        start = self.y[0]
        d = y1 - y0
        h = float(np.linalg.norm(d))
        if arclength > 20 * self.opts.step + 3 * h and h > 0:
            wv = start - y0
            a = min(max(float(wv @ d) / (h * h), 0.0), 1.0)
            if np.linalg.norm(wv - a * d) < 0.25 * h:
                return "closed", "closed curve: returned to its start"
        return None

    def result(self, parameter, seed, success, message, end, elapsed) -> SpecialPointCurve:
        aug = self.aug
        Y = np.array(self.y)
        n = aug.n
        coeffs = Y[:, :n].reshape(len(Y), self.N, -1)
        mult = None
        if self.opts.multipliers:
            mult = np.array(self.mult, dtype=complex)
        beta_T = None
        if self.kind == "neimark-sacker":
            beta_T = np.array([tv["beta_T"] for tv in self.tests])
        checks = []
        if self.opts.check:
            for k in (0, len(Y) - 1) if len(Y) > 1 else (0,):
                u, lam, p, e = aug.split(Y[k])
                th = self.pmap.theta(p)
                bt = None if beta_T is None else float(beta_T[k])
                c = shooting_check(self.kind, self.pmap.system(p), coeffs[k], lam, th, self.fns, bt,
                                    certify=self.opts.certify)
                c.update(index=k, parameter=p)
                checks.append(c)
        codim2 = sorted((q for q in self.codim2 if q.kind != "isola" or self._steady_after(q.index)),
                        key=lambda q: q.index)
        crit: list[dict] = []
        if self.kind == "period-doubling" and self.opts.criticality > 0 and len(Y) > 1:
            crit = self._criticality()
            codim2 = sorted(codim2 + self._gpd(crit), key=lambda q: q.index)
        return SpecialPointCurve(
            kind=self.kind, parameter=parameter, mesh_frequency=Y[:, n].copy(),
            values=Y[:, n + 1] * aug.ps, period_multiple=self.fns.period_multiple, harmonics=self.fns.harmonics,
            coefficients=coeffs, multipliers=mult, beta_T=beta_T, codim2=tuple(codim2), checks=tuple(checks),
            criticality=tuple(crit), seed=(float(seed[0]), float(seed[1])), success=success, message=message,
            end=end, elapsed=elapsed, gaps=tuple(self.jumps), contact_loss=np.array(self.loss, dtype=bool))

    def _criticality_at(self, i: int) -> dict:
        u, lam, p, e = self.aug.split(self.y[i])
        try:
            c = period_doubling_criticality(self.pmap.system(p), u.reshape(self.N, -1), lam, fns=self.fns)
        except (ConvergenceError, ParameterError, np.linalg.LinAlgError) as exc:
            c = {"criticality": "unknown", "message": str(exc)}
        c.update(index=int(i), mesh_frequency=float(lam), parameter=float(p))
        return c

    def _criticality(self) -> list[dict]:
        """Estimates at ``opts.criticality`` points along the curve, each change refined to adjacent points."""
        k = self.opts.criticality
        n_pts = len(self.y)
        idx = sorted(set(np.linspace(0, n_pts - 1, max(2, k)).round().astype(int).tolist()))
        est = {i: self._criticality_at(i) for i in idx}
        known = lambda c: c["criticality"] in ("supercritical", "subcritical")  # noqa: E731
        changed = True
        while changed:
            changed = False
            ks = sorted(i for i in est if known(est[i]))
            for a, b in zip(ks, ks[1:]):
                if est[a]["criticality"] != est[b]["criticality"]:
                    untried = [j for j in range(a + 1, b) if j not in est]
                    if untried:
                        mid = untried[len(untried) // 2]
                        est[mid] = self._criticality_at(mid)
                        changed = True
                        break
        return [est[i] for i in sorted(est)]

    def _gpd(self, crit) -> list[Codim2Point]:
        """A change of criticality between two adjacent estimates: a generalised period-doubling there.

        An interior estimate that disagrees with both its neighbours is taken for noise (a
        corner of the sampled 2 eta-T branch deciding its first bend) and not reported.
        """
        pts = []
        known = [c for c in crit if c["criticality"] in ("supercritical", "subcritical")]
        kinds = [c["criticality"] for c in known]
        known = [c for j, c in enumerate(known)
                 if not (0 < j < len(known) - 1 and kinds[j - 1] == kinds[j + 1] != kinds[j])]
        for c in crit:
            c["noise"] = c["criticality"] in ("supercritical", "subcritical") and c not in known
        for a, b in zip(known, known[1:]):
            if a["criticality"] != b["criticality"]:
                i = b["index"]
                u, lam, p, e = self.aug.split(self.y[i])
                info = {"theta": self.pmap.theta(p)}
                pts.append(self._point("generalised-period-doubling", i, self.y[i], info,
                                       {"between": [a["index"], b["index"]],
                                        "bracket_mesh_frequency": [a["mesh_frequency"], b["mesh_frequency"]],
                                        "bracket_parameter": [a["parameter"], b["parameter"]],
                                        "located": "between two adjacent curve points"}))
        return pts


_SWITCHES = {("fold-flip", "fold"): ("period-doubling", -1.0), ("fold-flip", "period-doubling"): ("fold", 1.0),
             ("resonance-1:2", "neimark-sacker"): ("period-doubling", -1.0),
             ("resonance-1:1", "neimark-sacker"): ("fold", 1.0)}


@dataclass(frozen=True)
class _Seed:
    """A special point to start a curve from (the fields :func:`continue_special_point` reads)."""

    kind: str
    mesh_frequency: float
    coefficients: np.ndarray
    period_multiple: int
    multiplier: complex


@renamed_keywords(bounds="value_range", mesh_bounds="mesh_frequency_range")
def switch_at_codim2(source, curve: SpecialPointCurve, point: Codim2Point, *, value_range: tuple[float, float],
                     mesh_frequency_range: tuple[float, float], overrides: Mapping[str, Any] | None = None,
                     options: CurveOptions | None = None, parameter_map: ParameterMap | None = None,
                     progress=None) -> SpecialPointCurve:
    """The other curve through a codimension-two point of ``curve``, followed both ways from it.

    At a ``fold-flip`` of a fold curve the period-doubling curve of the same orbit passes
    (and the fold curve through one found on a period-doubling curve); at a 1:2 resonance of a
    Neimark-Sacker curve the period-doubling curve, at a 1:1 resonance the fold curve.  The
    orbit of the point is the seed (its critical multiplier -1 or +1) and the new curve is
    followed from the point's value of p both ways within ``value_range`` x ``mesh_frequency_range``, as
    :func:`continue_special_point` does.  A generalised period-doubling emits the fold curve of
    the 2 eta-T branch, which is not switched onto here (start a chart with ``switch``).

    Raises ParameterError for a point where no curve is known to start, ConvergenceError when
    the new curve's seed does not converge.
    """
    key = (point.kind, curve.kind)
    if key not in _SWITCHES:
        known = ", ".join(f"{a} of a {b} curve" for a, b in _SWITCHES)
        raise ParameterError(f"no curve to switch onto at a {point.kind} point of a {curve.kind} curve "
                             f"(known: {known})")
    kind, mult = _SWITCHES[key]
    seed = _Seed(kind=kind, mesh_frequency=float(point.mesh_frequency),
                 coefficients=np.asarray(point.coefficients, dtype=float), period_multiple=curve.period_multiple,
                 multiplier=complex(mult))
    pmap = parameter_map or ParameterMap(source, curve.parameter, overrides)
    lo, hi = float(min(value_range)), float(max(value_range))
    return continue_special_point(source, seed, curve.parameter, value=float(np.clip(point.value, lo, hi)),
                                  value_range=value_range, mesh_frequency_range=mesh_frequency_range,
                                  harmonics=curve.harmonics,
                                  options=options, parameter_map=pmap, progress=progress)


@renamed_keywords(mesh_bounds="mesh_frequency_range", value_bounds="value_range")
def codim2_switches(curves: Sequence[SpecialPointCurve], *, mesh_frequency_range: tuple[float, float],
                    value_range: tuple[float, float], tol: float = 2e-3) -> list[tuple[int, Codim2Point]]:
    """The codim-2 points of ``curves`` from which :func:`switch_at_codim2` would start a new curve.

    ``(curve index, point)`` for every switchable point (see :func:`switch_at_codim2`) that no
    curve of the kind it leads to (same period) passes within ``tol`` of the box (scaled norm).
    """
    sl = abs(mesh_frequency_range[1] - mesh_frequency_range[0]) or 1.0
    sp = abs(value_range[1] - value_range[0]) or 1.0
    out = []
    for k, c in enumerate(curves):
        for q in c.codim2:
            target = _SWITCHES.get((q.kind, c.kind))
            if target is None:
                continue
            x = np.array([q.mesh_frequency / sl, q.value / sp])
            near = False
            for other in curves:
                if other.kind != target[0]:
                    continue
                if other.period_multiple != c.period_multiple or len(other) < 2:
                    continue
                P = np.column_stack([np.asarray(other.mesh_frequency) / sl, np.asarray(other.values) / sp])
                a, b = P[:-1], P[1:]
                d = b - a
                t = np.clip(np.einsum("ij,ij->i", x - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-300), 0, 1)
                if np.min(np.linalg.norm(a + t[:, None] * d - x, axis=1)) < tol:
                    near = True
                    break
            if not near and not any(abs(q.mesh_frequency - r.mesh_frequency) < tol * sl
                                    and abs(q.value - r.value) < tol * sp for _, r in out):
                out.append((k, q))
    return out



def curve_crossings(curve: SpecialPointCurve, value: float, source, *, overrides: Mapping[str, Any] | None = None,
                    parameter_map: ParameterMap | None = None, tol: float = 1e-10) -> list[float]:
    """The mesh frequencies where ``curve`` crosses ``parameter = value``, each solved exactly.

    Every segment of the curve that crosses the value gives a start (linear interpolation of
    its two points); the augmented system is then solved with p fixed at ``value`` (Newton,
    exact Jacobian), so the result is a point of the curve, not of its polyline.  A crossing
    whose Newton fails is left out.
    """
    pmap = parameter_map or ParameterMap(source, curve.parameter, overrides)
    system = pmap.system(value)
    fns = hb_functions(system, harmonics=curve.harmonics, period_multiple=curve.period_multiple)
    test = CriticalMatrix(curve.kind, system, fns)
    lam, p = np.asarray(curve.mesh_frequency), np.asarray(curve.values)
    ps = float(np.ptp(p)) or 1.0
    aug = AugmentedSystem(test, pmap, fns, ps, system.forcing_scale)
    out = []
    for i in range(1, len(curve)):
        if (p[i - 1] - value) * (p[i] - value) > 0 or p[i] == p[i - 1]:
            continue
        f = (value - p[i - 1]) / (p[i] - p[i - 1])
        u = (1 - f) * curve.coefficients[i - 1].ravel() + f * curve.coefficients[i].ravel()
        extra = np.zeros(test.n_extra)
        if curve.beta_T is not None:
            bt = (1 - f) * curve.beta_T[i - 1] + f * curve.beta_T[i]
            extra = np.array([bt * fns.fundamental(lam[i]) / (2 * np.pi)])
        y = np.concatenate([u, [(1 - f) * lam[i - 1] + f * lam[i], value / ps], extra])
        aug.init_borders(y)
        aug.forget_dtheta()
        row = np.zeros(aug.size)
        row[aug.n + 1] = 1.0
        y, ok, _, _, _ = aug.newton(y, row, value / ps, tol=tol, max_iter=20)
        if ok and not any(abs(y[aug.n] - x) < 1e-9 for x in out):
            out.append(float(y[aug.n]))
    return sorted(out)
