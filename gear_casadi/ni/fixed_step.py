"""Fixed-step integration of many excitation periods, code-generated to C.

Brute-force bifurcation diagrams and Lyapunov exponents need hundreds of
periods at hundreds of mesh frequencies.  This module builds, once per system
structure, a classical Runge-Kutta (RK4) integrator over one excitation period
in time scaled by the mesh period,

    tau = t / T,  T = 2 pi / Lambda,   dx/dtau = T * f(x, tau T; Lambda, theta),

so one compiled function serves every Lambda and every parameter vector theta
(both are inputs).  ``steps_per_period`` RK4 steps make one mesh period; one
call of the period map advances ``excitation_period`` mesh periods, i.e. from
one Poincare section t = k P (P = 2 pi excitation_period / Lambda) to the next.

The period map is ``fold``-ed over the steps and ``mapaccum``-ed over blocks
of 1, 8 and 64 periods; the variational equation dw/dtau = T (df/dx) w is
integrated by the same RK4 stages (which makes w the exact derivative of the
discrete map), renormalised at the end of every period, and its log growth
returned, so the largest Lyapunov exponent comes out of the same loop.

The functions are generated to C with CasADi's code generator and compiled
with ``gcc -O2 -shared -fPIC`` when gcc exists; the library is cached in
``$GEAR_CASADI_CACHE`` (else ``$XDG_CACHE_HOME/gear_casadi``, else
``~/.cache/gear_casadi``) under a hash of the generated source, and loaded with
``casadi.external``.  Without a compiler the same Functions run on CasADi's
virtual machine (same results, ~10x slower).

Accuracy (docs/ni_studies.md): the right-hand side of a dead-zone model is
continuous but its derivative jumps at the switching surfaces, so each crossing
costs an O(h^3) local error and the global order drops from 4 to about 2-3 on
impacting orbits.  With the default 128 steps per mesh period the Poincare
samples of the baseline gear model agree with CVODES (reltol 1e-10) to better
than 1e-6 on impacting and to ~1e-9 on non-impacting periodic orbits.
"""

from __future__ import annotations

import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem
from .._equality import ValueEquality
from ..errors import ParameterError
from ..native import CompilerError, compile_functions, find_compiler

__all__ = [
    "DEFAULT_STEPS_PER_PERIOD",
    "FixedStepIntegrator",
    "TangentRun",
    "fixed_step_integrator",
]

DEFAULT_STEPS_PER_PERIOD = 128
_BLOCKS = (64, 8, 1)  # mapaccum block lengths; any period count is a sum of these
_BACKENDS = ("auto", "c", "vm")


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class TangentRun(ValueEquality):
    """States and tangent growth over a run of periods (see :meth:`FixedStepIntegrator.advance_tangent`).

    ``states`` is ``(periods, n_state)``, the state at the end of each period;
    ``tangent`` the unit tangent vector at the end; ``log_growth`` ``(periods,)``
    the log of the tangent's growth over each period (before renormalising).
    """

    states: np.ndarray
    tangent: np.ndarray
    log_growth: np.ndarray


