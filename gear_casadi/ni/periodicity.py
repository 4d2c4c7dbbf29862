"""Period detection from Poincaré samples (one sample per mesh period).

A steady motion is called mT when its Poincaré samples repeat with period m:
``|x_{k+m} - x_k| <= tol`` for every recorded k, with m the smallest such
integer.  The tolerance is relative to the size of the attractor on the
section, with an absolute floor, so the same default works for small linear
motions and for large impacting ones.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError

__all__ = ["PeriodDetection", "detect_period_multiple", "DEFAULT_PERIOD_RTOL", "DEFAULT_PERIOD_ATOL"]

DEFAULT_PERIOD_RTOL = 1e-5
DEFAULT_PERIOD_ATOL = 1e-7


@dataclass(frozen=True)
class PeriodDetection:
    """Result of :func:`detect_period_multiple`.

    ``period_multiple`` is m (None when no m <= max_period repeats within the
    tolerance: aperiodic, quasi-periodic, chaotic, or not yet settled);
    ``mismatch`` is the largest ``|x_{k+m} - x_k|`` found for that m (or the
    smallest over all m tried when none passed); ``tolerance`` the threshold used.
    """

    period_multiple: int | None
    mismatch: float
    tolerance: float
    max_period: int


def detect_period_multiple(
    samples: np.ndarray,
    *,
    max_period: int = 64,
    rtol: float = DEFAULT_PERIOD_RTOL,
    atol: float = DEFAULT_PERIOD_ATOL,
) -> PeriodDetection:
    """Smallest m such that the Poincaré samples repeat every m mesh periods.

    Parameters
    ----------
    samples : (K, n) array
        Successive Poincaré samples (states at t = k * excitation period).
    max_period : int
        Largest m tried.  Testing m needs ``K >= m + min(m, 8)`` samples, so
        that each test compares at least ``min(m, 8)`` pairs; larger m are skipped.
    rtol, atol : float
        ``tol = atol + rtol * extent`` where ``extent`` is the largest range of
        any state component over the samples.
    """
    x = np.asarray(samples, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] < 2:
        raise ParameterError(f"samples must be a (K, n) array with K >= 2, got shape {np.shape(samples)}")
    if not np.all(np.isfinite(x)):
        raise ParameterError("samples contain NaN or infinite values")
    if max_period < 1:
        raise ParameterError(f"max_period must be >= 1, got {max_period}")
    K = x.shape[0]
    extent = float(np.max(np.ptp(x, axis=0)))
    tol = atol + rtol * extent
    best = np.inf
    for m in range(1, max_period + 1):
        if K < m + min(m, 8):
            break
        mismatch = float(np.max(np.linalg.norm(x[m:] - x[:-m], axis=1)))
        if mismatch <= tol:
            return PeriodDetection(m, mismatch, tol, max_period)
        best = min(best, mismatch)
    return PeriodDetection(None, best, tol, max_period)
