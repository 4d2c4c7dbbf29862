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

The excitation (mesh stiffness, forcing, transmission error) does not depend on
the state, so it is tabulated: the parts of the right-hand side that depend on
(tau, Lambda, theta) only are evaluated once per run at the RK4 stage times of
one Poincare period (they repeat every period) and the steps read them from the
table (:func:`_split_excitation`); the numbers are those of evaluating them at
every stage, to the last bit.  The variational equation dw/dtau = T (df/dx) w is
integrated by the same RK4 stages (which makes w the exact derivative of the
discrete map), renormalised at the end of every period, and its log growth
returned, so the largest Lyapunov exponent comes out of the same loop.

The step functions are generated to C with CasADi's code generator (straight-line
code specialised to the model's sizes) and compiled with gcc when it exists
(``_FAST_CFLAGS``), together with a C loop over the steps and periods
(``gear_casadi/ni/_c/fixed_step_loops.c``), so one call of :meth:`FixedStepIntegrator.advance` runs
a whole sweep step.  The library is cached in ``$GEAR_CASADI_CACHE`` (else
``$XDG_CACHE_HOME/gear_casadi``, else ``~/.cache/gear_casadi``) under a hash of
the generated source, and loaded with ``casadi.external`` and ctypes.  Without a
compiler the CasADi virtual machine runs the same steps (``fold`` over the steps,
``mapaccum`` over blocks of periods; same results, ~70x slower).

