"""Parameter studies: families of frequency-response curves over a model parameter.

* :mod:`~gear_casadi.studies.study` -- ``run_study``, ``StudyResult``, ``load_study``, ``value_label``;
* :mod:`~gear_casadi.studies.islands` -- ``IslandSearch``, ``search_isolated_branches``;
* :mod:`~gear_casadi.studies.task` -- ``StudyTask``, ``run_task``, ``task_label`` (one value, plain data);
* :mod:`~gear_casadi.studies.store` -- study.json and the value directories;
* :mod:`~gear_casadi.studies.executors` -- ``EXECUTORS``: serial, process-pool and dask runners.
"""
