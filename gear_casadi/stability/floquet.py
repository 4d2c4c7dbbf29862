"""Floquet stability of periodic orbits: monodromy matrices and multipliers.

A T-periodic orbit x*(t) of ``x' = f(x, t)`` is stable when every eigenvalue
(Floquet multiplier) of its monodromy matrix ``M = X(P)`` lies inside the unit
circle, where X solves the variational equation

    X' = A(t) X,   X(0) = I,   A(t) = df/dx (x*(t), t),

over one period P of the orbit.  For an eta-T motion of a train whose
excitation repeats every ``b`` mesh periods, ``P = 2 pi eta b / Lambda``.  The
system is forced (non-autonomous), so there is no trivial multiplier at +1.

Two methods, both generic in the number of degrees of freedom N (they use only
the :class:`~gear_casadi.equations.MechanicalSystem` interface):

``"product"`` (bulk; the continuation calls it at every branch point)
    The orbit is given by its Fourier coefficients (harmonic balance).  [0, P]
    is split at the times where a switching function (dead-zone edge
    ``p_i = +-b_i``) changes sign along the orbit: A(t) jumps there, and a
    step straddling a jump would lose the order of any integrator.  On each
    smooth piece the variational equation is integrated with the sixth-order
    Magnus method on three Gauss-Legendre nodes per step; A at all nodes comes
    from one mapped CasADi evaluation of ``system.rhs_jacobian`` with x(t)
    synthesised from the series (p from the coefficients, p' from their
    derivative).  The step propagators ``exp(Omega_k)`` are batched Taylor
    exponentials with scaling and squaring, and M is their ordered product,
    formed as a balanced tree.  The roots are located on a fine grid and
    refined by safeguarded Newton steps on the Fourier series of the switching
    functions (all in numpy when they are affine in p, as the dead zone is).

``"cvodes"`` (reference; the continuation checks stability changes with it)
    CVODES forward sensitivities of the flow over one period from x(0):
    ``casadi.jacobian`` of the integrator output with respect to x0 in an MX
    graph.  The integrator runs in scaled time tau = t/P in [0, 1] with
    parameters ``[Lambda; theta; P]``, so one integrator serves every orbit of
    a system.  It integrates the true trajectory from x(0), so on a
    harmonic-balance orbit it differs from "product" by the truncation error
    of the series.

:func:`monodromy_from_state` computes the "cvodes" monodromy from a plain
initial state (orbits from shooting or numerical integration).

Stability changes between neighbouring branch points are classified by
:func:`stability_change` (fold at +1, period doubling at -1, Neimark-Sacker for
a complex pair); :func:`crossing_distance` gives the signed distance of the
crossing multiplier to the unit circle for locating the point by bisection or
secant steps.

CasADi integrators must not run in several Python threads at once; every
integrator call here holds a module lock, so threads serialise instead of
crashing.  Parallelise over processes.
"""

from __future__ import annotations

import functools
import math
import threading
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem
from .._equality import ValueEquality
from ..errors import ParameterError
from ..interrupt import guard

__all__ = [
    "CriticalMultiplier",
    "FOLD",
    "FloquetResult",
    "FloquetSolver",
    "KINDS",
    "METHODS",
    "NEIMARK_SACKER",
    "PERIOD_DOUBLING",
    "STABILITY_TOLERANCE",
    "StabilityChange",
    "critical_multiplier",
    "crossing_distance",
    "multiplier_distance",
    "floquet_multipliers",
    "monodromy_from_state",
    "multiplier_kind",
    "period_of",
    "stability_change",
]

METHODS = ("product", "cvodes")
FOLD = "fold"
PERIOD_DOUBLING = "period-doubling"
NEIMARK_SACKER = "neimark-sacker"
KINDS = (FOLD, PERIOD_DOUBLING, NEIMARK_SACKER)

#: ``FloquetResult.stable`` requires every ``|mu| < 1 - STABILITY_TOLERANCE``.
STABILITY_TOLERANCE = 1e-9
#: A multiplier counts as real when ``|Im mu| <= REAL_TOLERANCE * max(1, |mu|)``.
#: numpy returns exactly real eigenvalues for real ones; the tolerance only
#: absorbs a pair that has just split off the real axis.
REAL_TOLERANCE = 1e-7

#: Default CVODES settings of the monodromy.  Measured on the 2T orbit of the
#: baseline model at Lambda = 3.8 (contact loss) against DOP853 at rtol 1e-12:
#: BDF at 1e-10 gives ~5e-9 in the multipliers (~7 ms); Adams at 1e-10 only
#: ~1e-7, Adams at 1e-12 ~3e-9 (~5 ms).
CVODES_TOL = 1e-10
CVODES_METHOD = "bdf"
_CVODES_METHODS = ("adams", "bdf")
_MAX_NUM_STEPS = 500_000

