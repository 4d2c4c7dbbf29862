"""What kind of steady motion an integration settled on: periodic, quasi-periodic, chaotic or not settled.

One classification for every integration entry point (``simulate``, the sweeps, the
coexisting motions of the charts), from the stroboscopic section -- the states at
t = k P, P = ``excitation_period`` mesh periods -- and, where it was computed, the
largest Lyapunov exponent:

1. ``"periodic"``: the section repeats every m samples
   (:func:`gear_casadi.ni.periodicity.detect_period_multiple`); ``period_multiple`` is m.
2. ``"not settled"``: the detection finds the section still converging.
3. ``"chaotic"``: the largest Lyapunov exponent is positive beyond its estimation error,
   ``lyapunov > lyapunov_threshold = max(3 * lyapunov_error, 2 ln K / (K P))`` (K periods
   averaged; the error is the standard error of the exponent over :data:`LYAPUNOV_BLOCKS`
   sub-windows; the floor is the apparent exponent of a tangent that only grows like t^2,
   as along a torus with shear).  Where no section period is given (the sweeps and the
   coexisting motions, whose short averages carry no error) the threshold is 0.
4. ``"quasi-periodic"``: the section lies on ``curves`` closed curves visited in turn
   (c = 1 .. :data:`MAX_CURVES`): the samples x_{c k + j} of each j, projected onto a plane
   (pairs of their three leading principal directions, whitened, or of the coordinates; the
   one with the fewest violations below) and ordered by the angle around their centroid,
   form a simple closed curve mapped onto itself in order -- the successor of each point
   follows the successor of its neighbour (at most :data:`ORDER_VIOLATIONS` of the
   successors out of cyclic order), the curve goes all the way round (no angular gap
   above pi/2) and keeps away from its centroid.  The exponent, where known, is not
   above the threshold of 3.
   For an excitation with two base frequencies (a train with hunting-tooth counts: bases 1 and
   p/q of the reference mesh frequency, the section at the reference mesh's period), the excitation
   repeats exactly after q sections, so the torus forced by both bases has a section of q distinct
   points repeated: it is ``"quasi-periodic"`` with ``torus = "forced"``, one curve and the rotation
   number p/q exactly (:func:`forced_curve`) when the section repeats every q samples (also where
   a period test reaching q calls it qT), is not chaotic, and its points, ordered by the second
   base's phase, form a smooth closed curve: their high harmonics small (:data:`SMOOTH_CURVE`; the
   section confirms the rotation number).  A section that
   does not (several curves, chaos) takes the general test above, on one cycle of its distinct
   points where it repeats every c q samples.
5. ``"aperiodic"``: none of these (a period longer than ``max_period_multiple``, a torus
   of higher dimension, a section too short to tell, or no exponent to call it chaotic).

The **rotation number** of a torus is the mean angle by which the section advances per c
section periods, over 2 pi, in [0, 1): a weighted Birkhoff average of the angle advances
(weight exp(-1/(s(1-s))), Das, Saiki, Sander & Yorke 2017), which converges faster than
any power of the record length on a smooth invariant curve and slowly on a chaotic set;
``rotation_error`` is the difference between the averages over the two halves of the section.

:func:`combination_spectrum` fits the amplitudes of the recorded coordinates at the
combination frequencies k1 w1 + k2 w2 (|k1|, |k2| <= order) by a Hann-weighted least
squares fit; :func:`torus_frequency` tells which of the aliases (n +- rho) w1 / c of the
rotation number is the torus's second frequency by the spectrum's largest line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from fractions import Fraction

import numpy as np

from .._equality import ValueEquality
from ..errors import ParameterError
from .periodicity import DEFAULT_PERIOD_ATOL, DEFAULT_PERIOD_RTOL, PeriodDetection, PeriodStatus, detect_period_multiple

__all__ = [
    "CHAOS_Z", "LYAPUNOV_BLOCKS", "MAX_CURVES", "MIN_CURVE_POINTS", "ORDER_VIOLATIONS", "SMOOTH_CURVE",
    "CombinationSpectrum", "ForcedCurve", "Motion", "MotionClassification", "SectionCurves",
    "classify_motion", "combination_spectrum", "forced_curve", "lyapunov_estimate", "lyapunov_threshold",
    "motion_kind", "section_curves", "section_rotation", "torus_frequency",
]

#: Sub-windows over which the spread of the Lyapunov exponent estimates its error.
LYAPUNOV_BLOCKS = 8
#: Standard errors by which a positive exponent must exceed zero to call a motion chaotic.
CHAOS_Z = 3.0
#: Most closed curves a torus's section is tested for (a torus born from an mT orbit has m).
MAX_CURVES = 8
#: Fewest samples per curve for the closed-curve test.
MIN_CURVE_POINTS = 24
#: Largest share of successors out of cyclic order on a closed invariant curve (noise near
#: nearly coincident points; a chaotic section has about half).
ORDER_VIOLATIONS = 0.02
#: Largest share of the variance of a forced torus's section points, ordered by the second base's
#: phase, in their harmonics above a quarter of their number.  Points in no order: about 1/2 (0.44
#: to 0.6 for 67 random points); the hunting-tooth reducer's 67 points: 1e-13 to 1e-8 off resonance,
#: 0.04 at Lambda = 0.6 (contact loss next to the first mode: harmonics of the second base beyond
#: what 67 points resolve).
SMOOTH_CURVE = 0.1


class Motion(StrEnum):
    """The kinds of steady motion (plain strings: ``motion == "quasi-periodic"`` holds)."""

    PERIODIC = "periodic"
    QUASI_PERIODIC = "quasi-periodic"
    CHAOTIC = "chaotic"
    NOT_SETTLED = "not settled"
    APERIODIC = "aperiodic"


@dataclass(frozen=True, eq=False)
class SectionCurves(ValueEquality):
    """Result of :func:`section_curves`.

    ``closed``: the section lies on ``curves`` closed invariant curves (``curves`` is 0 when
    it does not); ``violations``: the largest share of successors out of cyclic order over
    the curves (for the smallest c tried when none passed); ``rotation_number`` (NaN when not
    closed): mean angle advance per ``curves`` section periods / 2 pi in [0, 1), in the
    orientation of the projection; ``rotation_error``: the two halves' averages apart.
    """

    closed: bool
    curves: int
    violations: float
    rotation_number: float
    rotation_error: float


def _weights(n: int) -> np.ndarray:
    s = (np.arange(n) + 0.5) / n
    with np.errstate(divide="ignore", over="ignore"):
        w = np.exp(-1.0 / (s * (1.0 - s)))
    return w / np.sum(w)


def _projections(Z: np.ndarray) -> list[np.ndarray]:
    """Candidate 2-D projections (K, 2) of centred, scaled samples: pairs of the three leading principal
    directions (whitened: an ellipse becomes a circle) and pairs of the coordinates themselves."""
    try:
        _, s, Vt = np.linalg.svd(Z, full_matrices=False)
    except np.linalg.LinAlgError:
        return []
    out = []
    if len(s) >= 2 and s[0] > 0 and s[1] > 1e-6 * s[0]:
        lead = [i for i in range(min(3, len(s))) if s[i] > 1e-6 * s[0]]
        out += [Z @ Vt[[i, j]].T / s[[i, j]] for a, i in enumerate(lead) for j in lead[a + 1:]]
    n = Z.shape[1]
    if n <= 12:
        spread = np.std(Z, axis=0)
        out += [Z[:, [i, j]] / spread[[i, j]] for i in range(n) for j in range(i + 1, n)
                if spread[i] > 0 and spread[j] > 0]
    return out


def _in_order(W: np.ndarray) -> tuple[float, np.ndarray] | None:
    """(share of successors out of cyclic order, angles) of one projection, or None if it cannot be a
    closed curve around its centroid."""
    K = len(W)
    r = np.hypot(W[:, 0], W[:, 1])
    if not np.median(r) > 0 or np.min(r) < 0.05 * np.median(r):
        return None  # the curve passes through its centroid: no angle to order it by
    phi = np.arctan2(W[:, 1], W[:, 0])
    order = np.argsort(phi)
    gaps = np.diff(np.r_[phi[order], phi[order[0]] + 2 * np.pi])
    if np.max(gaps) > 0.5 * np.pi:
        return None  # an arc, not a closed curve
    pos = np.empty(K, dtype=int)
    pos[order] = np.arange(K)
    q = np.asarray([pos[i + 1] for i in order if i + 1 < K])  # successors in the points' cyclic order
    descents = int(np.sum(np.diff(np.r_[q, q[0]]) < 0))
    return max(descents - 1, 0) / max(len(q) - 1, 1), phi


def _one_curve(Y: np.ndarray) -> tuple[float, float, float] | None:
    """(violations, rotation number, rotation error) of samples on one closed curve, or None if not closed.

    The projection with the fewest successors out of order is used (a curve folded in one plane
    is star-shaped around its centroid in another)."""
    Z = Y - Y.mean(axis=0)
    scale = np.max(np.abs(Z), axis=0)
    scale[scale == 0] = 1.0
    Z = Z / scale  # coordinates and velocities on one footing
    best = None
    for W in _projections(Z):
        got = _in_order(W)
        if got is not None and (best is None or got[0] < best[0]):
            best = got
            if got[0] == 0.0:
                break
    if best is None:
        return None
    violations, phi = best
    adv = np.mod(np.diff(phi), 2 * np.pi)
    rho = float(np.sum(_weights(len(adv)) * adv) / (2 * np.pi))
    h = len(adv) // 2
    err = abs(float(np.sum(_weights(h) * adv[:h])) - float(np.sum(_weights(len(adv) - h) * adv[h:]))) / (2 * np.pi)
    return violations, rho % 1.0, err


def section_curves(samples, *, max_curves: int = MAX_CURVES) -> SectionCurves:
    """Test whether a ``(K, n)`` section lies on c closed curves visited in turn, c = 1..max_curves.

    Returns a :class:`SectionCurves` for the smallest c whose every subsequence x_{c k + j} passes
    (see the module docstring), the rotation number averaged over the c curves.  Raises
    ParameterError for a malformed or non-finite section.
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim != 2 or x.shape[0] < 2 or not np.all(np.isfinite(x)):
        raise ParameterError(f"samples must be a finite (K, n) array with K >= 2, got shape {np.shape(samples)}")
    if x.shape[1] < 2:
        return SectionCurves(False, 0, float("nan"), float("nan"), float("nan"))
    worst = float("nan")
    for c in range(1, max(1, int(max_curves)) + 1):
        if x.shape[0] // c < MIN_CURVE_POINTS:
            break
        found = [_one_curve(x[j::c]) for j in range(c)]
        if any(f is None for f in found):
            continue
        v = max(f[0] for f in found)
        if not np.isfinite(worst):
            worst = v
        if v <= ORDER_VIOLATIONS:
            rhos = np.array([f[1] for f in found])
            # each curve's projection has its own orientation: align them with the first curve's
            near = lambda a, b: abs((a - b + 0.5) % 1.0 - 0.5)  # noqa: E731
            rhos = np.array([r if near(r, rhos[0]) <= near(1.0 - r, rhos[0]) else (1.0 - r) % 1.0 for r in rhos])
            # the curves are images of one another: one rotation number (averaged on the circle)
            rho = float(np.angle(np.mean(np.exp(2j * np.pi * rhos))) / (2 * np.pi)) % 1.0
            spread = float(np.max(np.abs((rhos - rho + 0.5) % 1.0 - 0.5)))
            err = max(max(f[2] for f in found), spread)
            return SectionCurves(True, c, v, rho, err)
    return SectionCurves(False, 0, worst, float("nan"), float("nan"))


