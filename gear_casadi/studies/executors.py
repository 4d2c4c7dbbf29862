"""Where the values of a study run: serially, in a process pool, or on a dask cluster.

Each runner takes the pending :class:`~gear_casadi.studies.task.StudyTask` objects and calls
``finished(task, response, seconds)`` in this process as each one is done (in any order).
CasADi integrators must not run in several threads of one process: processes are spawned,
and a dask cluster started here has one thread per worker.
"""

from __future__ import annotations

import os
import time

from ..errors import ParameterError
from ..periodic.analysis import FrequencyResponse
from .task import StudyTask, run_task

__all__ = ["EXECUTORS", "RUNNERS", "run_dask", "run_processes", "run_serial"]


def _timed(task: StudyTask) -> tuple[FrequencyResponse, float]:
    """``(run_task(task), seconds)`` (what a worker sends back)."""
    t0 = time.perf_counter()
    r = run_task(task)
    return r, time.perf_counter() - t0


def run_serial(tasks, finished, *, workers, dask_address):
    """Every task in this process, one after the other."""
    for t in tasks:
        r, s = _timed(t)
        finished(t, r, s)


def run_processes(tasks, finished, *, workers, dask_address):
    """The tasks in a ProcessPoolExecutor of ``workers`` spawned processes."""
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


def run_dask(tasks, finished, *, workers, dask_address):
    """The tasks on a dask.distributed cluster (``dask_address``, or a local one of ``workers`` processes)."""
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


#: The executor names of :func:`~gear_casadi.studies.run_study` and their runners.
RUNNERS = {"process": run_processes, "serial": run_serial, "dask": run_dask}
#: The names of the executors.
EXECUTORS = tuple(RUNNERS)
