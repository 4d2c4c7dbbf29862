"""Brute-force bifurcation diagrams by numerical integration (the paper's Figs. 8, 12, 17).

Lambda is stepped from ``start`` to ``stop``; at every step the integration
starts from the previous step's final state (and tangent), runs ``transient``
Poincare periods, then records ``record`` Poincare samples at t = k P,
P = 2 pi excitation_period / Lambda.  Each step is classified by the smallest
period multiple m <= ``max_period`` with which its samples repeat
(:func:`gear_casadi.ni.periodicity.detect_period_multiple`; None when none does:
chaotic, quasi-periodic, longer period or not settled) and by the largest
Lyapunov exponent averaged over the recorded periods (the tangent runs through
the transient as well).  Integration uses the compiled fixed-step loop of
:mod:`gear_casadi.ni.fixed_step`.

Long runs
---------
With ``out_dir`` every finished Lambda is written at once as its own record
(``records/NNNNNN.npz``, written to a temporary name and renamed, so a record
is either complete or absent) next to ``sweep.json`` (system, theta, options,
grid, versions; a record stores an aperiodic step's period multiple as 0, read back
as None).  The size and SHA-256 of every record are appended to
``records/index.jsonl`` as it is written.  An interrupted sweep keeps every finished
Lambda; ``resume=True`` checks that the stored options match, checks every record
(size and checksum where indexed; always its arrays, shapes and Lambda), recomputes a
damaged one (one line on stderr each) and continues from the last good Lambda's stored
state and tangent, giving bit-for-bit the result of an uninterrupted run.  A damaged
``sweep.json`` makes the resume start afresh, with a warning.  Nothing is pickled, nor
ever unpickled.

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

import hashlib
import io
import json
import math
import os
import platform
import queue as queue_module
import time
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, Callable, Mapping

import casadi as ca
import numpy as np

from ..model.excitation import ExcitationBases
from ..model.system import MechanicalSystem, ParameterLayout
from ..errors import ConvergenceError, ParameterError
from .._equality import ValueEquality
from ..deprecation import renamed_keywords
from ..progress import TextProgress, as_meter
from ..limits import check_integration_size, check_mesh_frequency
from ..storage import DamagedFileError, atomic_write_bytes, atomic_write_json, remove_leftovers, report_damage
from .._version import __version__
from .fixed_step import DEFAULT_STEPS_PER_PERIOD, fixed_step_integrator
from .lyapunov import default_tangent
from .motion import classify_motion, motion_kind, section_rotation
from .periodicity import DEFAULT_PERIOD_ATOL, DEFAULT_PERIOD_RTOL, PeriodDetection, PeriodStatus, detect_period_multiple

__all__ = [
    "SweepPoint",
    "classify_poincare",
    "SweepResult",
    "TextProgress",
    "load_sweep",
    "motion_label",
    "mesh_frequency_grid",
    "section_label",
    "sweep",
]

FORMAT = "gear_casadi.sweep/1"
_META = "sweep.json"
_RECORDS = "records"
#: In records/: one JSON line per record written, ``{"index", "file", "bytes", "sha256"}``.
_INDEX = "index.jsonl"
_RECORD_KEYS = ("index", "mesh_frequency", "period_multiple", "lyapunov", "mismatch", "poincare", "final_state",
                "final_tangent", "seconds")


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class SweepPoint(ValueEquality):
    """One finished Lambda of a sweep (what a sweep's ``callback`` receives).

    ``period_multiple`` is None where no m <= max_period repeats; ``lyapunov`` per
    unit dimensionless time (NaN when not computed).
    """

    index: int
    mesh_frequency: float
    period_multiple: int | None
    lyapunov: float
    mismatch: float
    poincare: np.ndarray  # (record, n_state)
    final_state: np.ndarray
    final_tangent: np.ndarray
    seconds: float = 0.0

    def label(self) -> str:
        """The motion (:func:`section_label`): "2T", "quasi-periodic", "chaotic" or "aperiodic"."""
        return section_label(self.poincare, self.period_multiple, self.lyapunov)


def section_label(poincare, period_multiple: int | None, lyapunov: float = float("nan"), rotation=None) -> str:
    """The label of a sweep step by :func:`gear_casadi.ni.motion.classify_motion`: ``"mT"``, else
    ``"quasi-periodic"`` where the section lies on closed curves and the exponent is not positive,
    ``"chaotic"`` for a positive exponent, ``"aperiodic"`` otherwise (the exponent's sign decides: a
    sweep keeps no error of its short average).  ``rotation``: the excitation's rotation per section
    period for a train with two base frequencies (:func:`gear_casadi.ni.motion.section_rotation`).
    Raises ParameterError for a malformed section."""
    m = None if period_multiple is None or (isinstance(period_multiple, (float, np.floating))
                                            and np.isnan(period_multiple)) else int(period_multiple)
    if m is not None:
        return motion_label(m)
    x = np.asarray(poincare, dtype=float)
    if x.ndim != 2 or len(x) < 2 or not np.all(np.isfinite(x)):
        return motion_label(None, lyapunov)
    det = PeriodDetection(None, float("nan"), float("nan"), 0, PeriodStatus.APERIODIC)
    c = classify_motion(x, detection=det, lyapunov=float(lyapunov), rotation=rotation)
    return motion_kind(c.motion, c.period_multiple)


def motion_label(period_multiple: int | None, lyapunov: float = float("nan")) -> str:
    """The type of a motion: ``"mT"``, ``"chaotic"`` or ``"aperiodic"``.

    Takes the period multiple m (a positive integer; None -- or NaN, as an aperiodic
    step's entry of :attr:`SweepResult.period_multiple` -- when no period was found) and the
    largest Lyapunov exponent.  Returns ``"mT"`` for a period m, else ``"chaotic"`` for a
    positive exponent and ``"aperiodic"`` otherwise.  Raises ParameterError for another
    period multiple (0 included: it is not a period).
    """
    if period_multiple is None or (isinstance(period_multiple, (float, np.floating)) and np.isnan(period_multiple)):
        return "chaotic" if np.isfinite(lyapunov) and lyapunov > 0 else "aperiodic"
    whole = (isinstance(period_multiple, (int, float, np.integer, np.floating))
             and not isinstance(period_multiple, (bool, np.bool_))
             and math.isfinite(period_multiple) and period_multiple == int(period_multiple))
    if not whole or period_multiple < 1:
        raise ParameterError(f"period_multiple: expected a positive integer or None (no period found), "
                             f"got {period_multiple!r}")
    return f"{int(period_multiple)}T"


@renamed_keywords(max_period="max_period_multiple")
def classify_poincare(
    samples,
    lyapunov: float = float("nan"),
    *,
    max_period_multiple: int = 64,
    rtol: float = DEFAULT_PERIOD_RTOL,
    atol: float = DEFAULT_PERIOD_ATOL,
) -> tuple[int | None, str]:
    """Period multiple (None if none <= max_period_multiple) and label of a ``(K, n_state)`` Poincare series.

    The label is that of :func:`gear_casadi.ni.motion.classify_motion` (the exponent judged by its
    sign): ``"mT"``, or without a period ``"chaotic"`` when ``lyapunov`` > 0, ``"quasi-periodic"``
    when the series lies on closed curves, ``"aperiodic"`` otherwise (an unsettled series too).
    Raises ParameterError for a malformed series.
    """
    det = detect_period_multiple(samples, max_period_multiple=max_period_multiple, rtol=rtol, atol=atol)
    if det.period_multiple is not None:
        return det.period_multiple, motion_label(det.period_multiple)
    x = np.asarray(samples, dtype=float)
    c = classify_motion(x if x.ndim == 2 else x[:, None], detection=det, lyapunov=float(lyapunov))
    label = "aperiodic" if c.motion == "not settled" else motion_kind(c.motion, None)
    return None, label


@dataclass(frozen=True, eq=False)  # ValueEquality: arrays compared with np.array_equal
class SweepResult(ValueEquality):
    """A bifurcation diagram by numerical integration.

    Arrays over the n_lambda steps (in sweep order): ``mesh_frequency``;
    ``period_multiple`` (float, whole numbers, NaN where the samples do not repeat
    with any m <= max_period -- None in :meth:`period_multiples`, null in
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
    base_frequencies: tuple[str, ...] = ()  # the excitation's bases (multiples of Lambda) when there are several

    @property
    def rotation(self):
        """The excitation's rotation per section period p/q for two base frequencies, else None."""
        if len(self.base_frequencies) < 2:
            return None
        return section_rotation(tuple(Fraction(b) for b in self.base_frequencies), self.excitation_period)

    @property
    def lyapunov_per_mesh_period(self) -> np.ndarray:
        """Largest Lyapunov exponent per mesh period 2 pi / Lambda."""
        return self.lyapunov * 2.0 * np.pi / self.mesh_frequency

    def period_multiples(self) -> list[int | None]:
        """``period_multiple`` as a list of ints, None where the motion is not periodic within max_period."""
        return [None if np.isnan(m) else int(m) for m in self.period_multiple]

    def labels(self) -> list[str]:
        """The motion of every step (:func:`section_label`: "2T", "quasi-periodic", "chaotic", "aperiodic")."""
        rotation = self.rotation
        return [section_label(x, m, float(ly), rotation) for x, m, ly in zip(self.poincare, self.period_multiples(),
                                                                              self.lyapunov)]

    def at(self, mesh_frequency: float) -> int:
        """Index of the step nearest to ``mesh_frequency``."""
        return int(np.argmin(np.abs(self.mesh_frequency - float(mesh_frequency))))

    def to_dict(self) -> dict:
        """JSON-ready summary: every array, period multiples with null for aperiodic."""
        return {
            "mesh_frequency": self.mesh_frequency.tolist(),
            "period_multiple": self.period_multiples(),
            "motion": self.labels(),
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


def _step_text(point: SweepPoint, done: int, total: int, seconds: float) -> str:
    """What a sweep tells its meter after a step."""
    lyap = f"{point.lyapunov:+.4f}" if np.isfinite(point.lyapunov) else "n/a"
    return (f"[{done}/{total}] Lambda = {point.mesh_frequency:.6g}: {point.label()}, lyapunov = {lyap} "
            f"({seconds:.1f} s)")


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
    start, stop = check_mesh_frequency(start, "start"), check_mesh_frequency(stop, "stop")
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
    det = detect_period_multiple(samples, max_period_multiple=opts.max_period, rtol=opts.period_rtol,
                                 atol=opts.period_atol)
    return SweepPoint(
        index=index, mesh_frequency=float(lam), period_multiple=det.period_multiple, lyapunov=lyap,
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
    """Write one step's record atomically, then append its size and SHA-256 to the record index."""
    buf = io.BytesIO()
    # on disk an aperiodic step's period multiple is 0 (an npz of None would need pickle)
    np.savez(buf, index=pt.index, mesh_frequency=pt.mesh_frequency, period_multiple=pt.period_multiple or 0,
             lyapunov=pt.lyapunov, mismatch=pt.mismatch, poincare=pt.poincare, final_state=pt.final_state,
             final_tangent=pt.final_tangent, seconds=pt.seconds)
    name = f"{pt.index:06d}.npz"
    digest = atomic_write_bytes(out / _RECORDS / name, buf.getvalue())
    # Appended, not rewritten: O(1) per step however long the grid.  Every entry starts on a
    # new line, so a line torn by a kill never runs into the next entry.
    with open(out / _RECORDS / _INDEX, "a", encoding="utf-8") as fh:
        fh.write("\n" + json.dumps({"index": pt.index, "file": name, **digest}))
        fh.flush()
        os.fsync(fh.fileno())


def _read_index(out: Path) -> dict[str, dict]:
    """``{file name: {"bytes", "sha256", ...}}`` from the record index (the last entry of a file wins).

    Lines that do not parse (torn by a kill, or damaged) are skipped: their records are then
    checked without a checksum, like the records of sweeps written before the index existed.
    """
    try:
        text = (out / _RECORDS / _INDEX).read_bytes().decode("utf-8", errors="replace")
    except FileNotFoundError:
        return {}
    entries: dict[str, dict] = {}
    for line in text.splitlines():
        try:
            entry = json.loads(line)
        except ValueError:
            continue
        if isinstance(entry, dict) and isinstance(entry.get("file"), str):
            entries[entry["file"]] = entry
    return entries


def _read_record(path: Path, entry: Mapping[str, Any] | None, grid: np.ndarray, n_state: int,
                 record: int) -> SweepPoint:
    """One step's record, checked: against its index ``entry`` (size, SHA-256) when there is one,
    and always its contents (the arrays and their shapes, the step number of its name, its Lambda
    on the grid, finite states).  Never unpickles.  Raises DamagedFileError saying what is wrong.
    """
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise DamagedFileError(path, f"unreadable ({exc.strerror or exc})") from None
    if entry is not None:
        if len(raw) != entry.get("bytes"):
            raise DamagedFileError(path, f"has {len(raw)} bytes, the record index says {entry.get('bytes')}")
        if hashlib.sha256(raw).hexdigest() != entry.get("sha256"):
            raise DamagedFileError(path, "its SHA-256 differs from the record index's (the file was altered)")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            a = {k: z[k] for k in _RECORD_KEYS}
    except Exception as exc:  # noqa: BLE001 - whatever zipfile/numpy raise, foreign bytes are not a record
        # numpy's own text for foreign bytes suggests allow_pickle=True: never repeat that advice
        raise DamagedFileError(path, f"not a readable NPZ record ({type(exc).__name__})") from None
    scalars = ("index", "mesh_frequency", "period_multiple", "lyapunov", "mismatch", "seconds")
    bad = [k for k in scalars if a[k].shape != () or a[k].dtype.kind not in "iuf"]
    bad += [k for k, shape in (("poincare", (record, n_state)), ("final_state", (n_state,)),
                               ("final_tangent", (n_state,)))
            if a[k].shape != shape or a[k].dtype.kind != "f" or not np.all(np.isfinite(a[k]))]
    if bad:
        raise DamagedFileError(path, f"{', '.join(bad)} not of the expected shape and type (poincare "
                                     f"{record} x {n_state} finite numbers, states {n_state})")
    index = int(a["index"])
    if path.stem != f"{index:06d}" or not 0 <= index < len(grid):
        raise DamagedFileError(path, f"holds step {index}, expected step {path.stem} of 0-{len(grid) - 1}")
    if float(a["mesh_frequency"]) != float(grid[index]):
        raise DamagedFileError(path, f"holds Lambda = {float(a['mesh_frequency']):.12g}, the grid has "
                                     f"{float(grid[index]):.12g} at step {index}")
    if int(a["period_multiple"]) < 0:
        raise DamagedFileError(path, f"period_multiple {int(a['period_multiple'])} is negative")
    return SweepPoint(
        index=index, mesh_frequency=float(a["mesh_frequency"]),
        period_multiple=int(a["period_multiple"]) or None, lyapunov=float(a["lyapunov"]),
        mismatch=float(a["mismatch"]), poincare=a["poincare"].copy(), final_state=a["final_state"].copy(),
        final_tangent=a["final_tangent"].copy(), seconds=float(a["seconds"]),
    )


def _read_records(out: Path, grid: np.ndarray, meta: Mapping[str, Any], *, action: str) -> dict[int, SweepPoint]:
    """The records of ``out`` that pass :func:`_read_record`, by step.

    A damaged record is left out with one line on stderr naming it, what is wrong and
    ``action`` (what is done about it).
    """
    recs: dict[int, SweepPoint] = {}
    d = out / _RECORDS
    if not d.is_dir():
        return recs
    index = _read_index(out)
    n_state, record = len(meta["state_names"]), int(meta["options"]["record"])
    for p in sorted(d.glob("[0-9]*.npz")):
        try:
            pt = _read_record(p, index.get(p.name), grid, n_state, record)
        except DamagedFileError as exc:
            step = int(p.stem) if p.stem.isdigit() else -1
            where = f" (Lambda = {grid[step]:.6g})" if 0 <= step < len(grid) else ""
            report_damage(f"sweep record {exc.path}{where}: {exc.reason}; {action}")
            continue
        recs[pt.index] = pt
    return recs


def _clear_records(out: Path) -> int:
    """Remove every record, the record index and leftover temporary files; returns the records removed."""
    d = out / _RECORDS
    if not d.is_dir():
        return 0
    removed = 0
    for p in d.iterdir():
        if p.is_file() and (p.suffix == ".npz" or p.name == _INDEX):
            removed += p.suffix == ".npz"
            p.unlink()
    remove_leftovers(d)
    return removed


def _load_meta(path: Path) -> tuple[dict | None, str]:
    """``(sweep.json's contents, "")``, or ``(None, what is wrong)`` when it is not a readable sweep manifest."""
    try:
        meta = json.loads(path.read_bytes())
    except (OSError, ValueError) as exc:  # ValueError: JSONDecodeError, UnicodeDecodeError
        return None, f"not valid JSON ({type(exc).__name__}: {exc}); it may be half-written"
    try:
        ok = (isinstance(meta, dict) and isinstance(meta["state_names"], list)
              and isinstance(meta["grid"]["values"], list) and int(meta["options"]["record"]) >= 2
              and isinstance(meta["chunks"], list) and int(meta["excitation_period"]) >= 1)
    except (KeyError, TypeError, ValueError):
        ok = False
    return (meta, "") if ok else (None, "lacks the fields of a sweep manifest (state_names, grid, options, chunks)")


def _signature(meta: Mapping[str, Any]) -> dict:
    keys = ("format", "system", "state_names", "excitation_period", "theta", "grid", "options", "initial_state",
            "initial_tangent", "workers", "chunks")
    return {k: meta.get(k) for k in keys}


def load_sweep(out_dir: str | Path) -> SweepResult:
    """Read a sweep written with ``out_dir`` (finished or interrupted).

    Returns a :class:`SweepResult` with the finished steps in sweep order
    (``complete`` tells whether all were finished).  Every record is checked as a resume
    checks it; a damaged one is left out (one line on stderr each), so the result is then
    partial.  Raises ParameterError if the directory holds no sweep or its ``sweep.json``
    is damaged (a resume recomputes such a sweep).
    """
    out = Path(out_dir)
    meta_path = out / _META
    if not meta_path.is_file():
        raise ParameterError(f"out_dir {str(out)!r} holds no sweep ({_META} missing)")
    meta, problem = _load_meta(meta_path)
    if meta is None:
        raise ParameterError(f"{meta_path}: {problem}; the sweep cannot be read (resume it to recompute it)")
    if meta.get("format") != FORMAT:
        raise ParameterError(f"{meta_path}: unknown format {meta.get('format')!r}, expected {FORMAT!r}")
    grid = np.asarray(meta["grid"]["values"], dtype=float)
    recs = _read_records(out, grid, meta, action="left out")
    return _assemble(recs, grid, meta, seconds=sum(r.seconds for r in recs.values()))


def _assemble(recs: Mapping[int, SweepPoint], grid, meta, *, seconds=0.0, message=None) -> SweepResult:
    idx = np.array(sorted(recs), dtype=int)
    n_state = len(meta["state_names"])
    record = int(meta["options"]["record"])
    pts = [recs[i] for i in idx]
    complete = len(idx) == len(grid)
    return SweepResult(
        mesh_frequency=np.array([p.mesh_frequency for p in pts], dtype=float),
        period_multiple=np.array([np.nan if p.period_multiple is None else p.period_multiple for p in pts],
                                 dtype=float),
        lyapunov=np.array([p.lyapunov for p in pts], dtype=float),
        mismatch=np.array([p.mismatch for p in pts], dtype=float),
        poincare=np.array([p.poincare for p in pts], dtype=float).reshape(len(pts), record, n_state),
        final_state=np.array([p.final_state for p in pts], dtype=float).reshape(len(pts), n_state),
        final_tangent=np.array([p.final_tangent for p in pts], dtype=float).reshape(len(pts), n_state),
        indices=idx, state_names=tuple(meta["state_names"]), excitation_period=int(meta["excitation_period"]),
        options=dict(meta["options"]), chunks=tuple(tuple(c) for c in meta["chunks"]), complete=complete,
        success=complete, message=message or ("ok" if complete else f"{len(idx)} of {len(grid)} steps finished"),
        seconds=seconds, base_frequencies=tuple(meta.get("base_frequencies", ())),
    )


# ---------------------------------------------------------------------------
# the sweep

@renamed_keywords(max_period="max_period_multiple")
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
    max_period_multiple: int = 64,
    period_rtol: float = DEFAULT_PERIOD_RTOL,
    period_atol: float = DEFAULT_PERIOD_ATOL,
    out_dir: str | Path | None = None,
    resume: bool = False,
    workers: int = 1,
    prerun: int | None = None,
    progress=None,
    callback: Callable[[SweepPoint], object] | None = None,
    metadata: Mapping[str, Any] | None = None,
) -> SweepResult:
    """Sweep Lambda from ``start`` to ``stop`` by ``step``, each step from the previous final state.

    Takes the system; the grid (:func:`mesh_frequency_grid`); the state at
    t = 0 of the first step (default: zeros) and a start tangent; the periods
    discarded (``transient``) and recorded (``record``) per step, in Poincare
    periods; RK4 steps per mesh period; whether to compute Lyapunov exponents;
    the periodicity test's ``max_period_multiple``/``period_rtol``/``period_atol`` (``max_period``: the
    deprecated name of the first);
    ``out_dir`` to write records as they finish and ``resume`` to continue one;
    ``workers`` processes over contiguous chunks; ``prerun`` extra periods at the
    first step of each chunk (default ``transient``); ``progress``: None or a meter
    of :mod:`gear_casadi.progress` (``update(fraction, text)`` after every step;
    closing it is the caller's); ``callback``: called with every finished
    :class:`SweepPoint` once it is stored; ``metadata``: extra JSON-ready entries for
    ``sweep.json`` (e.g. the model file).

    With ``resume`` every stored record is checked first; a damaged one (truncated,
    altered, foreign bytes) is recomputed, and so are the stored steps after it in its
    chunk, with one line on stderr per damaged record; a damaged ``sweep.json`` starts the
    sweep afresh, with a warning.

    Returns a :class:`SweepResult`.  Raises ParameterError on bad options, an
    ``out_dir`` that holds a sweep without ``resume``, or a resume whose stored options
    differ; ConvergenceError if the integration diverges.  Exceptions raised by
    ``progress`` or ``callback`` (e.g. KeyboardInterrupt) propagate after the current
    step has been stored.
    """
    if not isinstance(system, MechanicalSystem):
        raise ParameterError(f"system must be a MechanicalSystem, got {type(system).__name__}")
    meter = as_meter(progress)
    if callback is not None and not callable(callback):
        raise ParameterError(f"callback: expected None or a callable(point), got {callback!r}")
    grid = mesh_frequency_grid(start, stop, step)
    n_state = system.n_state
    bases = tuple(getattr(system, "base_frequencies", ()) or ())
    rotation = section_rotation(bases, system.excitation_period) if len(bases) == 2 else None
    record = _check_int(record, "record", 2)
    if rotation is not None:
        # a section on the torus of two bases is recognised from two turns of its q phases
        record = max(record, 2 * rotation.denominator)
    opts = _Options(
        transient=_check_int(transient, "transient", 0),
        record=record,
        steps_per_period=_check_int(steps_per_period, "steps_per_period", 4),
        lyapunov=bool(lyapunov),
        max_period=_check_int(max_period_multiple, "max_period_multiple", 1),
        period_rtol=_check_pos(period_rtol, "period_rtol"),
        period_atol=_check_pos(period_atol, "period_atol"),
        prerun=_check_int(transient if prerun is None else prerun, "prerun", 0),
    )
    # A sweep step runs prerun or transient, then record periods; the steps are separate runs.
    check_integration_size(opts.record, max(opts.transient, opts.prerun), 1, n_state)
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
        "record_index": f"{_RECORDS}/{_INDEX}",
    }
    if len(bases) > 1:
        meta["base_frequencies"] = [f"{b.numerator}/{b.denominator}" if b.denominator != 1 else str(b.numerator)
                                    for b in bases]
    out = None
    recs: dict[int, SweepPoint] = {}
    if out_dir is not None:
        out = Path(out_dir)
        meta_path = out / _META
        fresh = True
        if os.path.lexists(meta_path):
            if not resume:
                raise ParameterError(f"out_dir {str(out)!r} already holds a sweep; pass resume=True to continue it "
                                     "or choose an empty directory")
            stored, problem = _load_meta(meta_path)
            if stored is None:
                # without the options the records cannot be told to belong to this sweep
                report_damage(f"{meta_path}: {problem}; its records cannot be checked against the options, so "
                              "the sweep starts afresh (every step is recomputed)")
            else:
                a, b = _signature(stored), _signature(json.loads(json.dumps(meta)))
                diff = [k for k in a if a[k] != b[k]]
                if diff:
                    raise ParameterError(f"cannot resume {str(out)!r}: stored sweep differs in {', '.join(diff)}")
                fresh = False
                recs = _read_records(out, grid, meta, action="recomputing it")
                remove_leftovers(out / _RECORDS)  # records a kill left half-written
        if fresh:
            # records without a readable sweep.json are of an unknown sweep: never mixed into this one
            removed = _clear_records(out)
            if removed and not os.path.lexists(meta_path):
                report_damage(f"{out / _RECORDS}: removed {removed} record(s) left without {_META}")
            (out / _RECORDS).mkdir(parents=True, exist_ok=True)
            atomic_write_json(meta_path, meta)
        remove_leftovers(out, lambda name: name == _META)
        (out / _RECORDS).mkdir(parents=True, exist_ok=True)

    # Each chunk continues after its longest finished prefix; stored steps after a gap (a
    # damaged record) are recomputed with it, since each step starts from the one before.
    tasks = []
    prefix: set[int] = set()
    for ci, (a, b) in enumerate(chunks):
        j = a
        while j < b and j in recs:
            j += 1
        prefix.update(range(a, j))
        if j == b:
            continue
        if j == a:
            x, w, extra = x0, w0, opts.prerun
        else:
            x, w, extra = recs[j - 1].final_state, recs[j - 1].final_tangent, 0
        tasks.append((ci, list(range(j, b)), x, w, extra))
    recs = {i: recs[i] for i in sorted(prefix)}

    total = len(grid)
    done = sum(1 for i in range(total) if i in recs)
    if done:
        meter.update(done / total, f"resuming: {done} of {total} steps read back from {out}")
    t_start = time.perf_counter()

    def emit(pt: SweepPoint):
        nonlocal done
        recs[pt.index] = pt
        if out is not None:
            _write_record(out, pt)
        done += 1
        meter.update(done / total, _step_text(pt, done, total, time.perf_counter() - t_start))
        if callback is not None:
            callback(pt)

    if tasks:
        integ = fixed_step_integrator(system, steps_per_period=opts.steps_per_period)
        if workers == 1 or len(tasks) == 1:
            for ci, idx, x, w, extra in tasks:
                _run_chunk(integ, grid, idx, x, w, opts, system.theta, extra, emit)
        else:
            _run_parallel(system, grid, tasks, opts, emit)
    return _assemble(recs, grid, meta, seconds=time.perf_counter() - t_start)


# ---------------------------------------------------------------------------
# processes

def _system_payload(system: MechanicalSystem) -> dict:
    """Everything a worker needs to rebuild the system, as plain data and serialized Functions."""
    return {
        "name": system.name, "n_dof": system.n_dof, "coordinate_names": list(system.coordinate_names),
        "layout": [[n, list(s)] for n, s in system.layout.entries], "theta": np.asarray(system.theta).tolist(),
        "excitation_period": system.excitation_period, "forcing_scale": system.forcing_scale,
        "excitation": None if system.excitation is None else {
            "frequencies": [str(f) for f in system.excitation.frequencies],
            "element_bases": [list(x) for x in system.excitation.element_bases],
            "reference_multiple": system.excitation.reference_multiple},
        "functions": {k: getattr(system, k).serialize() for k in ("acceleration", "rhs", "rhs_jacobian", "switching")},
    }


def _system_from_payload(d: dict) -> MechanicalSystem:
    fns = {k: ca.Function.deserialize(v) for k, v in d["functions"].items()}
    ex = d.get("excitation")
    bases = None if ex is None else ExcitationBases(
        frequencies=tuple(Fraction(f) for f in ex["frequencies"]),
        element_bases=tuple((int(b), int(m)) for b, m in ex["element_bases"]),
        reference_multiple=int(ex["reference_multiple"]))
    return MechanicalSystem(
        name=d["name"], n_dof=d["n_dof"], coordinate_names=tuple(d["coordinate_names"]),
        layout=ParameterLayout(tuple((n, tuple(s)) for n, s in d["layout"])), theta=np.asarray(d["theta"]),
        excitation_period=d["excitation_period"], forcing_scale=d["forcing_scale"], excitation=bases, **fns,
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
