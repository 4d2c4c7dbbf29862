"""Brute-force bifurcation diagrams by numerical integration (the paper's Figs. 8, 12, 17).

Lambda is stepped from ``start`` to ``stop``; at every step the integration
starts from the previous step's final state (and tangent), runs ``transient``
Poincare periods, then records ``record`` Poincare samples at t = k P,
P = 2 pi excitation_period / Lambda.  Each step is classified by the smallest
period multiple m <= ``max_period`` with which its samples repeat
(:func:`gear_casadi.periodicity.detect_period_multiple`; 0 when none does:
chaotic, quasi-periodic, longer period or not settled) and by the largest
Lyapunov exponent averaged over the recorded periods (the tangent runs through
the transient as well).  Integration uses the compiled fixed-step loop of
:mod:`gear_casadi.fixed_step`.

Long runs
---------
With ``out_dir`` every finished Lambda is written at once as its own record
(``records/NNNNNN.npz``, written to a temporary name and renamed, so a record
is either complete or absent) next to ``sweep.json`` (system, theta, options,
grid, versions).  An interrupted sweep keeps every finished Lambda;
``resume=True`` checks that the stored options match and continues from the
last finished Lambda's stored state and tangent, giving bit-for-bit the result
of an uninterrupted run.  Nothing is pickled.

Parallel runs
-------------
A sweep is sequential in Lambda.  ``workers=k`` splits the grid into k
contiguous chunks run in separate processes (``spawn``; each worker rebuilds
the CasADi Functions from ``Function.serialize()`` strings and re-opens the
cached compiled library); every chunk starts from ``initial_state`` with an
extra ``prerun`` of periods at its first Lambda (so does a one-process sweep).
Where several attractors coexist a chunk may therefore land on another
branch than the sequential sweep would have followed: chunked and sequential
diagrams differ there (and only there).  The result is deterministic for a
given ``workers``.
"""

from __future__ import annotations

import json
import math
import os
import platform
import queue as queue_module
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import casadi as ca
import numpy as np

from ..model.system import MechanicalSystem, ParameterLayout
from ..errors import ConvergenceError, ParameterError
from .._version import __version__
from .fixed_step import DEFAULT_STEPS_PER_PERIOD, fixed_step_integrator
from .lyapunov import default_tangent
from .periodicity import DEFAULT_PERIOD_ATOL, DEFAULT_PERIOD_RTOL, detect_period_multiple

__all__ = [
    "SweepPoint",
    "classify_poincare",
    "SweepResult",
    "TextProgress",
    "load_sweep",
    "motion_label",
    "mesh_frequency_grid",
    "sweep",
]

FORMAT = "gear_casadi.sweep/1"
_META = "sweep.json"
_RECORDS = "records"


@dataclass(frozen=True)
class SweepPoint:
    """One finished Lambda of a sweep (what a progress callback receives).

    ``period_multiple`` is 0 where no m <= max_period repeats; ``lyapunov`` per
    unit dimensionless time (NaN when not computed).
    """

    index: int
    mesh_frequency: float
    period_multiple: int
    lyapunov: float
    mismatch: float
    poincare: np.ndarray  # (record, n_state)
    final_state: np.ndarray
    final_tangent: np.ndarray
    seconds: float = 0.0

    def label(self) -> str:
        return motion_label(self.period_multiple, self.lyapunov)


def motion_label(period_multiple: int, lyapunov: float = float("nan")) -> str:
    """``"mT"`` for a period multiple m > 0, else ``"chaotic"`` (positive exponent) or ``"aperiodic"``."""
    if period_multiple:
        return f"{int(period_multiple)}T"
    if np.isfinite(lyapunov) and lyapunov > 0:
        return "chaotic"
    return "aperiodic"