@dataclass(frozen=True, eq=False)
class FixedStepIntegrator:
    """RK4 period maps of one system (build with :func:`fixed_step_integrator`).

    ``backend`` is ``"c"`` (compiled library at ``library``) or ``"vm"``.
    Time is counted in Poincare periods ``P = excitation_period * 2 pi / Lambda``.
    """

    system_name: str
    n_state: int
    excitation_period: int
    steps_per_period: int
    theta: np.ndarray
    backend: str
    library: Path | None
    functions: dict = field(repr=False)

    @property
    def steps_per_map(self) -> int:
        """RK4 steps per Poincare period."""
        return self.steps_per_period * self.excitation_period

    def poincare_period(self, mesh_frequency: float) -> float:
        """Length P of one Poincare period in dimensionless time."""
        return 2.0 * np.pi * self.excitation_period / float(mesh_frequency)

    # -- runs -----------------------------------------------------------------
    def advance(self, initial_state, mesh_frequency: float, periods: int, *, theta=None) -> np.ndarray:
        """States at the end of each of ``periods`` Poincare periods.

        Takes the state x(0) (at a Poincare section, t = 0 mod P); returns a
        ``(periods, n_state)`` array (x(P), x(2P), ...).
        Raises ParameterError on a wrong-sized state or a bad period count.
        """
        x = self._state(initial_state, "initial_state")
        lam, th = self._lam(mesh_frequency), self._theta(theta)
        periods = self._periods(periods)
        out = np.empty((periods, self.n_state))
        done = 0
        for block in self._blocks(periods):
            res = self.functions[f"map{block}"](x, lam, th)
            X = np.asarray(res).reshape(self.n_state, block, order="F").T
            out[done : done + block] = X
            done += block
            x = X[-1]
        return out

    def advance_tangent(self, initial_state, tangent, mesh_frequency: float, periods: int, *, theta=None) -> TangentRun:
        """States plus the renormalised tangent of the variational equation.

        ``tangent`` is any nonzero vector (normalised here).  Returns a
        :class:`TangentRun`.  Raises ParameterError on bad sizes.
        """
        x = self._state(initial_state, "initial_state")
        w = self._state(tangent, "tangent")
        nw = float(np.linalg.norm(w))
        if nw == 0.0:
            raise ParameterError("tangent must be a nonzero vector")
        w = w / nw
        lam, th = self._lam(mesh_frequency), self._theta(theta)
        periods = self._periods(periods)
        states = np.empty((periods, self.n_state))
        growth = np.empty(periods)
        done = 0
        for block in self._blocks(periods):
            X, W, G = self.functions[f"tan{block}"](x, w, lam, th)
            X = np.asarray(X).reshape(self.n_state, block, order="F").T
            W = np.asarray(W).reshape(self.n_state, block, order="F").T
            states[done : done + block] = X
            growth[done : done + block] = np.asarray(G).ravel()
            done += block
            x, w = X[-1], W[-1]
        return TangentRun(states=states, tangent=w.copy(), log_growth=growth)

    def dense(self, initial_state, mesh_frequency: float, periods: int, *, theta=None) -> tuple[np.ndarray, np.ndarray]:
        """The trajectory at every RK4 step over ``periods`` Poincare periods.

        Returns ``(t, x)``: dimensionless times ``(n+1,)`` from 0 and states
        ``(n+1, n_state)`` including the initial one, n = periods * steps_per_map.
        """
        x = self._state(initial_state, "initial_state")
        lam, th = self._lam(mesh_frequency), self._theta(theta)
        periods = self._periods(periods)
        n = self.steps_per_map
        out = np.empty((periods * n + 1, self.n_state))
        out[0] = x
        for k in range(periods):
            X = np.asarray(self.functions["dense"](x, lam, th)).reshape(self.n_state, n, order="F").T
            out[1 + k * n : 1 + (k + 1) * n] = X
            x = X[-1]
        t = np.arange(periods * n + 1) * (self.poincare_period(lam) / n)
        return t, out

    # -- argument checks --------------------------------------------------------
    def _state(self, x, name):
        arr = np.asarray(x, dtype=float).ravel()
        if arr.shape != (self.n_state,) or not np.all(np.isfinite(arr)):
            raise ParameterError(f"{name} must be {self.n_state} finite numbers, got {np.shape(x)}")
        return arr

    def _theta(self, theta):
        if theta is None:
            return self.theta
        arr = np.asarray(theta, dtype=float).ravel()
        if arr.shape != self.theta.shape:
            raise ParameterError(f"theta must have {self.theta.size} entries, got {arr.size}")
        return arr

    @staticmethod
    def _lam(mesh_frequency):
        lam = float(mesh_frequency)
        if not np.isfinite(lam) or lam <= 0:
            raise ParameterError(f"mesh_frequency must be a positive finite number, got {mesh_frequency!r}")
        return lam

    @staticmethod
    def _periods(periods):
        if isinstance(periods, bool) or int(periods) != periods or periods < 1:
            raise ParameterError(f"periods must be a positive integer, got {periods!r}")
        return int(periods)

    @staticmethod
    def _blocks(periods):
        blocks = []
        for b in _BLOCKS:
            q, periods = divmod(periods, b)
            blocks += [b] * q
        return blocks


