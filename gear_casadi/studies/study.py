"""Parameter studies: families of frequency-response curves (the paper's Figs. 22-24).

A study varies one model parameter over a list of values; for each value it
traces the harmonic-balance frequency response of
:func:`gear_casadi.analysis.frequency_response` (optionally with branch
switching at period-doublings) and, on request, looks for branches that are
not connected to it -- islands such as the 3T "boomerang" of Fig. 23 or the
closed 2T loop of Fig. 24 -- by numerical integration from many initial states
(:func:`gear_casadi.coexistence.coexisting_motions`) followed by continuation
through every new orbit found.

Parameters
----------
``parameter`` (and every key of the fixed ``overrides``) is one of

* a field of the model file, as a dotted TOML path or an unambiguous bare key
  (``"load.input_torque"``, ``"input_torque"``, ``"meshes.damping"``), applied
  by :meth:`GearTrainModel.with_overrides` (the model is reduced again);
* a dimensionless coefficient of Eq. (5) (:data:`DIMENSIONLESS_PARAMETERS`),
  set on the reduced model: a scalar ``zeta`` sets all four zeta_ij, a scalar
  ``backlash`` both b_i, a scalar ``frequency_ratio`` (or ``"p/q"``) is n; the
  others take their full shape;
* ``"damping_ratio"``: the paper's zeta of Sec. 4.1.  It scales the mesh
  damping c1, c2 of a dimensional model by zeta / 0.05 (Table 1's c1, c2 are
  the zeta = 0.05 values), and the zeta_ij of a dimensionless model likewise;
* ``"stiffness_amplitude"``: kappa_2^(1) = kappa_2^(2) = value, the cos
  coefficient of the first stiffness harmonic of both meshes.

Model-file fields are applied first, then the others in the order given.

Execution
---------
Every value is an independent :class:`StudyTask` -- plain data (the model file
path or document, the overrides, the analysis options) that a worker turns
into a model, a system and a :class:`~gear_casadi.analysis.FrequencyResponse`
with :func:`run_task`.  Tasks run in a ``concurrent.futures``
ProcessPoolExecutor (``spawn``; CasADi integrators must not run in several
threads of one process), serially in this process, or on a
``dask.distributed`` cluster (imported only when asked for).

Storage
-------
With ``out_dir`` each finished value is written at once --
``value_NNN/branch_K.csv`` and ``value_NNN/branch.json`` by
:class:`gear_casadi.results.store.BranchWriter` (with each CSV's size, SHA-256 and
point count) -- and then recorded in ``study.json`` with the size and SHA-256 of its
branch.json; every file is written to a temporary name and renamed.  An interrupted
study keeps every finished curve and ``resume=True`` checks each stored one and
skips it, or recomputes it when it is damaged (one line on stderr each); a damaged
``study.json`` makes the resume start afresh, with a warning.  :func:`load_study` reads
a study back.  Nothing is pickled to disk.
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import threading
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from ..periodic.analysis import FrequencyResponse, branch_from_orbit, frequency_response
from ..periodic.continuation import ContinuationOptions
from ..model.system import MechanicalSystem
from ..errors import ConvergenceError, GearCasadiError, ParameterError
from ..ni.coexistence import coexisting_motions, random_initial_states
from ..fourier import harmonic_amplitudes, rms_eq14
from ..periodic.harmonic_balance import hb_functions
from ..periodic.orbit import solve_orbit
from ..model.modelfile import GearTrainModel, load_model, parse_model
from .._equality import ValueEquality
from ..progress import as_meter
from ..results import Branch, BranchEnd, load_branch, load_branches
from ..storage import jsonable, versions
from ..results.store import BranchWriter
from ..interrupt import deferred
from ..model.overrides import apply_overrides, check_value, is_number, parameter_kind
from ..storage import DamagedFileError, atomic_write_json, digest_of, remove_leftovers, report_damage

__all__ = [
    "EXECUTORS",
    "IslandSearch",
    "StudyResult",
    "StudyTask",
    "load_study",
    "run_study",
    "run_task",
    "search_isolated_branches",
    "value_label",
]

EXECUTORS = ("process", "serial", "dask")

_STUDY_FILE = "study.json"
_FORMAT = "gear_casadi.study/1"
# CasADi integrators are not thread safe: a worker that runs tasks in several
# threads (a dask worker with --nthreads > 1) must still run them one at a time.
_TASK_LOCK = threading.Lock()


# ---------------------------------------------------------------------------
# Islands: branches reached from numerically integrated orbits
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class IslandSearch:
    """Where and how to look for eta-T branches not connected to the traced ones.

    At every Lambda of ``mesh_frequencies`` the fixed-step integrator runs
    ``initial_states`` random initial states (seeded by ``seed``) drawn in the
    box ``static configuration +- spread`` (see :meth:`state_spread`), discards
    ``transient`` excitation periods and classifies ``record`` Poincare samples
    (:func:`gear_casadi.coexistence.coexisting_motions`).  Every
    ``period_multiple``-T motion found that lies on no branch known so far is
    converged by harmonic balance with ``harmonics`` terms (default: the
    study's harmonics times ``period_multiple``) and followed both ways with
    steps of at most ``max_step`` (small steps keep the corrector from jumping
    between the close upper and lower parts of a small island).  ``bounds``
    (default: the study's range) limits the continuation of the branches
    found, e.g. wider than the study's range to close an island that reaches
    beyond it.

    ``spread`` is either 4 numbers, (first coordinate, every other coordinate,
    first velocity, every other velocity) -- for the paper's two-DOF train exactly
    (p1, p2, p1', p2'), and broadcast over the N coordinates of any other model --
    or 2N numbers for N >= 3, one per state (N coordinates then N velocities).
    """

    period_multiple: int
    mesh_frequencies: tuple[float, ...]
    initial_states: int = 48
    spread: tuple[float, ...] = (2.0, 3.0, 1.0, 4.0)
    transient: int = 1000
    record: int = 48
    seed: int = 0
    harmonics: int | None = None
    max_step: float = 0.03
    bounds: tuple[float, float] | None = None

    def __post_init__(self):
        eta = self.period_multiple
        if isinstance(eta, bool) or not isinstance(eta, (int, np.integer)) or eta < 1:
            raise ParameterError(f"IslandSearch.period_multiple must be a positive integer, got {eta!r}")
        lams = self.mesh_frequencies
        if is_number(lams):
            lams = (lams,)
        try:
            lams = tuple(float(x) for x in lams)
        except (TypeError, ValueError):
            raise ParameterError(f"IslandSearch.mesh_frequencies must be positive numbers, got {self.mesh_frequencies!r}") from None
        if not lams or not all(math.isfinite(x) and x > 0 for x in lams):
            raise ParameterError(f"IslandSearch.mesh_frequencies must be positive numbers, got {self.mesh_frequencies!r}")
        object.__setattr__(self, "mesh_frequencies", lams)
        for name, lo in (("initial_states", 1), ("transient", 0), ("record", 2)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < lo:
                raise ParameterError(f"IslandSearch.{name} must be an integer >= {lo}, got {v!r}")
        try:
            sp = np.asarray(self.spread, dtype=float)
        except (TypeError, ValueError):
            sp = np.zeros(0)
        # 2N = 2 or 4 would be ambiguous with the 4-entry shorthand (and N = 1 needs no more
        # than it gives), so an explicit per-state spread is for N >= 3 only.
        if (sp.ndim != 1 or not (sp.size == 4 or (sp.size >= 6 and sp.size % 2 == 0))
                or not np.all(np.isfinite(sp)) or np.any(sp < 0)):
            raise ParameterError(f"IslandSearch.spread: expected 4 non-negative numbers (first coordinate, other "
                                 f"coordinates, first velocity, other velocities) or 2N for N >= 3 (N coordinates "
                                 f"then N velocities), got {self.spread!r}")
        object.__setattr__(self, "spread", tuple(float(x) for x in sp))
        h = self.harmonics
        if h is not None and (isinstance(h, bool) or not isinstance(h, (int, np.integer)) or h < 1):
            raise ParameterError(f"IslandSearch.harmonics must be a positive integer or None, got {h!r}")
        if not (is_number(self.max_step) and math.isfinite(self.max_step) and self.max_step > 0):
            raise ParameterError(f"IslandSearch.max_step must be a positive number, got {self.max_step!r}")
        if self.bounds is not None:
            try:
                lo, hi = (float(x) for x in self.bounds)
            except (TypeError, ValueError):
                raise ParameterError(f"IslandSearch.bounds must be two mesh frequencies, got {self.bounds!r}") from None
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
                raise ParameterError(f"IslandSearch.bounds must be (low, high) with 0 < low < high, got {self.bounds!r}")
            object.__setattr__(self, "bounds", (lo, hi))

    def state_spread(self, n_dof: int) -> np.ndarray:
        """The half-widths of the box of initial states for an ``n_dof``-coordinate model, shape (2 n_dof,).

        A 4-entry spread (a, b, c, d) gives a to the first coordinate, b to every other one,
        c to the first velocity and d to every other one; a 2N-entry spread is used as it is.
        Raises ParameterError when a 2N-entry spread does not have 2 * n_dof entries.
        """
        sp = np.asarray(self.spread, dtype=float)
        if sp.size == 4:
            a, b, c, d = sp
            return np.concatenate([[a], np.full(n_dof - 1, b), [c], np.full(n_dof - 1, d)])
        if sp.size != 2 * n_dof:
            raise ParameterError(f"IslandSearch.spread: expected 4 or {2 * n_dof} numbers for this model of "
                                 f"{n_dof} coordinates ({n_dof} coordinate spreads then {n_dof} velocity "
                                 f"spreads), got {sp.size}")
        return sp.copy()

    def as_dict(self) -> dict:
        return jsonable(asdict(self))


def _on_branch(coefficients: np.ndarray, mesh_frequency: float, branches: Sequence[Branch], *, rtol: float = 0.05) -> bool:
    """Whether an orbit lies on one of ``branches`` (same period multiple), up to ``rtol``.

    Compared by the amplitudes of the first 2 eta harmonics (orders 1/eta .. 2),
    interpolated where a branch crosses ``mesh_frequency``: amplitudes do not
    change under a time shift by whole excitation periods, so the eta shifted
    copies of one motion compare equal.
    """
    amp = harmonic_amplitudes(coefficients)
    for br in branches:
        k = min(2 * br.period_multiple, amp.shape[1], br.harmonics)
        a = amp[:, :k].ravel()
        lam = br.mesh_frequency
        A = br.amplitudes[:, :, :k].reshape(len(br), -1)
        scale = float(np.linalg.norm(a)) + 1e-6
        for i in range(len(br) - 1):
            l0, l1 = lam[i], lam[i + 1]
            if (l0 - mesh_frequency) * (l1 - mesh_frequency) > 0:
                continue
            w = 0.5 if l1 == l0 else (mesh_frequency - l0) / (l1 - l0)
            if np.linalg.norm((1 - w) * A[i] + w * A[i + 1] - a) <= rtol * scale:
                return True
    return False


def _branch_through_orbit(system, orbit, *, bounds, options: ContinuationOptions, stability, callback) -> Branch:
    """Both directions from a converged orbit, closed loops recognised (see branch_from_orbit)."""
    br = branch_from_orbit(system, orbit, orbit.mesh_frequency, period_multiple=orbit.period_multiple,
                           bounds=bounds, harmonics=orbit.harmonics, samples=orbit.samples or None,
                           options=options, stability=stability, callback=callback)
    return replace(br, origin=f"{orbit.period_multiple}T through a numerically integrated orbit at "
                              f"mesh_frequency = {orbit.mesh_frequency:.6g}")


def search_isolated_branches(
    system: MechanicalSystem,
    search: IslandSearch,
    *,
    bounds: tuple[float, float],
    known: Sequence[Branch] = (),
    harmonics: int = 12,
    options: ContinuationOptions | None = None,
    stability="product",
    max_rms: float | None = None,
    callback=None,
) -> tuple[tuple[Branch, ...], tuple[str, ...]]:
    """Branches through the ``search.period_multiple``-T motions found by integration (see IslandSearch).

    ``known`` branches (e.g. a frequency response) and the branches found so
    far are not traced again, nor are motions whose Eq. (14a) r.m.s. exceeds
    ``max_rms``.  ``bounds`` is the range of Lambda (``search.bounds`` when
    set takes precedence for the continuation).  ``harmonics`` is the 1T
    series length the default of ``search.harmonics`` is scaled from.
    Returns the new branches and one message per orbit that could not be
    followed.
    """
    lo, hi = float(min(bounds)), float(max(bounds))
    trace_bounds = search.bounds or (lo, hi)
    eta = search.period_multiple
    R = search.harmonics or harmonics * eta
    opts = options or ContinuationOptions()
    step_max = min(opts.max_step, search.max_step)
    opts = replace(opts, max_step=step_max, step=min(opts.step, step_max))
    fns = hb_functions(system, harmonics=R, period_multiple=eta)
    centre = np.concatenate([system.static_guess, np.zeros(system.n_dof)])
    sp = search.state_spread(system.n_dof)
    box = np.stack([centre - sp, centre + sp], axis=1)
    X0 = random_initial_states(box, search.initial_states, seed=search.seed)
    found: list[Branch] = []
    notes: list[str] = []
    for lam in search.mesh_frequencies:
        if not trace_bounds[0] <= lam <= trace_bounds[1]:
            raise ParameterError(f"IslandSearch.mesh_frequencies must lie within [{trace_bounds[0]:g}, "
                                 f"{trace_bounds[1]:g}], got {lam:g}")
        res = coexisting_motions(system, lam, X0, transient=search.transient, record=search.record)
        for motion in res.motions:
            if motion.period_multiple != eta or motion.fourier is None:
                continue
            if max_rms is not None and float(np.max(motion.rms)) > max_rms:
                continue
            same = [b for b in (*known, *found) if b.period_multiple == eta]
            if _on_branch(motion.fourier, lam, same):
                continue
            orbit = solve_orbit(system, lam, initial=motion.fourier, functions=fns, tol=opts.tol)
            if not orbit.success:
                notes.append(f"{eta}T orbit found by integration at mesh_frequency = {lam:g} did not converge "
                             f"with R = {R}: {orbit.message}")
                continue
            if _on_branch(orbit.coefficients, lam, same):
                continue
            found.append(_branch_through_orbit(system, orbit, bounds=trace_bounds, options=opts,
                                               stability=stability, callback=callback))
    return tuple(found), tuple(notes)


# ---------------------------------------------------------------------------
# Tasks
# ---------------------------------------------------------------------------

@dataclass(frozen=True)
class StudyTask:
    """One value of a study, as plain data a worker process can rebuild everything from.

    ``model`` is ``{"path": file}`` or ``{"document": parsed TOML, "source": name}``;
    ``overrides`` the ordered (parameter, value) pairs of :func:`apply_overrides`;
    ``analysis`` the keyword arguments of the frequency response plus
    ``max_rms``, ``options`` (a dict of ContinuationOptions fields) and
    ``search`` (a list of IslandSearch dicts).
    """

    index: int
    value: Any
    model: Mapping[str, Any]
    overrides: tuple[tuple[str, Any], ...]
    analysis: Mapping[str, Any]


def _model_from_spec(spec: Mapping[str, Any]) -> GearTrainModel:
    if "path" in spec:
        return load_model(spec["path"])
    return parse_model(spec["document"], source=spec.get("source"))


def run_task(task: StudyTask) -> FrequencyResponse:
    """Rebuild the model of ``task``, apply its overrides and run its analysis.

    Returns the FrequencyResponse (frequency-response branches first, then
    the branches found by the island searches).  A first orbit that does not
    converge gives a response with no branches and ``success=False``.  Raises
    KeyboardInterrupt when a continuation was interrupted (so that a partial
    curve is never stored as finished) and ParameterError for bad input.
    """
    with _TASK_LOCK:
        try:
            model = _model_from_spec(task.model)
            system = apply_overrides(model, task.overrides)
        except GearCasadiError as exc:
            # re-raised as a plain ParameterError: it crosses process boundaries intact
            raise ParameterError(str(exc)) from None
        a = dict(task.analysis)
        opts = ContinuationOptions(**a["options"])
        max_rms = a.get("max_rms")
        capped = {"hit": False}

        def cap(point) -> bool:
            if max_rms is not None and float(np.max(rms_eq14(point.coefficients))) > max_rms:
                capped["hit"] = True
                return True
            return False

        callback = cap if max_rms is not None else None
        bounds = (min(a["start"], a["stop"]), max(a["start"], a["stop"]))
        try:
            fr = frequency_response(
                system, start=a["start"], stop=a["stop"], harmonics=a["harmonics"],
                period_multiple=a["period_multiple"], samples=a.get("samples"), switch=a["switch"],
                max_period_multiple=a["max_period_multiple"], max_harmonics=a["max_harmonics"],
                options=opts, stability=a["stability"], callback=callback)
        except ConvergenceError as exc:
            return FrequencyResponse((), False, f"{task_label(task)}: {exc}")
        branches = list(fr.branches)
        messages = [] if fr.success else [fr.message]
        for sdict in a.get("search") or ():
            search = IslandSearch(**{**sdict, "spread": tuple(sdict["spread"]),
                                     "mesh_frequencies": tuple(sdict["mesh_frequencies"]),
                                     "bounds": None if sdict.get("bounds") is None else tuple(sdict["bounds"])})
            new, notes = search_isolated_branches(
                system, search, bounds=bounds, known=branches,
                harmonics=max(1, a["harmonics"] // a["period_multiple"]),
                options=opts, stability=a["stability"], max_rms=max_rms, callback=callback)
            branches += new
            messages += list(notes)
            messages += [b.message for b in new if not b.success]
        for b in branches:
            # a joined branch's end is the worse of its two: an interrupted half shows here
            if b.end == BranchEnd.INTERRUPTED:
                raise KeyboardInterrupt(f"{task_label(task)}: {b.message}")
        if capped["hit"]:
            # the study's only callback is the max_rms cap: a branch it stopped ended there
            text = f"stopped where the Eq. (14a) r.m.s. exceeded max_rms = {max_rms:g}"
            branches = [replace(b, message=b.message.replace("stopped by callback", text),
                                end=BranchEnd.MAX_RMS if b.end == BranchEnd.CALLBACK else b.end)
                        for b in branches]
        ok = all(b.success for b in branches)
        return FrequencyResponse(tuple(branches), ok, "; ".join(messages) if messages else "all branches completed")


def task_label(task: StudyTask) -> str:
    return f"{task.overrides[-1][0]} = {task.value!r}"


# ---------------------------------------------------------------------------
# Results and storage
# ---------------------------------------------------------------------------

@dataclass(frozen=True, eq=False)  # ValueEquality: the branches' arrays compared with np.array_equal
class StudyResult(ValueEquality):
    """A finished (or partly finished) study.

    ``values[k]`` and ``responses[k]`` belong together (None for a value not
    computed, e.g. after an interruption read back by :func:`load_study`);
    ``elapsed[k]`` is the worker's time in seconds; ``resumed[k]`` says
    whether the curve was read from ``out_dir`` instead of computed.
    """

    parameter: str
    values: tuple[Any, ...]
    responses: tuple[FrequencyResponse | None, ...]
    overrides: Mapping[str, Any]
    analysis: Mapping[str, Any]
    model: Mapping[str, Any]
    elapsed: tuple[float, ...]
    resumed: tuple[bool, ...]
    success: bool
    message: str
    out_dir: str | None = None
    labels: tuple[str, ...] = field(default=())

    def __post_init__(self):
        if not self.labels:
            object.__setattr__(self, "labels", tuple(value_label(self.parameter, v) for v in self.values))

    def __len__(self) -> int:
        return len(self.values)

    @property
    def complete(self) -> bool:
        return all(r is not None for r in self.responses)

    def response(self, value) -> FrequencyResponse | None:
        """The response of one value (compared after JSON normalisation)."""
        key = json.dumps(jsonable(value))
        for v, r in zip(self.values, self.responses):
            if json.dumps(jsonable(v)) == key:
                return r
        raise ParameterError(f"value {value!r} is not one of the study's values {list(self.values)!r}")

    def branches(self, value=None, *, period_multiple: int | None = None) -> tuple[Branch, ...]:
        """Branches of one value (or of all), optionally of one period multiple."""
        pairs = zip(self.values, self.responses) if value is None else [(value, self.response(value))]
        return tuple(b for _, r in pairs if r is not None for b in r.branches
                     if period_multiple is None or b.period_multiple == period_multiple)

    def summary(self) -> dict:
        """JSON-ready: the study, and per value its branches' :meth:`Branch.summary`."""
        return jsonable({
            "parameter": self.parameter, "values": list(self.values), "labels": list(self.labels),
            "overrides": dict(self.overrides), "analysis": dict(self.analysis),
            "model": {k: v for k, v in self.model.items() if k != "document"},
            "success": self.success, "message": self.message, "out_dir": self.out_dir,
            "responses": [None if r is None else {
                "value": v, "label": lab, "success": r.success, "message": r.message, "elapsed_seconds": t,
                "resumed": res, "branches": [b.summary() for b in r.branches]}
                for v, lab, r, t, res in zip(self.values, self.labels, self.responses, self.elapsed, self.resumed)],
        })


def value_label(parameter: str, value, *, tex: bool = True) -> str:
    """Legend text for a value: the paper's symbol and unit where the parameter has one.

    ``tex=False`` gives plain text (for terminals and file names' neighbours).
    """
    def num(x):
        return f"{x:g}" if is_number(x) else str(jsonable(x))

    key = parameter.split(".")[-1]
    symbols = {
        "input_torque": ("$T_1$", "T1", " N m"),
        "output_torque": ("$T_4$", "T4", " N m"),
        "damping_ratio": ("$\\zeta$", "zeta", ""),
        "stiffness_amplitude": ("$\\kappa_2^{(1)} = \\kappa_2^{(2)}$", "kappa2", ""),
        "zeta": ("$\\zeta_{ij}$", "zeta_ij", ""),
        "backlash": ("$b_1 = b_2$", "b1 = b2", ""),
    }
    if key in symbols and (key in ("input_torque", "output_torque") or parameter == key):
        t, plain, unit = symbols[key]
        return f"{t if tex else plain} = {num(value)}{unit}"
    return f"{parameter} = {num(value)}"


def _write_json_atomic(path: Path, data) -> dict:
    """Write ``data`` (made JSON-ready) to ``path`` atomically; returns its size and SHA-256."""
    return atomic_write_json(path, jsonable(data))


def _signature(meta: Mapping[str, Any]) -> dict:
    """What must agree between a stored study and one resumed into the same directory."""
    return json.loads(json.dumps(jsonable({
        "parameter": meta["parameter"], "document": meta["model"]["document"],
        "overrides": meta["overrides"], "analysis": meta["analysis"]})))


def _load_study_file(path: Path) -> tuple[dict | None, str]:
    """``(study.json's contents, "")``, or ``(None, what is wrong)`` when it is damaged.

    Damaged: not valid JSON (e.g. half-written) or without the fields of a study file
    (format, parameter, values, model document, overrides, analysis, a list of finished
    values each with its value and directory).
    """
    try:
        meta = json.loads(path.read_bytes())
    except (OSError, ValueError) as exc:  # ValueError: JSONDecodeError, UnicodeDecodeError
        return None, f"not valid JSON ({type(exc).__name__}: {exc}); it may be half-written"
    try:
        ok = (isinstance(meta, dict) and isinstance(meta["values"], list) and isinstance(meta["done"], list)
              and all(isinstance(r, dict) and "value" in r and "directory" in r for r in meta["done"])
              and isinstance(meta["model"]["document"], dict) and "parameter" in meta
              and "overrides" in meta and "analysis" in meta)
    except (KeyError, TypeError):
        ok = False
    return (meta, "") if ok else (None, "lacks the fields of a study file (values, done, model, analysis)")


def _save_value(out: Path, directory: str, task: StudyTask, response: FrequencyResponse, elapsed: float,
                meta: dict) -> None:
    """Write one finished value: its branches (checksummed, see BranchWriter), then its record in study.json.

    The record holds ``branch_json``, the size and SHA-256 of the value's branch.json, which
    a resume checks; study.json is written last, so a value it lists is complete on disk.
    """
    writer = BranchWriter(out / directory, metadata={
        "study": {"parameter": meta["parameter"], "value": task.value, "overrides": dict(task.overrides)},
        "success": response.success, "message": response.message, "elapsed_seconds": elapsed})
    for branch in response.branches:
        writer.add(branch)
    digest = writer.finish()
    key = json.dumps(jsonable(task.value))
    meta["done"] = [r for r in meta["done"] if json.dumps(r["value"]) != key]
    meta["done"].append({"value": jsonable(task.value), "directory": directory, "success": response.success,
                         "message": response.message, "elapsed_seconds": elapsed,
                         "branches": len(response.branches), "branch_json": digest})
    _write_json_atomic(out / _STUDY_FILE, meta)


def _read_value(out: Path, record: Mapping[str, Any]) -> FrequencyResponse:
    """One finished value read back from ``out``, checked before it is used.

    Takes the study directory and the value's record in study.json.  Checks the directory
    name, branch.json against the record's ``branch_json`` size and SHA-256 (studies written
    since it is stored), that branch.json is complete and lists the record's number of
    branches, and every branch CSV (:func:`gear_casadi.results.load_branch`: size, checksum,
    rows).  Returns the FrequencyResponse.  Raises DamagedFileError naming the file and what
    is wrong.
    """
    directory = record["directory"]
    if not isinstance(directory, str) or not re.fullmatch(r"value_\d{3,}", directory):
        raise DamagedFileError(out / _STUDY_FILE, f"lists the directory {directory!r}; expected value_NNN")
    d = out / directory
    path = d / "branch.json"
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise DamagedFileError(path, "missing (study.json lists the value as finished)") from None
    expected = record.get("branch_json")
    if isinstance(expected, Mapping):
        if len(raw) != expected.get("bytes"):
            raise DamagedFileError(path, f"has {len(raw)} bytes, study.json says {expected.get('bytes')}")
        if digest_of(raw)["sha256"] != expected.get("sha256"):
            raise DamagedFileError(path, "its SHA-256 differs from study.json's (the file was altered)")
    try:
        stored = json.loads(raw)
    except ValueError:
        raise DamagedFileError(path, "not valid JSON; it may be half-written") from None
    records = stored.get("branches") if isinstance(stored, dict) else None
    if not isinstance(records, list):
        raise DamagedFileError(path, "lacks its list of branches")
    if stored.get("complete") is False:
        raise DamagedFileError(path, "was not finished (complete is false)")
    if "branches" in record and len(records) != record["branches"]:
        raise DamagedFileError(path, f"lists {len(records)} branches, study.json says {record['branches']}")
    branches = []
    for r in records:
        name = r.get("file") if isinstance(r, dict) else None
        if not isinstance(name, str) or Path(name).name != name:
            raise DamagedFileError(path, f"a branch record names the file {name!r}; expected branch_K.csv")
        try:
            branches.append(load_branch(d / name, r))
        except DamagedFileError:
            raise
        except (KeyError, TypeError, ValueError) as exc:  # ValueError: GearCasadiError from a bad record
            raise DamagedFileError(path, f"the record of {name} is unusable ({type(exc).__name__}: {exc})") from None
    return FrequencyResponse(tuple(branches), bool(record["success"]), record["message"])


def load_study(out_dir: str | Path) -> StudyResult:
    """Read a study written by :func:`run_study` (finished values only; the others are None).

    Every finished value is checked as a resume checks it (see :func:`_read_value`); a
    damaged one is left out (None) with one line on stderr.  Raises ParameterError when the
    directory holds no study.json, or a damaged or foreign one.
    """
    out = Path(out_dir)
    path = out / _STUDY_FILE
    if not path.is_file():
        raise ParameterError(f"out_dir {str(out)!r} holds no {_STUDY_FILE}; expected a study directory")
    meta, problem = _load_study_file(path)
    if meta is None:
        raise ParameterError(f"{path}: {problem}")
    if meta.get("format") != _FORMAT:
        raise ParameterError(f"{path}: expected a study file of format {_FORMAT!r}, got {meta.get('format')!r}")
    done = {json.dumps(r["value"]): r for r in meta["done"]}
    responses, elapsed = [], []
    for v in meta["values"]:
        rec = done.get(json.dumps(v))
        response = None
        if rec is not None:
            try:
                response = _read_value(out, rec)
            except (DamagedFileError, KeyError, TypeError) as exc:
                report_damage(f"study value {value_label(meta['parameter'], v, tex=False)}: {exc}; left out")
        responses.append(response)
        elapsed.append(float("nan") if response is None else float(rec.get("elapsed_seconds", "nan")))
    missing = sum(r is None for r in responses)
    ok = missing == 0 and all(r.success for r in responses if r is not None)
    return StudyResult(
        parameter=meta["parameter"], values=tuple(meta["values"]), responses=tuple(responses),
        overrides=meta["overrides"], analysis=meta["analysis"], model=meta["model"], elapsed=tuple(elapsed),
        resumed=tuple(r is not None for r in responses), success=ok,
        message=meta.get("message", "") if missing == 0 else f"{missing} of {len(responses)} values not computed",
        out_dir=str(out))


# ---------------------------------------------------------------------------
# Running
# ---------------------------------------------------------------------------

def _model_spec(model) -> tuple[GearTrainModel, dict]:
    if isinstance(model, GearTrainModel):
        m = model
        spec = {"document": copy.deepcopy(dict(m.document)), "source": m.source}
    elif isinstance(model, (str, os.PathLike)):
        m = load_model(model)
        spec = {"path": str(Path(model).resolve())}
    elif isinstance(model, Mapping):
        m = parse_model(model)
        spec = {"document": copy.deepcopy(dict(model)), "source": None}
    else:
        raise ParameterError(f"model must be a model file path, a GearTrainModel or a model document (mapping), "
                             f"got {type(model).__name__}")
    if not m.document:
        raise ParameterError("model has no document to rebuild it from; load it with load_model or parse_model")
    return m, spec


def _check_positive_int(name, v):
    if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
        raise ParameterError(f"{name} must be a positive integer, got {v!r}")
    return int(v)


def _check_frequency(name, v):
    if not is_number(v) or not math.isfinite(float(v)) or float(v) <= 0:
        raise ParameterError(f"{name} must be a positive mesh frequency, got {v!r}")
    return float(v)


def run_study(
    model,
    *,
    parameter: str,
    values: Sequence[Any],
    start: float,
    stop: float,
    period_multiple: int = 1,
    harmonics: int = 12,
    switch: bool = False,
    max_period_multiple: int = 4,
    max_harmonics: int = 48,
    samples: int | None = None,
    overrides: Mapping[str, Any] | None = None,
    options: ContinuationOptions | None = None,
    stability: str | None = "product",
    max_rms: float | None = None,
    search: IslandSearch | Sequence[IslandSearch] | None = None,
    executor: str = "process",
    workers: int = 2,
    dask_address: str | None = None,
    out_dir: str | Path | None = None,
    resume: bool = False,
    progress=None,
) -> StudyResult:
    """Frequency responses for every value of one parameter.

    Parameters
    ----------
    model : model file path, GearTrainModel or model document
    parameter, values : the parameter (see the module docstring) and its values.
    start, stop, period_multiple, harmonics, switch, max_period_multiple,
    max_harmonics, samples, stability : as for
        :func:`gear_casadi.analysis.frequency_response`, the same for every value.
    overrides : fixed changes applied to every value before ``parameter``
        (e.g. ``{"backlash": 1/3}`` for Fig. 23).
    options : ContinuationOptions; default ``ContinuationOptions(max_points=3000)``.
    max_rms : end a branch where the largest Eq. (14a) r.m.s. of any
        coordinate exceeds this (branches of double-sided impacts grow without
        bound towards the linear system's instability boundaries).
    search : IslandSearch (or several): look for branches not connected to
        the frequency response, by integration from many initial states.
    executor : "process" (ProcessPoolExecutor, spawn, ``workers`` processes),
        "serial" (in this process) or "dask" (a ``dask.distributed`` Client on
        ``dask_address``, or a local cluster of ``workers`` single-threaded
        processes).
    out_dir, resume : write every finished value there at once; with
        ``resume=True`` values already stored with the same study settings are
        checked and read back instead of computed, damaged ones recomputed (one
        line on stderr each).  Without ``resume`` a study in ``out_dir`` is
        started afresh (the CLI refuses such a directory instead).
    progress : a meter of :mod:`gear_casadi.progress` (``update(fraction, text)``),
        updated after every finished value (closing it is the caller's).

    Returns
    -------
    StudyResult

    Raises
    ------
    ParameterError
        For an unknown parameter, a bad value or option (the message names it),
        or a resume into a directory holding a different study.
    KeyboardInterrupt
        Propagated after the finished values have been written.
    """
    m, spec = _model_spec(model)
    kind = parameter_kind(m, parameter)
    if isinstance(values, (str, bytes)) or not isinstance(values, (Sequence, np.ndarray)):
        raise ParameterError(f"values must be a sequence of values of {parameter!r}, got {values!r}")
    values = [jsonable(v) for v in values]
    if not values:
        raise ParameterError("values must hold at least one value")
    keys = [json.dumps(v) for v in values]
    if len(set(keys)) != len(keys):
        raise ParameterError(f"values must be distinct, got {values!r}")
    meter = as_meter(progress)
    if overrides is not None and not isinstance(overrides, Mapping):
        raise ParameterError(f"overrides must be a mapping of parameter -> value, got {overrides!r}")
    fixed = dict(overrides or {})
    if parameter in fixed:
        raise ParameterError(f"parameter {parameter!r} is also in overrides; give it only once")
    for k in fixed:
        parameter_kind(m, k)
    start, stop = _check_frequency("start", start), _check_frequency("stop", stop)
    if start == stop:
        raise ParameterError(f"start and stop must differ, got {start!r} and {stop!r}")
    period_multiple = _check_positive_int("period_multiple", period_multiple)
    harmonics = _check_positive_int("harmonics", harmonics)
    max_period_multiple = _check_positive_int("max_period_multiple", max_period_multiple)
    max_harmonics = _check_positive_int("max_harmonics", max_harmonics)
    if samples is not None:
        samples = _check_positive_int("samples", samples)
    if not isinstance(switch, (bool, np.bool_)):
        raise ParameterError(f"switch must be True or False, got {switch!r}")
    if stability not in ("product", "cvodes", None):
        raise ParameterError(f"stability must be 'product', 'cvodes' or None, got {stability!r}")
    if options is None:
        options = ContinuationOptions(max_points=3000)
    if not isinstance(options, ContinuationOptions):
        raise ParameterError(f"options must be a ContinuationOptions, got {type(options).__name__}")
    if max_rms is not None and not (is_number(max_rms) and math.isfinite(max_rms) and max_rms > 0):
        raise ParameterError(f"max_rms must be a positive number or None, got {max_rms!r}")
    searches = () if search is None else ((search,) if isinstance(search, IslandSearch) else tuple(search))
    for s in searches:
        if not isinstance(s, IslandSearch):
            raise ParameterError(f"search must be an IslandSearch or a sequence of them, got {s!r}")
        lo, hi = s.bounds or (min(start, stop), max(start, stop))
        bad = [x for x in s.mesh_frequencies if not lo <= x <= hi]
        if bad:
            raise ParameterError(f"search mesh_frequencies {bad} lie outside the search range [{lo:g}, {hi:g}]")
        s.state_spread(m.n_dof)  # a spread of the wrong length fails here, not in a worker
    if executor not in EXECUTORS:
        raise ParameterError(f"executor must be one of {', '.join(map(repr, EXECUTORS))}, got {executor!r}")
    workers = _check_positive_int("workers", workers)
    if dask_address is not None and executor != "dask":
        raise ParameterError(f"dask_address is only used with executor='dask', got executor={executor!r}")
    if resume and out_dir is None:
        raise ParameterError("resume=True needs out_dir (the directory of the study to resume)")

    analysis = {
        "start": start, "stop": stop, "period_multiple": period_multiple, "harmonics": harmonics,
        "samples": samples, "switch": bool(switch), "max_period_multiple": max_period_multiple,
        "max_harmonics": max_harmonics, "stability": stability, "max_rms": max_rms,
        "options": asdict(options), "search": [s.as_dict() for s in searches],
    }
    fixed_plain = {k: jsonable(v) for k, v in fixed.items()}
    tasks = []
    for k, v in enumerate(values):
        pairs = tuple(fixed_plain.items()) + ((parameter, v),)
        # validate every value here, where errors are plain to report
        if kind == "convenience":
            check_value(kind, parameter, v)
        apply_overrides(m, pairs)
        tasks.append(StudyTask(index=k, value=v, model=spec, overrides=pairs, analysis=analysis))

    meta = {
        "format": _FORMAT, "parameter": parameter, "values": values,
        "model": {"name": m.name, "form": m.form, "source": m.source, "document": jsonable(dict(m.document))},
        "overrides": fixed_plain, "analysis": analysis, "versions": versions(), "done": [],
    }
    out = Path(out_dir) if out_dir is not None else None
    stored: dict[str, dict] = {}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        path = out / _STUDY_FILE
        if resume and os.path.lexists(path):
            old, problem = _load_study_file(path)
            if old is None:
                # without the settings the stored values cannot be told to belong to this study
                report_damage(f"{path}: {problem}; its values cannot be checked against the settings, so the "
                              "study starts afresh (every value is recomputed)")
            else:
                if old.get("format") != _FORMAT:
                    raise ParameterError(f"{path}: expected a study file of format {_FORMAT!r}, "
                                         f"got {old.get('format')!r}")
                a, b = _signature(old), _signature(meta)
                diff = [k for k in a if a[k] != b[k]]
                if diff:
                    raise ParameterError(f"out_dir {str(out)!r} holds a study with different {', '.join(diff)}; "
                                         "resume needs the same settings (or use another out_dir, or resume=False)")
                stored = {json.dumps(r["value"]): r for r in old["done"]}
                meta["done"] = [r for r in old["done"]]

    responses: list[FrequencyResponse | None] = [None] * len(tasks)
    elapsed = [float("nan")] * len(tasks)
    resumed = [False] * len(tasks)
    pending = []
    directories = {}
    for t, key in zip(tasks, keys):
        rec = stored.get(key)
        if rec is not None:
            try:
                responses[t.index] = _read_value(out, rec)
            except (DamagedFileError, KeyError, TypeError) as exc:
                # checked before use: a truncated CSV must not come back as a short finished branch
                report_damage(f"study value {value_label(parameter, t.value, tex=False)}: {exc}; recomputing it")
                meta["done"] = [r for r in meta["done"] if r is not rec]
                if isinstance(rec.get("directory"), str) and re.fullmatch(r"value_\d{3,}", rec["directory"]):
                    directories[t.index] = rec["directory"]  # rewritten in place
            else:
                elapsed[t.index] = float(rec.get("elapsed_seconds", "nan"))
                resumed[t.index] = True
                continue
        pending.append(t)
    if out is not None:
        # written once the stored values are checked: it never lists a damaged one as finished
        _write_json_atomic(out / _STUDY_FILE, meta)
        remove_leftovers(out, lambda name: name == _STUDY_FILE)
    used = {r["directory"] for r in meta["done"]} | set(directories.values())
    n = 0
    for t in pending:
        if t.index in directories:
            continue
        while f"value_{n:03d}" in used:
            n += 1
        directories[t.index] = f"value_{n:03d}"
        used.add(directories[t.index])

    total = len(tasks)
    count = {"done": total - len(pending)}

    def finished(task: StudyTask, response: FrequencyResponse, seconds: float) -> None:
        responses[task.index] = response
        elapsed[task.index] = seconds
        if out is not None:
            # the value's files and the study.json that lists them are written as one:
            # a Ctrl-C between them would leave a finished value that resume recomputes
            with deferred():
                _save_value(out, directories[task.index], task, response, seconds, meta)
        count["done"] += 1
        meter.update(count["done"] / total, f"{value_label(parameter, task.value, tex=False)}: "
                                            f"{len(response.branches)} branches")

    if count["done"]:
        meter.update(count["done"] / total, f"{count['done']} values read back from {out}")
    if pending:
        _RUNNERS[executor](pending, finished, workers=workers, dask_address=dask_address)

    failed = [f"{value_label(parameter, t.value, tex=False)}: {responses[t.index].message}"
              for t in tasks if not responses[t.index].success]
    ok = not failed
    message = "all values completed" if ok else "; ".join(failed)
    if out is not None:
        meta["success"], meta["message"] = ok, message
        _write_json_atomic(out / _STUDY_FILE, meta)
    return StudyResult(
        parameter=parameter, values=tuple(values), responses=tuple(responses), overrides=fixed_plain,
        analysis=analysis, model={k: v for k, v in meta["model"].items()}, elapsed=tuple(elapsed),
        resumed=tuple(resumed), success=ok, message=message, out_dir=None if out is None else str(out))


def _timed(task: StudyTask) -> tuple[FrequencyResponse, float]:
    t0 = time.perf_counter()
    r = run_task(task)
    return r, time.perf_counter() - t0


def _run_serial(tasks, finished, *, workers, dask_address):
    for t in tasks:
        r, s = _timed(t)
        finished(t, r, s)


def _run_processes(tasks, finished, *, workers, dask_address):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    from concurrent.futures.process import BrokenProcessPool

    pool = ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=mp.get_context("spawn"))
    try:
        futures = {pool.submit(_timed, t): t for t in tasks}
        for fut in as_completed(futures):
            r, s = fut.result()
            finished(futures[fut], r, s)
    except BrokenProcessPool as exc:
        pool.shutdown(wait=False, cancel_futures=True)
        raise RuntimeError("a study worker process exited abruptly: it crashed, or the script that started "
                           "the study lacks the `if __name__ == \"__main__\":` guard that spawned workers "
                           "need (they import the script)") from exc
    except BaseException:
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_dask(tasks, finished, *, workers, dask_address):
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ParameterError('executor="dask" needs dask.distributed, which is not installed; install it with '
                             'pip install "dask[distributed]" or use executor="process"') from None
    owned = []
    if dask_address:
        client = Client(dask_address)
        owned.append(client)
    else:
        # one thread per worker process: CasADi integrators are not thread safe
        cluster = LocalCluster(n_workers=min(workers, len(tasks)), threads_per_worker=1, processes=True,
                               dashboard_address=None, host="127.0.0.1")  # this machine only
        client = Client(cluster)
        owned += [client, cluster]
    futures = []
    try:
        futures = [client.submit(_timed, t, pure=False, key=f"gear-casadi-study-{os.getpid()}-{t.index}-{time.time_ns()}")
                   for t in tasks]
        by_key = {f.key: t for f, t in zip(futures, tasks)}
        for fut in as_completed(futures):
            r, s = fut.result()
            finished(by_key[fut.key], r, s)
    except BaseException:
        for f in futures:
            f.cancel()
        raise
    finally:
        for obj in owned:
            obj.close()


_RUNNERS = {"serial": _run_serial, "process": _run_processes, "dask": _run_dask}