Accuracy (docs/ni_studies.md): the right-hand side of a dead-zone model is
continuous but its derivative jumps at the switching surfaces, so each crossing
costs an O(h^3) local error and the global order drops from 4 to about 2-3 on
impacting orbits.  With the default 128 steps per mesh period the Poincare
samples of the baseline gear model agree with CVODES (reltol 1e-10) to better
than 1e-6 on impacting and to ~1e-9 on non-impacting periodic orbits.
"""

from __future__ import annotations

import ctypes
import sys
import threading
from functools import lru_cache
from importlib import resources
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem
from .._equality import ValueEquality
from ..errors import ParameterError
from ..native import DEFAULT_CFLAGS, CompilerError, c_function, compile_functions, find_compiler, resolve_compiled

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
    #: the excitation tables of the last run (:meth:`_excitation`), reused by the next one at the same inputs
    _tables: dict = field(default_factory=dict, repr=False)
    #: the excitation never repeats (several base frequencies): each Poincare period is tabulated at its own
    #: times, counted from the start of the run (``start`` of :meth:`dense`)
    quasi_periodic: bool = False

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
        if self.quasi_periodic and periods > 1:  # one period at a time, each with its own table
            out = np.empty((periods, self.n_state))
            for k in range(periods):
                out[k] = self._advance_from(x, lam, th, k)
                x = out[k]
            return out
        table, const = self._excitation(lam, th)
        out = np.empty((periods, self.n_state))
        if self.backend == "c":
            self._call("gc_fs_advance", x, ctypes.c_double(lam), th, table, const, periods, out)
            return out
        done = 0
        for block in self._blocks(periods):
            res = self.functions[f"map{block}"](x, lam, th, table.T, const)
            X = np.asarray(res).reshape(self.n_state, block, order="F").T
            out[done : done + block] = X
            done += block
            x = X[-1]
        return out

    def _advance_from(self, x, lam, th, start: int) -> np.ndarray:
        """The state one Poincare period after ``x``, the period starting ``start`` periods into the run."""
        table, const = self._excitation(lam, th, start)
        out = np.empty((1, self.n_state))
        if self.backend == "c":
            self._call("gc_fs_advance", np.ascontiguousarray(x, dtype=float), ctypes.c_double(lam), th, table, const,
                       1, out)
            return out[0]
        res = self.functions["map1"](x, lam, th, table.T, const)
        return np.asarray(res).ravel()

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
        if self.quasi_periodic:  # one period at a time, each with its own table
            for k in range(periods):
                table, const = self._excitation(lam, th, k)
                if self.backend == "c":
                    w_end = np.empty(self.n_state)
                    st, gr = np.empty((1, self.n_state)), np.empty(1)
                    self._call("gc_fs_advance_tangent", np.ascontiguousarray(x, dtype=float),
                               np.ascontiguousarray(w, dtype=float), ctypes.c_double(lam), th, table, const, 1, st,
                               gr, w_end)
                    x, w, g = st[0], w_end, gr[0]
                else:
                    X, W, G = self.functions["tan1"](x, w, lam, th, table.T, const)
                    x, w, g = np.asarray(X).ravel(), np.asarray(W).ravel(), float(np.asarray(G).ravel()[0])
                states[k], growth[k] = x, g
            return TangentRun(states=states, tangent=np.asarray(w, dtype=float).copy(), log_growth=growth)
        table, const = self._excitation(lam, th)
        if self.backend == "c":
            w_end = np.empty(self.n_state)
            self._call("gc_fs_advance_tangent", x, w, ctypes.c_double(lam), th, table, const, periods, states,
                       growth, w_end)
            return TangentRun(states=states, tangent=w_end, log_growth=growth)
        done = 0
        for block in self._blocks(periods):
            X, W, G = self.functions[f"tan{block}"](x, w, lam, th, table.T, const)
            X = np.asarray(X).reshape(self.n_state, block, order="F").T
            W = np.asarray(W).reshape(self.n_state, block, order="F").T
            states[done : done + block] = X
            growth[done : done + block] = np.asarray(G).ravel()
            done += block
            x, w = X[-1], W[-1]
        return TangentRun(states=states, tangent=w.copy(), log_growth=growth)

    def dense(self, initial_state, mesh_frequency: float, periods: int, *, theta=None,
              start: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """The trajectory at every RK4 step over ``periods`` Poincare periods.

        Returns ``(t, x)``: dimensionless times ``(n+1,)`` from 0 and states
        ``(n+1, n_state)`` including the initial one, n = periods * steps_per_map.
        ``start``: the Poincare periods already run before ``initial_state`` (for a quasi-periodic
        system, whose excitation never repeats, the run continues at those times).
        """
        x = self._state(initial_state, "initial_state")
        lam, th = self._lam(mesh_frequency), self._theta(theta)
        periods = self._periods(periods)
        table, const = self._excitation(lam, th)
        n = self.steps_per_map
        out = np.empty((periods * n + 1, self.n_state))
        out[0] = x
        for k in range(periods):
            if self.quasi_periodic:
                table, const = self._excitation(lam, th, int(start) + k)
            X = np.asarray(self.functions["dense"](x, lam, th, table.T, const)).reshape(self.n_state, n, order="F").T
            out[1 + k * n : 1 + (k + 1) * n] = X
            x = X[-1]
        t = np.arange(periods * n + 1) * (self.poincare_period(lam) / n)
        return t, out

    # -- the excitation tables ----------------------------------------------------
    def _excitation(self, lam: float, theta: np.ndarray, start: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """(table, constants) of one run at ``lam``, ``theta`` (the last pair is kept).

        ``start``: the Poincare period the table is of (its times shifted by ``start`` periods; only a
        quasi-periodic excitation differs from one period to the next).

        ``table`` is ``(m, 3 n_p)``, row k the tabulated values at the stage times tau_k, tau_k + h/2,
        tau_k + h of step k (m steps per Poincare period, h = 1 / steps_per_period): the layout of the
        generated functions' ``(3 n_p, m)`` input in column-major order.
        """
        key = (lam, theta.tobytes(), int(start))
        hit = self._tables.get("last")
        if hit is not None and hit[0] == key:
            return hit[1], hit[2]
        stages = self._tables.get("stages")
        if stages is None:
            m, h = self.steps_per_map, 1.0 / self.steps_per_period
            tau = np.arange(m, dtype=float) / self.steps_per_period  # as the untabulated loop's step times
            stages = self._tables["stages"] = np.concatenate([tau, tau + h / 2, tau + h]).reshape(1, 3 * m)
        if start:
            stages = np.ascontiguousarray(stages + float(start) * self.excitation_period)
        m = self.steps_per_map
        if self.backend == "c":  # one C call (a CasADi call from Python costs more than the evaluation)
            fs = self.functions["stage_values"]
            table = np.empty((m, 3 * fs.size1_out(0)))
            const = np.empty(self.functions["constants"].size1_out(0))
            self._call("gc_fs_tables", ctypes.c_double(lam), theta, stages, table, const)
        else:
            values = np.asarray(self.functions["stage_values"](stages, lam, theta))  # (n_p, 3 m)
            n_p = values.shape[0]
            table = np.ascontiguousarray(values.reshape(n_p, 3, m).transpose(2, 1, 0).reshape(m, 3 * n_p))
            const = np.ascontiguousarray(np.asarray(self.functions["constants"](lam, theta), dtype=float).ravel())
        self._tables["last"] = (key, table, const)
        return table, const

    def _call(self, symbol: str, *args) -> None:
        """One C loop of the library (:data:`_DRIVER_FILE`); arrays by pointer, ints as casadi_int."""
        fn = c_function(self.library, symbol, ctypes.c_int,
                        [ctypes.c_double if isinstance(a, ctypes.c_double) else
                         ctypes.c_longlong if isinstance(a, int) else ctypes.c_void_p for a in args])
        ptrs = [a if isinstance(a, (ctypes.c_double, int)) else a.ctypes.data_as(ctypes.c_void_p) for a in args]
        flag = fn(*ptrs)
        if flag:
            raise RuntimeError(f"the compiled fixed-step loop {symbol} failed ("
                               f"{'out of memory' if flag == 2 else 'a generated function returned an error'})")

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
    Raises ParameterError on bad options.  For a quasi-periodic system (several base
    frequencies) the excitation never repeats: every Poincare period gets its own table, at its
    own times (``quasi_periodic``), so a run is exact but not faster than the tables.
    """
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system must be a MechanicalSystem, got {type(system).__name__}")
    if isinstance(steps_per_period, bool) or int(steps_per_period) != steps_per_period or steps_per_period < 4:
        raise ParameterError(f"steps_per_period must be an integer >= 4, got {steps_per_period!r}")
    steps_per_period = int(steps_per_period)
    if backend not in _BACKENDS:
        raise ParameterError(f"backend must be one of {', '.join(_BACKENDS)}, got {backend!r}")
    # The equation builders cache their Functions, so their identity names the structure.
    key = (id(system.rhs), system.n_state, system.excitation_period, steps_per_period, backend,
           system.is_quasi_periodic)
    with _CACHE_LOCK:
        hit = _CACHE.get(key)
        if hit is not None and hit[0] is system.rhs:
            return _with_theta(hit[1], system)
    functions = _build_functions(system, steps_per_period)
    library = None
    used = "vm"
    # the backend as the solvers' compiled= ("auto": C where a compiler exists)
    if resolve_compiled({"auto": "auto", "c": True, "vm": False}[backend]):
        if find_compiler() is None:
            raise ParameterError("backend='c' needs a C compiler (gcc) on PATH; use backend='vm'")
        else:
            try:
                m = steps_per_period * system.excitation_period
                rows = functions["steps"].size1_in(1)
                sizes = (f"#define GC_FS_N {system.n_state}\n#define GC_FS_M {m}\n#define GC_FS_P {rows}\n"
                         f"#define GC_FS_U {_unroll(m)}\n")
                functions, library = _compile(functions, sizes + _driver_source())
                used = "c"
            except (CompilerError, RuntimeError) as exc:
                if backend == "c":
                    raise ParameterError(f"compiling the fixed-step integrator failed: {exc}") from exc
                library = None
                print(f"gear_casadi: compiling the fixed-step integrator failed ({exc}); using the CasADi VM",
                      file=sys.stderr)
    if used == "vm":
        functions = _with_blocks(functions)
    integ = FixedStepIntegrator(
        system_name=system.name, n_state=system.n_state, excitation_period=system.excitation_period,
        steps_per_period=steps_per_period, theta=np.asarray(system.theta, dtype=float).copy(),
        backend=used, library=library, functions=functions, quasi_periodic=system.is_quasi_periodic,
    )
    with _CACHE_LOCK:
        _CACHE[key] = (system.rhs, integ)
    return integ


