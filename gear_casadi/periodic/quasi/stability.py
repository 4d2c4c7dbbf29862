"""Stability of a quasi-periodic motion: Lyapunov exponents of the variational equation along its torus.

There is no Floquet theorem for a torus; its stability is that of the variational equation
``y' = A(t) y``, ``A = [[0, I], [da/dp, da/dv]]`` evaluated along the motion
``x(t) = X(w1 t + phi1, w2 t + phi2)`` of the harmonic-balance torus X, decided by its largest
Lyapunov exponents (as CoSTAR's ``ST_QPS_SHM`` does; Lyapunov exponents by Gram-Schmidt,
Benettin et al. 1980, Meccanica 15).

The flow is advanced step by step with the sixth-order Magnus method on three Gauss-Legendre nodes
(:func:`gear_casadi.stability.magnus.magnus6`, :func:`~gear_casadi.stability.magnus.expm_batch`);
the Jacobians come from CasADi's AD of the balance's ``acceleration``, every node of a block of
periods in one mapped call, the torus evaluated by separable complex exponentials.  Steps:
``h max(rho, w1, w2) <= 0.3`` with rho = sqrt(max ||A^2||_inf) on a grid of the torus (the
rule of the periodic "product" monodromy).  Measured on the Mathieu torus of the tests: errors
5.9e-7, 1.2e-8, 1.9e-10 at 11, 21, 42 steps per base period (order 6).

A dead zone makes ``da/dp`` jump where a mesh loses contact: a step whose Jacobian at one of its
ends departs from the quadratic through its three nodes by more than 1e-3 of the largest entry
of A holds a switching, and is split into 8 sub-steps, recursively, down to 8^-3 of a step.  A
switching then leaves a defect of order (h / 512) |jump| in the sub-step that holds it; on the
dead-zone torus of the tests the exponents move by 4e-3 without the refinement and by 7e-7 with
it (against a run with 8x shorter steps).  A stretch out of contact shorter than about 0.4 of a
step, between two nodes, goes unseen (grazing contact: its effect is as small as its length).

Every base period 2 pi / w1 the tangent vectors are re-orthonormalised (QR) and, after a transient
(a quarter of the record by default: the vectors turn towards the leading directions at the rate
of the gaps between the exponents), the logarithms of the diagonal of R are collected.  The
exponents are the weighted Birkhoff averages of these increments, with the bump weight
exp(-1 / (s (1 - s))) over the record (Das, Sander & Yorke, "Quantitative quasiperiodicity",
Nonlinearity 30 (2017)): the increments are a function of the stroboscopic phase, so the weighted
mean converges much faster than the plain mean's O(1 / T) (on the dead-zone torus, 400 periods
after the transient: 7e-7 against 4e-6), and what is left of the vectors' transient carries
little weight.  The error estimate is the sum of

* the averaging error: the largest difference between the whole record's estimate and those of
  its two halves (each converges more slowly than the whole, so this overestimates it), and
* the discretisation error: twice the difference of the mean growth over the last 16 periods
  with steps of h / 2, from the same vectors (measured 0.85-1 times the actual error before the
  factor 2 on the Mathieu torus).

``stable`` is True when the deciding exponent plus its error is below zero, False when minus its
error it is above zero, and None ("neutral") when zero lies within its error: the exponents of
an undamped (conservative) system, or of a motion at a stability boundary, are zero and the
method says so rather than guessing.  The exponents are those of the harmonic-balance torus: its
truncation error moves them (the dead-zone torus of the tests: by 3e-4 from box 8 x 8 to 12 x 12).

A torus born at a Neimark-Sacker point has a free second frequency (its phase theta2 is
arbitrary, the acceleration does not depend on it): ``free_frequency=2`` makes the first vector
the torus tangent (dX/dtheta2, dV/dtheta2), put back exactly every period so the others span its
complement; its own growth over each period gives the first exponent, zero up to the torus's and
the steps' errors (a check); the stability is decided by the others.

Sign changes along a branch: :func:`stability_crossings`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...errors import ParameterError
from ...stability.magnus import GAUSS_NODES, expm_batch, magnus6, ordered_product
from .balance import QuasiPeriodicBalance, Torus

__all__ = ["STEP_RATE", "StabilityCrossing", "TorusStability", "stability_crossings", "torus_stability"]

#: steps so that h * max(rho, w1, w2) <= STEP_RATE, rho = sqrt(max ||A^2||_inf) along the sampled torus
STEP_RATE = 0.3
MIN_STEPS = 16
#: a step is refined when the Jacobian at an end departs from the quadratic through its nodes by more
#: than this fraction of the largest entry of A along the torus
SWITCH_TOLERANCE = 1e-3
SUBSTEPS = 8
REFINEMENTS = 3
_CHUNKS = (2048, 256, 32)  # points per mapped call of the Jacobian (the last one padded)
_PERIODS_PER_BLOCK = 16


@dataclass(frozen=True)
class TorusStability:
    """The largest Lyapunov exponents of a torus's variational equation and the stability they decide.

    exponents : the k largest exponents (1/time), in Gram-Schmidt order (with ``free_frequency``
        the first is the torus tangent's, zero up to the integration error).
    error : the error estimate of each exponent (same units).
    stable : True (every deciding exponent below zero by more than its error), False (one above
        zero by more than its error) or None (neutral: none above zero, one within its error of zero,
        or not finite).
    verdict : "stable", "unstable" or "neutral".
    periods, steps_per_period : the record, in base periods 2 pi / w1, and the Magnus steps in each.
    transient : the base periods run before the record.
    refined_steps : steps split because they hold a switching of the Jacobian (dead zone).
    free_frequency : None, or 2 when the second frequency is free.
    discretisation_error : the part of ``error`` due to the steps (the last 16 periods with steps of
        h against h / 2); the rest is the spread of the average over the record.
    """

    exponents: np.ndarray
    error: np.ndarray
    stable: bool | None
    verdict: str
    periods: int
    steps_per_period: int
    refined_steps: int
    free_frequency: int | None
    discretisation_error: np.ndarray
    transient: int

    @property
    def deciding(self) -> int:
        """Index of the exponent that decides the stability (1 with a free frequency, else 0)."""
        return 1 if self.free_frequency else 0

    @property
    def largest(self) -> float:
        """The largest exponent, the tangent's excluded (the one whose sign changes at a stability boundary)."""
        return float(self.exponents[self._top])

    @property
    def largest_error(self) -> float:
        """The error estimate of :attr:`largest`."""
        return float(self.error[self._top])

    @property
    def _top(self) -> int:
        return self.deciding + int(np.argmax(self.exponents[self.deciding:]))


class _Series:
    """The torus P(theta) and V(theta) = (w . d/dtheta) P at many phases, by separable complex exponentials.

    Each pair's term a cos(k . theta) + b sin(k . theta) is Re(Z_k exp(i k1 theta1) exp(i k2 theta2)) with
    Z_k = a - i b; the sum over k2 is one matrix product per k1, so the cost is (H1 + 1)(2 H2 + 1)
    multiply-adds and (H1 + 1) + (2 H2 + 1) complex exponentials per phase, not a cosine per term.
    """

    def __init__(self, torus: Torus, coefficients: np.ndarray | None = None):
        C = torus.coefficients if coefficients is None else coefficients
        hs = torus.harmonic_set
        n = C.shape[0]
        pairs = np.array(hs.pairs, dtype=int).reshape(-1, 2)
        self.h1 = int(max(pairs[:, 0].max(initial=0), 0))
        self.h2 = int(np.abs(pairs[:, 1]).max(initial=0))
        freq = hs.frequencies(*torus.base_frequencies)
        Z = np.zeros((2, n, self.h1 + 1, 2 * self.h2 + 1), dtype=complex)   # [p or v, coordinate, k1, k2 + H2]
        Z[0, :, 0, self.h2] = C[:, 0]
        for m, (k1, k2) in enumerate(pairs):
            z = C[:, 1 + 2 * m] - 1j * C[:, 2 + 2 * m]
            Z[0, :, k1, k2 + self.h2] += z
            Z[1, :, k1, k2 + self.h2] += 1j * freq[m] * z
        self.n = n
        self.Z = Z

    def __call__(self, theta1: np.ndarray, theta2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(P, V), each (n, N), at the phases theta1, theta2 (N,)."""
        E1 = _powers(np.exp(1j * theta1), self.h1)                                     # (H1 + 1, N)
        E2 = _powers(np.exp(1j * theta2), self.h2)
        E2 = np.concatenate([E2[:0:-1].conj(), E2])                                   # (2 H2 + 1, N), k2 = -H2..H2
        Y = (self.Z.reshape(-1, self.Z.shape[-1]) @ E2).reshape(2, self.n, self.h1 + 1, -1)
        out = np.einsum("scjN,jN->scN", Y, E1).real
        return out[0], out[1]


def _powers(z: np.ndarray, h: int) -> np.ndarray:
    """z^k for k = 0..h (h + 1, N) by repeated products (unit-modulus z: error ~ k x round-off)."""
    out = np.empty((h + 1, z.size), dtype=complex)
    out[0] = 1.0
    for k in range(1, h + 1):
        np.multiply(out[k - 1], z, out=out[k])
    return out


class _Jacobians:
    """A(t) = [[0, I], [da/dp, da/dv]] of the torus at any times, in mapped CasADi calls (:data:`_CHUNKS`)."""

    def __init__(self, balance: QuasiPeriodicBalance, torus: Torus, params: np.ndarray, phases):
        acc = balance.acceleration
        n, m = balance.n_dof, balance.n_params
        try:
            sym = ca.SX.sym
            p, v, t1, t2, par = sym("p", n), sym("v", n), sym("t1"), sym("t2"), sym("par", m)
            a = acc(p, v, t1, t2, par)
        except (RuntimeError, NotImplementedError, TypeError):
            sym = ca.MX.sym
            p, v, t1, t2, par = sym("p", n), sym("v", n), sym("t1"), sym("t2"), sym("par", m)
            a = acc(p, v, t1, t2, par)
        jac = ca.Function("torus_jacobian", [p, v, t1, t2, par],
                          [ca.densify(ca.jacobian(a, p)), ca.densify(ca.jacobian(a, v))])
        self._theta2 = ca.Function("torus_theta2", [p, v, t1, t2, par], [a, ca.densify(ca.jacobian(a, t2))])
        self._maps = {c: jac.map(c, [False, False, False, False, True], [False, False]) for c in _CHUNKS}
        self.n = n
        self.series = _Series(torus)
        self.params = ca.DM(params) if params.size else ca.DM(0, 1)
        self.w = np.asarray(torus.base_frequencies, float)
        self.phases = phases

    def theta2_dependence(self, th1: np.ndarray, th2: np.ndarray) -> tuple[float, float]:
        """(max |da/dtheta2|, max |a|) on the torus at the phases (th1, th2) (N,)."""
        P, V = self.series(th1, th2)
        a, d = self._theta2.map(th1.size)(P, V, th1[None, :], th2[None, :],
                                         ca.repmat(self.params, 1, th1.size))
        return float(np.max(np.abs(np.asarray(d)))), float(np.max(np.abs(np.asarray(a))))

    def __call__(self, t: np.ndarray) -> np.ndarray:
        """A at the times t (any shape S): (*S, 2n, 2n)."""
        return self.at_phases(self.w[0] * t + self.phases[0], self.w[1] * t + self.phases[1])

    def at_phases(self, th1: np.ndarray, th2: np.ndarray) -> np.ndarray:
        """A on the torus at the phases (th1, th2) (any one shape S): (*S, 2n, 2n)."""
        shape = th1.shape
        th1, th2 = th1.ravel(), th2.ravel()
        n = self.n
        out = np.zeros((th1.size, 2 * n, 2 * n))
        out[:, np.arange(n), n + np.arange(n)] = 1.0
        P, V = self.series(th1, th2)
        a = 0
        while a < th1.size:
            rest = th1.size - a
            c = next((c for c in _CHUNKS if c <= rest), _CHUNKS[-1])
            k = min(c, rest)
            args = []
            for x in (P, V, th1[None, :], th2[None, :]):
                padded = np.zeros((x.shape[0], c))
                padded[:, :k] = x[:, a:a + k]
                args.append(padded)
            Jp, Jv = self._maps[c](*args, self.params)
            # CasADi stacks the mapped n x n results side by side: column block q is sample q
            out[a:a + k, n:, :n] = np.asarray(Jp).reshape(n, c, n).transpose(1, 0, 2)[:k]
            out[a:a + k, n:, n:] = np.asarray(Jv).reshape(n, c, n).transpose(1, 0, 2)[:k]
            a += k
        return out.reshape(shape + (2 * n, 2 * n))


def _quadratic_misfit(A_nodes: np.ndarray, A_ends: np.ndarray) -> np.ndarray:
    """max |A(end) - quadratic through the three Gauss nodes, extrapolated to the end| per step.

    A_nodes (K, 3, n, n), A_ends (K, 2, n, n); returns (K,).
    """
    c = GAUSS_NODES
    out = np.zeros(A_nodes.shape[0])
    for j, x in enumerate((0.0, 1.0)):
        # Lagrange weights of the nodes at x
        L = [np.prod([(x - c[m]) / (c[i] - c[m]) for m in range(3) if m != i]) for i in range(3)]
        pred = L[0] * A_nodes[:, 0] + L[1] * A_nodes[:, 1] + L[2] * A_nodes[:, 2]
        out = np.maximum(out, np.max(np.abs(pred - A_ends[:, j]), axis=(1, 2)))
    return out


class _Propagator:
    """Step propagators exp(Omega) of the variational flow, steps holding a switching refined."""

    def __init__(self, jacobians: _Jacobians, threshold: float):
        self.A = jacobians
        self.threshold = threshold
        self.refined = 0

    def steps(self, t0: np.ndarray, h: float, depth: int = 0) -> np.ndarray:
        """Propagators over [t0_k, t0_k + h], (K, 2n, 2n)."""
        K = t0.size
        nodes = t0[:, None] + h * GAUSS_NODES[None, :]
        refine = depth < REFINEMENTS and K > 0
        ends = np.concatenate([t0, t0[-1:] + h]) if refine else t0[:0]
        both = self.A(np.concatenate([nodes.ravel(), ends]))
        A_nodes = both[:3 * K].reshape((K, 3) + both.shape[1:])
        A_end = both[3 * K:]
        E = expm_batch(magnus6(A_nodes, np.full(K, h))).copy()
        if not refine:
            return E
        # consecutive steps share their ends only when they are contiguous: evaluate the right end apart
        contiguous = np.isclose(np.diff(t0), h, rtol=0, atol=1e-12 * max(1.0, abs(float(t0[-1])))) \
            if K > 1 else np.zeros(0, bool)
        right = A_end[1:].copy()
        if not np.all(contiguous):
            far = np.flatnonzero(~contiguous)
            right[far] = self.A(t0[far] + h)
        misfit = _quadratic_misfit(A_nodes, np.stack([A_end[:-1], right], axis=1))
        flagged = np.flatnonzero(misfit > self.threshold)
        if flagged.size:
            self.refined += flagged.size if depth == 0 else 0
            hs = h / SUBSTEPS
            sub_t0 = (t0[flagged, None] + hs * np.arange(SUBSTEPS)[None, :]).ravel()
            sub = self.steps(sub_t0, hs, depth + 1).reshape((flagged.size, SUBSTEPS) + E.shape[1:])
            for i, k in enumerate(flagged):
                E[k] = ordered_product(sub[i])
        return E


def _bump_weights(N: int) -> np.ndarray:
    s = (np.arange(N) + 0.5) / N
    w = np.exp(-1.0 / (s * (1.0 - s)))
    return w / w.sum()


def _weighted_mean(x: np.ndarray) -> np.ndarray:
    """Bump-weighted mean of the rows of x (N, k) -> (k,)."""
    return _bump_weights(x.shape[0]) @ x


def _state(series: _Series, theta1: float, theta2: float) -> np.ndarray:
    """The (p, v) of a series at one phase pair, as one vector (2 n,), normalised when not zero."""
    P, V = series(np.array([theta1]), np.array([theta2]))
    x = np.concatenate([P.ravel(), V.ravel()])
    norm = float(np.linalg.norm(x))
    return x / norm if norm > 0 else x


def _count(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{name}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


def torus_stability(balance: QuasiPeriodicBalance, torus: Torus, params=(), *, periods: int | None = None,
                    transient: int | None = None,
                    steps_per_period: int | None = None, exponents: int = 2, free_frequency: int | None = None,
                    phases=(0.0, 0.0)) -> TorusStability:
    """The ``exponents`` largest Lyapunov exponents of the torus's variational equation (see the module doc).

    balance : the :class:`QuasiPeriodicBalance` the torus solves (its ``acceleration`` and ``n_dof``);
    torus : the :class:`Torus`; params : the parameters it was solved with.
    periods : the record in base periods 2 pi / w1 (default: 400, and at least 40 periods of w2);
    transient : base periods run before the record, so the vectors align with the leading directions
        (default: a quarter of ``periods``);
    steps_per_period : Magnus steps per base period (default: h max(rho, w1, w2) <= :data:`STEP_RATE`,
        rho = sqrt(max ||A^2||_inf) sampled along the torus, at least 16);
    exponents : how many (1 .. 2 n_dof; at least 2 with a free frequency);
    free_frequency : None, or 2 when the torus's second frequency is free (its phase arbitrary);
    phases : the torus phases (theta1, theta2) at t = 0.

    Returns a :class:`TorusStability`.  Raises ParameterError for bad options or a torus that
    does not fit the balance.
    """
    if not isinstance(balance, QuasiPeriodicBalance):
        raise ParameterError("balance: expected a QuasiPeriodicBalance")
    if not isinstance(torus, Torus):
        raise ParameterError("torus: expected a Torus")
    n = balance.n_dof
    if torus.coefficients.shape != (n, torus.harmonic_set.size):
        raise ParameterError(f"torus: coefficients of shape {torus.coefficients.shape} do not fit a balance of "
                             f"{n} coordinates")
    par = np.asarray(params, dtype=float).ravel()
    if par.size != balance.n_params:
        raise ParameterError(f"params: expected {balance.n_params} numbers, got {par.size}")
    if free_frequency not in (None, 2):
        raise ParameterError(f"free_frequency: expected None or 2, got {free_frequency!r}")
    k = _count("exponents", exponents, 2 if free_frequency else 1)
    if k > 2 * n:
        raise ParameterError(f"exponents: expected at most 2 n_dof = {2 * n}, got {k}")
    ph = np.asarray(phases, dtype=float)
    if ph.shape != (2,) or not np.all(np.isfinite(ph)):
        raise ParameterError(f"phases: expected two finite numbers, got {phases!r}")
    w1, w2 = (float(x) for x in torus.base_frequencies)
    T1 = 2 * math.pi / w1
    if periods is None:
        periods = max(400, int(math.ceil(40 * w1 / w2)))
    periods = _count("periods", periods, 8)
    transient = _count("transient", periods // 4 if transient is None else transient, 0)
    jac = _Jacobians(balance, torus, par, ph)
    # A on a 48 x 48 grid of the torus phases: the scale of the switching test and the step rule
    grid1, grid2 = (x.ravel() for x in np.meshgrid(*(2 * np.pi * np.arange(48) / 48,) * 2, indexing="ij"))
    probe = jac.at_phases(grid1, grid2)
    a_max = float(np.max(np.abs(probe)))
    if steps_per_period is None:
        rho = math.sqrt(float(np.max(np.sum(np.abs(probe @ probe), axis=-1))))
        steps_per_period = max(MIN_STEPS, int(math.ceil(T1 * max(rho, w1, w2) / STEP_RATE)))
    m = _count("steps_per_period", steps_per_period, 1)
    h = T1 / m
    prop = _Propagator(jac, SWITCH_TOLERANCE * max(a_max, 1e-300))

    Y = np.linalg.qr(np.random.default_rng(20).normal(size=(2 * n, k)))[0]
    tangent = None
    if free_frequency:
        d2, a_scale = jac.theta2_dependence(grid1, grid2)
        if d2 > 1e-9 * max(1.0, a_scale):
            raise ParameterError(f"free_frequency: the acceleration depends on theta2 (|da/dtheta2| up to {d2:.3g}); "
                                 "a free second frequency needs a flow that does not force it")
        D2 = torus.harmonic_set.derivative_matrix(0.0, 1.0)
        tangent = _Series(torus, torus.coefficients @ D2.T)
        tan = _state(tangent, ph[0], ph[1])
        if not np.linalg.norm(tan) > 1e-12 * max(1.0, float(np.max(np.abs(torus.coefficients)))):
            raise ParameterError("free_frequency: the torus does not depend on theta2 (no tangent along it)")
        Y = np.linalg.qr(np.column_stack([tan, Y[:, : k - 1]]))[0]

    def advance(M: np.ndarray, Y: np.ndarray, period: int) -> tuple[np.ndarray, np.ndarray]:
        """One base period: the vectors re-orthonormalised and the logs of their growth."""
        Z = M @ Y
        if tangent is not None:
            # the tangent's own growth over the period (a check: zero on average for an invariant torus),
            # then the exact tangent at the period's end in its place, so the others span the complement
            tan_log = math.log(max(float(np.linalg.norm(Z[:, 0])), 1e-300))
            t_end = (period + 1) * T1
            Z[:, 0] = _state(tangent, w1 * t_end + ph[0], w2 * t_end + ph[1])
        Q, R = np.linalg.qr(Z)
        d = np.diag(R)
        sign = np.where(d < 0, -1.0, 1.0)
        out = np.log(np.maximum(d * sign, 1e-300))
        if tangent is not None:
            out[0] = tan_log
        return Q * sign, out

    total = transient + periods
    logs = np.empty((total, k))
    step_index = np.arange(m)
    for b in range(0, total, _PERIODS_PER_BLOCK):
        nb = min(_PERIODS_PER_BLOCK, total - b)
        t0 = ((b + np.arange(nb))[:, None] * T1 + step_index[None, :] * h).ravel()
        E = prop.steps(t0, h).reshape((nb, m, 2 * n, 2 * n))
        if b + _PERIODS_PER_BLOCK >= total:
            # the discretisation error: the last block again with steps of h / 2 from the same vectors (by
            # then aligned with the leading directions), chained through the block
            refined = prop.refined
            t_half = ((b + np.arange(nb))[:, None] * T1 + np.arange(2 * m)[None, :] * (h / 2)).ravel()
            fine = prop.steps(t_half, h / 2).reshape((nb, 2 * m, 2 * n, 2 * n))
            prop.refined = refined
            Yf, chained, block_start = Y, np.zeros(k), b
            for i in range(nb):
                Yf, lf = advance(ordered_product(fine[i]), Yf, b + i)
                chained += lf
        for i in range(nb):
            Y, logs[b + i] = advance(ordered_product(E[i]), Y, b + i)
    rates = logs[transient:] / T1
    lam = _weighted_mean(rates)
    half = periods // 2
    averaging = np.maximum(np.abs(_weighted_mean(rates[:half]) - lam), np.abs(_weighted_mean(rates[half:]) - lam))
    # steps of h / 2 are 2^6 times more accurate: the difference is the error of the steps of h (chained, it
    # holds the drift of the directions the step errors cause, and averages the defects of the switchings)
    chained = np.abs(logs[block_start:].sum(axis=0) - chained) / (total - block_start)
    discretisation = 2.0 * chained / T1   # x 2: chained measured 0.85-1 times the actual error
    err = averaging + discretisation
    deciding = slice(1 if free_frequency else 0, None)
    if np.any(lam[deciding] - err[deciding] > 0):
        stable, verdict = False, "unstable"
    elif np.all(lam[deciding] + err[deciding] < 0):
        stable, verdict = True, "stable"
    else:                                        # zero within an error, or not finite: undecided
        stable, verdict = None, "neutral"
    return TorusStability(lam, err, stable, verdict, periods, m, prop.refined, free_frequency, discretisation,
                          transient)


@dataclass(frozen=True)
class StabilityCrossing:
    """Where the deciding exponent changes sign between two consecutive branch points.

    index : the first of the two points; value : the interpolated parameter value of the crossing;
    fraction : its position between them (0 at ``index``, 1 at ``index + 1``);
    direction : "loses stability" (exponent going up through zero) or "gains stability".
    """

    index: int
    value: float
    fraction: float
    direction: str


def stability_crossings(values, exponents) -> tuple[StabilityCrossing, ...]:
    """The sign changes of the deciding exponent along a branch, each located by interpolation.

    values : the branch parameter at consecutive points (n,); exponents : the deciding exponent at
    each point (n,) (e.g. :attr:`TorusStability.largest`).  Between points i and i+1 whose
    exponents have strictly opposite signs, the crossing is the root inside the interval of the
    quadratic through points (i-1, i, i+1) and of the one through (i, i+1, i+2) when both exist
    and agree to 5 % of the interval (their mean: exact for a quadratic exponent); otherwise the
    secant's root.  The exponent of a tongue's edge is not smooth (it turns from a constant, the
    real part of a complex pair, into a square root), so there the two quadratics disagree and the
    secant is used: its error is then up to about a quarter of the spacing (refine the branch
    there for more).  An exact zero between neighbours of opposite signs is a crossing at that
    point.  Returns the crossings in branch order.  Raises ParameterError for arrays of different
    lengths or non-finite entries.
    """
    x = np.asarray(values, dtype=float).ravel()
    y = np.asarray(exponents, dtype=float).ravel()
    if x.size != y.size:
        raise ParameterError(f"exponents: expected {x.size} numbers (one per value), got {y.size}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ParameterError("values, exponents: expected finite numbers")
    out = []
    for i in range(x.size - 1):
        if y[i] == 0 and 0 < i and y[i - 1] * y[i + 1] < 0:
            out.append(StabilityCrossing(i, float(x[i]), 0.0, _direction(y[i - 1], y[i + 1])))
        elif y[i] * y[i + 1] < 0:
            root = x[i] - y[i] * (x[i + 1] - x[i]) / (y[i + 1] - y[i])
            lo, hi = sorted((x[i], x[i + 1]))
            cands = [_quadratic_root(x[j:j + 3], y[j:j + 3], lo, hi) for j in (i - 1, i) if 0 <= j and j + 3 <= x.size]
            if len(cands) == 2 and None not in cands and abs(cands[0] - cands[1]) <= 0.05 * (hi - lo):
                root = 0.5 * (cands[0] + cands[1])
            frac = float((root - x[i]) / (x[i + 1] - x[i]))
            out.append(StabilityCrossing(i, float(root), frac, _direction(y[i], y[i + 1])))
    return tuple(out)


def _quadratic_root(x: np.ndarray, y: np.ndarray, lo: float, hi: float) -> float | None:
    """The one root in [lo, hi] of the quadratic through three points, or None."""
    c = np.polyfit(x - lo, y, 2)
    roots = [float(r.real) + lo for r in np.roots(c) if abs(r.imag) <= 1e-12 * max(1.0, abs(r.real))]
    inside = [r for r in roots if lo <= r <= hi]
    return inside[0] if len(inside) == 1 else None


def _direction(before: float, after: float) -> str:
    return "loses stability" if after > before else "gains stability"
