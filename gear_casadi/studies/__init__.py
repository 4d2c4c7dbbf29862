"""Parameter studies: families of frequency-response curves over a model parameter.

* :mod:`~gear_casadi.studies.study` -- ``run_study``, ``StudyResult``, ``load_study``, ``value_label``;
* :mod:`~gear_casadi.studies.islands` -- ``IslandSearch``, ``search_isolated_branches``;
* :mod:`~gear_casadi.studies.task` -- ``StudyTask``, ``run_task``, ``task_label`` (one value, plain data);
* :mod:`~gear_casadi.studies.store` -- study.json and the value directories;
* :mod:`~gear_casadi.studies.executors` -- ``EXECUTORS``: serial, process-pool and dask runners.

The names are imported on first use (as at the package root), so importing a module of the
package does not import all of them.
"""

from __future__ import annotations

import importlib

#: public name -> the module of this package that defines it
_EXPORTS = {
    "EXECUTORS": "executors",
    "IslandSearch": "islands", "search_isolated_branches": "islands",
    "StudyResult": "study", "load_study": "study", "run_study": "study", "value_label": "study",
    "StudyTask": "task", "run_task": "task", "task_label": "task",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
