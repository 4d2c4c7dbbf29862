"""Parameter studies: families of frequency-response curves (the paper's Figs. 22-24).

A study varies one model parameter over a list of values; for each value it
traces the harmonic-balance frequency response of
:func:`gear_casadi.periodic.analysis.frequency_response` (optionally with branch
switching at period-doublings) and, on request, looks for branches that are
not connected to it -- islands such as the 3T "boomerang" of Fig. 23 or the
closed 2T loop of Fig. 24 -- by numerical integration from many initial states
(:func:`gear_casadi.ni.coexistence.coexisting_motions`) followed by continuation
through every new orbit found (:mod:`gear_casadi.studies.islands`).

Parameters
----------
``parameter`` (and every key of the fixed ``overrides``) is a model-file field, a
dimensionless coefficient of Eq. (5), ``"damping_ratio"`` or ``"stiffness_amplitude"``,
applied by :func:`gear_casadi.model.overrides.apply_overrides` (whose docstring lists them).

Execution
---------
Every value is an independent :class:`~gear_casadi.studies.task.StudyTask` -- plain data (the model file
path or document, the overrides, the analysis options) that a worker turns
into a model, a system and a :class:`~gear_casadi.periodic.analysis.FrequencyResponse`
with :func:`~gear_casadi.studies.task.run_task`.  Tasks run in a ``concurrent.futures``
ProcessPoolExecutor (``spawn``; CasADi integrators must not run in several
threads of one process), serially in this process, or on a
``dask.distributed`` cluster (imported only when asked for; :mod:`gear_casadi.studies.executors`).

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
a study back.  Nothing is pickled to disk (:mod:`gear_casadi.studies.store`).
"""


from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .._equality import ValueEquality
from ..errors import ParameterError
from ..interrupt import deferred
from ..limits import resolve_harmonics
from ..model.modelfile import GearTrainModel, load_model, parse_model
from ..model.overrides import apply_overrides, check_value, is_number, parameter_kind
from ..periodic.analysis import FrequencyResponse
from ..periodic.certify import CertifyOptions
from ..periodic.continuation import ContinuationOptions
from ..periodic.keywords import refuse_unknown, take_certify, take_harmonic_balance, take_renamed
from ..periodic.options import StabilityOptions
from ..progress import as_meter
from ..results import Branch
from ..storage import DamagedFileError, jsonable, remove_leftovers, report_damage, versions
from .executors import EXECUTORS, RUNNERS
from .islands import IslandSearch
from .store import (FORMAT, STUDY_FILE, analysis_record, is_value_directory, open_study, read_study_file,
                    read_value, save_value, write_study_file)
from .task import StudyTask
from ..deprecation import moved_names

__all__ = ["StudyResult", "load_study", "run_study", "value_label"]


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


