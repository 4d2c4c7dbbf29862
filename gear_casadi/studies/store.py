"""The store of a study: ``study.json`` and one checksummed branch directory per finished value.

``study.json`` holds the study's settings (parameter, values, model document, overrides, the
``analysis`` record) and the list of finished values, each with the size and SHA-256 of its
``value_NNN/branch.json`` (written by :class:`gear_casadi.results.store.BranchWriter`).  It is
written last, atomically, so a value it lists is complete on disk; every read goes through
:func:`gear_casadi.storage.read_manifest` and :func:`gear_casadi.results.load_branches`.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import asdict
from pathlib import Path
from typing import Any, Mapping

from ..periodic.analysis import FrequencyResponse
from ..results import load_branches
from ..results.store import BranchWriter
from ..errors import ParameterError
from ..storage import DamagedFileError, atomic_write_json, jsonable, read_manifest, report_damage
from .task import StudyTask

__all__ = ["FORMAT", "STUDY_FILE", "analysis_record", "is_value_directory", "open_study", "read_study_file",
           "read_value", "save_value", "signature", "write_study_file"]

#: The name of a study's manifest in its directory.
STUDY_FILE = "study.json"
#: The ``format`` of study.json.
FORMAT = "gear_casadi.study/1"

_DIRECTORY = re.compile(r"value_\d{3,}")


def is_value_directory(name) -> bool:
    """Whether ``name`` is a value directory's name (``value_NNN``)."""
    return isinstance(name, str) and bool(_DIRECTORY.fullmatch(name))


def analysis_record(problem: Mapping[str, Any], harmonic_balance, continuation, stability, certify) -> dict:
    """The ``analysis`` record of study.json: the problem and the options of its frequency responses.

    The keys of earlier releases (start, stop, period_multiple, harmonics, samples, switch,
    max_period_multiple, max_harmonics, stability, max_rms, options, search) are always
    written; ``target_distance`` with ``harmonics="auto"``, and ``compiled``, ``start_on`` and
    ``certify`` where they differ from their defaults, so that a study stored before them
    resumes under the same settings.
    """
    hb = harmonic_balance
    record = {
        "start": problem["start"], "stop": problem["stop"], "period_multiple": problem["period_multiple"],
        "harmonics": hb.harmonics, "samples": hb.samples, "switch": problem["switch"],
        "max_period_multiple": problem["max_period_multiple"], "max_harmonics": hb.max_harmonics,
        "stability": stability.method, "max_rms": problem["max_rms"], "options": asdict(continuation),
        "search": list(problem["search"]),
    }
    if hb.auto:
        record["target_distance"] = hb.target_distance
    if hb.compiled != "auto":
        record["compiled"] = hb.compiled
    if hb.start_on != "auto":
        record["start_on"] = jsonable(hb.start_on)
    if certify is not None:
        record["certify"] = asdict(certify)
    return record


def write_study_file(out: Path, meta) -> dict:
    """Write study.json (made JSON-ready) atomically; returns its size and SHA-256."""
    return atomic_write_json(out / STUDY_FILE, jsonable(meta))


def signature(meta: Mapping[str, Any]) -> dict:
    """What must agree between a stored study and one resumed into the same directory."""
    return json.loads(json.dumps(jsonable({
        "parameter": meta["parameter"], "document": meta["model"]["document"],
        "overrides": meta["overrides"], "analysis": meta["analysis"]})))


def read_study_file(path: Path) -> tuple[dict | None, str]:
    """``(study.json's contents, "")``, or ``(None, what is wrong)`` when it is damaged.

    Damaged: not valid JSON (e.g. half-written) or without the fields of a study file
    (format, parameter, values, model document, overrides, analysis, a list of finished
    values each with its value and directory).
    """
    try:
        meta = read_manifest(path, what="study file run_study writes")
    except DamagedFileError as exc:
        return None, exc.reason
    try:
        ok = (isinstance(meta["values"], list) and isinstance(meta["done"], list)
              and all(isinstance(r, dict) and "value" in r and "directory" in r for r in meta["done"])
              and isinstance(meta["model"]["document"], dict) and "parameter" in meta
              and "overrides" in meta and "analysis" in meta)
    except (KeyError, TypeError):
        ok = False
    return (meta, "") if ok else (None, "lacks the fields of a study file (values, done, model, analysis)")


def open_study(out: Path, meta: dict, *, resume: bool) -> dict[str, dict]:
    """Make the study directory; with ``resume``, the records of the values stored there, by JSON value.

    The stored study must be of this format and have the settings of ``meta`` (its
    :func:`signature`), else ParameterError naming what differs; its finished values are
    copied into ``meta["done"]``.  A damaged study.json makes the study start afresh (one line on
    stderr): without its settings the stored values cannot be told to belong to this study.
    """
    out.mkdir(parents=True, exist_ok=True)
    path = out / STUDY_FILE
    if not (resume and os.path.lexists(path)):
        return {}
    old, problem = read_study_file(path)
    if old is None:
        report_damage(f"{path}: {problem}; its values cannot be checked against the settings, so the "
                      "study starts afresh (every value is recomputed)")
        return {}
    if old.get("format") != FORMAT:
        raise ParameterError(f"{path}: expected a study file of format {FORMAT!r}, got {old.get('format')!r}")
    a, b = signature(old), signature(meta)
    diff = [k for k in a if a[k] != b[k]]
    if diff:
        raise ParameterError(f"out_dir {str(out)!r} holds a study with different {', '.join(diff)}; "
                             "resume needs the same settings (or use another out_dir, or resume=False)")
    meta["done"] = [r for r in old["done"]]
    return {json.dumps(r["value"]): r for r in old["done"]}


def save_value(out: Path, directory: str, task: StudyTask, response: FrequencyResponse, elapsed: float,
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
    write_study_file(out, meta)


def read_value(out: Path, record: Mapping[str, Any]) -> FrequencyResponse:
    """One finished value read back from ``out``, checked before it is used.

    Takes the study directory and the value's record in study.json.  Checks the directory
    name, branch.json against the record's ``branch_json`` size and SHA-256 (studies written
    since it is stored), that branch.json is complete and lists the record's number of
    branches, and every branch CSV (:func:`gear_casadi.results.load_branches`: size, checksum,
    rows).  Returns the FrequencyResponse.  Raises DamagedFileError naming the file and what
    is wrong.
    """
    directory = record["directory"]
    if not is_value_directory(directory):
        raise DamagedFileError(out / STUDY_FILE, f"lists the directory {directory!r}; expected value_NNN")
    expected = record.get("branch_json")
    branches = load_branches(out / directory, expected=expected if isinstance(expected, Mapping) else None)
    if "branches" in record and len(branches) != record["branches"]:
        raise DamagedFileError(out / directory / "branch.json",
                               f"lists {len(branches)} branches, study.json says {record['branches']}")
    return FrequencyResponse(tuple(branches), bool(record["success"]), record["message"])