def classify_poincare(
    samples,
    lyapunov: float = float("nan"),
    *,
    max_period: int = 64,
    rtol: float = DEFAULT_PERIOD_RTOL,
    atol: float = DEFAULT_PERIOD_ATOL,
) -> tuple[int, str]:
    """Period multiple (0 if none <= max_period) and label of a ``(K, n_state)`` Poincare series.

    The label is ``"mT"``, or for m = 0 ``"chaotic"`` when ``lyapunov`` > 0 and
    ``"aperiodic"`` otherwise.  Raises ParameterError for a malformed series.
    """
    det = detect_period_multiple(samples, max_period=max_period, rtol=rtol, atol=atol)
    m = int(det.period_multiple or 0)
    return m, motion_label(m, lyapunov)


@dataclass(frozen=True)
class SweepResult:
    """A bifurcation diagram by numerical integration.

    Arrays over the n_lambda steps (in sweep order): ``mesh_frequency``;
    ``period_multiple`` (int; 0 where the samples do not repeat with any
    m <= max_period -- shown as None/null by :meth:`period_multiples` and
    :meth:`to_dict`); ``lyapunov`` (largest exponent per unit dimensionless
    time, NaN when not computed); ``mismatch`` (the periodicity test's
    residual); ``poincare`` ``(n_lambda, record, n_state)``; ``final_state`` and
    ``final_tangent`` ``(n_lambda, n_state)``.  ``complete`` is False for a
    partial sweep read back from an interrupted run (then arrays hold only the
    finished steps, whose indices into the full grid are ``indices``).
    """

    mesh_frequency: np.ndarray
    period_multiple: np.ndarray
    lyapunov: np.ndarray
    mismatch: np.ndarray
    poincare: np.ndarray
    final_state: np.ndarray
    final_tangent: np.ndarray
    indices: np.ndarray
    state_names: tuple[str, ...]
    excitation_period: int
    options: Mapping[str, Any]
    chunks: tuple[tuple[int, int], ...]
    complete: bool
    success: bool
    message: str
    seconds: float = 0.0

    @property
    def lyapunov_per_mesh_period(self) -> np.ndarray:
        """Largest Lyapunov exponent per mesh period 2 pi / Lambda."""
        return self.lyapunov * 2.0 * np.pi / self.mesh_frequency

    def period_multiples(self) -> list[int | None]:
        """``period_multiple`` with None where the motion is not periodic within max_period."""
        return [int(m) if m > 0 else None for m in self.period_multiple]

    def at(self, mesh_frequency: float) -> int:
        """Index of the step nearest to ``mesh_frequency``."""
        return int(np.argmin(np.abs(self.mesh_frequency - float(mesh_frequency))))

    def to_dict(self) -> dict:
        """JSON-ready summary: every array, period multiples with null for aperiodic."""
        return {
            "mesh_frequency": self.mesh_frequency.tolist(),
            "period_multiple": self.period_multiples(),
            "lyapunov": [float(x) if np.isfinite(x) else None for x in self.lyapunov],
            "lyapunov_per_mesh_period": [float(x) if np.isfinite(x) else None for x in self.lyapunov_per_mesh_period],
            "mismatch": self.mismatch.tolist(),
            "poincare": self.poincare.tolist(),
            "final_state": self.final_state.tolist(),
            "state_names": list(self.state_names),
            "excitation_period": self.excitation_period,
            "options": dict(self.options),
            "chunks": [list(c) for c in self.chunks],
            "complete": self.complete,
            "success": self.success,
            "message": self.message,
            "seconds": self.seconds,
        }


class TextProgress:
    """A progress meter printing one line per Lambda to a stream (stderr by default)."""

    def __init__(self, stream=None, *, every: int = 1):
        self.stream = stream if stream is not None else sys.stderr
        self.every = max(1, int(every))
        self._t0 = time.perf_counter()

    def start(self, total: int, done: int) -> None:
        self._t0 = time.perf_counter()
        self._total = total
        if done:
            print(f"resuming: {done}/{total} steps already done", file=self.stream)

    def update(self, point: SweepPoint, done: int, total: int) -> None:
        if done % self.every and done != total:
            return
        lyap = f"{point.lyapunov:+.4f}" if np.isfinite(point.lyapunov) else "n/a"
        print(f"[{done:>5}/{total}] Lambda = {point.mesh_frequency:.6g}: {point.label():>9}  "
              f"lyapunov = {lyap}  ({time.perf_counter() - self._t0:.1f} s)", file=self.stream, flush=True)

    def close(self) -> None:
        pass