#: The flags of the fixed-step library on top of DEFAULT_CFLAGS.  -fno-semantic-interposition lets gcc
#: inline the generated helpers (CasADi's fmin/fmax: with -fPIC every exported function is otherwise
#: called through the PLT); gnu89 makes those helpers the comparisons (one instruction each) rather than
#: calls of libm's fmin/fmax (the same values for numbers; a NaN state stays NaN through the dead zone).
#: Neither changes the arithmetic.  A compiler that rejects them gets DEFAULT_CFLAGS alone.
_FAST_CFLAGS = ("-std=gnu89", "-fno-semantic-interposition")


def _compile(functions: dict[str, ca.Function], extra_source: str):
    library_functions = {k: functions[k] for k in _LIBRARY_FUNCTIONS}
    try:
        return compile_functions(library_functions, stem="fixed_step", cflags=(*DEFAULT_CFLAGS, *_FAST_CFLAGS),
                                 extra_source=extra_source)
    except CompilerError:
        return compile_functions(library_functions, stem="fixed_step", extra_source=extra_source)


def load_fixed_step_library(library: str | Path, *, system_name: str, n_state: int, excitation_period: int,
                            steps_per_period: int, theta) -> FixedStepIntegrator:
    """Re-open a compiled library (e.g. in a worker process) without rebuilding the graphs."""
    names = _LIBRARY_FUNCTIONS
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
        library=integ.library, functions=integ.functions, quasi_periodic=integ.quasi_periodic,
    )


