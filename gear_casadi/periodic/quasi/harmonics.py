"""Two-frequency harmonic sets and their operators: the torus x(theta1, theta2) as a real Fourier series.

A quasi-periodic motion with base frequencies w1, w2 lives on a torus, ``x(t) = X(w1 t, w2 t)``
with ``X(theta1, theta2) = c0 + sum_k [a_k cos(k . theta) + b_k sin(k . theta)]`` over a set of
integer pairs ``k = (k1, k2)``.  Since (-k) gives the same terms as k, a set keeps one of each
pair: k1 > 0, or k1 = 0 and k2 > 0 (the zero pair is the mean).  Two truncations:

* ``box``: |k1| <= H1, |k2| <= H2 -- (2 H1 + 1)(2 H2 + 1) real coefficients per coordinate;
* ``diamond``: |k1| + |k2| <= H -- 2 H (H + 1) + 1 of them (the combinations of low total order).

The coefficients of one coordinate are ``[c0, a_1, b_1, a_2, b_2, ...]`` in the set's order.
On a grid of N1 x N2 phases (the hypertime grid of the AFT) the synthesis matrix evaluates a
series and the analysis matrix projects samples back.  With N_i > 2 max|k_i| no two distinct
terms of the set alias on the grid, so the analysis is the exact inverse of the synthesis on the
set (the discrete orthogonality of the 2-D DFT).  The time derivative of a series is the matrix
``derivative_matrix(w1, w2)``: the term of pair k turns at k1 w1 + k2 w2.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ParameterError

__all__ = ["HARMONIC_SET_KINDS", "HarmonicSet", "HypertimeGrid"]

HARMONIC_SET_KINDS = ("box", "diamond")


def _half_plane(k1: int, k2: int) -> bool:
    return k1 > 0 or (k1 == 0 and k2 > 0)


@dataclass(frozen=True)
class HarmonicSet:
    """A two-frequency harmonic set (see the module docstring).

    kind : "box" or "diamond"; orders : (H1, H2) for a box, (H, H) for a diamond.
    pairs : the kept pairs (k1, k2), without the zero pair, in the order of the coefficients.
    """

    kind: str
    orders: tuple[int, int]
    pairs: tuple[tuple[int, int], ...]

    @classmethod
    def box(cls, h1: int, h2: int) -> "HarmonicSet":
        """|k1| <= h1, |k2| <= h2."""
        h1, h2 = _order("h1", h1), _order("h2", h2)
        pairs = [(k1, k2) for k1 in range(0, h1 + 1) for k2 in range(-h2, h2 + 1) if _half_plane(k1, k2)]
        return cls("box", (h1, h2), tuple(sorted(pairs, key=_order_key)))

    @classmethod
    def diamond(cls, h: int) -> "HarmonicSet":
        """|k1| + |k2| <= h."""
        h = _order("h", h)
        pairs = [(k1, k2) for k1 in range(0, h + 1) for k2 in range(-h, h + 1)
                 if abs(k1) + abs(k2) <= h and _half_plane(k1, k2)]
        return cls("diamond", (h, h), tuple(sorted(pairs, key=_order_key)))

    @classmethod
    def of(cls, kind: str, orders) -> "HarmonicSet":
        """The set of ``kind`` ("box": orders (H1, H2); "diamond": orders H or (H, H))."""
        if kind == "box":
            h1, h2 = orders if np.ndim(orders) else (orders, orders)
            return cls.box(h1, h2)
        if kind == "diamond":
            h = orders if not np.ndim(orders) else orders[0]
            if np.ndim(orders) and orders[0] != orders[1]:
                raise ParameterError(f"harmonic set: a diamond has one order, got {tuple(orders)}")
            return cls.diamond(h)
        raise ParameterError(f"harmonic set: expected a kind among {', '.join(HARMONIC_SET_KINDS)}, got {kind!r}")

    @property
    def size(self) -> int:
        """Real coefficients per coordinate: 1 + 2 x the number of pairs."""
        return 1 + 2 * len(self.pairs)

    @property
    def max_orders(self) -> tuple[int, int]:
        """The largest |k1| and |k2| in the set."""
        return (max(abs(k1) for k1, _ in self.pairs), max(abs(k2) for _, k2 in self.pairs))

    def frequencies(self, w1: float, w2: float) -> np.ndarray:
        """k1 w1 + k2 w2 of every pair, in the set's order."""
        k = np.array(self.pairs, dtype=float)
        return k[:, 0] * w1 + k[:, 1] * w2

    def index(self, k1: int, k2: int) -> int:
        """The position of the cos coefficient of pair (k1, k2) (or of its mirror -k); 0 for (0, 0).

        The sin coefficient follows it.  Raises ParameterError for a pair not in the set.
        """
        if (k1, k2) == (0, 0):
            return 0
        key = (k1, k2) if _half_plane(k1, k2) else (-k1, -k2)
        try:
            return 1 + 2 * self.pairs.index(key)
        except ValueError:
            raise ParameterError(f"harmonic set: the pair {(k1, k2)} is not in the {self.kind} "
                                 f"set of orders {self.orders}") from None

    def complex_amplitude(self, coefficients, k1: int, k2: int) -> complex:
        """X with ``x = Re(X exp(i (k1 theta1 + k2 theta2)))`` for the pair (k1, k2) of one coordinate's series."""
        c = np.asarray(coefficients, dtype=float)
        i = self.index(k1, k2)
        if i == 0:
            return complex(c[0])
        a, b = c[i], c[i + 1]
        return complex(a, -b) if _half_plane(k1, k2) else complex(a, b)

    def derivative_matrix(self, w1: float, w2: float) -> np.ndarray:
        """d/dt of a series in coefficient space, (size, size): a' = w b, b' = -w a per pair."""
        D = np.zeros((self.size, self.size))
        for m, w in enumerate(self.frequencies(w1, w2)):
            i = 1 + 2 * m
            D[i, i + 1] = w
            D[i + 1, i] = -w
        return D