class _NoProgress:
    def start(self, total, done):
        pass

    def update(self, point, done, total):
        pass

    def close(self):
        pass


class _CallbackProgress(_NoProgress):
    def __init__(self, fn):
        self.fn = fn

    def update(self, point, done, total):
        self.fn(point, done, total)


class _FractionProgress(_NoProgress):
    """Adapter for the project's generic meters (``gear_casadi.progress``: ``update(fraction, text)``, ``close()``)."""

    def __init__(self, meter):
        self.meter = meter

    def update(self, point, done, total):
        self.meter.update(done / total, f"Lambda = {point.mesh_frequency:.6g}: {point.label()}")

    def close(self):
        if hasattr(self.meter, "close"):
            self.meter.close()


def _meter(progress):
    if progress is None or progress is False:
        return _NoProgress()
    if progress is True or progress == "text":
        return TextProgress()
    if hasattr(progress, "update") and hasattr(progress, "start"):
        return progress
    if hasattr(progress, "update"):
        return _FractionProgress(progress)
    if callable(progress):
        return _CallbackProgress(progress)
    raise ParameterError("progress must be None, 'text', a meter with start/update/close, "
                         f"or a callable(point, done, total), got {progress!r}")


# ---------------------------------------------------------------------------
# the grid and the options

def mesh_frequency_grid(start: float, stop: float, step: float) -> np.ndarray:
    """Lambda values start, start + step, ... up to stop (included when on the grid).

    Each value is computed as ``start + i * step`` (not by accumulation) and
    rounded to 12 significant digits, so a resumed or chunked run sees the same
    numbers.  Raises ParameterError when step is zero, has the wrong sign, or
    a value would not be positive.
    """
    vals = {}
    for name, v in (("start", start), ("stop", stop), ("step", step)):
        try:
            vals[name] = float(v)
        except (TypeError, ValueError):
            raise ParameterError(f"{name} must be a number, got {v!r}") from None
        if not math.isfinite(vals[name]):
            raise ParameterError(f"{name} must be finite, got {v!r}")
    start, stop, step = vals["start"], vals["stop"], vals["step"]
    if start <= 0 or stop <= 0:
        raise ParameterError(f"start and stop must be positive mesh frequencies, got {start:g} and {stop:g}")
    if step == 0:
        raise ParameterError("step must be nonzero")
    if stop != start and (stop - start) * step < 0:
        direction = "negative" if stop < start else "positive"
        raise ParameterError(f"step must be {direction} to sweep from {start:g} to {stop:g}, got {step:g}")
    n = int(math.floor((stop - start) / step + 1e-9)) + 1
    if n > 10**6:
        raise ParameterError(f"the grid from {start:g} to {stop:g} with step {step:g} has {n} points (limit 1e6)")
    grid = np.array([float(f"{start + i * step:.12g}") for i in range(n)])
    return grid


@dataclass(frozen=True)
class _Options:
    transient: int
    record: int
    steps_per_period: int
    lyapunov: bool
    max_period: int
    period_rtol: float
    period_atol: float
    prerun: int

    def as_dict(self):
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def _check_int(value, name, minimum):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _check_pos(value, name):
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a non-negative number, got {value!r}") from None
    if not math.isfinite(v) or v < 0:
        raise ParameterError(f"{name} must be a non-negative finite number, got {value!r}")
    return v


# ---------------------------------------------------------------------------
# one step