# ---------------------------------------------------------------------------
# construction

_CACHE: dict = {}
_CACHE_LOCK = threading.Lock()


def fixed_step_integrator(
    system: MechanicalSystem,
    *,
    steps_per_period: int = DEFAULT_STEPS_PER_PERIOD,
    backend: str = "auto",
) -> FixedStepIntegrator:
    """The (cached) fixed-step integrator of ``system``.

    Takes the system, the number of RK4 steps per mesh period and the backend
    (``"auto"``: compiled C when gcc is available, else the CasADi virtual
    machine; ``"c"``: compiled, raising if no compiler; ``"vm"``).  Returns a
    :class:`FixedStepIntegrator`; the graphs are built and compiled once per
    process and system structure, the library once per machine.
    Raises ParameterError on bad options.
    """
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system must be a MechanicalSystem, got {type(system).__name__}")
    if isinstance(steps_per_period, bool) or int(steps_per_period) != steps_per_period or steps_per_period < 4:
        raise ParameterError(f"steps_per_period must be an integer >= 4, got {steps_per_period!r}")
    steps_per_period = int(steps_per_period)
    if backend not in _BACKENDS:
        raise ParameterError(f"backend must be one of {', '.join(_BACKENDS)}, got {backend!r}")
    # The equation builders cache their Functions, so their identity names the structure.
    key = (id(system.rhs), system.n_state, system.excitation_period, steps_per_period, backend)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None and hit[0] is system.rhs:
            return _with_theta(hit[1], system)
    functions = _build_functions(system, steps_per_period)
    library = None
    used = "vm"
    if backend in ("auto", "c"):
        if find_compiler() is None:
            if backend == "c":
                raise ParameterError("backend='c' needs a C compiler (gcc) on PATH; use backend='vm'")
        else:
            try:
                functions, library = compile_functions(functions, stem="fixed_step")
                used = "c"
            except (CompilerError, RuntimeError) as exc:
                if backend == "c":
                    raise ParameterError(f"compiling the fixed-step integrator failed: {exc}") from exc
                library = None
                print(f"gear_casadi: compiling the fixed-step integrator failed ({exc}); using the CasADi VM",
                      file=sys.stderr)
    integ = FixedStepIntegrator(
        system_name=system.name, n_state=system.n_state, excitation_period=system.excitation_period,
        steps_per_period=steps_per_period, theta=np.asarray(system.theta, dtype=float).copy(),
        backend=used, library=library, functions=functions,
    )
    with _CACHE_LOCK:
        _CACHE[key] = (system.rhs, integ)
    return integ


def load_fixed_step_library(library: str | Path, *, system_name: str, n_state: int, excitation_period: int,
                            steps_per_period: int, theta) -> FixedStepIntegrator:
    """Re-open a compiled library (e.g. in a worker process) without rebuilding the graphs."""
    names = [f"map{b}" for b in _BLOCKS] + [f"tan{b}" for b in _BLOCKS] + ["dense"]
    functions = {n: ca.external(f"fs_{n}", str(library)) for n in names}
    return FixedStepIntegrator(
        system_name=system_name, n_state=n_state, excitation_period=excitation_period,
        steps_per_period=steps_per_period, theta=np.asarray(theta, dtype=float).copy(),
        backend="c", library=Path(library), functions=functions,
    )


