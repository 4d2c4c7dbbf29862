"""Numerical integration (NI) of a :class:`~gear_casadi.model.system.MechanicalSystem` with CVODES.

Time is scaled by the mesh period: with ``T = 2*pi/Lambda`` and ``tau = t/T``
the state obeys ``dx/dtau = T * rhs(x, T*tau, Lambda, theta)``, so one CasADi
integrator (parameters ``p = [Lambda; theta]``) serves every mesh frequency
and every parameter set of a given structure, and the Poincaré section
``t = k * excitation_period * T`` sits at integer multiples of
``excitation_period`` in tau.  The right-hand side is continuous (only its
derivative jumps on the switching surfaces), so CVODES steps through the
kinks without event handling.

Public entry points:

* :func:`simulate` -- transient, record, Poincaré samples, period detection
  and the Fourier analysis of the steady motion, as a :class:`SimulationResult`;
* :func:`flow_map` -- ``(x0, mesh_frequency, theta) -> xf`` after a whole
  number of mesh periods, a differentiable ``casadi.Function`` for shooting and
  Floquet multipliers;
* :func:`trajectory_map` -- the same with a dense output grid.

Integrators are built once per (right-hand side, output grid, options) and
cached.  A CasADi integrator must not be called from several Python threads at
once (CVODES state is not thread safe): parallelise over processes.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Callable, Sequence

import casadi as ca
import numpy as np

from .. import fourier
from ..model.flow import flow_integrator, scaled_flow
from ..model.system import MechanicalSystem, as_system
from .._equality import ValueEquality
from ..deprecation import renamed_attribute, renamed_keywords
from ..errors import ParameterError
from ..interrupt import guard
from ..progress import as_meter
from ..storage import jsonable
from ..limits import MAX_PERIODS, check_int, check_integration_size, check_mesh_frequency, check_tolerance
from .motion import (
    CombinationSpectrum, Motion, classify_motion, combination_spectrum, lyapunov_estimate, section_rotation,
    torus_frequency,
)
from .periodicity import (
    DEFAULT_PERIOD_ATOL, DEFAULT_PERIOD_RTOL, PeriodDetection, PeriodStatus, detect_period_multiple,
)

__all__ = [
    "DEFAULT_ATOL",
    "DEFAULT_PERIODS",
    "DEFAULT_RTOL",
    "DEFAULT_SAMPLES_PER_PERIOD",
    "DEFAULT_SECTION_PERIODS",
    "DEFAULT_SPECTRUM_ORDER",
    "DEFAULT_TRANSIENT",
    "MAX_INITIAL_STATE",
    "METHODS",
    "MIN_RECORD_EXCITATION_PERIODS",
    "SETTLE_FACTOR",
    "SimulationResult",
    "default_record",
    "excitation_base_frequencies",
    "flow_map",
    "simulate",
    "trajectory_map",
]

DEFAULT_RTOL = 1e-8
DEFAULT_ATOL = 1e-10
DEFAULT_TRANSIENT = 400  # mesh periods; Lambda = 3.8 from rest needs ~300-400 to settle on its 2T motion
DEFAULT_PERIODS = 64
# Excitation periods a default record spans at least: the period detection tells up to 4T apart
# (it compares m + min(m, 8) Poincare samples for an mT motion).
MIN_RECORD_EXCITATION_PERIODS = 8


def default_record(excitation_period: int) -> tuple[int, int]:
    """(periods, transient) in mesh periods when the caller gives neither: DEFAULT_PERIODS and
    DEFAULT_TRANSIENT rounded up to whole excitation periods (the integration samples the Poincare
    section once an excitation period), the record at least MIN_RECORD_EXCITATION_PERIODS of them.
    A train whose excitation repeats every mesh period keeps 64 and 400."""
    E = int(excitation_period)
    periods = E * max(-(-DEFAULT_PERIODS // E), MIN_RECORD_EXCITATION_PERIODS)
    return periods, E * -(-DEFAULT_TRANSIENT // E)
DEFAULT_SAMPLES_PER_PERIOD = 64
# Excitation periods of the section integrated on to classify a motion without a period: the
# rotation number of the baseline's torus at Lambda = 2.39 settles to 1e-6 over 1000 of them.
DEFAULT_SECTION_PERIODS = 1024
# Largest |k1|, |k2| of the combination lines of a quasi-periodic motion's spectrum.
DEFAULT_SPECTRUM_ORDER = 3
METHODS = ("adams", "bdf")

# Mesh periods per integrator call: long enough that the restart of the
# multistep method costs nothing measurable, short enough for progress reports.
_CHUNK_PERIODS = 50
# CVODES counts steps per output interval; a transient chunk's interval is one
# excitation period, which at small Lambda needs many thousand steps.
_MAX_NUM_STEPS = 200_000
# Poincaré samples repeat only up to the integration error, measured at about
# 20-40 x rtol for the baseline model; the automatic detection tolerance sits
# above that noise (see _auto_period_atol).
_NOISE_FACTOR = 100.0
# By default a transient that has not died is extended up to this many times the one asked for.
SETTLE_FACTOR = 4
# Largest |initial state| accepted: coordinates in units of b_c (1e6 b_c is metres of
# deflection), far beyond any motion of a gear train; larger ones only overflow the integrator.
MAX_INITIAL_STATE = 1e6


# ---------------------------------------------------------------------------
# Integrator factory
# ---------------------------------------------------------------------------

def _check_method(method) -> str:
    if method not in METHODS:
        raise ParameterError(f"method must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    return method


def _check_nonnegative(name: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise ParameterError(f"{name} must be a non-negative number, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value < 0:
        raise ParameterError(f"{name} must be a non-negative finite number, got {value!r}")
    return value


@functools.lru_cache(maxsize=64)
def _scaled_dae(rhs: ca.Function, n_state: int, n_theta: int, time_offset: bool = False) -> dict:
    """The ODE in mesh-period time tau = t/T, p = [Lambda; theta] (SX inlined for an SX right-hand side).

    With ``time_offset`` p = [Lambda; theta; tau0], the clock starting at tau0 (a quasi-periodic
    excitation never repeats, so a chunk must start where the last one ended).
    """
    # Inlining an SX right-hand side into an SX DAE avoids a function call per
    # evaluation (measured ~25% faster than the MX form on the baseline model).
    return scaled_flow(rhs, n_state, n_theta, time="mesh", time_offset=time_offset)


@functools.lru_cache(maxsize=128)
def _integrator(rhs: ca.Function, n_state: int, n_theta: int, span: int, n_out: int,
                method: str, rtol: float, atol: float, time_offset: bool = False) -> ca.Function:
    """CVODES from tau = 0 to ``span`` with outputs at tau_j = j*span/n_out, j = 1..n_out.

    Inputs ``x0`` (n_state), ``p`` = [Lambda; theta]; output ``xf`` is
    n_state x n_out.  Cached: the key holds the right-hand side Function itself
    (CasADi Functions hash by identity of the underlying object).  ``time_offset``: p ends with
    the start time tau0.
    """
    grid = np.arange(1, n_out + 1) * (span / n_out)
    return flow_integrator("mesh_period_flow", _scaled_dae(rhs, n_state, n_theta, time_offset), grid, rtol=rtol,
                           atol=atol, method=method, max_num_steps=_MAX_NUM_STEPS)


def _integrator_for(system: MechanicalSystem, span: int, n_out: int, method: str, rtol: float, atol: float):
    """The chunk integrator of ``simulate``: with the start time as its last parameter for a quasi-periodic system."""
    return _integrator(system.rhs, system.n_state, system.layout.size, span, n_out, method, rtol, atol,
                       bool(getattr(system, "is_quasi_periodic", False)))


@functools.lru_cache(maxsize=64)
def _offset_rhs(rhs: ca.Function, n_state: int, n_theta: int) -> ca.Function:
    """``rhs(x, t + t0, Lambda, theta)`` with t0 the last entry of an extended theta (SX, inlined)."""
    sym = ca.SX if rhs.is_a("SXFunction") else ca.MX
    x, t, lam, th = sym.sym("x", n_state), sym.sym("t"), sym.sym("mesh_frequency"), sym.sym("theta", n_theta + 1)
    return ca.Function("rhs_from", [x, t, lam, th], [rhs(x, t + th[n_theta], lam, th[:n_theta])],
                       ["x", "t", "mesh_frequency", "theta"], ["xdot"])


def _chunk_integrator(system: MechanicalSystem, span: int, n_out: int, method: str, rtol: float, atol: float):
    """CVODES over one chunk starting at any time: parameters ``[Lambda; theta; t0]``, t0 the chunk's
    start (an excitation that is not periodic with the excitation period -- a system whose
    ``is_quasi_periodic`` is true -- must not restart at t = 0 with every chunk)."""
    n_theta = system.layout.size
    rhs = _offset_rhs(system.rhs, system.n_state, n_theta)
    return _integrator(rhs, system.n_state, n_theta + 1, span, n_out, method, rtol, atol)


@functools.lru_cache(maxsize=64)
def _wrapped(rhs: ca.Function, n_state: int, n_theta: int, span: int, n_out: int,
             method: str, rtol: float, atol: float, name: str, out_name: str) -> ca.Function:
    F = _integrator(rhs, n_state, n_theta, span, n_out, method, rtol, atol)
    x0 = ca.MX.sym("x0", n_state)
    lam = ca.MX.sym("mesh_frequency")
    theta = ca.MX.sym("theta", n_theta)
    xf = F(x0=x0, p=ca.vertcat(lam, theta))["xf"]
    return ca.Function(name, [x0, lam, theta], [xf], ["x0", "mesh_frequency", "theta"], [out_name])


def flow_map(system_or_model, *, periods: int = 1, method: str = "adams",
             rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL) -> ca.Function:
    """The flow over a whole number of mesh periods as a CasADi Function.

    Takes
        system_or_model: a MechanicalSystem (or a GearTrainModel, whose
            ``system()`` is used); periods: number of mesh periods T = 2*pi/Lambda
            (a positive integer; use ``eta * excitation_period`` for the
            monodromy map of an eta-T motion); method: ``"adams"`` or ``"bdf"``;
            rtol, atol: CVODES tolerances.

    Returns
        ``casadi.Function("flow_map", [x0, mesh_frequency, theta] -> [xf])`` with
        x0, xf of size ``n_state`` (x = [p; p']) and theta of size
        ``system.layout.size``.  The flow starts at t = 0, i.e. at phase 0 of
        every excitation, as the Poincaré section of :func:`simulate`.  It is
        differentiable: ``casadi.jacobian(F(x0, lam, theta), x0)`` on an MX
        graph gives the monodromy matrix by CVODES forward sensitivities.
        Built once per (system structure, periods, options) and cached.

    Raises
        ParameterError for a bad system, period count, method or tolerance.
    """
    system = as_system(system_or_model, name="system_or_model")
    periods = check_int(periods, "periods", minimum=1)
    method = _check_method(method)
    rtol, atol = check_tolerance(rtol, "rtol"), check_tolerance(atol, "atol")
    return _wrapped(system.rhs, system.n_state, system.layout.size, periods, 1, method, rtol, atol,
                    "flow_map", "xf")


def trajectory_map(system_or_model, *, periods: int, samples_per_period: int = DEFAULT_SAMPLES_PER_PERIOD,
                   method: str = "adams", rtol: float = DEFAULT_RTOL, atol: float = DEFAULT_ATOL) -> ca.Function:
    """The flow sampled densely over a whole number of mesh periods.

    Takes
        the arguments of :func:`flow_map`, plus samples_per_period (states per
        mesh period; CVODES interpolates them, so a dense grid costs little).

    Returns
        ``casadi.Function("trajectory_map", [x0, mesh_frequency, theta] -> [x])``
        where ``x`` is ``n_state x (periods * samples_per_period)``, the states
        at tau = t/T = j / samples_per_period, j = 1 .. periods*samples_per_period
        (the initial state is not repeated).  Column ``k * samples_per_period - 1``
        is the state after k mesh periods.  Cached like :func:`flow_map`.

    Raises
        ParameterError for bad arguments.
    """
    system = as_system(system_or_model, name="system_or_model")
    periods = check_int(periods, "periods", minimum=1)
    samples = check_int(samples_per_period, "samples_per_period", minimum=1)
    method = _check_method(method)
    rtol, atol = check_tolerance(rtol, "rtol"), check_tolerance(atol, "atol")
    return _wrapped(system.rhs, system.n_state, system.layout.size, periods, periods * samples, method,
                    rtol, atol, "trajectory_map", "x")


# ---------------------------------------------------------------------------
# Result
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class SimulationResult(ValueEquality):
    """A numerically integrated steady motion and its analysis.

    Time is dimensionless (the paper's t); ``tau = t / T`` counts mesh periods
    ``T = 2*pi/Lambda`` from the start of the integration.

    Attributes
    ----------
    mesh_frequency : float
        Lambda.
    excitation_period : int
        Common period of the excitations in mesh periods (Poincaré spacing).
    state_names : tuple of str
        Names of the state components, coordinates first, then velocities.
    t, tau : (S,) arrays
        Sample times of the record (after the transient), both ends included.
    x : (S, n_state) array
        States [p; p'] at those times, one row per sample.
    initial_state : (n_state,) array
        State at t = 0 (``initial``: its deprecated name).
    poincare : (K, n_state) array
        States at t = k * excitation_period * T over the record (K =
        periods / excitation_period + 1).
    period_multiple : int or None
        eta of an eta-T motion: the Poincaré samples repeat every eta
        excitation periods within ``period_tolerance``; None when no
        eta <= ``max_period_multiple`` does (aperiodic within tolerance, or not settled).
    period_mismatch, period_tolerance : float
        Largest ``|x_{k+eta} - x_k|`` for the eta found (the smallest over all
        tried when none passed) and the threshold it was compared with.
    period_status : str
        ``"periodic"``, ``"aperiodic"`` (no period <= ``max_period_multiple`` and nothing
        converging: chaotic or quasi-periodic) or ``"not settled"`` (the Poincaré
        samples were still converging when ``max_transient`` was used up; the
        values of :class:`~gear_casadi.ni.periodicity.PeriodStatus`); ``""`` after
        a failed integration.
    period_decay : float
        Factor by which the best-matching shift's mismatch fell per excitation
        period over the record (1 = flat; < 1 = still settling); NaN when a
        period was found or the integration failed.
    analysis_periods : int
        Mesh periods spanned by the Fourier window: ``eta * excitation_period``
        for a periodic motion, the whole record otherwise.
    fundamental : float
        Fundamental frequency of the Fourier series,
        ``Lambda / analysis_periods``.
    mean : (N,) array
        Mean of each coordinate over the window.
    coefficients : (N, 2R+1) array
        Fourier coefficients of the coordinates in the convention of
        :mod:`gear_casadi.fourier`, every harmonic below the Nyquist limit.
    orders : (R,) array
        Order of harmonic r relative to the mesh frequency, r / analysis_periods
        (1/2, 1, 3/2, ... for a 2T motion of a train with n = 1).
    amplitudes : (N, R) array
        A_{r/eta} of Eq. (14b).
    rms : (N,) array
        The paper's "r.m.s." of Eq. (14a), sqrt(sum_r A_r^2) with the mean
        excluded: sqrt(2) times the statistical r.m.s. of the alternating part.
    max_period_multiple : int
        Largest eta the detection tried (``max_period``: its deprecated name).
    transient, periods, samples_per_period : int
        Mesh periods discarded (the transient asked for, extended while the
        motion had not settled), mesh periods recorded, samples per mesh period.
    rtol, atol, method :
        The CVODES settings used.
    n_steps : int
        CVODES steps taken in total (transient and record).
    motion : str
        What the motion is (:mod:`gear_casadi.ni.motion`): ``"periodic"``, ``"quasi-periodic"``,
        ``"chaotic"``, ``"not settled"``, or ``"aperiodic"`` (none of these could be told); ``""``
        after a failed integration.  ``motion_reason`` says why.
    section : (K', n_state) array
        The stroboscopic section the classification used: ``poincare`` and, for a motion without
        a period (or one repeating only with an excitation of two bases), ``section_periods`` more
        excitation periods integrated on from the record's end.
    section_curves, rotation_number, rotation_error : int, float, float
        A quasi-periodic section lies on ``section_curves`` closed curves; its rotation number in
        [0, 1) is the mean angle advance per ``section_curves`` excitation periods over 2 pi, with
        the estimate's error (NaN unless quasi-periodic).  On the torus forced by an excitation with
        two bases (1, p/q) the section repeats every q excitation periods with the excitation: one
        curve, the rotation number p/q exactly (error 0), confirmed by the section
        (:func:`gear_casadi.ni.motion.forced_curve`), even where the period detection reaches q.
    lyapunov, lyapunov_error, lyapunov_threshold : float
        Largest Lyapunov exponent per unit time over the section (fixed-step tangent), its
        standard error over sub-windows and the value above which it is called chaotic (NaN
        when not computed: a periodic or unsettled motion).
    torus : str
        ``"autonomous"`` (exponent ~ 0: a second frequency of its own), ``"forced"`` (exponent < 0:
        both frequencies imposed) for a quasi-periodic motion, else ``""``.
    base_frequencies : tuple of float
        Base frequencies of the motion in multiples of Lambda: the excitation's (the system's
        ``base_frequencies``, else 1/excitation_period); for a torus the section's frequency
        1/(excitation_period x ``section_curves``) first, the excitation's other bases, and the
        torus's own frequency from the rotation number last (unless an excitation base is it).
    spectrum : CombinationSpectrum or None
        For a quasi-periodic motion, the amplitudes of the record at k1 w1 + k2 w2 (frequencies
        in multiples of Lambda), |k1| <= ``spectrum_order * section_curves``, |k2| <= ``spectrum_order``;
        else None.
    success : bool
        False when CVODES failed or the state became non-finite; the record then
        ends where the integration stopped and the analysis is NaN.
    message : str
        What happened.
    """

    mesh_frequency: float
    excitation_period: int
    state_names: tuple[str, ...]
    t: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    initial_state: np.ndarray
    poincare: np.ndarray
    period_multiple: int | None
    period_mismatch: float
    period_tolerance: float
    max_period_multiple: int
    period_status: str
    period_decay: float
    analysis_periods: int
    fundamental: float
    mean: np.ndarray
    coefficients: np.ndarray
    orders: np.ndarray
    amplitudes: np.ndarray
    rms: np.ndarray
    transient: int
    periods: int
    samples_per_period: int
    rtol: float
    atol: float
    method: str
    n_steps: int
    success: bool
    message: str
    motion: str = ""
    motion_reason: str = ""
    section: np.ndarray | None = None
    section_curves: int = 0
    rotation_number: float = float("nan")
    rotation_error: float = float("nan")
    lyapunov: float = float("nan")
    lyapunov_error: float = float("nan")
    lyapunov_threshold: float = float("nan")
    torus: str = ""
    base_frequencies: tuple[float, ...] = ()
    spectrum: CombinationSpectrum | None = None

    initial = renamed_attribute("initial_state", "initial")
    max_period = renamed_attribute("max_period_multiple", "max_period")

    @property
    def n_dof(self) -> int:
        return len(self.state_names) // 2

    @property
    def mesh_period(self) -> float:
        """T = 2*pi/Lambda (dimensionless time)."""
        return 2.0 * math.pi / self.mesh_frequency

    @property
    def period(self) -> float | None:
        """Period of the motion in dimensionless time, None when aperiodic."""
        if self.period_multiple is None:
            return None
        return self.period_multiple * self.excitation_period * self.mesh_period

    @property
    def final_state(self) -> np.ndarray:
        return self.x[-1] if len(self.x) else self.initial_state

    def amplitude_at(self, order: float) -> np.ndarray:
        """Amplitudes (N,) of the harmonic at ``order`` times the mesh frequency.

        Raises ParameterError when that order is not a harmonic of the analysed
        window (e.g. 1/3 for a 2T motion) or lies above the Nyquist limit.
        """
        r = float(order) * self.analysis_periods
        k = int(round(r))
        if not math.isfinite(r) or abs(r - k) > 1e-9 * max(1.0, abs(r)) or not 1 <= k <= len(self.orders):
            raise ParameterError(
                f"order must be a positive multiple of 1/{self.analysis_periods} up to "
                f"{self.orders[-1] if len(self.orders) else 0:g}, got {order!r}"
            )
        return self.amplitudes[:, k - 1]

    def to_dict(self, *, record: bool = False, max_order: float | None = None) -> dict:
        """Plain Python types for JSON.

        ``record=True`` adds t, tau and x; ``max_order`` keeps only harmonics up
        to that order of the mesh frequency in orders, amplitudes and
        coefficients.
        """
        keep = len(self.orders) if max_order is None else int(np.searchsorted(self.orders, max_order + 1e-12))
        out = {
            "mesh_frequency": self.mesh_frequency,
            "excitation_period": self.excitation_period,
            "state_names": list(self.state_names),
            "transient": self.transient,
            "periods": self.periods,
            "samples_per_period": self.samples_per_period,
            "rtol": self.rtol,
            "atol": self.atol,
            "method": self.method,
            "initial": self.initial_state.tolist(),
            "final_state": self.final_state.tolist(),
            "period_multiple": self.period_multiple,
            "period_mismatch": jsonable(self.period_mismatch),
            "period_tolerance": jsonable(self.period_tolerance),
            "max_period": self.max_period_multiple,
            "period_status": self.period_status,
            "period_decay": jsonable(self.period_decay),
            "analysis_periods": self.analysis_periods,
            "fundamental": self.fundamental,
            "mean": jsonable(self.mean),
            "rms": jsonable(self.rms),
            "rms_definition": "Eq. (14a): sqrt(sum_r A_r^2), mean excluded (sqrt(2) x statistical r.m.s.)",
            "orders": self.orders[:keep].tolist(),
            "amplitudes": jsonable(self.amplitudes[:, :keep]),
            "coefficients": jsonable(self.coefficients[:, : 2 * keep + 1]),
            "poincare": jsonable(self.poincare),
            "n_steps": self.n_steps,
            "success": self.success,
            "message": self.message,
            "motion": self.motion,
            "motion_reason": self.motion_reason,
            "section_curves": self.section_curves,
            "rotation_number": jsonable(self.rotation_number),
            "rotation_error": jsonable(self.rotation_error),
            "lyapunov": jsonable(self.lyapunov),
            "lyapunov_error": jsonable(self.lyapunov_error),
            "lyapunov_threshold": jsonable(self.lyapunov_threshold),
            "torus": self.torus,
            "base_frequencies": [float(f) for f in self.base_frequencies],
            "spectrum": None if self.spectrum is None else {
                "order": list(self.spectrum.order),
                "base_frequencies": list(self.spectrum.base_frequencies),
                "pairs": self.spectrum.pairs.tolist(),
                "frequencies": self.spectrum.frequencies.tolist(),
                "mean": jsonable(self.spectrum.mean),
                "amplitudes": jsonable(self.spectrum.amplitudes),
                "residual": jsonable(self.spectrum.residual),
            },
        }
        if record:
            out.update({"t": self.t.tolist(), "tau": self.tau.tolist(), "x": jsonable(self.x)})
        return out



# ---------------------------------------------------------------------------
# simulate
# ---------------------------------------------------------------------------

def _auto_period_atol(poincare: np.ndarray, rtol: float, atol: float) -> float:
    """Detection floor above the integration noise of the Poincaré samples."""
    scale = max(1.0, float(np.max(np.abs(poincare)))) if poincare.size else 1.0
    return max(DEFAULT_PERIOD_ATOL, _NOISE_FACTOR * (rtol * scale + atol))


@renamed_keywords(initial="initial_state", max_period="max_period_multiple")
def simulate(
    system_or_model,
    mesh_frequency: float,
    *,
    periods: int | None = None,
    transient: int | None = None,
    initial_state: Sequence[float] | None = None,
    samples_per_period: int = DEFAULT_SAMPLES_PER_PERIOD,
    max_period_multiple: int = 64,
    period_rtol: float = DEFAULT_PERIOD_RTOL,
    period_atol: float | None = None,
    rtol: float = DEFAULT_RTOL,
    atol: float = DEFAULT_ATOL,
    method: str = "adams",
    progress=None,
    max_transient: int | None = None,
    section_periods: int = DEFAULT_SECTION_PERIODS,
    spectrum_order: int = DEFAULT_SPECTRUM_ORDER,
) -> SimulationResult:
    """Integrate from ``initial_state``, discard a transient, record and analyse the motion.

    Takes
        system_or_model: a MechanicalSystem or a GearTrainModel (its
            ``system()`` is used).
        mesh_frequency: Lambda > 0.
        periods: mesh periods recorded after the transient (positive multiple of
            the excitation period); None: :func:`default_record`.
        transient: mesh periods integrated and discarded first (non-negative
            multiple of the excitation period); None: :func:`default_record`.
        initial_state: state [p; p'] at t = 0 (``n_state`` numbers); None = rest (zeros).
        samples_per_period: record samples per mesh period (>= 4).
        max_period_multiple: largest eta tried by the period detection.
        (The old keywords ``initial`` and ``max_period`` still work, with a DeprecationWarning.)
        period_rtol, period_atol: detection tolerance
            ``atol + rtol * extent`` (extent = largest range of any state over the
            Poincaré samples).  ``period_atol=None`` sets it above the
            integration noise: ``max(1e-7, 100 * (rtol * max|x| + atol))`` with
            the integrator's rtol, atol (the Poincaré samples of a settled 1T
            motion scatter by ~20-40 x rtol).
        rtol, atol: CVODES tolerances; method: ``"adams"`` or ``"bdf"``.
        progress: None or a meter of :mod:`gear_casadi.progress`: its
            ``update(fraction, text)`` is called after every chunk of 50 mesh
            periods ("done/total mesh periods"); closing it is the caller's.
        max_transient: longest transient (mesh periods, a multiple of the
            excitation period, >= ``transient``) allowed while the motion has
            not settled: when the period detection finds the Poincaré samples
            still converging (status "not settled"), the record is counted as
            transient and a new one of ``periods`` mesh periods is integrated,
            until the motion settles or the next record would pass this limit.
            None: ``SETTLE_FACTOR`` (4) times ``transient``; ``transient`` to
            never extend it.
        section_periods: for a motion without a period, excitation periods of the section
            integrated on from the record's end (CVODES, same tolerances) and of the fixed-step
            Lyapunov exponent, to tell quasi-periodic from chaotic (:mod:`gear_casadi.ni.motion`);
            0 skips it (the motion is then ``"aperiodic"`` unless the record's own section shows
            closed curves).
        spectrum_order: largest |k1|, |k2| of the combination lines of a quasi-periodic spectrum.

    Returns
        a :class:`SimulationResult`.  The mean, Fourier coefficients, amplitudes
        and Eq. (14a) r.m.s. (mean excluded, sqrt(2) x the statistical r.m.s.)
        are taken over the last detected period, or over the whole record when
        no period was found.  A CVODES failure gives ``success=False`` with the
        record up to the failure, not an exception.

    Raises
        ParameterError for invalid arguments (the message names the argument).
    """
    system = as_system(system_or_model, name="system_or_model")
    lam = check_mesh_frequency(mesh_frequency)
    E = int(system.excitation_period)
    default_periods, default_transient = default_record(E)
    periods = check_int(default_periods if periods is None else periods, "periods", minimum=1)
    transient = default_transient if transient is None else transient
    transient = check_int(transient, "transient", minimum=0)
    for name, value in (("periods", periods), ("transient", transient)):
        if value % E:
            raise ParameterError(
                f"{name} must be a multiple of the excitation period ({E} mesh periods for this model), got {value}"
            )
    samples = check_int(samples_per_period, "samples_per_period", minimum=4)
    max_period = check_int(max_period_multiple, "max_period_multiple", minimum=1)
    period_rtol = _check_nonnegative("period_rtol", period_rtol)
    if period_atol is not None:
        period_atol = _check_nonnegative("period_atol", period_atol)
    rtol, atol = check_tolerance(rtol, "rtol"), check_tolerance(atol, "atol")
    check_integration_size(periods, transient, samples, system.n_state)
    if max_transient is None:  # within the integration limit, a multiple of the excitation period
        max_transient = max(transient, min(SETTLE_FACTOR * transient, (MAX_PERIODS - periods) // E * E))
    else:
        max_transient = check_int(max_transient, "max_transient", minimum=0)
        if max_transient % E:
            raise ParameterError(f"max_transient must be a multiple of the excitation period ({E} mesh periods "
                                 f"for this model), got {max_transient}")
        if max_transient < transient:
            raise ParameterError(f"max_transient must be >= transient ({transient}), got {max_transient}")
        check_integration_size(periods, max_transient, samples, system.n_state)
    method = _check_method(method)
    section_periods = check_int(section_periods, "section_periods", minimum=0)
    spectrum_order = check_int(spectrum_order, "spectrum_order", minimum=1)
    report = _progress_reporter(progress)
    n = system.n_state
    if initial_state is None:
        x0 = np.zeros(n)
    else:
        try:
            x0 = np.asarray(initial_state, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"initial_state must be {n} numbers {list(system.state_names)}, "
                                 f"got {initial_state!r}") from None
        if x0.shape != (n,):
            raise ParameterError(
                f"initial_state must be {n} numbers {list(system.state_names)}, got an array of shape {x0.shape}"
            )
        if not np.all(np.isfinite(x0)):
            raise ParameterError(f"initial_state must be finite, got {x0.tolist()}")
        if float(np.max(np.abs(x0))) > MAX_INITIAL_STATE:
            raise ParameterError(f"initial_state must be at most {MAX_INITIAL_STATE:g} in magnitude (units of b_c), "
                                 f"got {x0.tolist()}")
    p = np.concatenate([[lam], np.asarray(system.theta, dtype=float)])
    T = 2.0 * math.pi / lam
    # an excitation periodic with E restarts exactly at t = 0 with every chunk; one with
    # incommensurate frequencies is integrated in absolute time
    absolute = bool(getattr(system, "is_quasi_periodic", False))

    chunk = max(E, (_CHUNK_PERIODS // E) * E)
    total = transient + periods  # grows when the transient is extended
    done = 0
    n_steps = 0
    failure = None

    def run(span: int, n_out: int, x_start: np.ndarray):
        nonlocal n_steps, failure
        if absolute:
            F, p_chunk = _chunk_integrator(system, span, n_out, method, rtol, atol), np.r_[p, done * T]
        else:
            F, p_chunk = _integrator_for(system, span, n_out, method, rtol, atol), p
        try:
            with guard():
                xs = np.array(F(x0=x_start, p=p_chunk)["xf"]).reshape(n, n_out)
        except RuntimeError as exc:
            failure = f"CVODES failed between t/T = {done} and {done + span}: {_first_line(exc)}"
            return None
        finally:
            try:
                n_steps += int(F.stats().get("nsteps", 0))
            except RuntimeError:  # no statistics when the call failed before setup
                pass
        if not np.all(np.isfinite(xs)):
            failure = f"the state became non-finite between t/T = {done} and {done + span}"
            return None
        return xs

    # Transient: only the Poincaré states are needed.
    x_cur = x0.copy()
    while done < transient and failure is None:
        span = min(chunk, transient - done)
        xs = run(span, span // E, x_cur)
        if xs is None:
            break
        x_cur = xs[:, -1]
        done += span
        report(done, total)

    N = system.n_dof
    while True:
        # Record: dense samples, the start point included.
        blocks = [x_cur[None, :]] if failure is None else []
        recorded = 0
        while failure is None and recorded < periods:
            span = min(chunk, periods - recorded)
            xs = run(span, span * samples, x_cur)
            if xs is None:
                break
            blocks.append(xs.T)
            x_cur = xs[:, -1]
            recorded += span
            done += span
            report(done, total)

        x = np.concatenate(blocks, axis=0) if blocks else np.zeros((0, n))
        poincare = x[:: samples * E].copy()
        analysis = _analyse(x, poincare, recorded, lam, E, samples, N, max_period, period_rtol,
                            period_atol if period_atol is not None else _auto_period_atol(poincare, rtol, atol),
                            complete=failure is None)
        # A transient that has not died: the record becomes transient, a new one follows.
        if analysis["period_status"] != PeriodStatus.NOT_SETTLED or transient + periods > max_transient:
            break
        transient += periods
        total += periods

    tau = transient + np.arange(len(x)) / samples
    T = 2.0 * math.pi / lam
    kind = {}
    if failure is None:
        kind = _classify(system, x, tau, poincare, analysis, lam, p, E, samples, max_period, section_periods,
                         spectrum_order, method, rtol, atol)
        eta = analysis["period_multiple"]
        status = analysis["period_status"]
        if eta is not None and kind["motion"] == Motion.QUASI_PERIODIC:
            message = (f"{kind['motion']}: {kind['motion_reason']}; the Poincaré samples repeat every {eta} "
                       f"excitation periods, as the excitation does")
        elif eta is not None:
            message = f"{eta}T motion: Poincaré samples repeat every {eta} excitation period(s)"
        elif status == PeriodStatus.NOT_SETTLED:
            message = (f"not settled after a transient of {transient} mesh periods: the Poincaré samples "
                       f"still converge (mismatch x {analysis['period_decay']:.4g} per excitation period, "
                       f"smallest {analysis['period_mismatch']:.2g} > tolerance {analysis['period_tolerance']:.2g}); "
                       f"give a longer transient (max_transient {max_transient})")
        else:
            message = (f"{kind['motion']}: {kind['motion_reason']}; no period <= {max_period} within tolerance "
                       f"and no convergence; analysed over the whole record of {periods} mesh periods")
    else:
        message = failure
    return SimulationResult(
        mesh_frequency=lam, excitation_period=E, state_names=tuple(system.state_names),
        t=tau * T, tau=tau, x=x, initial_state=x0, poincare=poincare,
        transient=transient, periods=periods, samples_per_period=samples,
        rtol=rtol, atol=atol, method=method, n_steps=n_steps,
        success=failure is None, message=message, **analysis, **kind,
    )


def excitation_base_frequencies(system: MechanicalSystem) -> tuple[float, ...]:
    """The excitation's base frequencies in multiples of Lambda: the system's ``base_frequencies`` where
    it has them, else ``1 / excitation_period``."""
    bases = getattr(system, "base_frequencies", None)
    if not bases:
        return (1.0 / int(system.excitation_period),)
    return tuple(float(b) for b in bases)


@functools.lru_cache(maxsize=16)
def _absolute_tangent_integrator(rhs: ca.Function, n_state: int, n_theta: int, span: int, rtol: float, atol: float):
    dae = scaled_flow(_offset_rhs(rhs, n_state, n_theta), n_state, n_theta + 1, time="mesh", variational="tangent",
                      symbolic=ca.MX)
    return flow_integrator("tangent_from", dae, float(span), rtol=rtol, atol=atol, method="adams",
                           max_num_steps=_MAX_NUM_STEPS)


def _absolute_tangent_growth(system, x0, p, t0: float, periods: int, E: int, rtol: float, atol: float):
    """Per-section logs of the growth of a tangent along the flow from ``x0`` at time ``t0`` (CVODES in
    absolute time, renormalised every section); None when CVODES fails."""
    from .lyapunov import default_tangent

    n = system.n_state
    F = _absolute_tangent_integrator(system.rhs, n, system.layout.size, E, rtol, atol)
    x, w = np.asarray(x0, dtype=float), default_tangent(n)
    T = 2.0 * math.pi / float(p[0])
    growth = np.empty(periods)
    for k in range(periods):
        try:
            with guard():
                z = np.asarray(F(x0=np.r_[x, w], p=np.r_[p, t0 + k * E * T])["xf"]).ravel()
        except RuntimeError:
            return None
        x, wt = z[:n], z[n:]
        g = float(np.linalg.norm(wt))
        if not (np.isfinite(g) and g > 0):
            return None
        growth[k], w = math.log(g), wt / g
    return growth


def _classify(system, x, tau, poincare, analysis, lam, p, E, samples, max_period, section_periods, spectrum_order,
              method, rtol, atol) -> dict:
    """The motion's classification, rotation number, exponent, base frequencies and combination spectrum."""
    from .lyapunov import largest_lyapunov_exponent

    bases = excitation_base_frequencies(system)
    # two bases: the excitation's rotation per section (19/67 for the hunting-tooth reducer)
    rotation = section_rotation(getattr(system, "base_frequencies", None), E)
    n = system.n_state
    section = poincare
    status = analysis["period_status"]
    eta = analysis["period_multiple"]
    lyap = err = float("nan")
    K_lyap = None
    P = 2.0 * math.pi * E / lam
    # a section repeating only with the excitation (every multiple of q sections) is a torus's
    with_excitation = (rotation is not None and status == PeriodStatus.PERIODIC and eta is not None
                       and eta % rotation.denominator == 0)
    if (status == PeriodStatus.APERIODIC or with_excitation) and section_periods > 0 and len(poincare):
        if getattr(system, "is_quasi_periodic", False):
            F = _chunk_integrator(system, section_periods * E, section_periods, method, rtol, atol)
            p_more = np.r_[p, 2.0 * math.pi / lam * float(tau[-1])]
        else:
            F, p_more = _integrator_for(system, section_periods * E, section_periods, method, rtol, atol), p
        try:
            with guard():
                more = np.array(F(x0=poincare[-1], p=p_more)["xf"]).reshape(n, section_periods).T
        except RuntimeError:
            more = np.zeros((0, n))
        if len(more) and np.all(np.isfinite(more)):
            section = np.concatenate([poincare, more], axis=0)
        # the tangent aligns over a tenth of the run, then its growth is averaged
        align = max(section_periods // 10, 1)
        growth = None
        if getattr(system, "is_quasi_periodic", False):
            # the fixed-step map restarts the excitation every section: CVODES in absolute time here
            growth = _absolute_tangent_growth(system, poincare[-1], p, 2.0 * math.pi / lam * float(tau[-1]),
                                              align + section_periods, E, rtol, atol)
            growth = None if growth is None else growth[align:]
        else:
            try:
                ly = largest_lyapunov_exponent(system, lam, initial_state=poincare[-1], transient=align,
                                               periods=section_periods, theta=p[1:])
            except (RuntimeError, ValueError):
                ly = None
            if ly is not None and ly.success:
                k = np.arange(1, len(ly.history) + 1)
                growth = np.diff(np.r_[0.0, ly.history * k * P])
        if growth is not None and np.all(np.isfinite(growth)):
            lyap, err = lyapunov_estimate(growth, P)
            K_lyap = len(growth)
    det = PeriodDetection(analysis["period_multiple"], analysis["period_mismatch"], analysis["period_tolerance"],
                          max_period, PeriodStatus(status) if status else PeriodStatus.APERIODIC)
    c = classify_motion(section, detection=det, lyapunov=lyap, lyapunov_error=err, lyapunov_periods=K_lyap,
                        section_period=P, rotation=rotation)
    found = tuple(bases)
    spectrum = None
    if c.motion == Motion.QUASI_PERIODIC:
        w_s = 1.0 / (E * c.curves)  # the section's frequency, multiples of Lambda
        phase = 2.0 * math.pi * tau  # mesh phase: angular frequencies in multiples of Lambda
        N = system.n_dof
        # the other bases of the excitation (the one of the section itself left out)
        others = tuple(b for b in bases if abs(b * E - round(b * E)) > 1e-9)
        f2 = torus_frequency(phase, x[:, :N], w_s, c.rotation_number, max_frequency=0.5 * samples)
        rho = (f2 / w_s) % 1.0

        def alias(b):  # b stands for the section's rotation (in either orientation)
            r = (b / w_s) % 1.0
            return min(abs((r - rho + 0.5) % 1.0 - 0.5), abs((r - (1.0 - rho) + 0.5) % 1.0 - 0.5)) < 1e-6

        forcing = next((b for b in others if alias(b)), None)
        if forcing is not None:  # a forced torus of the excitation's own frequencies
            found, w2, rho = (w_s,) + others, forcing, (forcing / w_s) % 1.0
        else:
            found, w2 = (w_s,) + others + (f2,), f2
        # oriented by the spectrum: the reason states the same number
        c = replace(c, rotation_number=rho, reason=c.reason.replace(f"rotation number {c.rotation_number:.6g}",
                                                                    f"rotation number {rho:.6g}"))
        if len(x) >= 4:
            # k1 counts harmonics of w_s = base / curves: up to the same order of the excitation's base
            spectrum = combination_spectrum(phase, x[:, :N], (w_s, w2),
                                            order=(spectrum_order * c.curves, spectrum_order))
    return {
        "motion": c.motion, "motion_reason": c.reason, "section": section, "section_curves": c.curves,
        "rotation_number": c.rotation_number, "rotation_error": c.rotation_error, "lyapunov": c.lyapunov,
        "lyapunov_error": c.lyapunov_error, "lyapunov_threshold": c.lyapunov_threshold, "torus": c.torus,
        "base_frequencies": found, "spectrum": spectrum,
    }


def _progress_reporter(progress) -> Callable[[int, int], None]:
    """``report(done, total)`` in mesh periods, told to a meter of :mod:`gear_casadi.progress`."""
    meter = as_meter(progress)
    return lambda done, total: meter.update(done / total, f"{done}/{total} mesh periods")


def _first_line(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    # CasADi prefixes the solver's message with call-site lines; the last line names the CVODES flag.
    return lines[-1] if lines else type(exc).__name__


def _analyse(x, poincare, recorded, lam, E, samples, N, max_period, period_rtol, period_atol, *, complete):
    """Period detection and the Fourier analysis of the coordinates."""
    nan = float("nan")
    empty = {
        "period_multiple": None, "period_mismatch": nan, "period_tolerance": nan, "max_period_multiple": max_period,
        "period_status": "", "period_decay": nan,
        "analysis_periods": max(recorded, 1), "fundamental": lam / max(recorded, 1),
        "mean": np.full(N, nan), "coefficients": np.full((N, 1), nan), "orders": np.zeros(0),
        "amplitudes": np.zeros((N, 0)), "rms": np.full(N, nan),
    }
    if not complete or len(poincare) < 2:
        return empty
    det = detect_period_multiple(poincare, max_period_multiple=max_period, rtol=period_rtol, atol=period_atol)
    window = det.period_multiple * E if det.period_multiple is not None else recorded
    Q = window * samples
    # Q samples of one period, endpoint excluded (fourier convention, Eq. 11).
    seg = x[len(x) - 1 - Q : len(x) - 1, :N]
    R = (Q - 1) // 2
    coeffs = fourier.coefficients_from_samples(seg, R)
    return {
        "period_multiple": det.period_multiple, "period_mismatch": det.mismatch,
        "period_tolerance": det.tolerance, "max_period_multiple": max_period,
        "period_status": det.status, "period_decay": nan if det.period_multiple is not None else det.decay,
        "analysis_periods": window, "fundamental": lam / window,
        "mean": coeffs[:, 0].copy(), "coefficients": coeffs,
        "orders": np.arange(1, R + 1) / window,
        "amplitudes": fourier.harmonic_amplitudes(coeffs),
        "rms": fourier.rms_eq14(coeffs),  # Eq. (14a)
    }