def _run_point(integ, index, lam, x, w, opts: _Options, theta, extra_periods=0) -> SweepPoint:
    t0 = time.perf_counter()
    total = extra_periods + opts.transient + opts.record
    P = integ.poincare_period(lam)
    if opts.lyapunov:
        run = integ.advance_tangent(x, w, lam, total, theta=theta)
        states, w_end = run.states, run.tangent
        lyap = float(np.mean(run.log_growth[-opts.record:]) / P)
    else:
        states, w_end = integ.advance(x, lam, total, theta=theta), np.asarray(w, dtype=float)
        lyap = float("nan")
    samples = states[-opts.record:]
    if not np.all(np.isfinite(samples)) or (opts.lyapunov and not np.isfinite(lyap)):
        raise ConvergenceError(f"the integration diverged at Lambda = {lam:g} (non-finite state)")
    det = detect_period_multiple(samples, max_period=opts.max_period, rtol=opts.period_rtol, atol=opts.period_atol)
    return SweepPoint(
        index=index, mesh_frequency=float(lam), period_multiple=int(det.period_multiple or 0), lyapunov=lyap,
        mismatch=float(det.mismatch), poincare=samples.copy(), final_state=states[-1].copy(),
        final_tangent=np.asarray(w_end, dtype=float).copy(), seconds=time.perf_counter() - t0,
    )


def _run_chunk(integ, grid, indices, x, w, opts, theta, first_prerun, emit):
    """Sequential sweep over ``indices``; calls ``emit(point)`` after each step."""
    for j, i in enumerate(indices):
        pt = _run_point(integ, int(i), grid[i], x, w, opts, theta, extra_periods=first_prerun if j == 0 else 0)
        emit(pt)
        x, w = pt.final_state, pt.final_tangent


# ---------------------------------------------------------------------------
# storage

def _versions():
    return {"gear_casadi": __version__, "casadi": ca.__version__, "numpy": np.__version__,
            "python": platform.python_version()}


def _write_record(out: Path, pt: SweepPoint) -> None:
    d = out / _RECORDS
    final = d / f"{pt.index:06d}.npz"
    tmp = d / f".{pt.index:06d}.{os.getpid()}.tmp.npz"
    np.savez(tmp, index=pt.index, mesh_frequency=pt.mesh_frequency, period_multiple=pt.period_multiple,
             lyapunov=pt.lyapunov, mismatch=pt.mismatch, poincare=pt.poincare, final_state=pt.final_state,
             final_tangent=pt.final_tangent, seconds=pt.seconds)
    os.replace(tmp, final)


def _read_record(path: Path) -> SweepPoint:
    with np.load(path, allow_pickle=False) as z:
        return SweepPoint(
            index=int(z["index"]), mesh_frequency=float(z["mesh_frequency"]),
            period_multiple=int(z["period_multiple"]), lyapunov=float(z["lyapunov"]), mismatch=float(z["mismatch"]),
            poincare=z["poincare"].copy(), final_state=z["final_state"].copy(),
            final_tangent=z["final_tangent"].copy(), seconds=float(z["seconds"]),
        )


def _read_records(out: Path) -> dict[int, SweepPoint]:
    recs = {}
    d = out / _RECORDS
    if d.is_dir():
        for p in sorted(d.glob("[0-9]*.npz")):
            pt = _read_record(p)
            recs[pt.index] = pt
    return recs


def _signature(meta: Mapping[str, Any]) -> dict:
    keys = ("format", "system", "state_names", "excitation_period", "theta", "grid", "options", "initial_state",
            "initial_tangent", "workers", "chunks")
    return {k: meta.get(k) for k in keys}


def load_sweep(out_dir: str | Path) -> SweepResult:
    """Read a sweep written with ``out_dir`` (finished or interrupted).

    Returns a :class:`SweepResult` with the finished steps in sweep order
    (``complete`` tells whether all were finished).  Raises ParameterError if
    the directory holds no sweep.
    """
    out = Path(out_dir)
    meta_path = out / _META
    if not meta_path.is_file():
        raise ParameterError(f"out_dir {str(out)!r} holds no sweep ({_META} missing)")
    meta = json.loads(meta_path.read_text())
    if meta.get("format") != FORMAT:
        raise ParameterError(f"{meta_path}: unknown format {meta.get('format')!r}, expected {FORMAT!r}")
    grid = np.asarray(meta["grid"]["values"], dtype=float)
    recs = _read_records(out)
    return _assemble(recs, grid, meta, seconds=sum(r.seconds for r in recs.values()))