def _with_theta(integ: FixedStepIntegrator, system: MechanicalSystem) -> FixedStepIntegrator:
    theta = np.asarray(system.theta, dtype=float)
    if integ.theta.shape == theta.shape and np.array_equal(integ.theta, theta) and integ.system_name == system.name:
        return integ
    return FixedStepIntegrator(
        system_name=system.name, n_state=integ.n_state, excitation_period=integ.excitation_period,
        steps_per_period=integ.steps_per_period, theta=theta.copy(), backend=integ.backend,
        library=integ.library, functions=integ.functions,
    )


def _build_functions(system: MechanicalSystem, S: int) -> dict[str, ca.Function]:
    n = system.n_state
    n_theta = int(np.size(system.theta))
    sym = ca.SX if system.rhs.is_a("SXFunction") else ca.MX
    x, w = sym.sym("x", n), sym.sym("w", n)
    tau, lam, th = sym.sym("tau"), sym.sym("mesh_frequency"), sym.sym("theta", n_theta)
    T = 2 * np.pi / lam  # mesh period; the right-hand side is scaled by it
    h = 1.0 / S

    def f(xx, tt):
        return T * system.rhs(xx, tt * T, lam, th)

    xs, ws, ts = sym.sym("xs", n), sym.sym("ws", n), sym.sym("ts")
    fs = f(xs, ts)
    aug = ca.Function("aug", [xs, ws, ts, lam, th], [fs, ca.jtimes(fs, xs, ws)])
    plain = ca.Function("plain", [xs, ts, lam, th], [fs])

    # Classical RK4 (one step of length h in tau); on the augmented system the
    # tangent update is the exact linearisation of the state update.
    k1 = plain(x, tau, lam, th)
    k2 = plain(x + h / 2 * k1, tau + h / 2, lam, th)
    k3 = plain(x + h / 2 * k2, tau + h / 2, lam, th)
    k4 = plain(x + h * k3, tau + h, lam, th)
    step = ca.Function("step", [x, tau, lam, th], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    a1, b1 = aug(x, w, tau, lam, th)
    a2, b2 = aug(x + h / 2 * a1, w + h / 2 * b1, tau + h / 2, lam, th)
    a3, b3 = aug(x + h / 2 * a2, w + h / 2 * b2, tau + h / 2, lam, th)
    a4, b4 = aug(x + h * a3, w + h * b3, tau + h, lam, th)
    z = ca.vertcat(x, w)
    stepw = ca.Function("stepw", [z, tau, lam, th],
                        [ca.vertcat(x + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4), w + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4))])

    m = S * system.excitation_period
    taus = ca.DM(np.arange(m, dtype=float).reshape(1, m) / S)
    X, L, TH, W = ca.MX.sym("x", n), ca.MX.sym("mesh_frequency"), ca.MX.sym("theta", n_theta), ca.MX.sym("w", n)
    map1 = ca.Function("fs_map1", [X, L, TH], [step.fold(m)(X, taus, L, TH)],
                       ["x", "mesh_frequency", "theta"], ["xf"])
    zf = stepw.fold(m)(ca.vertcat(X, W), taus, L, TH)
    growth = ca.norm_2(zf[n:])
    tan1 = ca.Function("fs_tan1", [X, W, L, TH], [zf[:n], zf[n:] / growth, ca.log(growth)],
                       ["x", "w", "mesh_frequency", "theta"], ["xf", "wf", "log_growth"])
    dense = ca.Function("fs_dense", [X, L, TH], [step.mapaccum(m)(X, taus, L, TH)],
                        ["x", "mesh_frequency", "theta"], ["xs"])
    out = {"map1": map1, "tan1": tan1, "dense": dense}
    for b in _BLOCKS:
        if b == 1:
            continue
        out[f"map{b}"] = map1.mapaccum(f"fs_map{b}", b)
        out[f"tan{b}"] = tan1.mapaccum(f"fs_tan{b}", b, 2)
    return out
