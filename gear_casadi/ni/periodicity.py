"""Period detection from Poincaré samples (one sample per mesh period).

A steady motion is called mT when its Poincaré samples repeat with period m:
``|x_{k+m} - x_k| <= tol`` for every recorded k, with m the smallest such
integer.  The tolerance is relative to the size of the attractor on the
section, with an absolute floor, so the same default works for small linear
motions and for large impacting ones.

Two things make a plain threshold give a wrong m, and both are measured here:

* Integration noise.  The samples of a settled motion repeat only to the
  integration error, which depends on the model (a rectangular stiffness
  waveform scatters the samples ten times more than a sinusoidal one at the
  same CVODES tolerances).  With the threshold below that scatter, shift 1
  fails and some large shift passes by chance, since its maximum runs over
  fewer pairs: a 1T motion reported as "45T".  The scatter is measured as the
  smallest mismatch over all shifts (``noise``); the threshold is raised to
  :data:`NOISE_MARGIN` times it, never above :data:`NOISE_CAP` of the samples' size,
  and the period found must stand out: every smaller shift mismatches by at
  least :data:`PERIOD_GAP` times more.
* A transient that has not died.  The distance of the sequence to its shifted
  self then still falls along the record.  A transient that spirals in (complex
  Floquet multipliers) nearly cancels over a shift that matches its rotation:
  shift 4 of a 2T motion still settling passes before shift 2 does, and a 5T
  one is called "39T".  So every shift is tested for a significant downward
  trend of ``log |x_{k+m} - x_k|``; a period m is accepted only when no smaller
  shift is still converging, and where a shift is, the status is
  ``NOT_SETTLED`` (integrate longer), neither a period nor "aperiodic".
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

import numpy as np

from ..deprecation import renamed_attribute, renamed_keywords
from ..errors import ParameterError

__all__ = [
    "PeriodDetection", "PeriodStatus", "detect_period_multiple", "DEFAULT_PERIOD_RTOL", "DEFAULT_PERIOD_ATOL",
    "NOISE_MARGIN", "NOISE_CAP", "PERIOD_GAP",
]

DEFAULT_PERIOD_RTOL = 1e-5
DEFAULT_PERIOD_ATOL = 1e-7
# The maximum of |x_{k+m} - x_k| over the pairs of a settled motion varies by a factor of
# 2-3 from one shift to another (a maximum of noise); the threshold sits well above it.
NOISE_MARGIN = 10.0
# A scatter above 1e-5 of the samples' size (their largest magnitude or range) is no longer
# integration noise at the default CVODES tolerances (measured: up to 5e-6 with a rectangular
# stiffness waveform at rtol 1e-8); coarser integrations are covered by the tolerance itself.
NOISE_CAP = 1e-5
# The period found mismatches at least this many times less than every smaller shift.
PERIOD_GAP = 10.0
# A downward trend of log|x_{k+m} - x_k| counts when, over a shift with 3/4 of the
# record's pairs, its fit lies beyond _TREND_T standard errors (dying transients measured -5 to
# -300: one that spirals in oscillates about its trend), falls by _TREND_FALL over the record,
# and the envelope falls too (the largest mismatch over the first third against the last).
_TREND_T = 4.0
_TREND_FALL = 2.0
_TREND_ENVELOPE = 1.5
_TREND_PAIRS = 16


class PeriodStatus(StrEnum):
    """What :func:`detect_period_multiple` concluded (plain strings: ``status == "periodic"`` holds).

    PERIODIC : the samples repeat every ``period_multiple`` sections within the tolerance.
    APERIODIC : no shift up to ``max_period_multiple`` repeats and none is converging: chaotic,
        quasi-periodic, or periodic with a longer period.
    NOT_SETTLED : no shift repeats yet, but the best one's mismatch is still falling along
        the record: a transient that has not died.  Integrate longer.
    """

    PERIODIC = "periodic"
    APERIODIC = "aperiodic"
    NOT_SETTLED = "not settled"


@dataclass(frozen=True)
class PeriodDetection:
    """Result of :func:`detect_period_multiple`.

    ``period_multiple`` is m (None unless ``status`` is PERIODIC); ``mismatch`` is the
    largest ``|x_{k+m} - x_k|`` found for that m (or the smallest over all m tried when none
    passed); ``tolerance`` the threshold used (the requested one, raised above the measured
    noise); ``noise`` the smallest mismatch over all shifts tried; ``best_shift`` the period
    found, or the shift whose mismatch falls most significantly along the record, and
    ``decay`` the factor by which that shift's mismatch changes per section (fitted;
    1 = flat, < 1 = still settling).
    """

    period_multiple: int | None
    mismatch: float
    tolerance: float
    max_period_multiple: int
    status: PeriodStatus = PeriodStatus.APERIODIC
    noise: float = float("nan")
    best_shift: int | None = None
    decay: float = float("nan")

    max_period = renamed_attribute("max_period_multiple", "max_period")

    @property
    def settled(self) -> bool:
        return self.status != PeriodStatus.NOT_SETTLED


def _trend(e: np.ndarray) -> tuple[float, float]:
    """(slope of log e per sample, its t statistic) by least squares; (0, 0) when undefined."""
    n = len(e)
    if n < 8:
        return 0.0, 0.0
    y = np.log(np.maximum(e, np.finfo(float).tiny))
    k = np.arange(n, dtype=float)
    kc = k - k.mean()
    sxx = float(kc @ kc)
    slope = float(kc @ (y - y.mean())) / sxx
    resid = y - y.mean() - slope * kc
    s2 = float(resid @ resid) / (n - 2)
    if s2 <= 0.0:
        return slope, -np.inf if slope < 0 else (np.inf if slope > 0 else 0.0)
    return slope, slope / np.sqrt(s2 / sxx)


@renamed_keywords(max_period="max_period_multiple")
def detect_period_multiple(
    samples: np.ndarray,
    *,
    max_period_multiple: int = 64,
    rtol: float = DEFAULT_PERIOD_RTOL,
    atol: float = DEFAULT_PERIOD_ATOL,
) -> PeriodDetection:
    """Smallest m such that the Poincaré samples repeat every m mesh periods.

    Parameters
    ----------
    samples : (K, n) array
        Successive Poincaré samples (states at t = k * excitation period).
    max_period_multiple : int
        Largest m tried (``max_period``: its deprecated name).  Testing m needs ``K >= m + min(m, 8)`` samples, so
        that each test compares at least ``min(m, 8)`` pairs; larger m are skipped.
    rtol, atol : float
        ``tol = atol + rtol * extent`` where ``extent`` is the largest range of
        any state component over the samples.  The threshold used is
        ``max(tol, min(NOISE_MARGIN * noise, NOISE_CAP * size))`` with ``noise`` the
        smallest mismatch over all shifts (the samples' measured repeatability) and
        ``size`` the larger of ``extent`` and the largest ``|x|``.

    Returns
    -------
    PeriodDetection
        PERIODIC with the smallest m within the threshold whose every smaller shift
        mismatches at least PERIOD_GAP times more and is not converging; NOT_SETTLED when
        that m has a smaller shift that does not (the motion nears a shorter period) or
        when no m passes and some shift's mismatch is still falling significantly along
        the record; APERIODIC otherwise.
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 2:
        raise ParameterError(f"samples must be a (K, n) array with K >= 2, got shape {np.shape(samples)}")
    if not np.all(np.isfinite(x)):
        raise ParameterError("samples contain NaN or infinite values")
    max_period = max_period_multiple
    if max_period < 1:
        raise ParameterError(f"max_period_multiple must be >= 1, got {max_period}")
    K = x.shape[0]
    with np.errstate(over="ignore", invalid="ignore"):  # finite samples whose range overflows
        extent = float(np.max(np.ptp(x, axis=0)))
        size = max(extent, float(np.max(np.abs(x))))
    if not np.isfinite(extent):
        raise ParameterError("samples span more than the largest float: no period can be measured")
    tol = atol + rtol * extent
    shifts = [m for m in range(1, max_period + 1) if K >= m + min(m, 8)]
    with np.errstate(over="ignore", invalid="ignore"):
        pairs = {m: np.linalg.norm(x[m:] - x[:-m], axis=1) for m in shifts}
    if not all(np.all(np.isfinite(e)) for e in pairs.values()):
        raise ParameterError("samples too large to compare: their distances overflow")
    d = {m: float(np.max(e)) for m, e in pairs.items()}
    noise = min(d.values())
    thr = max(tol, min(NOISE_MARGIN * noise, NOISE_CAP * size))
    trends = {m: _trend(e) for m, e in pairs.items()}

    def falling(m: int) -> bool:
        slope, t = trends[m]
        e = pairs[m]
        if len(e) < max(_TREND_PAIRS, 3 * K // 4):  # too few pairs for a trend to mean anything
            return False
        third = len(e) // 3
        return (t <= -_TREND_T and slope * (len(e) - 1) <= -np.log(_TREND_FALL)
                and float(np.max(e[:third])) >= _TREND_ENVELOPE * float(np.max(e[-third:])))

    for m in shifts:
        if d[m] <= thr:
            smaller = [j for j in shifts if j < m]
            unclear = [j for j in smaller if d[j] < PERIOD_GAP * d[m] or falling(j)]
            if not unclear:
                return PeriodDetection(m, d[m], thr, max_period, PeriodStatus.PERIODIC, noise, m,
                                       float(np.exp(trends[m][0])))
            # the samples repeat every m sections, but a smaller shift almost does too or is still
            # converging: the motion is near a shorter period it has not reached yet
            j = min(unclear, key=lambda j: d[j])
            return PeriodDetection(None, noise, thr, max_period, PeriodStatus.NOT_SETTLED, noise, j,
                                   float(np.exp(trends[j][0])))
    # No period: is some shift still converging (a transient approaching an mT motion)?
    best = min(shifts, key=lambda m: trends[m][1] if falling(m) else np.inf)
    status = PeriodStatus.NOT_SETTLED if falling(best) else PeriodStatus.APERIODIC
    return PeriodDetection(None, noise, thr, max_period, status, noise, best, float(np.exp(trends[best][0])))