def _assemble(recs: Mapping[int, SweepPoint], grid, meta, *, seconds=0.0, message=None) -> SweepResult:
    idx = np.array(sorted(recs), dtype=int)
    n_state = len(meta["state_names"])
    record = int(meta["options"]["record"])
    pts = [recs[i] for i in idx]
    complete = len(idx) == len(grid)
    return SweepResult(
        mesh_frequency=np.array([p.mesh_frequency for p in pts], dtype=float),
        period_multiple=np.array([p.period_multiple for p in pts], dtype=int),
        lyapunov=np.array([p.lyapunov for p in pts], dtype=float),
        mismatch=np.array([p.mismatch for p in pts], dtype=float),
        poincare=np.array([p.poincare for p in pts], dtype=float).reshape(len(pts), record, n_state),
        final_state=np.array([p.final_state for p in pts], dtype=float).reshape(len(pts), n_state),
        final_tangent=np.array([p.final_tangent for p in pts], dtype=float).reshape(len(pts), n_state),
        indices=idx, state_names=tuple(meta["state_names"]), excitation_period=int(meta["excitation_period"]),
        options=dict(meta["options"]), chunks=tuple(tuple(c) for c in meta["chunks"]), complete=complete,
        success=complete, message=message or ("ok" if complete else f"{len(idx)} of {len(grid)} steps finished"),
        seconds=seconds,
    )


# ---------------------------------------------------------------------------
# the sweep