def _split_excitation(fs, ts, lam, th):
    """The right-hand side with its x-independent parts taken out, for tables.

    CasADi's ``extract_parametric`` takes out every largest subexpression of ``fs`` that depends on
    (tau, Lambda, theta) only: those that depend on tau (the mesh stiffness, the forcing, the
    transmission error at time tau) are tabulated at the RK4 stage times, the others (T = 2 pi / Lambda,
    -b, ...) evaluated once per run.  Returns ``(expr, p, timed, c, constant)``: ``expr`` in the state,
    the symbols ``p`` of the tabulated values ``timed`` (expressions in tau, Lambda, theta), the symbols
    ``c`` of the per-run constants ``constant`` (in Lambda, theta); ``expr`` may also hold Lambda and theta.
    """
    expr, syms, pars = ca.extract_parametric(fs, ca.vertcat(ts, lam, th))
    p_syms, timed, c_syms, constant = [], [], [], []
    for sy, pa in zip(syms, pars):
        if ca.depends_on(pa, ts):
            p_syms.append(sy)
            timed.append(pa)
        else:
            c_syms.append(sy)
            constant.append(pa)
    if ca.depends_on(expr, ts):  # tau multiplying the state: tau itself becomes a table entry
        q = type(ts).sym("tau_value")
        expr = ca.substitute(expr, ts, q)
        p_syms.append(q)
        timed.append(ts)
    kind = type(ts)
    return (expr, kind(ca.vertcat(*p_syms)) if p_syms else kind(0, 1),
            kind(ca.vertcat(*timed)) if timed else kind(0, 1),
            kind(ca.vertcat(*c_syms)) if c_syms else kind(0, 1),
            kind(ca.vertcat(*constant)) if constant else kind(0, 1))