def load_study(out_dir: str | Path) -> StudyResult:
    """Read a study written by :func:`run_study` (finished values only; the others are None).

    Every finished value is checked as a resume checks it (see :func:`~gear_casadi.studies.store.read_value`); a
    damaged one is left out (None) with one line on stderr.  Raises ParameterError when the
    directory holds no study.json, or a damaged or foreign one.
    """
    out = Path(out_dir)
    path = out / STUDY_FILE
    if not path.is_file():
        raise ParameterError(f"out_dir {str(out)!r} holds no {STUDY_FILE}; expected a study directory")
    meta, problem = read_study_file(path)
    if meta is None:
        raise ParameterError(f"{path}: {problem}")
    if meta.get("format") != FORMAT:
        raise ParameterError(f"{path}: expected a study file of format {FORMAT!r}, got {meta.get('format')!r}")
    done = {json.dumps(r["value"]): r for r in meta["done"]}
    responses, elapsed = [], []
    for v in meta["values"]:
        rec = done.get(json.dumps(v))
        response = None
        if rec is not None:
            try:
                response = read_value(out, rec)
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
    harmonics: int | str | None = None,
    switch: bool = False,
    max_period_multiple: int = 4,
    harmonic_balance=None,
    continuation: ContinuationOptions | None = None,
    stability: StabilityOptions | str | None = "product",
    certify: CertifyOptions | None = None,
    overrides: Mapping[str, Any] | None = None,
    max_rms: float | None = None,
    search: IslandSearch | Sequence[IslandSearch] | None = None,
    executor: str = "process",
    workers: int = 2,
    dask_address: str | None = None,
    out_dir: str | Path | None = None,
    resume: bool = False,
    progress=None,
    **deprecated,
) -> StudyResult:
    """Frequency responses for every value of one parameter.

    Parameters
    ----------
    model : model file path, GearTrainModel or model document
    parameter, values : the parameter (see the module docstring) and its values.
    start, stop, period_multiple, harmonics, switch, max_period_multiple,
    harmonic_balance, stability, certify : as for
        :func:`gear_casadi.periodic.analysis.frequency_response`, the same for every value and
        passed on whole; ``harmonics`` None (the default) is the model's default count (12 on
        a train whose excitation repeats every mesh period), resolved once on the base model.
    continuation : ContinuationOptions; default ``ContinuationOptions(max_points=3000)``.
    overrides : fixed changes applied to every value before ``parameter``
        (e.g. ``{"backlash": 1/3}`` for Fig. 23).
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

    The keywords of earlier releases ``options``, ``samples`` and ``max_harmonics`` keep working
    for one release with a DeprecationWarning.
    """
    where = "run_study"
    hb = take_harmonic_balance(where, harmonic_balance, harmonics, deprecated)
    options = take_renamed(where, deprecated, "options", "continuation", continuation)
    certify = take_certify(where, certify, deprecated)
    refuse_unknown(where, deprecated)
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
    max_period_multiple = _check_positive_int("max_period_multiple", max_period_multiple)
    if hb.harmonics is None:
        # the default count, once for the study (its record holds the number)
        hb = replace(hb, harmonics=resolve_harmonics(m.system(), None, period_multiple)[0])
    if not isinstance(switch, (bool, np.bool_)):
        raise ParameterError(f"switch must be True or False, got {switch!r}")
    stab = stability if isinstance(stability, StabilityOptions) else None
    if stab is None and stability not in ("product", "cvodes", None):
        raise ParameterError(f"stability must be 'product', 'cvodes' or None, got {stability!r}")
    stab = stab or StabilityOptions(method=stability)
    if callable(stab.method):
        raise ParameterError("stability must be 'product', 'cvodes' or None in a study (a callable does not "
                             "cross to the worker processes)")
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

    problem = {"start": start, "stop": stop, "period_multiple": period_multiple, "switch": bool(switch),
               "max_period_multiple": max_period_multiple, "max_rms": max_rms,
               "search": [s.as_dict() for s in searches]}
    analysis = analysis_record(problem, hb, options, stab, certify)
    fixed_plain = {k: jsonable(v) for k, v in fixed.items()}
    tasks = []
    for k, v in enumerate(values):
        pairs = tuple(fixed_plain.items()) + ((parameter, v),)
        # validate every value here, where errors are plain to report
        if kind == "convenience":
            check_value(kind, parameter, v)
        apply_overrides(m, pairs)
        tasks.append(StudyTask(index=k, value=v, model=spec, overrides=pairs, analysis=problem, harmonic_balance=hb,
                               continuation=options, stability=stab, certify=certify))

    meta = {
        "format": FORMAT, "parameter": parameter, "values": values,
        "model": {"name": m.name, "form": m.form, "source": m.source, "document": jsonable(dict(m.document))},
        "overrides": fixed_plain, "analysis": analysis, "versions": versions(), "done": [],
    }
    out = Path(out_dir) if out_dir is not None else None
    stored = open_study(out, meta, resume=resume) if out is not None else {}

    responses: list[FrequencyResponse | None] = [None] * len(tasks)
    elapsed = [float("nan")] * len(tasks)
    resumed = [False] * len(tasks)
    pending = []
    directories = {}
    for t, key in zip(tasks, keys):
        rec = stored.get(key)
        if rec is not None:
            try:
                responses[t.index] = read_value(out, rec)
            except (DamagedFileError, KeyError, TypeError) as exc:
                # checked before use: a truncated CSV must not come back as a short finished branch
                report_damage(f"study value {value_label(parameter, t.value, tex=False)}: {exc}; recomputing it")
                meta["done"] = [r for r in meta["done"] if r is not rec]
                if is_value_directory(rec.get("directory")):
                    directories[t.index] = rec["directory"]  # rewritten in place
            else:
                elapsed[t.index] = float(rec.get("elapsed_seconds", "nan"))
                resumed[t.index] = True
                continue
        pending.append(t)
    if out is not None:
        # written once the stored values are checked: it never lists a damaged one as finished
        write_study_file(out, meta)
        remove_leftovers(out, lambda name: name == STUDY_FILE)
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
                save_value(out, directories[task.index], task, response, seconds, meta)
        count["done"] += 1
        meter.update(count["done"] / total, f"{value_label(parameter, task.value, tex=False)}: "
                                            f"{len(response.branches)} branches")

    if count["done"]:
        meter.update(count["done"] / total, f"{count['done']} values read back from {out}")
    if pending:
        RUNNERS[executor](pending, finished, workers=workers, dask_address=dask_address)

    failed = [f"{value_label(parameter, t.value, tex=False)}: {responses[t.index].message}"
              for t in tasks if not responses[t.index].success]
    ok = not failed
    message = "all values completed" if ok else "; ".join(failed)
    if out is not None:
        meta["success"], meta["message"] = ok, message
        write_study_file(out, meta)
    return StudyResult(
        parameter=parameter, values=tuple(values), responses=tuple(responses), overrides=fixed_plain,
        analysis=analysis, model={k: v for k, v in meta["model"].items()}, elapsed=tuple(elapsed),
        resumed=tuple(resumed), success=ok, message=message, out_dir=None if out is None else str(out))


# names of the releases before this module was split, served from their new homes for one release
__getattr__ = moved_names("gear_casadi.studies.study", {
    "apply_overrides": "gear_casadi.model.overrides",
    "CONVENIENCE_PARAMETERS": "gear_casadi.model.overrides",
    "DIMENSIONLESS_PARAMETERS": "gear_casadi.model.overrides",
    "StudyTask": "gear_casadi.studies.task",
    "run_task": "gear_casadi.studies.task",
    "search_isolated_branches": "gear_casadi.studies.islands",
})