def _order(name: str, h) -> int:
    if isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 0:
        raise ParameterError(f"harmonic set: {name} must be an integer >= 0, got {h!r}")
    return int(h)


def _order_key(k: tuple[int, int]):
    return (abs(k[0]) + abs(k[1]), k[0], k[1])


@dataclass(frozen=True)
class HypertimeGrid:
    """N1 x N2 phases of the torus, flattened theta1-major: sample q = j N2 + l at (2 pi j/N1, 2 pi l/N2)."""

    n1: int
    n2: int

    @classmethod
    def for_set(cls, harmonic_set: HarmonicSet, *, oversampling: int = 4) -> "HypertimeGrid":
        """A grid that resolves products of the set's terms: N_i = oversampling x (max|k_i| + 1), at least 8,
        rounded up to an even number."""
        if not isinstance(oversampling, (int, np.integer)) or oversampling < 2:
            raise ParameterError(f"hypertime grid: oversampling must be an integer >= 2, got {oversampling!r}")
        m1, m2 = harmonic_set.max_orders
        n1, n2 = (max(8, oversampling * (m + 1)) for m in (m1, m2))
        return cls(n1 + n1 % 2, n2 + n2 % 2)

    @property
    def samples(self) -> int:
        return self.n1 * self.n2

    def phases(self) -> tuple[np.ndarray, np.ndarray]:
        """(theta1, theta2), each (samples,)."""
        t1 = 2 * np.pi * np.arange(self.n1) / self.n1
        t2 = 2 * np.pi * np.arange(self.n2) / self.n2
        T1, T2 = np.meshgrid(t1, t2, indexing="ij")
        return T1.ravel(), T2.ravel()

    def check(self, harmonic_set: HarmonicSet) -> None:
        """Refuse a grid on which two terms of the set alias (N_i <= 2 max|k_i|)."""
        m1, m2 = harmonic_set.max_orders
        if self.n1 <= 2 * m1 or self.n2 <= 2 * m2:
            raise ParameterError(f"hypertime grid {self.n1} x {self.n2} aliases the {harmonic_set.kind} set of "
                                 f"orders {harmonic_set.orders}; expected N1 > {2 * m1} and N2 > {2 * m2}")

    def synthesis(self, harmonic_set: HarmonicSet) -> np.ndarray:
        """E (samples, size): the series' values at the grid phases."""
        self.check(harmonic_set)
        t1, t2 = self.phases()
        E = np.empty((self.samples, harmonic_set.size))
        E[:, 0] = 1.0
        for m, (k1, k2) in enumerate(harmonic_set.pairs):
            arg = k1 * t1 + k2 * t2
            E[:, 1 + 2 * m] = np.cos(arg)
            E[:, 2 + 2 * m] = np.sin(arg)
        return E

    def analysis(self, harmonic_set: HarmonicSet) -> np.ndarray:
        """A (size, samples): the projection of samples onto the set, A E = I (discrete orthogonality)."""
        E = self.synthesis(harmonic_set)
        w = np.full(harmonic_set.size, 2.0 / self.samples)
        w[0] = 1.0 / self.samples
        return w[:, None] * E.T