def section_rotation(base_frequencies, excitation_period: int) -> Fraction | None:
    """The rotation per section period of an excitation with two base frequencies, or None.

    Takes the excitation's base frequencies (multiples of Lambda, as ``system.base_frequencies``) and
    the section period in mesh periods.  Returns the second base times the section period, mod 1, as
    a Fraction p/q in (0, 1) (the hunting-tooth reducer's (1, 19/67) at period 1: 19/67; its excitation
    repeats after q sections), or None when there are not exactly two bases, they are not exact
    fractions, or the second is a multiple of the section frequency.
    """
    bases = tuple(base_frequencies or ())
    if len(bases) != 2 or not all(isinstance(b, (Fraction, int)) for b in bases):
        return None
    r = (Fraction(bases[1]) * int(excitation_period)) % 1
    return r if r != 0 else None


@dataclass(frozen=True, eq=False)
class ForcedCurve(ValueEquality):
    """Result of :func:`forced_curve`.

    ``closed``: the section lies on the one closed curve of the torus forced by the two bases;
    ``mismatch``: the largest distance between samples q apart (q: the rotation's denominator),
    against ``tolerance``; ``roughness``: the share of the variance of the last q samples, ordered by
    the second base's phase, in their harmonics above q/4 (NaN when the section does not repeat);
    ``smoothest``: the rotation j/q (oriented as the given one: j or q - j) whose ordering makes the
    points smoothest, NaN when the section does not repeat (a curve with only low harmonics of the
    second base's phase is smooth in several orderings, so this need not be the given rotation).
    """

    closed: bool
    mismatch: float
    tolerance: float
    roughness: float
    smoothest: float


