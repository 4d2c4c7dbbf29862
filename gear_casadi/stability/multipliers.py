"""Floquet multipliers: the result types, their one classification and the one stability threshold.

Every place that asks "is this orbit stable?", "how many multipliers lie outside the unit
circle?" or "what kind of bifurcation did this multiplier cross at?" asks it here:

* :func:`n_unstable` counts ``|mu| > 1`` (the count whose change between neighbouring branch
  points is a stability change);
* :func:`is_stable` is every ``|mu| < 1 - STABILITY_TOLERANCE`` (a multiplier within
  ``STABILITY_TOLERANCE`` of the circle is neither counted unstable nor called stable);
* :func:`multiplier_kind` names the crossing a multiplier makes where it is: +1 (:data:`FOLD`, or
  :data:`BRANCH_POINT` on a branch that does not turn back), -1 (:data:`PERIOD_DOUBLING`) or a
  complex pair (:data:`NEIMARK_SACKER`); :func:`classify_crossing` the crossing between two
  multiplier sets.

The results (:class:`FloquetResult`, :class:`CriticalMultiplier`, :class:`StabilityChange`) and
the eigen-decomposition of a monodromy (:func:`sorted_eigen`) live here too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._equality import ValueEquality
from ..errors import ParameterError
from ..lapack import lapack_routine

__all__ = [
    "BRACKET_REAL_TOLERANCE", "BRANCH_POINT", "BRANCH_STABILITY_MARGIN", "CriticalMultiplier", "FOLD",
    "FloquetResult", "KINDS", "LOCATED_REAL_TOLERANCE", "NEIMARK_SACKER", "PERIOD_DOUBLING", "REAL_TOLERANCE",
    "STABILITY_TOLERANCE", "StabilityChange", "classify_crossing", "critical_multiplier", "crossing_distance",
    "crossing_multiplier", "failed_result", "is_stable", "multiplier_distance", "multiplier_kind", "n_unstable",
    "result_from_monodromy", "sorted_eigen", "stability_change",
]

FOLD = "fold"
PERIOD_DOUBLING = "period-doubling"
NEIMARK_SACKER = "neimark-sacker"
#: A +1 crossing on a branch followed by arclength that does not turn back in the parameter.
BRANCH_POINT = "branch-point"
KINDS = (FOLD, PERIOD_DOUBLING, NEIMARK_SACKER)

#: The one stability threshold: an orbit is stable when every ``|mu| < 1 - STABILITY_TOLERANCE``
#: (:func:`is_stable`; ``FloquetResult.stable``, ``ShootingResult.stable``): a multiplier within
#: 1e-9 of the circle (a located bifurcation) is not called stable.  A multiplier is unstable when
#: ``|mu| > 1`` (:func:`n_unstable`, the count every stability change is read from).
STABILITY_TOLERANCE = 1e-9
#: The margin of the per-point stability flags of a branch (``Branch.stable``): ``|mu| < 1``.  Kept
#: apart from STABILITY_TOLERANCE because the flags of the points of a branch, its stability
#: intervals and its plots were published with it: a point closer than 1e-9 to the circle (a
#: special point located on the branch) keeps the flag it always had.  Measured over
#: tests/test_continuation.py, test_certify.py, test_floquet.py and test_shooting.py (slow ones
#: included): 2 of 939 stability verdicts differ between the two margins, so one margin for both
#: would change results.
BRANCH_STABILITY_MARGIN = 0.0

#: A multiplier counts as real when ``|Im mu| <= REAL_TOLERANCE * max(1, |mu|)``.
#: numpy returns exactly real eigenvalues for real ones; the tolerance only
#: absorbs a pair that has just split off the real axis.
REAL_TOLERANCE = 1e-7
#: The same test on the multiplier that crossed between two neighbouring branch points (the
#: continuation's classification, :func:`classify_crossing`): it is sampled up to a step away from
#: the circle, where a pair about to merge on the real axis still has an imaginary part, and the
#: continuation's special points were classified with this value.  It cannot be REAL_TOLERANCE:
#: measured over tests/test_continuation.py, test_certify.py and test_floquet.py (slow ones
#: included), one crossing multiplier has |Im mu| / |mu| = 4.8e-4, real here and complex for a
#: FloquetResult; one tolerance would reclassify that special point.  (LOCATED_REAL_TOLERANCE saw
#: only exactly real multipliers and pairs with |Im mu| / |mu| > 0.4 there.)
BRACKET_REAL_TOLERANCE = 1e-3
#: The same test on the critical multiplier of a located special point of the exact orbit
#: (:mod:`gear_casadi.periodic.certify`), as certified so far.
LOCATED_REAL_TOLERANCE = 1e-6


# ---------------------------------------------------------------------------
# Results
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class CriticalMultiplier(ValueEquality):
    """One multiplier with its type and eigenvector.

    ``kind`` is :data:`FOLD` (real, positive: crosses at +1), :data:`PERIOD_DOUBLING`
    (real, negative: crosses at -1) or :data:`NEIMARK_SACKER` (complex pair).
    On a branch followed by arclength, a +1 crossing is a fold when the branch
    turns back in the parameter and a branch point otherwise.
    """

    value: complex
    kind: str
    eigenvector: np.ndarray
    index: int

    @property
    def modulus(self) -> float:
        return float(abs(self.value))

    @property
    def distance(self) -> float:
        """``|mu| - 1``: negative inside the unit circle."""
        return self.modulus - 1.0


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class FloquetResult(ValueEquality):
    """Monodromy matrix and Floquet multipliers of one periodic orbit.

    Attributes
    ----------
    multipliers : (2N,) complex array
        Eigenvalues of the monodromy, sorted by modulus, largest first.
    monodromy : (2N, 2N) array
        ``M = X(P)``, state ordered as x = [p; p'].
    eigenvectors : (2N, 2N) complex array
        Column j belongs to ``multipliers[j]`` (unit 2-norm).
    method : str
        ``"product"`` or ``"cvodes"``.
    success, message :
        False (with NaN arrays) when the monodromy could not be computed.
    period : float
        P, the period of the orbit in dimensionless time.
    mesh_frequency : float
        Lambda.
    period_multiple : int
        eta.
    steps : int
        Magnus steps over the period ("product"); 0 for "cvodes".
    switching_times : array
        Times in [0, P) where a switching function changes sign along the orbit
        ("product"; empty for "cvodes").
    """

    multipliers: np.ndarray
    monodromy: np.ndarray
    eigenvectors: np.ndarray
    method: str
    success: bool
    message: str
    period: float = math.nan
    mesh_frequency: float = math.nan
    period_multiple: int = 1
    steps: int = 0
    switching_times: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def moduli(self) -> np.ndarray:
        return np.abs(self.multipliers)

    @property
    def max_multiplier(self) -> float:
        """Largest ``|mu|`` (NaN after a failure)."""
        return float(np.max(np.abs(self.multipliers))) if self.success else math.nan

    @property
    def n_unstable(self) -> int:
        """Number of multipliers with ``|mu| > 1``."""
        return n_unstable(self.multipliers) if self.success else 0

    @property
    def stable(self) -> bool:
        """True when every ``|mu| < 1 - STABILITY_TOLERANCE`` (False after a failure)."""
        return bool(self.success and is_stable(self.multipliers))

    @property
    def critical(self) -> CriticalMultiplier | None:
        """The largest multiplier (the one that decides stability)."""
        return critical_multiplier(self)


def failed_result(n: int, method: str, message: str, **kw) -> FloquetResult:
    """A FloquetResult with ``success=False`` and NaN arrays of size n."""
    nan = np.full(n, np.nan + 0j)
    return FloquetResult(
        multipliers=nan, monodromy=np.full((n, n), np.nan), eigenvectors=np.full((n, n), np.nan + 0j),
        method=method, success=False, message=message, **kw,
    )


def result_from_monodromy(M: np.ndarray, method: str, **kw) -> FloquetResult:
    """The FloquetResult of a monodromy matrix (a failed one when M is not finite)."""
    n = M.shape[0]
    if not np.isfinite(M).all():
        return failed_result(n, method, "the monodromy matrix is not finite", **kw)
    w, V = sorted_eigen(M)
    return FloquetResult(multipliers=w, monodromy=M, eigenvectors=V, method=method, success=True, message="ok", **kw)


# ---------------------------------------------------------------------------
# Classification of multipliers and of stability changes
# ---------------------------------------------------------------------------

def multiplier_distance(a, b) -> float:
    """Largest distance between two multiplier sets, matched greedily nearest first.

    Takes two equally long sequences of complex multipliers; returns the worst
    ``|a_i - b_j|`` over the matched pairs.
    """
    rest = list(b)
    worst = 0.0
    for mu in a:
        j = int(np.argmin([abs(mu - x) for x in rest]))
        worst = max(worst, abs(mu - rest[j]))
        rest.pop(j)
    return worst


def n_unstable(multipliers) -> int:
    """Number of multipliers with ``|mu| > 1`` (NaN counts as not unstable)."""
    return int(np.sum(np.abs(np.asarray(multipliers)) > 1.0))


def is_stable(multipliers, *, margin: float = STABILITY_TOLERANCE, axis=None):
    """Every ``|mu| < 1 - margin`` (False with a NaN); along ``axis`` of an array of multiplier sets.

    The default margin is :data:`STABILITY_TOLERANCE`; branch flags pass
    :data:`BRANCH_STABILITY_MARGIN`.  A bool, or a bool array with ``axis``.
    """
    verdict = np.all(np.abs(np.asarray(multipliers)) < 1.0 - margin, axis=axis)
    return bool(verdict) if axis is None else verdict


def multiplier_kind(mu: complex, *, real_tol: float = REAL_TOLERANCE, plus_one: str = FOLD) -> str:
    """Crossing type of a multiplier: ``plus_one`` (:data:`FOLD`), :data:`PERIOD_DOUBLING` or :data:`NEIMARK_SACKER`.

    Takes a multiplier; returns the kind it would have if it crossed the unit
    circle where it is (real positive: +1, real negative: -1, complex: a pair).
    It is real when ``|Im mu| <= real_tol * max(1, |mu|)``; a +1 crossing is named
    ``plus_one`` (:data:`BRANCH_POINT` where a fold is told apart by the tangent).
    """
    mu = complex(mu)
    if abs(mu.imag) > real_tol * max(1.0, abs(mu)):
        return NEIMARK_SACKER
    return plus_one if mu.real > 0 else PERIOD_DOUBLING


def crossing_multiplier(before, after) -> complex | None:
    """The multiplier that crossed the unit circle between two multiplier sets, or None.

    None when :func:`n_unstable` is the same on both sides.  Otherwise the crossing one is
    taken on the more unstable side: its outside multiplier closest to the circle.
    """
    n0, n1 = n_unstable(before), n_unstable(after)
    if n0 == n1:
        return None
    hi = np.asarray(after if n1 > n0 else before)
    order = np.argsort(-np.abs(hi))
    return complex(hi[order[max(n0, n1) - 1]])


def classify_crossing(before, after, *, real_tol: float = BRACKET_REAL_TOLERANCE,
                      plus_one: str = BRANCH_POINT) -> tuple[str, complex] | None:
    """``(kind, multiplier)`` of the crossing between two neighbouring multiplier sets, or None.

    The multiplier of :func:`crossing_multiplier` and its :func:`multiplier_kind`
    (:data:`BRANCH_POINT`, :data:`PERIOD_DOUBLING` or :data:`NEIMARK_SACKER` by default, with the
    continuation's :data:`BRACKET_REAL_TOLERANCE`); None when no multiplier crossed.
    """
    mu = crossing_multiplier(before, after)
    if mu is None:
        return None
    return multiplier_kind(mu, real_tol=real_tol, plus_one=plus_one), mu


def _check_index(result: FloquetResult, index) -> int:
    n = len(result.multipliers)
    if isinstance(index, bool) or not isinstance(index, (int, np.integer)) or not 0 <= index < n:
        raise ParameterError(f"index must be an integer in [0, {n - 1}], got {index!r}")
    return int(index)


def critical_multiplier(result: FloquetResult, index: int = 0) -> CriticalMultiplier | None:
    """One multiplier of a result with its crossing type and eigenvector.

    Takes a :class:`FloquetResult` and an index into its multipliers (sorted
    by modulus, largest first; 0, the default, is the multiplier that decides
    stability).  Returns a :class:`CriticalMultiplier`, or None when the
    result failed.  Raises ParameterError for an index out of range.
    """
    i = _check_index(result, index)
    if not result.success:
        return None
    mu = complex(result.multipliers[i])
    return CriticalMultiplier(value=mu, kind=multiplier_kind(mu), eigenvector=result.eigenvectors[:, i].copy(), index=i)


def crossing_distance(result: FloquetResult, index: int = 0) -> float:
    """Signed distance ``|mu_index| - 1`` of the index-th largest multiplier to the unit circle.

    The function a continuation brackets and refines (bisection or secant along
    the branch) to locate a stability change reported by :func:`stability_change`:
    pass its ``index``.  Sorted moduli are continuous in the orbit, so this
    stays defined and continuous through a collision of two real multipliers
    into a complex pair (as at the edge of a parametric-instability tongue),
    and it changes sign exactly where the number of unstable multipliers goes
    from ``index`` to more.  NaN when the result failed.
    """
    i = _check_index(result, index)
    return float(abs(result.multipliers[i])) - 1.0 if result.success else math.nan


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class StabilityChange(ValueEquality):
    """How stability changed between two neighbouring orbits (``before`` -> ``after``).

    Attributes
    ----------
    changed : bool
        The number of multipliers outside the unit circle differs.
    kind : str or None
        :data:`FOLD`, :data:`PERIOD_DOUBLING`, :data:`NEIMARK_SACKER`, or
        ``"multiple"`` when several real multipliers crossed at once; None if
        nothing changed.
    direction : str or None
        ``"lost"`` (more unstable multipliers after), ``"gained"`` (fewer), None.
    unstable_before, unstable_after : int
        Numbers of multipliers with ``|mu| > 1``.
    index : int
        Position (modulus descending) of the first crossing multiplier: the
        smaller of the two counts.  Pass it to :func:`crossing_distance`.
    multiplier_before, multiplier_after : complex or None
        The multiplier at ``index`` on either side (Im >= 0 for a pair).
    eigenvector_after : array or None
        Its eigenvector after the change.
    distance_before, distance_after : float
        :func:`crossing_distance` on either side; of opposite signs.
    """

    changed: bool
    kind: str | None
    direction: str | None
    unstable_before: int
    unstable_after: int
    index: int = 0
    multiplier_before: complex | None = None
    multiplier_after: complex | None = None
    eigenvector_after: np.ndarray | None = None
    distance_before: float = math.nan
    distance_after: float = math.nan


def _upper(result: FloquetResult, i: int) -> int:
    """Of a conjugate pair at positions i, i+1 (equal moduli), the one with Im >= 0."""
    m = result.multipliers
    if i + 1 < len(m) and m[i].imag < 0 and abs(m[i + 1] - np.conj(m[i])) <= 1e-12 * max(1.0, abs(m[i])):
        return i + 1
    return i


def stability_change(before: FloquetResult, after: FloquetResult) -> StabilityChange:
    """Whether and how stability changed between two neighbouring branch points.

    Takes the FloquetResults of two neighbouring orbits.  A change is a change
    in the number of multipliers with ``|mu| > 1``; the crossing multipliers
    are the smallest unstable ones on the more unstable side, and their type
    gives ``kind``.  Returns a :class:`StabilityChange`.  Raises ParameterError
    if either result failed or their sizes differ.
    """
    for name, r in (("before", before), ("after", after)):
        if not isinstance(r, FloquetResult):
            raise ParameterError(f"{name} must be a FloquetResult, got {type(r).__name__}")
        if not r.success:
            raise ParameterError(f"{name} is a failed FloquetResult ({r.message})")
    if len(before.multipliers) != len(after.multipliers):
        raise ParameterError(
            f"before and after must have the same number of multipliers, got "
            f"{len(before.multipliers)} and {len(after.multipliers)}")
    nb, na = before.n_unstable, after.n_unstable
    if nb == na:
        return StabilityChange(changed=False, kind=None, direction=None, unstable_before=nb, unstable_after=na)
    hi = after if na > nb else before
    n_lo, n_hi = min(nb, na), max(nb, na)
    kinds = [multiplier_kind(mu) for mu in hi.multipliers[n_lo:n_hi]]
    if NEIMARK_SACKER in kinds:
        kind = NEIMARK_SACKER
    elif len(kinds) == 1:
        kind = kinds[0]
    else:  # several real multipliers crossed between the two points
        kind = "multiple"
    ib, ia = _upper(before, n_lo), _upper(after, n_lo)
    return StabilityChange(
        changed=True, kind=kind, direction="lost" if na > nb else "gained",
        unstable_before=nb, unstable_after=na, index=n_lo,
        multiplier_before=complex(before.multipliers[ib]), multiplier_after=complex(after.multipliers[ia]),
        eigenvector_after=after.eigenvectors[:, ia].copy(),
        distance_before=crossing_distance(before, n_lo), distance_after=crossing_distance(after, n_lo),
    )


def sorted_eigen(M: np.ndarray, vectors: bool = True):
    """Eigenvalues of M sorted by decreasing modulus (stable), with unit eigenvectors or None."""
    geev = lapack_routine("dgeev")
    if geev is None:
        if vectors:
            w, V = np.linalg.eig(M)
        else:
            w, V = np.linalg.eigvals(M), None
    else:
        # the LAPACK routine numpy's eig calls, without its wrapper: complex pairs come as
        # (re, im) column pairs, each eigenvector normalised to unit 2-norm
        wr, wi, _, vr, info = geev(M, compute_vl=0, compute_vr=int(vectors))
        if info != 0:
            raise np.linalg.LinAlgError("eigenvalue computation did not converge")
        if not vectors:  # a handful of values: sorted in Python (stable, by the same moduli)
            wl = [complex(a, b) for a, b in zip(wr.tolist(), wi.tolist())]
            wl.sort(key=abs, reverse=True)
            return np.array(wl, dtype=complex), None
        w = wr + 1j * wi
        V = None
        if vectors:
            V = vr.astype(complex)
            j = 0
            while j < len(wr):
                if wi[j] != 0.0:
                    re, im = vr[:, j].copy(), vr[:, j + 1].copy()
                    V[:, j], V[:, j + 1] = re + 1j * im, re - 1j * im
                    j += 2
                else:
                    j += 1
    order = np.argsort(-np.abs(w), kind="stable")
    return np.asarray(w[order], dtype=complex), (None if V is None else np.asarray(V[:, order], dtype=complex))


_GEEV: list = []
