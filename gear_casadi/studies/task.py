"""One value of a study as plain data, and the worker function that runs it.

A :class:`StudyTask` holds what a worker process needs to rebuild everything: the model
file (path or document), the ordered overrides, the problem (range, period multiple,
switching, the r.m.s. cap, the island searches) and the option objects of the frequency
response, whole.  :func:`run_task` turns it into a
:class:`~gear_casadi.periodic.analysis.FrequencyResponse`.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np

from ..errors import ConvergenceError, GearCasadiError, ParameterError
from ..fourier import rms_eq14
from ..model.modelfile import GearTrainModel, load_model, parse_model
from ..model.overrides import apply_overrides
from ..periodic.analysis import FrequencyResponse, frequency_response
from ..periodic.certify import CertifyOptions
from ..periodic.continuation import ContinuationOptions
from ..periodic.options import HarmonicBalanceOptions, StabilityOptions
from ..periodic.segments import AUTO_START
from ..results import BranchEnd
from .islands import IslandSearch, search_isolated_branches

__all__ = ["StudyTask", "run_task", "task_label"]

# CasADi integrators are not thread safe: a worker that runs tasks in several
# threads (a dask worker with --nthreads > 1) must still run them one at a time.
_TASK_LOCK = threading.Lock()


@dataclass(frozen=True)
class StudyTask:
    """One value of a study, as plain data a worker process can rebuild everything from.

    ``model`` is ``{"path": file}`` or ``{"document": parsed TOML, "source": name}``;
    ``overrides`` the ordered (parameter, value) pairs of :func:`apply_overrides`;
    ``analysis`` the problem: ``start``, ``stop``, ``period_multiple``, ``switch``,
    ``max_period_multiple``, ``max_rms`` and ``search`` (a list of IslandSearch dicts);
    ``harmonic_balance``, ``continuation``, ``stability`` and ``certify`` the options of the
    frequency response, passed on whole.
    """

    index: int
    value: Any
    model: Mapping[str, Any]
    overrides: tuple[tuple[str, Any], ...]
    analysis: Mapping[str, Any]
    harmonic_balance: HarmonicBalanceOptions = field(default_factory=HarmonicBalanceOptions)
    continuation: ContinuationOptions = field(default_factory=ContinuationOptions)
    stability: StabilityOptions = field(default_factory=StabilityOptions)
    certify: CertifyOptions | None = None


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
        hb, opts = task.harmonic_balance, task.continuation
        max_rms = a.get("max_rms")
        capped = {"hit": False}

        def cap(point) -> bool:
            if max_rms is not None and float(np.max(rms_eq14(point.coefficients))) > max_rms:
                capped["hit"] = True
                return True
            return False

        callback = cap if max_rms is not None else None
        lo, hi = min(a["start"], a["stop"]), max(a["start"], a["stop"])
        try:
            fr = frequency_response(
                system, start=a["start"], stop=a["stop"], period_multiple=a["period_multiple"], switch=a["switch"],
                max_period_multiple=a["max_period_multiple"], harmonic_balance=hb, continuation=opts,
                stability=task.stability, certify=task.certify, callback=callback)
        except ConvergenceError as exc:
            return FrequencyResponse((), False, f"{task_label(task)}: {exc}")
        branches = list(fr.branches)
        messages = [] if fr.success else [fr.message]
        # the 1T series length an island search scales its own from ("auto": the first R it tries)
        R = AUTO_START if hb.auto else hb.harmonics
        for sdict in a.get("search") or ():
            search = IslandSearch(**{**sdict, "spread": tuple(sdict["spread"]),
                                     "mesh_frequencies": tuple(sdict["mesh_frequencies"]),
                                     "bounds": None if sdict.get("bounds") is None else tuple(sdict["bounds"])})
            new, notes = search_isolated_branches(
                system, search, start=lo, stop=hi, known=branches,
                harmonics=max(1, R // a["period_multiple"]),
                continuation=opts, stability=task.stability, max_rms=max_rms, callback=callback)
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
    """``parameter = value`` of the task (the last override is the study's parameter)."""
    return f"{task.overrides[-1][0]} = {task.value!r}"