def _build_functions(system: MechanicalSystem, S: int) -> dict[str, ca.Function]:
    """The period maps over RK4 steps whose excitation comes from tables (see :func:`_split_excitation`).

    Every step takes one column of a ``(3 n_p, m)`` table, the tabulated values at its stage times
    tau_k, tau_k + h/2 and tau_k + h (tau_k = k / S, m = S * excitation_period steps; the stage times
    repeat every Poincare period, so one table serves a whole run at one Lambda), and the per-run
    constants: no cos/sin and no Lambda-only arithmetic inside the loop.  The stage times and the
    tabulated expressions are those of the untabulated step, so the results are the same to the last
    bit (up to the compiler's reordering, which -O2 without -ffast-math does not do).
    """
    n = system.n_state
    n_theta = int(np.size(system.theta))
    sym = ca.SX if system.rhs.is_a("SXFunction") else ca.MX
    lam, th = sym.sym("mesh_frequency"), sym.sym("theta", n_theta)
    T = 2 * np.pi / lam  # mesh period; the right-hand side is scaled by it
    h = 1.0 / S

    xs, ws, ts = sym.sym("xs", n), sym.sym("ws", n), sym.sym("ts")
    fs = T * system.rhs(xs, ts * T, lam, th)
    expr, p, timed, c, constant = _split_excitation(fs, ts, lam, th)
    n_p, n_c = p.numel(), c.numel()
    aug = ca.Function("aug", [xs, ws, p, c, lam, th], [expr, ca.jtimes(expr, xs, ws)])
    plain = ca.Function("plain", [xs, p, c, lam, th], [expr])

    # Classical RK4 (one step of length h in tau); on the augmented system the
    # tangent update is the exact linearisation of the state update.
    x, w, col, cc = sym.sym("x", n), sym.sym("w", n), sym.sym("table", 3 * n_p), sym.sym("constants", n_c)
    p1, p2, p3 = col[:n_p], col[n_p : 2 * n_p], col[2 * n_p :]
    k1 = plain(x, p1, cc, lam, th)
    k2 = plain(x + h / 2 * k1, p2, cc, lam, th)
    k3 = plain(x + h / 2 * k2, p2, cc, lam, th)
    k4 = plain(x + h * k3, p3, cc, lam, th)
    step = ca.Function("fs_step", [x, col, cc, lam, th], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
    a1, b1 = aug(x, w, p1, cc, lam, th)
    a2, b2 = aug(x + h / 2 * a1, w + h / 2 * b1, p2, cc, lam, th)
    a3, b3 = aug(x + h / 2 * a2, w + h / 2 * b2, p2, cc, lam, th)
    a4, b4 = aug(x + h * a3, w + h * b3, p3, cc, lam, th)
    z = ca.vertcat(x, w)
    stepw = ca.Function("fs_stepw", [z, col, cc, lam, th],
                        [ca.vertcat(x + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4), w + h / 6 * (b1 + 2 * b2 + 2 * b3 + b4))])

    m = S * system.excitation_period
    # the C loops call `unroll` steps at a time: theta, Lambda and the constants read once per call
    unroll = _unroll(m)
    cols = sym.sym("tables", 3 * n_p, unroll)
    xu, zu = x, z
    for j in range(unroll):
        xu = step(xu, cols[:, j], cc, lam, th)
        zu = stepw(zu, cols[:, j], cc, lam, th)
    steps = ca.Function("fs_steps", [x, cols, cc, lam, th], [xu])
    stepsw = ca.Function("fs_stepsw", [z, cols, cc, lam, th], [zu])

    X, L, TH, W = ca.MX.sym("x", n), ca.MX.sym("mesh_frequency"), ca.MX.sym("theta", n_theta), ca.MX.sym("w", n)
    TAB, C = ca.MX.sym("table", 3 * n_p, m), ca.MX.sym("constants", n_c)
    names = ["x", "mesh_frequency", "theta", "table", "constants"]
    map1 = ca.Function("fs_map1", [X, L, TH, TAB, C], [step.fold(m)(X, TAB, C, L, TH)], names, ["xf"])
    zf = stepw.fold(m)(ca.vertcat(X, W), TAB, C, L, TH)
    growth = ca.norm_2(zf[n:])
    tan1 = ca.Function("fs_tan1", [X, W, L, TH, TAB, C], [zf[:n], zf[n:] / growth, ca.log(growth)],
                       ["x", "w", "mesh_frequency", "theta", "table", "constants"], ["xf", "wf", "log_growth"])
    dense = ca.Function("fs_dense", [X, L, TH, TAB, C], [step.mapaccum(m)(X, TAB, C, L, TH)], names, ["xs"])
    # the tabulated values at 3 m stage times (a row), and the per-run constants
    values = ca.Function("values", [ts, lam, th], [timed])
    TS = ca.MX.sym("stage_times", 1, 3 * m)
    stage_values = ca.Function("fs_stage_values", [TS, L, TH], [values.map(3 * m)(TS, L, TH)],
                               ["stage_times", "mesh_frequency", "theta"], ["values"])
    constants = ca.Function("fs_constants", [lam, th], [constant], ["mesh_frequency", "theta"], ["constants"])
    return {"steps": steps, "stepsw": stepsw, "map1": map1, "tan1": tan1, "dense": dense, "stage_values": stage_values,
            "constants": constants}


def _unroll(steps: int) -> int:
    """RK4 steps per call of the generated step in the C loops: 8, 4, 2 or 1, dividing ``steps``."""
    return next(u for u in (8, 4, 2, 1) if steps % u == 0)


def _with_blocks(functions: dict[str, ca.Function]) -> dict[str, ca.Function]:
    """``functions`` plus the period maps over blocks of 8 and 64 periods, for the virtual machine.

    (The compiled library loops over the periods in C instead, :data:`_DRIVER_FILE`.)  The
    inputs other than the state and tangent are the same for every period of a block.
    """
    out = dict(functions)
    for b in _BLOCKS:
        if b > 1:
            out[f"map{b}"] = functions["map1"].mapaccum(f"fs_map{b}", b, [0], [0])
            out[f"tan{b}"] = functions["tan1"].mapaccum(f"fs_tan{b}", b, [0, 1], [0, 1])
    return out


#: The names of the functions the compiled library holds (the VM runs map1 and tan1 instead of the
#: C loops of :data:`_DRIVER_FILE` around steps and stepsw: GC_FS_U RK4 steps each).
_LIBRARY_FUNCTIONS = ("steps", "stepsw", "dense", "stage_values", "constants")

#: The C loops of the library (``gear_casadi/ni/_c/fixed_step_loops.c``): GC_FS_N (state size),
#: GC_FS_M (steps per Poincare period), GC_FS_P (rows of a table column) and GC_FS_U (steps per call
#: of the generated function) are defined before them, so the loops are specialised to the model.
_DRIVER_FILE = "fixed_step_loops.c"


@lru_cache(maxsize=None)
def _driver_source() -> str:
    """The text of the C loops (:data:`_DRIVER_FILE`, shipped with the package)."""
    return resources.files(__package__).joinpath("_c", _DRIVER_FILE).read_text(encoding="ascii")
