"""The CVODES monodromy: the flow of a system over one period of an orbit and its sensitivities.

The integrator runs in scaled time tau = t/P in [0, 1] with parameters ``[Lambda; theta; P]``
(:func:`~gear_casadi.model.flow.scaled_flow`), so one integrator serves every orbit of a system.
:func:`cvodes_call` runs such an integrator locked, interruptible and quiet, and
:func:`fallback_settings` is the ladder of CVODES settings every CVODES user here climbs when a
run fails.  CasADi integrators must not run in several Python threads at once; every call holds
one module lock, so threads serialise instead of crashing.
"""

from __future__ import annotations

import contextlib
import functools
import io
import math
import re
import threading
from dataclasses import replace

import casadi as ca
import numpy as np

from ..model.flow import flow_integrator, scaled_flow
from ..model.system import MechanicalSystem
from ..errors import ParameterError
from ..interrupt import guard
from ..limits import check_int, check_periodic, check_positive, check_state, check_theta
from .multipliers import FloquetResult, failed_result, result_from_monodromy

__all__ = [
    "CVODES_METHOD", "CVODES_METHODS", "CVODES_TOL", "CvodesFailure", "check_cvodes_method", "check_orbit_start",
    "check_system",
    "cvodes_call", "cvodes_monodromy", "fallback_settings", "flow_parameters", "period_integrator", "period_of",
    "settings_name",
]

#: Default CVODES settings of the monodromy.  Measured on the 2T orbit of the
#: baseline model at Lambda = 3.8 (contact loss) against DOP853 at rtol 1e-12:
#: BDF at 1e-10 gives ~5e-9 in the multipliers (~7 ms); Adams at 1e-10 only
#: ~1e-7, Adams at 1e-12 ~3e-9 (~5 ms).
CVODES_TOL = 1e-10
CVODES_METHOD = "bdf"
CVODES_METHODS = ("adams", "bdf")
_MAX_NUM_STEPS = 500_000


# CVODES is not thread safe (measured: concurrent calls crash).
_CVODES_LOCK = threading.RLock()


# ---------------------------------------------------------------------------
# Argument checks
# ---------------------------------------------------------------------------

def check_system(system) -> MechanicalSystem:
    """The argument itself when it is a MechanicalSystem; ParameterError otherwise."""
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system must be a MechanicalSystem, got {type(system).__name__}")
    return system


def check_cvodes_method(value, name: str = "integrator") -> str:
    """``"adams"`` or ``"bdf"`` (CVODES's linear multistep method); ParameterError otherwise."""
    if value not in CVODES_METHODS:
        raise ParameterError(f"{name} must be 'adams' or 'bdf', got {value!r}")
    return value


def check_orbit_start(system, initial_state, mesh_frequency, period_multiple, theta):
    """``(system, state, Lambda, eta, theta)`` checked in turn: what every CVODES orbit entry point takes."""
    system = check_system(system)
    check_periodic(system, "shooting (the flow over one period, its monodromy)")
    x = check_state(system, initial_state)
    lam = check_positive(mesh_frequency, "mesh_frequency")
    eta = check_int(period_multiple, "period_multiple", minimum=1)
    return system, x, lam, eta, check_theta(system, theta)


def period_of(system: MechanicalSystem, mesh_frequency: float, period_multiple: int) -> float:
    """P = 2 pi eta b / Lambda, the period of an eta-T motion (b = excitation period)."""
    return 2.0 * math.pi * period_multiple * system.excitation_period / mesh_frequency


# ---------------------------------------------------------------------------
# CVODES: flow and monodromy over one period, tau = t/P in [0, 1]
# ---------------------------------------------------------------------------

@functools.lru_cache(maxsize=32)
def _period_dae(rhs: ca.Function, n_state: int, n_theta: int) -> dict:
    # tau = t/P, p = [Lambda; theta; P]; an SX right-hand side is inlined (no call per evaluation)
    return scaled_flow(rhs, n_state, n_theta, time="period")


@functools.lru_cache(maxsize=64)
def period_integrator(rhs: ca.Function, n_state: int, n_theta: int, tol: float, method: str,
                      samples: int) -> ca.Function:
    """CVODES over tau in [0, 1]; outputs at tau = 1 (samples = 0) or at q/samples, q = 1..samples."""
    grid = 1.0 if samples == 0 else list(np.arange(1, samples + 1) / samples)
    return flow_integrator("period_flow", _period_dae(rhs, n_state, n_theta), grid, rtol=tol, atol=tol,
                           method=method, max_num_steps=_MAX_NUM_STEPS)