def _roughness(Y: np.ndarray, j: int) -> float:
    """Share of the variance of the q points Y (sample k at phase j k / q) above harmonic q/4."""
    q = len(Y)
    Z = np.empty_like(Y)
    Z[(j * np.arange(q)) % q] = Y
    Z = Z - Z.mean(axis=0)
    scale = np.max(np.abs(Z), axis=0)
    Z = Z[:, scale > 0] / scale[scale > 0]  # coordinates and velocities on one footing
    power = np.abs(np.fft.rfft(Z, axis=0)) ** 2
    total = float(np.sum(power[1:]))
    return float(np.sum(power[q // 4 + 1:]) / total) if total > 0 else float("inf")


def forced_curve(samples, rotation, *, tolerance: float) -> ForcedCurve:
    """Test whether a ``(K, n)`` section lies on the one closed curve of a torus forced by two bases.

    Takes the section, the excitation's rotation per section period p/q (:func:`section_rotation`)
    and the distance within which samples count as equal.  The excitation repeats after q sections,
    so on that torus the section repeats every q samples, and its q distinct points, sample k placed
    at the second base's phase p k / q, form a smooth closed curve.  ``closed`` needs: K >= 2 q,
    q >= MIN_CURVE_POINTS, every pair q samples apart within ``tolerance``, and the points so
    ordered smooth: their roughness at most :data:`SMOOTH_CURVE` (the section confirms the rotation
    number; points in no order, or ordered by a rotation they do not make, are rough).  Returns a
    :class:`ForcedCurve`.  Raises ParameterError for a malformed section or rotation.
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim != 2 or x.shape[0] < 2 or not np.all(np.isfinite(x)):
        raise ParameterError(f"samples must be a finite (K, n) array with K >= 2, got shape {np.shape(samples)}")
    try:
        r = Fraction(rotation) % 1
    except (TypeError, ValueError):
        raise ParameterError(f"rotation must be a fraction p/q, got {rotation!r}") from None
    p, q = r.numerator, r.denominator
    nan = float("nan")
    tol = float(tolerance)
    if r == 0 or q < MIN_CURVE_POINTS or x.shape[0] < 2 * q:
        return ForcedCurve(False, nan, tol, nan, nan)
    mismatch = float(np.max(np.linalg.norm(x[q:] - x[:-q], axis=1)))
    if not mismatch <= tol:
        return ForcedCurve(False, mismatch, tol, nan, nan)
    # the last q samples, sample k (counted from the section's start) at phase p k / q
    Y = np.roll(x[-q:], (x.shape[0] - q) % q, axis=0)
    rough = {j: _roughness(Y, j) for j in range(1, q // 2 + 1) if math.gcd(j, q) == 1}
    best = min(rough, key=rough.get)
    p_best = best if abs(best - p) < abs(q - best - p) else q - best
    own = rough[min(p, q - p)]
    return ForcedCurve(own <= SMOOTH_CURVE, mismatch, tol, own, p_best / q)


def lyapunov_estimate(log_growth, section_period: float, *, blocks: int = LYAPUNOV_BLOCKS) -> tuple[float, float]:
    """(exponent, standard error) per unit time from the per-section logs of the tangent's growth.

    The exponent is their mean over ``section_period``; its error the standard deviation of the
    exponents of ``blocks`` equal sub-windows over sqrt(blocks) (NaN with fewer than 2 periods
    per block).  Raises ParameterError for an empty series or a non-positive period.
    """
    g = np.asarray(log_growth, dtype=float).ravel()
    if g.size == 0:
        raise ParameterError("log_growth must hold at least one period")
    if not (np.isfinite(section_period) and section_period > 0):
        raise ParameterError(f"section_period must be a positive number, got {section_period!r}")
    lam = float(np.mean(g) / section_period)
    b = int(blocks)
    if b < 2 or g.size < 2 * b:
        return lam, float("nan")
    n = g.size // b
    means = g[g.size - n * b:].reshape(b, n).mean(axis=1) / section_period
    return lam, float(np.std(means, ddof=1) / math.sqrt(b))


def lyapunov_threshold(error: float, periods: int, section_period: float) -> float:
    """Smallest exponent called chaotic: ``max(CHAOS_Z * error, 2 ln K / (K P))`` (error NaN: the floor)."""
    K = max(int(periods), 2)
    floor = 2.0 * math.log(K) / (K * float(section_period))
    return max(CHAOS_Z * error, floor) if np.isfinite(error) else floor


@dataclass(frozen=True, eq=False)
class MotionClassification(ValueEquality):
    """Result of :func:`classify_motion`.

    ``motion``: one of :class:`Motion`; ``period_multiple``: m of a periodic motion (else None);
    ``curves``, ``rotation_number``, ``rotation_error``, ``order_violations``: the section's
    closed-curve test (:class:`SectionCurves`; rotation number NaN unless quasi-periodic);
    ``lyapunov``, ``lyapunov_error``, ``lyapunov_threshold``: the exponent per unit time, its
    standard error and the threshold above which it is called chaotic (NaN when not computed);
    ``torus``: for a quasi-periodic motion ``"autonomous"`` (exponent within the threshold of 0:
    a second frequency of the motion's own) or ``"forced"`` (clearly negative: both frequencies
    imposed; always on the torus forced by two bases, :func:`forced_curve`), ``""`` otherwise;
    ``reason``: one line saying why.
    """

    motion: str
    period_multiple: int | None
    curves: int
    rotation_number: float
    rotation_error: float
    order_violations: float
    lyapunov: float
    lyapunov_error: float
    lyapunov_threshold: float
    torus: str
    reason: str

    @property
    def label(self) -> str:
        """``"mT"`` for a periodic motion, else ``motion``."""
        return motion_kind(self.motion, self.period_multiple)


def motion_kind(motion: str, period_multiple: int | None) -> str:
    """The short label of a motion: ``"mT"`` when periodic, else the motion itself."""
    return f"{int(period_multiple)}T" if motion == Motion.PERIODIC and period_multiple else str(motion)


def classify_motion(
    samples,
    *,
    detection: PeriodDetection | None = None,
    lyapunov: float = float("nan"),
    lyapunov_error: float = float("nan"),
    lyapunov_periods: int | None = None,
    section_period: float | None = None,
    max_period_multiple: int = 64,
    rtol: float = DEFAULT_PERIOD_RTOL,
    atol: float = DEFAULT_PERIOD_ATOL,
    max_curves: int = MAX_CURVES,
    rotation=None,
) -> MotionClassification:
    """Classify the steady motion whose stroboscopic section is ``samples`` ``(K, n_state)``.

    Takes the section, optionally its period detection (else computed with
    ``max_period_multiple``, ``rtol``, ``atol``), the largest Lyapunov exponent per unit time
    with its standard error, the number of section periods it was averaged over
    (``lyapunov_periods``, default K) and the section period P in dimensionless time.  Without P
    (the sweeps and the coexisting motions, which keep no error of their short averages) the
    threshold is 0: the exponent's sign alone.  ``rotation``: for an excitation with two base
    frequencies, its rotation per section period p/q (:func:`section_rotation`), else None: a
    section on the torus forced by both bases (:func:`forced_curve`) is quasi-periodic with that
    rotation number, and a section that repeats every c q samples (c <= ``max_curves``) is
    tested by its c q distinct points.  Returns a :class:`MotionClassification` (criteria in the
    module docstring).  Raises ParameterError for a malformed section.
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    det = detection if detection is not None else detect_period_multiple(
        x, max_period_multiple=max_period_multiple, rtol=rtol, atol=atol)
    lam, err = float(lyapunov), float(lyapunov_error)
    thr = float("nan")
    if np.isfinite(lam):
        # without the section period (and error) the exponent is judged by its sign alone
        thr = 0.0 if section_period is None else lyapunov_threshold(err, lyapunov_periods or len(x), section_period)
    nan = float("nan")

    def result(motion, reason, curves=None, m=None, torus=""):
        c = curves or SectionCurves(False, 0, nan, nan, nan)
        return MotionClassification(motion=str(motion), period_multiple=m, curves=c.curves,
                                    rotation_number=c.rotation_number if c.closed else nan,
                                    rotation_error=c.rotation_error if c.closed else nan,
                                    order_violations=c.violations, lyapunov=lam, lyapunov_error=err,
                                    lyapunov_threshold=thr, torus=torus, reason=reason)

    try:
        r = None if rotation is None else Fraction(rotation) % 1
    except (TypeError, ValueError):
        raise ParameterError(f"rotation must be a fraction p/q or None, got {rotation!r}") from None
    q = r.denominator if r else 0
    # a section that repeats only with the excitation (every c q samples) is a torus of the two bases
    torus_period = q > 1 and (det.status != PeriodStatus.PERIODIC or det.period_multiple % q == 0)
    forced = None
    tol = det.tolerance if np.isfinite(det.tolerance) else atol + rtol * float(np.max(np.ptp(x, axis=0)))
    if torus_period and det.status != PeriodStatus.NOT_SETTLED:
        forced = forced_curve(x, r, tolerance=tol)
    if det.status == PeriodStatus.PERIODIC and not (forced is not None and forced.closed):
        return result(Motion.PERIODIC, f"the section repeats every {det.period_multiple} sample(s)",
                      m=det.period_multiple)
    if det.status == PeriodStatus.NOT_SETTLED:
        return result(Motion.NOT_SETTLED, "the section is still converging")
    if np.isfinite(lam) and lam > thr:
        return result(Motion.CHAOTIC, f"largest Lyapunov exponent {lam:.3g} > threshold {thr:.3g} "
                                      f"(error {err:.2g})")
    if forced is not None and forced.closed:
        # both frequencies imposed: the rotation number is the excitation's, confirmed by the section
        c = SectionCurves(True, 1, 0.0, float(r), 0.0)
        what = (f"the section repeats every {q} samples with the excitation on one closed curve ordered by the "
                f"second base's phase (roughness {forced.roughness:.2g}), rotation number {float(r):.6g} = {r}")
        if np.isfinite(lam):
            what += f", Lyapunov exponent {lam:.3g} (threshold {thr:.3g})"
        return result(Motion.QUASI_PERIODIC, what, curves=c, torus="forced")
    if torus_period and x.shape[0] >= 2 * q:
        # repeated points spoil the closed-curve test: only one cycle of distinct ones (c q samples)
        for c in range(1, max(1, int(max_curves)) + 1):
            L = c * q
            if x.shape[0] < 2 * L:
                break
            if float(np.max(np.linalg.norm(x[L:] - x[:-L], axis=1))) <= tol:
                x = x[-L:]
                break
    curves = section_curves(x, max_curves=max_curves)
    if curves.closed:
        torus = "" if not np.isfinite(lam) else ("forced" if lam < -thr else "autonomous")
        what = f"the section lies on {curves.curves} closed curve(s), rotation number {curves.rotation_number:.6g}"
        if np.isfinite(lam):
            what += f", Lyapunov exponent {lam:.3g} (threshold {thr:.3g})"
        return result(Motion.QUASI_PERIODIC, what, curves=curves, torus=torus)
    why = ("no period, the section lies on no closed curve"
           + (f" and the Lyapunov exponent {lam:.3g} is not above {thr:.3g}" if np.isfinite(lam)
              else " and no Lyapunov exponent was computed"))
    return result(Motion.APERIODIC, why, curves=curves)


# ---------------------------------------------------------------------------
# spectrum at combination frequencies


@dataclass(frozen=True, eq=False)
class CombinationSpectrum(ValueEquality):
    """Amplitudes of a record at the combination frequencies k1 w1 + k2 w2.

    ``base_frequencies`` (w1, w2) and ``frequencies`` (one per pair) are angular frequencies in
    the units of the record's time; ``order`` (largest |k1|, largest |k2|); ``pairs`` ``(L, 2)``
    the (k1, k2) with k1 > 0, or k1 = 0 and k2 > 0, within ``order``, ordered by frequency;
    ``mean`` ``(N,)``; ``amplitudes``
    ``(N, L)`` (x ~ mean + sum A cos(w t + phase)); ``residual`` ``(N,)``: the r.m.s. of the
    weighted misfit over that of the signal (0: the lines explain the record).
    """

    base_frequencies: tuple[float, float]
    order: tuple[int, int]
    pairs: np.ndarray
    frequencies: np.ndarray
    mean: np.ndarray
    amplitudes: np.ndarray
    residual: np.ndarray

    def amplitude(self, k1: int, k2: int) -> np.ndarray:
        """Amplitudes (N,) of the line (k1, k2) (or of (-k1, -k2)).  Raises ParameterError if not in the set."""
        for sign in (1, -1):
            hit = np.flatnonzero((self.pairs[:, 0] == sign * k1) & (self.pairs[:, 1] == sign * k2))
            if hit.size:
                return self.amplitudes[:, hit[0]]
        raise ParameterError(f"(k1, k2) = ({k1}, {k2}) is not a line of this spectrum (order {self.order})")


def _pairs(o1: int, o2: int) -> list[tuple[int, int]]:
    return [(k1, k2) for k1 in range(0, o1 + 1) for k2 in range(-o2, o2 + 1) if k1 > 0 or k2 > 0]


def combination_spectrum(t, x, base_frequencies, *, order: int = 3) -> CombinationSpectrum:
    """Fit a record at the combination frequencies of two base frequencies.

    Takes the sample times ``t`` (S,), the record ``x`` (S, N), the angular base frequencies
    (w1, w2) in the units of t, and the largest |k1|, |k2| (one integer for both, or two).
    A Hann-weighted least-squares fit of
    the mean and a cosine and sine at every k1 w1 + k2 w2 gives each line's amplitude; a line
    within the record's resolution 2 pi / (t[-1] - t[0]) of a lower-order one (or of 0) cannot be
    told from it and is left out (the lower order stands for both).  Returns a
    :class:`CombinationSpectrum`.  Raises ParameterError for a malformed record or frequencies.
    """
    t = np.asarray(t, dtype=float).ravel()
    X = np.asarray(x, dtype=float)
    if X.ndim == 1:
        X = X[:, None]
    if X.ndim != 2 or X.shape[0] != t.size or t.size < 4 or not (np.all(np.isfinite(X)) and np.all(np.isfinite(t))):
        raise ParameterError(f"t and x must be finite, x of shape (len(t), N) with len(t) >= 4, got "
                             f"{t.shape} and {np.shape(x)}")
    try:
        w1, w2 = (float(w) for w in base_frequencies)
    except (TypeError, ValueError):
        raise ParameterError(f"base_frequencies must be two numbers, got {base_frequencies!r}") from None
    if not (np.isfinite(w1) and np.isfinite(w2)):
        raise ParameterError(f"base_frequencies must be finite, got {base_frequencies!r}")
    orders = tuple(order) if isinstance(order, (tuple, list)) else (order, order)
    if len(orders) != 2 or any(isinstance(o, bool) or not isinstance(o, (int, np.integer)) or o < 1 for o in orders):
        raise ParameterError(f"order must be a positive integer or two of them (|k1|, |k2|), got {order!r}")
    o1, o2 = (int(o) for o in orders)
    span = float(t[-1] - t[0])
    if span <= 0:
        raise ParameterError("t must increase")
    resolution = 2 * np.pi / span
    kept: list[tuple[int, int]] = []
    freqs: list[float] = []
    # lowest orders first: a line within the record's resolution of a lower-order one is left to it
    for k1, k2 in sorted(_pairs(o1, o2), key=lambda k: (abs(k[0]) + abs(k[1]), abs(k[0] * w1 + k[1] * w2))):
        f = k1 * w1 + k2 * w2
        if f < 0:
            k1, k2, f = -k1, -k2, -f
        if f < resolution or any(abs(f - g) < resolution for g in freqs):
            continue  # (near) the constant, or a line another pair already stands for
        kept.append((k1, k2))
        freqs.append(f)
    by_frequency = np.argsort(freqs, kind="stable")
    kept, freqs = [kept[i] for i in by_frequency], [freqs[i] for i in by_frequency]
    w = np.sin(np.pi * (t - t[0]) / span) ** 2  # Hann window
    tc = t - 0.5 * (t[0] + t[-1])  # centred: a well-conditioned basis
    F = np.asarray(freqs)
    A = np.column_stack([np.ones_like(t), np.cos(np.outer(tc, F)), np.sin(np.outer(tc, F))])
    sw = np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(A * sw, X * sw, rcond=None)
    L = len(F)
    a, b = coef[1:1 + L], coef[1 + L:]
    misfit = (X - A @ coef) * sw
    signal = (X - coef[0]) * sw
    with np.errstate(invalid="ignore", divide="ignore"):
        residual = np.sqrt(np.sum(misfit ** 2, axis=0) / np.sum(signal ** 2, axis=0))
    return CombinationSpectrum(base_frequencies=(w1, w2), order=(o1, o2),
                               pairs=np.array(kept, dtype=int).reshape(-1, 2), frequencies=F,
                               mean=coef[0].copy(), amplitudes=np.hypot(a, b).T.copy(),
                               residual=np.nan_to_num(residual, nan=0.0))


def torus_frequency(t, x, section_frequency: float, rotation_number: float, *, max_frequency: float) -> float:
    """The second frequency of a torus from its rotation number, the alias chosen by the record's spectrum.

    Takes the record (t (S,), x (S, N)), the angular frequency of the section (2 pi / (c P) for
    c curves of period P), the rotation number rho and the largest frequency to consider.  The
    candidates (n + rho) w_s and (n + 1 - rho) w_s, n >= 0, below ``max_frequency`` are the
    frequencies the section's rotation can stand for; the one at which the Hann-windowed
    record (each coordinate scaled by its spread) has the largest amplitude is returned.
    Raises ParameterError for bad frequencies.
    """
    ws, rho = float(section_frequency), float(rotation_number)
    if not (np.isfinite(ws) and ws > 0 and np.isfinite(rho)):
        raise ParameterError(f"section_frequency must be positive and rotation_number finite, got {ws!r}, {rho!r}")
    t = np.asarray(t, dtype=float).ravel()
    X = np.asarray(x, dtype=float).reshape(t.size, -1)
    X = X - X.mean(axis=0)
    spread = X.std(axis=0)
    X = X / np.where(spread > 0, spread, 1.0)
    w = np.sin(np.pi * (t - t[0]) / (t[-1] - t[0])) ** 2
    cands = sorted({(n + r) * ws for n in range(0, int(max_frequency / ws) + 2) for r in (rho, 1.0 - rho)
                    if 0 < (n + r) * ws <= max_frequency})
    if not cands:
        return rho * ws
    best, top = cands[0], -1.0
    for f in cands:
        e = np.exp(-1j * f * t) * w
        power = float(np.sum(np.abs(e @ X) ** 2))
        if power > top:
            best, top = f, power
    return best