# Step rule of the automatic "product" step count: h * max(rho, Lambda) <= 0.3,
# where rho = sqrt(max ||A(t)^2||_inf) bounds the fastest local rate of the
# variational equation and Lambda that of the excitation.  Measured on the
# baseline model in contact (1T to 8T, Lambda 0.3-4, against DOP853 at rtol
# 1e-13): relative error of M below 4e-8, of the multipliers below 3e-8.
_STEP_RATE = 0.3
_MIN_STEPS = 16
_GAUSS = np.array([0.5 - math.sqrt(15.0) / 10.0, 0.5, 0.5 + math.sqrt(15.0) / 10.0])

# CVODES is not thread safe (measured: concurrent calls crash).
_CVODES_LOCK = threading.RLock()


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
        return int(np.sum(np.abs(self.multipliers) > 1.0)) if self.success else 0

    @property
    def stable(self) -> bool:
        """True when every ``|mu| < 1 - STABILITY_TOLERANCE`` (False after a failure)."""
        return bool(self.success and np.all(np.abs(self.multipliers) < 1.0 - STABILITY_TOLERANCE))

    @property
    def critical(self) -> CriticalMultiplier | None:
        """The largest multiplier (the one that decides stability)."""
        return critical_multiplier(self)


def _failed(n: int, method: str, message: str, **kw) -> FloquetResult:
    nan = np.full(n, np.nan + 0j)
    return FloquetResult(
        multipliers=nan, monodromy=np.full((n, n), np.nan), eigenvectors=np.full((n, n), np.nan + 0j),
        method=method, success=False, message=message, **kw,
    )


def _from_monodromy(M: np.ndarray, method: str, **kw) -> FloquetResult:
    n = M.shape[0]
    if not np.isfinite(M).all():
        return _failed(n, method, "the monodromy matrix is not finite", **kw)
    w, V = np.linalg.eig(M)
    order = np.argsort(-np.abs(w), kind="stable")
    return FloquetResult(
        multipliers=np.asarray(w[order], dtype=complex), monodromy=M,
        eigenvectors=np.asarray(V[:, order], dtype=complex), method=method, success=True, message="ok", **kw,
    )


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


def multiplier_kind(mu: complex, *, real_tol: float = REAL_TOLERANCE) -> str:
    """Crossing type of a multiplier: :data:`FOLD`, :data:`PERIOD_DOUBLING` or :data:`NEIMARK_SACKER`.

    Takes a multiplier; returns the kind it would have if it crossed the unit
    circle where it is (real positive: +1, real negative: -1, complex: a pair).
    """
    mu = complex(mu)
    if abs(mu.imag) > real_tol * max(1.0, abs(mu)):
        return NEIMARK_SACKER
    return FOLD if mu.real > 0 else PERIOD_DOUBLING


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


# ---------------------------------------------------------------------------
# Argument checks
# ---------------------------------------------------------------------------

def _check_system(system) -> MechanicalSystem:
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system must be a MechanicalSystem, got {type(system).__name__}")
    return system


