"""Real Fourier series: the coefficient convention every module shares.

A periodic signal of period ``P = 2*pi/omega`` with R harmonics is stored as
the 2R+1 real coefficients ``[c0, a1, b1, a2, b2, ..., aR, bR]`` of

    x(t) = c0 + sum_{r=1}^{R} [a_r cos(r omega t) + b_r sin(r omega t)]      (Eq. 7)

For an eta-T motion of a train whose excitation repeats every
``excitation_period`` mesh periods, ``omega = Lambda / (eta * excitation_period)``;
with n = 1 harmonic r is the paper's order r/eta.  A state of N coordinates is an
``(N, 2R+1)`` array (one row per coordinate), flattened row by row where a
solver needs one vector.

Samples are taken at ``t_q = q P / Q``, q = 0..Q-1 (Eq. 11); the analysis
matrix is Eq. (12) and inverts the synthesis exactly for Q > 2R.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "analysis_matrix",
    "coefficients_from_samples",
    "derivative_matrix",
    "evaluate",
    "harmonic_amplitudes",
    "odd_indices",
    "rms_eq14",
    "sample_phases",
    "synthesis_matrix",
]


def n_coefficients(harmonics: int) -> int:
    return 2 * harmonics + 1


def sample_phases(samples: int) -> np.ndarray:
    """Phases theta_q = 2 pi q / Q of the Q collocation samples (Eq. 11)."""
    return 2.0 * np.pi * np.arange(samples) / samples


def synthesis_matrix(harmonics: int, samples: int) -> np.ndarray:
    """E with ``x_q = E @ coeffs`` at the Q sample times (Eq. 11)."""
    th = sample_phases(samples)
    E = np.empty((samples, n_coefficients(harmonics)))
    E[:, 0] = 1.0
    for r in range(1, harmonics + 1):
        E[:, 2 * r - 1] = np.cos(r * th)
        E[:, 2 * r] = np.sin(r * th)
    return E


def analysis_matrix(harmonics: int, samples: int) -> np.ndarray:
    """A with ``coeffs = A @ x_q`` (discrete Fourier transform, Eq. 12)."""
    if samples <= 2 * harmonics:
        raise ValueError(f"samples must exceed 2*harmonics = {2 * harmonics}, got {samples}")
    E = synthesis_matrix(harmonics, samples)
    A = (2.0 / samples) * E.T
    A[0] *= 0.5
    return A


def derivative_matrix(harmonics: int, omega: float = 1.0) -> np.ndarray:
    """D with ``coeffs(x') = D @ coeffs(x)`` for fundamental frequency omega."""
    n = n_coefficients(harmonics)
    D = np.zeros((n, n))
    for r in range(1, harmonics + 1):
        D[2 * r - 1, 2 * r] = r * omega  # a_r' = r w b_r
        D[2 * r, 2 * r - 1] = -r * omega  # b_r' = -r w a_r
    return D


def coefficients_from_samples(x: np.ndarray, harmonics: int) -> np.ndarray:
    """Fourier coefficients of uniformly sampled periods.

    ``x`` has shape ``(Q,)`` or ``(Q, N)`` holding Q samples over exactly one
    period (the endpoint excluded); returns ``(2R+1,)`` or ``(N, 2R+1)``.
    """
    x = np.asarray(x, dtype=float)
    Q = x.shape[0]
    R = min(harmonics, (Q - 1) // 2)
    spec = np.fft.rfft(x, axis=0) / Q
    out = np.zeros((n_coefficients(harmonics),) + x.shape[1:])
    out[0] = spec[0].real
    out[1 : 2 * R + 1 : 2] = 2.0 * spec[1 : R + 1].real
    out[2 : 2 * R + 2 : 2] = -2.0 * spec[1 : R + 1].imag
    return out.T if x.ndim == 2 else out


def evaluate(coeffs: np.ndarray, t, omega: float, derivative: int = 0) -> np.ndarray:
    """x(t) (or its ``derivative``-th time derivative) from coefficients.

    ``coeffs`` is ``(2R+1,)`` or ``(N, 2R+1)``; returns shape ``t.shape`` or
    ``(N,) + t.shape``.
    """
    c = np.atleast_2d(np.asarray(coeffs, dtype=float))
    t = np.asarray(t, dtype=float)
    R = (c.shape[1] - 1) // 2
    r = np.arange(1, R + 1)
    ph = np.multiply.outer(t, r * omega)  # t.shape + (R,)
    a, b = c[:, 1::2], c[:, 2::2]
    k = derivative % 4
    scale = (r * omega) ** derivative
    cos, sin = np.cos(ph), np.sin(ph)
    # d^k/dt^k of a cos + b sin cycles through (a cos + b sin), (b cos - a sin), ...
    if k == 0:
        terms = cos[..., None, :] * a + sin[..., None, :] * b
    elif k == 1:
        terms = cos[..., None, :] * b - sin[..., None, :] * a
    elif k == 2:
        terms = -(cos[..., None, :] * a + sin[..., None, :] * b)
    else:
        terms = sin[..., None, :] * a - cos[..., None, :] * b
    x = np.sum(terms * scale, axis=-1)
    if derivative == 0:
        x = x + c[:, 0]
    x = np.moveaxis(x, -1, 0)
    return x[0] if np.ndim(coeffs) == 1 else x


def harmonic_amplitudes(coeffs: np.ndarray) -> np.ndarray:
    """A_r = sqrt(a_r^2 + b_r^2), r = 1..R (Eq. 14b); shape (R,) or (N, R)."""
    c = np.asarray(coeffs, dtype=float)
    return np.hypot(c[..., 1::2], c[..., 2::2])


def rms_eq14(coeffs: np.ndarray) -> np.ndarray:
    """The paper's "r.m.s." of Eq. (14a): sqrt(sum_r A_r^2), mean excluded.

    Eq. (14a) has no factor 1/2, so this is sqrt(2) times the statistical
    r.m.s. (standard deviation) of the alternating part.
    """
    return np.sqrt(np.sum(harmonic_amplitudes(coeffs) ** 2, axis=-1))


def product_spectrum_matrix(harmonics: int, samples: int) -> np.ndarray:
    """W with ``W @ d = [C_0..C_2R, S_1..S_2R]``, the discrete sums of Eq. (12) up to 2R.

    ``C_j = (1/Q) sum_q d_q cos(j theta_q)`` and ``S_j = (1/Q) sum_q d_q sin(j theta_q)``.
    With :func:`galerkin_gather` they give ``A diag(d) E`` exactly (see there).
    """
    th = sample_phases(samples)
    j = np.arange(2 * harmonics + 1)
    Wc = np.cos(np.outer(j, th)) / samples
    Ws = np.sin(np.outer(j[1:], th)) / samples
    return np.vstack([Wc, Ws])


def galerkin_gather(harmonics: int):
    """Sparse map G with ``vec(A diag(d) E) = G @ (W @ d)`` (column-major vec).

    Product-to-sum identities of the real basis turn the (2R+1)^2 entries of the
    Galerkin matrix into sums and differences of the 4R+1 discrete spectral sums
    of d (cos.cos = [cos(k-l) + cos(k+l)]/2, ...).  The identity is exact in the
    discrete sums -- aliasing of d's higher harmonics is already inside C_j, S_j
    -- so this is the same matrix as the dense product, at O(R Q + R^2) cost
    instead of O(R^2 Q).  Returns (rows, cols, values, shape) of G.
    """
    R = harmonics
    n = 2 * R + 1
    nC = 2 * R + 1

    def C(j):  # index and sign of C_|j|
        return [(abs(j), 1.0)]

    def S(j):  # S_{-j} = -S_j, S_0 = 0
        if j == 0:
            return []
        return [(nC + abs(j) - 1, 1.0 if j > 0 else -1.0)]

    rows, cols, vals = [], [], []

    def put(row, col, terms):
        for idx, v in terms:
            rows.append(col * n + row)  # column-major position of entry (row, col)
            cols.append(idx)
            vals.append(v)

    def kind(m):
        return ("c0", 0) if m == 0 else (("cos", (m + 1) // 2) if m % 2 == 1 else ("sin", m // 2))

    for row in range(n):
        rk, k = kind(row)
        for col in range(n):
            ck, l = kind(col)
            if rk == "c0":
                terms = C(0) if ck == "c0" else (C(l) if ck == "cos" else S(l))
            elif rk == "cos":
                if ck == "c0":
                    terms = [(i, 2 * v) for i, v in C(k)]
                elif ck == "cos":
                    terms = C(k - l) + C(k + l)
                else:
                    terms = S(k + l) + S(l - k)
            else:
                if ck == "c0":
                    terms = [(i, 2 * v) for i, v in S(k)]
                elif ck == "cos":
                    terms = S(k + l) + S(k - l)
                else:
                    terms = C(k - l) + [(i, -v) for i, v in C(k + l)]
            put(row, col, terms)
    return np.array(rows), np.array(cols), np.array(vals), (n * n, 4 * R + 1)


def odd_indices(n_dof: int, harmonics: int) -> np.ndarray:
    """Indices (in the flat coefficient vector, coordinate-major) of the odd harmonics of every coordinate."""
    nc = 2 * harmonics + 1
    idx = []
    for i in range(n_dof):
        for k in range(1, harmonics + 1, 2):
            idx += [i * nc + 2 * k - 1, i * nc + 2 * k]
    return np.array(idx, dtype=int)