@functools.lru_cache(maxsize=32)
def _monodromy_function(rhs: ca.Function, n_state: int, n_theta: int, tol: float, method: str) -> ca.Function:
    """``(x0, p) -> (xf, M)`` with M = d xf / d x0 by CVODES forward sensitivities."""
    F = period_integrator(rhs, n_state, n_theta, tol, method, 0)
    x0 = ca.MX.sym("x0", n_state)
    par = ca.MX.sym("p", n_theta + 2)
    xf = F(x0=x0, p=par)["xf"]
    return ca.Function("monodromy", [x0, par], [xf, ca.jacobian(xf, x0)], ["x0", "p"], ["xf", "monodromy"])


def flow_parameters(lam: float, theta: np.ndarray, P: float) -> np.ndarray:
    """The parameter vector ``[Lambda; theta; P]`` of :func:`period_integrator`."""
    return np.concatenate([[lam], theta, [P]])


def _first_line(exc: Exception) -> str:
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[-1] if lines else type(exc).__name__


class CvodesFailure(Exception):
    """A CVODES run that stopped (raised by :func:`cvodes_call`; callers turn it into a result)."""


def cvodes_call(fn: ca.Function, *args, **kwargs):
    """``fn(*args, **kwargs)`` for a Function that runs CVODES: locked, interruptible, quiet.

    On a failed run CasADi prints the inputs of every Function on the call stack (hundreds of
    lines) to ``sys.stderr`` before raising; that text is captured here, and only CVODES's own
    reason ("At t = ... the error test failed repeatedly ...") is kept, in the message of the
    :class:`CvodesFailure` raised instead of the RuntimeError.  A SIGINT still ends the call
    with KeyboardInterrupt (:class:`~gear_casadi.interrupt.guard`).
    """
    captured = io.StringIO()
    try:
        with _CVODES_LOCK, guard(), contextlib.redirect_stderr(captured):
            return fn(*args, **kwargs)
    except RuntimeError as exc:
        why = [ln.strip() for ln in captured.getvalue().splitlines() if ln.strip().startswith("At t =")]
        code = re.search(r'CVode returned "(\w+)"', str(exc))
        head = code.group(1) if code else _first_line(exc)
        raise CvodesFailure(f"{head}{f' ({why[0]})' if why else ''}") from None


def fallback_settings(method: str, tol: float) -> tuple[tuple[str, float], ...]:
    """The CVODES settings tried in turn when a run at ``(method, tol)`` fails.

    The right-hand side is continuous but its derivative jumps where a mesh loses or regains
    contact; a step across such a kink can fail CVODES's error test "repeatedly or with |h| =
    hmin" (measured on the baseline's 1T orbit at Lambda = 0.788, Adams at 1e-11, at one Newton
    iterate of shooting: a state-dependent event, so whether it happens depends on the last
    digits of the iterate).  Another step sequence passes the same kink: first the same method
    ten times tighter (as accurate or more), then the other method at the asked tolerance.
    """
    other = "adams" if method == "bdf" else "bdf"
    return ((method, tol), (method, tol / 10.0), (other, tol))


def settings_name(method: str, tol: float) -> str:
    """How a CVODES setting is named in messages: ``"bdf at 1e-10"``."""
    return f"{method} at {tol:g}"


def cvodes_monodromy(system: MechanicalSystem, x0: np.ndarray, lam: float, eta: int, theta: np.ndarray,
                      tol: float, method: str) -> FloquetResult:
    """The CVODES monodromy of the orbit through x0 (checked arguments), climbing :func:`fallback_settings`."""
    P = period_of(system, lam, eta)
    info = dict(period=P, mesh_frequency=lam, period_multiple=eta)
    failures = []
    for m, t in fallback_settings(method, tol):
        fn = _monodromy_function(system.rhs, system.n_state, system.layout.size, t, m)
        try:
            _, M = cvodes_call(fn, x0, flow_parameters(lam, theta, P))
        except CvodesFailure as exc:
            failures.append(f"{settings_name(m, t)}: {exc}")
            continue
        res = result_from_monodromy(np.array(M, dtype=float), "cvodes", **info)
        if res.success and failures:
            res = replace(res, message=f"ok with {settings_name(m, t)} (CVODES failed with {'; '.join(failures)})")
        return res
    return failed_result(system.n_state, "cvodes", f"CVODES failed: {'; '.join(failures)}", **info)