def _check_frequency(value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"mesh_frequency must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ParameterError(f"mesh_frequency must be a positive number, got {value!r}")
    return v


def _check_int(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or int(value) < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_tol(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ParameterError(f"{name} must be a positive number, got {value!r}")
    return v


def _check_theta(system: MechanicalSystem, theta) -> np.ndarray:
    if theta is None:
        return np.ascontiguousarray(system.theta, dtype=float)
    try:
        th = np.asarray(theta, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"theta must be {system.layout.size} numbers, got {theta!r}") from None
    if th.size != system.layout.size:
        raise ParameterError(f"theta must have {system.layout.size} entries (the system's layout), got {th.size}")
    if not np.all(np.isfinite(th)):
        raise ParameterError("theta must be finite")
    return np.ascontiguousarray(th)


def _check_state(system: MechanicalSystem, x0) -> np.ndarray:
    n = system.n_state
    try:
        x = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"x0 must be {n} numbers {list(system.state_names)}, got {x0!r}") from None
    if x.shape != (n,):
        raise ParameterError(f"x0 must be {n} numbers {list(system.state_names)}, got an array of shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ParameterError(f"x0 must be finite, got {x.tolist()}")
    return x


def _check_method(method) -> str:
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    return method


def _check_cvodes_method(value) -> str:
    if value not in _CVODES_METHODS:
        raise ParameterError(f"integrator must be 'adams' or 'bdf', got {value!r}")
    return value


def period_of(system: MechanicalSystem, mesh_frequency: float, period_multiple: int) -> float:
    """P = 2 pi eta b / Lambda, the period of an eta-T motion (b = excitation period)."""
    return 2.0 * math.pi * period_multiple * system.excitation_period / mesh_frequency


# ---------------------------------------------------------------------------
# CVODES: flow and monodromy over one period, tau = t/P in [0, 1]
# ---------------------------------------------------------------------------

@functools.lru_cache(maxsize=32)
def _period_dae(rhs: ca.Function, n_state: int, n_theta: int) -> dict:
    # Inlining an SX right-hand side into an SX DAE avoids one call per evaluation.
    sym = ca.SX if rhs.is_a("SXFunction") else ca.MX
    x = sym.sym("x", n_state)
    tau = sym.sym("tau")
    par = sym.sym("p", n_theta + 2)  # [Lambda; theta; P]
    lam, theta, P = par[0], par[1:1 + n_theta], par[1 + n_theta]
    return {"x": x, "t": tau, "p": par, "ode": P * rhs(x, P * tau, lam, theta)}


def _integrator_options(tol: float, method: str) -> dict:
    return {"abstol": tol, "reltol": tol, "linear_multistep_method": method, "max_num_steps": _MAX_NUM_STEPS}


@functools.lru_cache(maxsize=64)
def _period_integrator(rhs: ca.Function, n_state: int, n_theta: int, tol: float, method: str,
                       samples: int) -> ca.Function:
    """CVODES over tau in [0, 1]; outputs at tau = 1 (samples = 0) or at q/samples, q = 1..samples."""
    grid = 1.0 if samples == 0 else list(np.arange(1, samples + 1) / samples)
    return ca.integrator("period_flow", "cvodes", _period_dae(rhs, n_state, n_theta), 0.0, grid,
                         _integrator_options(tol, method))


@functools.lru_cache(maxsize=32)
def _monodromy_function(rhs: ca.Function, n_state: int, n_theta: int, tol: float, method: str) -> ca.Function:
    """``(x0, p) -> (xf, M)`` with M = d xf / d x0 by CVODES forward sensitivities."""
    F = _period_integrator(rhs, n_state, n_theta, tol, method, 0)
    x0 = ca.MX.sym("x0", n_state)
    par = ca.MX.sym("p", n_theta + 2)
    xf = F(x0=x0, p=par)["xf"]
    return ca.Function("monodromy", [x0, par], [xf, ca.jacobian(xf, x0)], ["x0", "p"], ["xf", "monodromy"])


def _parameters(lam: float, theta: np.ndarray, P: float) -> np.ndarray:
    return np.concatenate([[lam], theta, [P]])


def _first_line(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[-1] if lines else type(exc).__name__


def _cvodes_monodromy(system: MechanicalSystem, x0: np.ndarray, lam: float, eta: int, theta: np.ndarray,
                      tol: float, method: str) -> FloquetResult:
    P = period_of(system, lam, eta)
    info = dict(period=P, mesh_frequency=lam, period_multiple=eta)
    fn = _monodromy_function(system.rhs, system.n_state, system.layout.size, tol, method)
    try:
        with _CVODES_LOCK, guard():
            _, M = fn(x0, _parameters(lam, theta, P))
    except RuntimeError as exc:
        return _failed(system.n_state, "cvodes", f"CVODES failed: {_first_line(exc)}", **info)
    return _from_monodromy(np.array(M, dtype=float), "cvodes", **info)


def monodromy_from_state(system: MechanicalSystem, x0, mesh_frequency: float, period_multiple: int = 1, *,
                         theta=None, tol: float = CVODES_TOL, integrator: str = CVODES_METHOD) -> FloquetResult:
    """Monodromy and multipliers of the orbit through a state, by CVODES sensitivities.

    Takes
        system: a MechanicalSystem; x0: the state [p; p'] at t = 0 on the orbit
        (e.g. ``ShootingResult.x0``); mesh_frequency: Lambda > 0;
        period_multiple: eta (the orbit's period is eta excitation periods);
        theta: parameter vector (default ``system.theta``); tol: CVODES
        relative and absolute tolerance; integrator: ``"bdf"`` or ``"adams"``.
    Returns
        a :class:`FloquetResult` with ``method="cvodes"`` (``success=False``
        when CVODES failed).
    Raises
        ParameterError for invalid arguments.
    """
    system = _check_system(system)
    x = _check_state(system, x0)
    lam = _check_frequency(mesh_frequency)
    eta = _check_int("period_multiple", period_multiple, 1)
    th = _check_theta(system, theta)
    return _cvodes_monodromy(system, x, lam, eta, th, _check_tol("tol", tol), _check_cvodes_method(integrator))


# ---------------------------------------------------------------------------
# Product method: kernels
# ---------------------------------------------------------------------------

def _magnus6(A: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Sixth-order Magnus exponent on three Gauss-Legendre nodes per step.

    ``A`` is (K, 3, n, n) at t_k + c_i h_k; returns Omega (K, n, n) with
    X(t_k + h_k) = exp(Omega_k) X(t_k) + O(h^7):

        a1 = h A2,  a2 = sqrt(15)/3 h (A3 - A1),  a3 = 10/3 h (A3 - 2 A2 + A1),
        C1 = [a1, a2],  C2 = -1/60 [a1, 2 a3 + C1],
        Omega = a1 + a3/12 + 1/240 [-20 a1 - a3 + C1, a2 + C2]

    (Blanes, Casas & Ros 2000; Blanes, Casas, Oteo & Ros, Phys. Rep. 470 (2009)).
    Each commutator's two products run as one batched matmul.
    """
    hh = h[:, None, None]
    a1 = hh * A[:, 1]
    a2 = (math.sqrt(15.0) / 3.0 * hh) * (A[:, 2] - A[:, 0])
    a3 = (10.0 / 3.0 * hh) * (A[:, 2] + A[:, 0]) - (20.0 / 3.0) * a1
    K = len(h)

    def comm(x, y):
        xy = np.matmul(np.concatenate([x, y]), np.concatenate([y, x]))
        return xy[:K] - xy[K:]

    c1 = comm(a1, a2)
    c2 = comm(a1, 2.0 * a3 + c1)
    return a1 + a3 / 12.0 + comm(-20.0 * a1 - a3 + c1, a2 - c2 / 60.0) / 240.0


# Taylor coefficients 1/k!, k = 0..12
_TAYLOR = np.array([1.0 / math.factorial(k) for k in range(13)])


def _expm_batch(W: np.ndarray) -> np.ndarray:
    """exp of a stack of small matrices: degree-12 Taylor, Paterson-Stockmeyer, scaling and squaring.

    After scaling to ||W||_inf <= 1/2 the truncation error is below
    0.5^13/13! ~ 2e-14 per step; five batched products evaluate the polynomial.
    """
    n = W.shape[-1]
    norm = float(np.max(np.sum(np.abs(W), axis=-1))) if W.size else 0.0
    s = max(0, int(math.ceil(math.log2(norm / 0.5)))) if norm > 0.5 else 0
    if s:
        W = W * (0.5 ** s)
    I = np.eye(n)
    W2 = W @ W
    W3 = W2 @ W
    W4 = W2 @ W2
    c = _TAYLOR
    B0 = c[0] * I + c[1] * W + c[2] * W2 + c[3] * W3
    B1 = c[4] * I + c[5] * W + c[6] * W2 + c[7] * W3
    B2 = c[8] * I + c[9] * W + c[10] * W2 + c[11] * W3 + c[12] * W4
    E = B0 + W4 @ (B1 + W4 @ B2)
    for _ in range(s):
        E = E @ E
    return E


def _ordered_product(E: np.ndarray) -> np.ndarray:
    """E[K-1] @ ... @ E[1] @ E[0] as a balanced tree of batched products."""
    n = E.shape[-1]
    while E.shape[0] > 1:
        if E.shape[0] % 2:
            E = np.concatenate([E, np.eye(n)[None]], axis=0)
        E = E[1::2] @ E[0::2]
    return E[0]


def _bucket(k: int) -> int:
    """Round a step count up to 2^j or 1.5 * 2^j (few distinct mapped Functions)."""
    k = max(_MIN_STEPS, int(k))
    j = int(math.floor(math.log2(k)))
    for cand in (2 ** j, 3 * 2 ** (j - 1), 2 ** (j + 1)):
        if cand >= k:
            return int(cand)
    return int(2 ** (j + 1))


def _allocate(lengths: np.ndarray, total: int) -> np.ndarray:
    """Steps per interval, at least one each, summing to ``total``, roughly proportional to length."""
    ideal = total * lengths / lengths.sum()
    ks = np.maximum(1, np.rint(ideal)).astype(int)
    i = int(np.argmax(lengths))
    ks[i] += total - int(ks.sum())  # the longest interval absorbs the rounding
    if ks[i] >= 1:
        return ks
    # many short intervals each took their one step: largest remainders instead
    ks = np.maximum(1, np.floor(ideal)).astype(int)
    diff = total - int(ks.sum())
    if diff > 0:
        ks[np.argsort(-(ideal - ks), kind="stable")[:diff]] += 1
    while diff < 0:
        j = int(np.argmax(np.where(ks > 1, ks - ideal, -np.inf)))
        ks[j] -= 1
        diff += 1
    return ks


class _JacobianBatch:
    """``rhs_jacobian`` at a fixed number of nodes, evaluated through a CasADi buffer.

    The Map is built once per node count; arguments and result are bound to
    numpy arrays so an evaluation converts nothing (measured ~85 us for 144
    nodes of the baseline model, against ~240 us through an ordinary call).
    """

    def __init__(self, dense_jacobian: ca.Function, n_nodes: int, n_state: int, n_theta: int):
        self.n_nodes = n_nodes
        self.n = n_state
        self.fn = dense_jacobian.map(n_nodes, [False, False, True, True], [False])
        self.x = np.zeros((n_nodes, n_state))  # C order (nodes, n) == CasADi's column-major n x nodes
        self.t = np.zeros(n_nodes)
        self.lam = np.zeros(1)
        self.theta = np.zeros(max(n_theta, 1))
        self.out = np.zeros((n_nodes * n_state, n_state))
        self.buf, self.trigger = self.fn.buffer()
        for i, arr in enumerate((self.x, self.t, self.lam, self.theta)):
            if self.fn.nnz_in(i):
                self.buf.set_arg(i, memoryview(arr))
        self.buf.set_res(0, memoryview(self.out))

    def __call__(self) -> np.ndarray:
        self.trigger()
        if self.buf.ret() != 0:
            raise RuntimeError("evaluation of rhs_jacobian failed")
        # out[k*n + j, i] = A_k[i, j]
        return self.out.reshape(self.n_nodes, self.n, self.n).transpose(0, 2, 1)


class _SwitchingRoots:
    """Times where a switching function changes sign along a Fourier-series orbit.

    Affine switching functions s = S(theta) p + s0(theta) (the dead zone's
    p_i -+ b_i) give trigonometric polynomials whose roots are found in numpy;
    any other switching function is evaluated through CasADi with
    Illinois-regula-falsi refinement.
    """

    _MAX_NEWTON = 12

    def __init__(self, system: MechanicalSystem, harmonics: int, grid: int):
        N = system.n_dof
        self.R = harmonics
        self.grid = grid
        sw = system.switching
        self.fn = sw
        self.n_switch = int(sw.size1_out(0) * sw.size2_out(0))
        ph = 2.0 * math.pi * np.arange(grid) / grid
        r = np.arange(1, harmonics + 1)
        E = np.empty((grid, 2 * harmonics + 1))
        E[:, 0] = 1.0
        E[:, 1::2] = np.cos(np.outer(ph, r))
        E[:, 2::2] = np.sin(np.outer(ph, r))
        self.E_T = np.ascontiguousarray(E.T)
        self.r = r.astype(float)
        self._next = (np.arange(grid) + 1) % grid
        self.affine = None
        if self.n_switch == 0:
            return
        sym = ca.SX if sw.is_a("SXFunction") else ca.MX
        p = sym.sym("p", N)
        th = sym.sym("theta", system.layout.size)
        s = sw(p, th)
        J = ca.jacobian(s, p)
        if not ca.depends_on(J, p):
            s0 = ca.substitute(s, p, ca.DM.zeros(N)) if sym is ca.SX else ca.substitute(s, p, ca.MX.zeros(N))
            self.affine = ca.Function("switching_affine", [th], [ca.densify(J), ca.densify(s0)])
        self._theta_key = None
        self._S = None
        self._s0 = None

    def _affine_parts(self, theta: np.ndarray):
        key = theta.tobytes()
        if key != self._theta_key:
            S, s0 = self.affine(theta)
            self._S, self._s0 = np.array(S, dtype=float), np.array(s0, dtype=float).ravel()
            self._theta_key = key
        return self._S, self._s0

    def phases(self, C: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """Sorted phases omega*t in (0, 2 pi) of the sign changes."""
        if self.n_switch == 0:
            return np.zeros(0)
        if self.affine is not None:
            S, s0 = self._affine_parts(theta)
            D = S @ C
            D[:, 0] += s0
            G = D @ self.E_T
            return self._refine_affine(D, G)
        P = C @ self.E_T
        G = np.array(self.fn(P, theta), dtype=float).reshape(self.n_switch, self.grid)
        return self._refine_general(C, G, theta)

    def _brackets(self, G: np.ndarray):
        pos = G >= 0.0
        i, q = np.nonzero(pos != pos[:, self._next])  # the period wraps around
        h = 2.0 * math.pi / self.grid
        return i, q * h, q * h + h, G[i, q], G[i, self._next[q]]

    def _refine_affine(self, D: np.ndarray, G: np.ndarray) -> np.ndarray:
        i, a, b, fa, fb = self._brackets(G)
        if i.size == 0:
            return np.zeros(0)
        Di = D[i]
        c0 = Di[:, 0]
        d = Di[:, 1::2] - 1j * Di[:, 2::2]  # a cos + b sin = Re[(a - i b) e^{i r x}]
        dr = (1j * self.r) * d
        x = a - fa * (b - a) / (fb - fa)
        with np.errstate(divide="ignore", invalid="ignore"):
            for _ in range(self._MAX_NEWTON):
                Z = np.exp(1j * np.multiply.outer(x, self.r))
                f = c0 + np.einsum("kr,kr->k", Z, d).real
                df = np.einsum("kr,kr->k", Z, dr).real
                left = (f > 0.0) == (fa > 0.0)  # same sign as the left end
                a = np.where(left, x, a)
                fa = np.where(left, f, fa)
                b = np.where(left, b, x)
                step = f / df
                xn = x - step
                bad = ~((xn >= a) & (xn <= b))  # also catches df = 0 (inf, nan)
                if bad.any():  # safeguard: bisect the bracket
                    xn = np.where(bad, 0.5 * (a + b), xn)
                # Newton converges quadratically: after a step below 1e-7 the
                # error is ~ |f''/2f'| * 1e-14, so no further evaluation is needed.
                done = not bad.any() and np.max(np.abs(step)) < 1e-7
                x = xn
                if done:
                    break
        return np.sort(np.mod(x, 2.0 * math.pi))

    def _refine_general(self, C: np.ndarray, G: np.ndarray, theta: np.ndarray) -> np.ndarray:
        i, a, b, fa, fb = self._brackets(G)
        if i.size == 0:
            return np.zeros(0)
        r = self.r
        cols = np.arange(i.size)
        x = b
        for _ in range(60):  # Illinois: superlinear, bracket kept
            x_old = x
            x = b - fb * (b - a) / (fb - fa)
            ph = x[:, None] * r
            p = C[:, :1] + C[:, 1::2] @ np.cos(ph).T + C[:, 2::2] @ np.sin(ph).T
            f = np.array(self.fn(p, theta), dtype=float).reshape(self.n_switch, i.size)[i, cols]
            same = np.sign(f) == np.sign(fb)
            fa = np.where(same, 0.5 * fa, fb)
            a = np.where(same, a, b)
            b, fb = x, f
            if np.max(np.abs(x - x_old)) < 1e-14 or np.all(f == 0.0):
                break
        return np.sort(np.mod(x, 2.0 * math.pi))


# ---------------------------------------------------------------------------
# FloquetSolver
# ---------------------------------------------------------------------------

@functools.lru_cache(maxsize=32)
def _dense_jacobian(jac: ca.Function, n_state: int, n_theta: int) -> ca.Function:
    sym = ca.SX if jac.is_a("SXFunction") else ca.MX
    x = sym.sym("x", n_state)
    t = sym.sym("t")
    lam = sym.sym("mesh_frequency")
    th = sym.sym("theta", n_theta)
    return ca.Function("rhs_jacobian_dense", [x, t, lam, th], [ca.densify(jac(x, t, lam, th))])


class FloquetSolver:
    """Floquet multipliers of eta-T harmonic-balance orbits of one system, built once, called often.

    Parameters
    ----------
    system : MechanicalSystem
    period_multiple : int
        eta of the orbits.
    harmonics : int
        R; coefficients are (N, 2R+1) arrays (:mod:`gear_casadi.fourier`).
    method : "product" or "cvodes"
        See the module docstring.
    steps : int, optional
        "product": Magnus steps over one period (distributed over the smooth
        pieces).  Default: automatic, ``h * max(rho, Lambda) <= 0.3`` with
        ``rho = sqrt(max ||A(t)^2||_inf)`` over the orbit, at least 16,
        rounded up to 2^j or 1.5 * 2^j.  A model whose A(t) varies faster
        than the mesh frequency (high stiffness harmonics) may need more.
    grid : int, optional
        Points per period on which sign changes of the switching functions are
        sought (default ``max(64, 16 R)``).  Two roots closer than a grid cell
        are missed; the error this causes is of the order of the grazing time.
    tol, integrator :
        "cvodes": CVODES tolerance and multistep method.

    ``compute`` is not re-entrant (it writes into preallocated buffers); a
    lock serialises concurrent calls.
    """

    def __init__(self, system: MechanicalSystem, *, period_multiple: int, harmonics: int,
                 method: str = "product", steps: int | None = None, grid: int | None = None,
                 tol: float = CVODES_TOL, integrator: str = CVODES_METHOD):
        self.system = _check_system(system)
        self.period_multiple = _check_int("period_multiple", period_multiple, 1)
        self.harmonics = _check_int("harmonics", harmonics, 0)
        self.method = _check_method(method)
        self.steps = None if steps is None else _check_int("steps", steps, 1)
        self.grid = max(64, 16 * self.harmonics) if grid is None else _check_int("grid", grid, 8)
        self.tol = _check_tol("tol", tol)
        self.integrator = _check_cvodes_method(integrator)
        self._lock = threading.Lock()
        self._batches: dict[int, _JacobianBatch] = {}
        self._auto_steps = _MIN_STEPS
        self._r = np.arange(1, self.harmonics + 1, dtype=float)
        if self.method == "product":
            n, nth = system.n_state, system.layout.size
            self._jac = _dense_jacobian(system.rhs_jacobian, n, nth)
            self._roots = _SwitchingRoots(system, self.harmonics, self.grid)

    # -- helpers -----------------------------------------------------------
    def _coefficients(self, coefficients) -> np.ndarray:
        N, R = self.system.n_dof, self.harmonics
        try:
            C = np.asarray(coefficients, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"coefficients must be an (N, 2R+1) = ({N}, {2 * R + 1}) array") from None
        if C.ndim == 1 and C.size == N * (2 * R + 1):
            C = C.reshape(N, 2 * R + 1)
        if C.shape != (N, 2 * R + 1):
            raise ParameterError(
                f"coefficients must have shape (N, 2R+1) = ({N}, {2 * R + 1}) for this solver, got {C.shape}")
        if not np.all(np.isfinite(C)):
            raise ParameterError("coefficients must be finite")
        return C

    def _batch(self, K: int) -> _JacobianBatch:
        b = self._batches.get(K)
        if b is None:
            b = _JacobianBatch(self._jac, 3 * K, self.system.n_state, self.system.layout.size)
            self._batches[K] = b
        return b

    def _state_at(self, C: np.ndarray, phase: np.ndarray, omega: float, out: np.ndarray) -> None:
        """x = [p; p'] at the given phases omega*t into ``out`` (nodes, 2N); fourier.py's convention.

        a cos(r ph) + b sin(r ph) = Re[(a - i b) z^r] with z = exp(i ph): the powers
        come from one cumulative product (rounding grows like r * eps), which is
        cheaper than 2R trigonometric evaluations per node.
        """
        N = C.shape[0]
        R = self.harmonics
        if R == 0:
            out[:, :N] = C[:, 0]
            out[:, N:] = 0.0
            return
        z = np.exp(1j * phase)
        Z = np.cumprod(np.broadcast_to(z[:, None], (len(phase), R)), axis=1)
        cz = C[:, 1::2] - 1j * C[:, 2::2]
        q = Z @ np.concatenate([cz, (1j * omega * self._r) * cz]).T
        out[:, :N] = C[:, 0] + q[:, :N].real
        out[:, N:] = q[:, N:].real

    # -- main entry --------------------------------------------------------
    def compute(self, coefficients, mesh_frequency: float, theta=None) -> FloquetResult:
        """Floquet multipliers of the orbit with these Fourier coefficients.

        Takes
            coefficients: (N, 2R+1) array (or its row-by-row flattening) of an
            eta-T orbit, fundamental omega = Lambda / (eta b); mesh_frequency:
            Lambda > 0; theta: parameter vector (default ``system.theta``).
        Returns
            a :class:`FloquetResult` (``success=False`` when CVODES or the
            Jacobian evaluation failed).
        Raises
            ParameterError for invalid arguments.
        """
        C = self._coefficients(coefficients)
        lam = _check_frequency(mesh_frequency)
        th = _check_theta(self.system, theta)
        eta = self.period_multiple
        P = period_of(self.system, lam, eta)
        omega = 2.0 * math.pi / P
        info = dict(period=P, mesh_frequency=lam, period_multiple=eta)
        if self.method == "cvodes":
            x0 = np.concatenate([C[:, 0] + C[:, 1::2].sum(axis=1), omega * (C[:, 2::2] * self._r).sum(axis=1)])
            return _cvodes_monodromy(self.system, x0, lam, eta, th, self.tol, self.integrator)
        with self._lock:
            return self._product(C, lam, th, P, omega, info)

    def _product(self, C, lam, th, P, omega, info) -> FloquetResult:
        n = self.system.n_state
        ph_roots = self._roots.phases(C, th)
        edges = np.concatenate([[0.0], ph_roots, [2.0 * math.pi]])
        lengths = np.diff(edges)
        keep = lengths > 1e-12
        if not np.all(keep):  # a root at phase 0 or 2 pi, or two coincident roots
            edges = np.concatenate([edges[:-1][keep], [2.0 * math.pi]])
            edges[0] = 0.0
            lengths = np.diff(edges)
        m = len(lengths)
        K = self.steps if self.steps is not None else self._auto_steps
        K = max(K, m) if self.steps is not None else _bucket(max(K, 2 * m))
        for attempt in range(3):
            ks = _allocate(lengths, K)
            hph = np.repeat(lengths / ks, ks)  # step lengths in phase
            start = np.repeat(edges[:-1], ks) + (np.arange(K) - np.repeat(np.cumsum(ks) - ks, ks)) * hph
            nodes = (start[:, None] + hph[:, None] * _GAUSS).ravel()
            batch = self._batch(K)
            self._state_at(C, nodes, omega, batch.x)
            batch.t[:] = nodes / omega
            batch.lam[0] = lam
            batch.theta[: th.size] = th
            try:
                with guard():
                    A = batch()
            except RuntimeError as exc:
                return _failed(n, "product", str(exc), steps=K, **info)
            if self.steps is not None or attempt == 2:
                break
            Am = A[1::3]  # the middle node of every step is enough for a rate estimate
            rho = math.sqrt(float(np.max(np.sum(np.abs(Am @ Am), axis=-1))))
            need = _bucket(max(2 * m, math.ceil(P * max(rho, lam) / _STEP_RATE)))
            if need > K or 2 * need <= K:
                K = need
                continue
            break
        self._auto_steps = K if self.steps is None else self._auto_steps
        h = hph / omega
        W = _magnus6(A.reshape(K, 3, n, n), h)
        M = _ordered_product(_expm_batch(W))
        return _from_monodromy(M, "product", steps=K, switching_times=ph_roots / omega, **info)


_SOLVERS: dict = {}
_SOLVERS_LOCK = threading.Lock()


def floquet_multipliers(system: MechanicalSystem, coefficients, mesh_frequency: float, period_multiple: int, *,
                        theta=None, method: str = "product", steps: int | None = None) -> FloquetResult:
    """Floquet multipliers of a harmonic-balance orbit (convenience wrapper of :class:`FloquetSolver`).

    Takes
        system; coefficients: (N, 2R+1) Fourier coefficients of the eta-T orbit;
        mesh_frequency: Lambda; period_multiple: eta; theta: parameter vector
        (default ``system.theta``); method: ``"product"`` or ``"cvodes"``;
        steps: see :class:`FloquetSolver`.
    Returns
        a :class:`FloquetResult`.  Solvers are cached per (system, R, eta,
        method, steps), so repeated calls do not rebuild anything.
    Raises
        ParameterError for invalid arguments.
    """
    system = _check_system(system)
    C = np.asarray(coefficients, dtype=float)
    if C.ndim != 2 or C.shape[0] != system.n_dof or C.shape[1] % 2 != 1:
        raise ParameterError(
            f"coefficients must be an (N, 2R+1) array with N = {system.n_dof}, got shape {C.shape}")
    R = (C.shape[1] - 1) // 2
    eta = _check_int("period_multiple", period_multiple, 1)
    method = _check_method(method)
    key = (id(system.rhs), id(system.rhs_jacobian), id(system.switching), system.excitation_period, R, eta,
           method, steps)
    funcs = (system.rhs, system.rhs_jacobian, system.switching)
    with _SOLVERS_LOCK:
        entry = _SOLVERS.get(key)
        # the entry keeps the Functions alive, so their ids cannot be reused while it exists
        if entry is None or any(a is not b for a, b in zip(entry[0], funcs)):
            if len(_SOLVERS) > 64:
                _SOLVERS.clear()
            entry = (funcs, FloquetSolver(system, period_multiple=eta, harmonics=R, method=method, steps=steps))
            _SOLVERS[key] = entry
    return entry[1].compute(C, mesh_frequency, theta=system.theta if theta is None else theta)