def sweep(
    system: MechanicalSystem,
    *,
    start: float,
    stop: float,
    step: float,
    initial_state=None,
    initial_tangent=None,
    transient: int = 300,
    record: int = 64,
    steps_per_period: int = DEFAULT_STEPS_PER_PERIOD,
    lyapunov: bool = True,
    max_period: int = 64,
    period_rtol: float = DEFAULT_PERIOD_RTOL,
    period_atol: float = DEFAULT_PERIOD_ATOL,
    out_dir: str | Path | None = None,
    resume: bool = False,
    workers: int = 1,
    prerun: int | None = None,
    progress=None,
    metadata: Mapping[str, Any] | None = None,
) -> SweepResult:
    """Sweep Lambda from ``start`` to ``stop`` by ``step``, each step from the previous final state.

    Takes the system; the grid (:func:`mesh_frequency_grid`); the state at
    t = 0 of the first step (default: zeros) and a start tangent; the periods
    discarded (``transient``) and recorded (``record``) per step, in Poincare
    periods; RK4 steps per mesh period; whether to compute Lyapunov exponents;
    the periodicity test's ``max_period``/``period_rtol``/``period_atol``;
    ``out_dir`` to write records as they finish and ``resume`` to continue one;
    ``workers`` processes over contiguous chunks; ``prerun`` extra periods at the
    first step of each chunk (default ``transient``); ``progress``: None
    (silent), ``"text"``, a meter (``start(total, done)``,
    ``update(point, done, total)``, ``close()``) or a callable
    ``(point, done, total)``, or a generic meter of :mod:`gear_casadi.progress`
    (``update(fraction, text)``, ``close()``); ``metadata``: extra JSON-ready entries for
    ``sweep.json`` (e.g. the model file).

    Returns a :class:`SweepResult`.  Raises ParameterError on bad options or a
    resume whose stored options differ, ConvergenceError if the integration
    diverges.  Exceptions raised by ``progress`` (e.g. KeyboardInterrupt)
    propagate after the current step has been stored.
    """
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system must be a MechanicalSystem, got {type(system).__name__}")
    grid = mesh_frequency_grid(start, stop, step)
    n_state = system.n_state
    opts = _Options(
        transient=_check_int(transient, "transient", 0),
        record=_check_int(record, "record", 2),
        steps_per_period=_check_int(steps_per_period, "steps_per_period", 4),
        lyapunov=bool(lyapunov),
        max_period=_check_int(max_period, "max_period", 1),
        period_rtol=_check_pos(period_rtol, "period_rtol"),
        period_atol=_check_pos(period_atol, "period_atol"),
        prerun=_check_int(transient if prerun is None else prerun, "prerun", 0),
    )
    workers = _check_int(workers, "workers", 1)
    x0 = np.zeros(n_state) if initial_state is None else np.asarray(initial_state, dtype=float).ravel()
    if x0.shape != (n_state,) or not np.all(np.isfinite(x0)):
        raise ParameterError(f"initial_state must be {n_state} finite numbers "
                             f"({', '.join(system.state_names)}), got shape {np.shape(initial_state)}")
    w0 = default_tangent(n_state) if initial_tangent is None else np.asarray(initial_tangent, dtype=float).ravel()
    if w0.shape != (n_state,) or not np.all(np.isfinite(w0)) or not np.any(w0):
        raise ParameterError(f"initial_tangent must be {n_state} finite numbers, not all zero")
    w0 = w0 / np.linalg.norm(w0)
    chunks = tuple((int(c[0]), int(c[-1]) + 1) for c in np.array_split(np.arange(len(grid)), min(workers, len(grid))))
    meter = _meter(progress)
    meta = {
        "format": FORMAT,
        "system": system.name,
        "state_names": list(system.state_names),
        "excitation_period": int(system.excitation_period),
        "theta": [float(v) for v in system.theta],
        "theta_layout": [[n, list(s)] for n, s in system.layout.entries],
        "grid": {"start": float(start), "stop": float(stop), "step": float(step), "values": grid.tolist()},
        "options": opts.as_dict(),
        "initial_state": x0.tolist(),
        "initial_tangent": w0.tolist(),
        "workers": workers,
        "chunks": [list(c) for c in chunks],
        "metadata": dict(metadata or {}),
        "versions": _versions(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    out = None
    recs: dict[int, SweepPoint] = {}
    if out_dir is not None:
        out = Path(out_dir)
        meta_path = out / _META
        if meta_path.exists():
            if not resume:
                raise ParameterError(f"out_dir {str(out)!r} already holds a sweep; pass resume=True to continue it "
                                     "or choose an empty directory")
            stored = json.loads(meta_path.read_text())
            a, b = _signature(stored), _signature(json.loads(json.dumps(meta)))
            diff = [k for k in a if a[k] != b[k]]
            if diff:
                raise ParameterError(f"cannot resume {str(out)!r}: stored sweep differs in {', '.join(diff)}")
            recs = _read_records(out)
        else:
            (out / _RECORDS).mkdir(parents=True, exist_ok=True)
            tmp = out / f".{_META}.tmp"
            tmp.write_text(json.dumps(meta, indent=1))
            os.replace(tmp, meta_path)
        (out / _RECORDS).mkdir(parents=True, exist_ok=True)

    # Each chunk continues after its longest finished prefix.
    tasks = []
    for ci, (a, b) in enumerate(chunks):
        j = a
        while j < b and j in recs:
            j += 1
        if j == b:
            continue
        if j == a:
            x, w, extra = x0, w0, opts.prerun
        else:
            x, w, extra = recs[j - 1].final_state, recs[j - 1].final_tangent, 0
        tasks.append((ci, list(range(j, b)), x, w, extra))

    total = len(grid)
    done = sum(1 for i in range(total) if i in recs)
    meter.start(total, done)
    t_start = time.perf_counter()

    def emit(pt: SweepPoint):
        nonlocal done
        recs[pt.index] = pt
        if out is not None:
            _write_record(out, pt)
        done += 1
        meter.update(pt, done, total)

    try:
        if tasks:
            integ = fixed_step_integrator(system, steps_per_period=opts.steps_per_period)
            if workers == 1 or len(tasks) == 1:
                for ci, idx, x, w, extra in tasks:
                    _run_chunk(integ, grid, idx, x, w, opts, system.theta, extra, emit)
            else:
                _run_parallel(system, grid, tasks, opts, emit)
    finally:
        meter.close()
    return _assemble(recs, grid, meta, seconds=time.perf_counter() - t_start)


# ---------------------------------------------------------------------------
# processes

def _system_payload(system: MechanicalSystem) -> dict:
    """Everything a worker needs to rebuild the system, as plain data and serialized Functions."""
    return {
        "name": system.name, "n_dof": system.n_dof, "coordinate_names": list(system.coordinate_names),
        "layout": [[n, list(s)] for n, s in system.layout.entries], "theta": np.asarray(system.theta).tolist(),
        "excitation_period": system.excitation_period, "forcing_scale": system.forcing_scale,
        "functions": {k: getattr(system, k).serialize() for k in ("acceleration", "rhs", "rhs_jacobian", "switching")},
    }


def _system_from_payload(d: dict) -> MechanicalSystem:
    fns = {k: ca.Function.deserialize(v) for k, v in d["functions"].items()}
    return MechanicalSystem(
        name=d["name"], n_dof=d["n_dof"], coordinate_names=tuple(d["coordinate_names"]),
        layout=ParameterLayout(tuple((n, tuple(s)) for n, s in d["layout"])), theta=np.asarray(d["theta"]),
        excitation_period=d["excitation_period"], forcing_scale=d["forcing_scale"], **fns,
    )


def _point_to_msg(pt: SweepPoint) -> dict:
    return {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in pt.__dict__.items()}


def _msg_to_point(d: dict) -> SweepPoint:
    return SweepPoint(
        index=d["index"], mesh_frequency=d["mesh_frequency"], period_multiple=d["period_multiple"],
        lyapunov=d["lyapunov"], mismatch=d["mismatch"], poincare=np.asarray(d["poincare"], dtype=float),
        final_state=np.asarray(d["final_state"], dtype=float), final_tangent=np.asarray(d["final_tangent"], dtype=float),
        seconds=d["seconds"],
    )


def _worker(payload, grid, task, opts_dict, q):
    ci, idx, x, w, extra = task
    try:
        system = _system_from_payload(payload)
        opts = _Options(**opts_dict)
        integ = fixed_step_integrator(system, steps_per_period=opts.steps_per_period)
        _run_chunk(integ, np.asarray(grid), idx, np.asarray(x), np.asarray(w), opts, system.theta, extra,
                   lambda pt: q.put(("point", _point_to_msg(pt))))
        q.put(("done", ci))
    except BaseException as exc:  # reported to the parent, which raises it there
        q.put(("error", ci, f"{type(exc).__name__}: {exc}", isinstance(exc, ConvergenceError)))


def _run_parallel(system, grid, tasks, opts: _Options, emit):
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    payload = _system_payload(system)
    # The parent compiles (or finds) the library first so workers only load it.
    fixed_step_integrator(system, steps_per_period=opts.steps_per_period)
    procs = []
    for task in tasks:
        ci, idx, x, w, extra = task
        p = ctx.Process(target=_worker, args=(payload, grid.tolist(), (ci, idx, np.asarray(x).tolist(),
                                                                       np.asarray(w).tolist(), extra),
                                              opts.as_dict(), q), daemon=True)
        p.start()
        procs.append(p)
    running = len(procs)
    try:
        while running:
            try:
                msg = q.get(timeout=1.0)
            except queue_module.Empty:
                if not any(p.is_alive() for p in procs):
                    # Drain what the workers managed to send before exiting.
                    try:
                        msg = q.get(timeout=1.0)
                    except queue_module.Empty:
                        raise ConvergenceError("a sweep worker process exited unexpectedly") from None
                else:
                    continue
            if msg[0] == "point":
                emit(_msg_to_point(msg[1]))
            elif msg[0] == "done":
                running -= 1
            else:
                _, ci, text, numerical = msg
                if numerical:
                    raise ConvergenceError(f"chunk {ci}: {text}")
                raise RuntimeError(f"sweep worker for chunk {ci} failed: {text}")
    finally:
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)
