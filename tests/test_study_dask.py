"""Studies on a dask.distributed cluster, for real: a LocalCluster of two worker processes, and a
scheduler started here and reached by its address (what a user's cluster looks like)."""

from __future__ import annotations

import os

import pytest

from gear_casadi.studies.study import run_study

from test_study import MODEL, SMALL, assert_same_responses

if os.environ.get("CI"):
    # CI installs the dask extra (README set-up command): there the test must run, not skip.
    import dask.distributed  # noqa: F401
else:
    pytest.importorskip("dask.distributed")


@pytest.fixture(scope="module")
def serial():
    return run_study(MODEL, executor="serial", **SMALL)


def test_local_cluster_with_two_workers(serial):
    res = run_study(MODEL, executor="dask", workers=2, **SMALL)
    assert res.success and res.complete
    assert_same_responses(serial, res)


def test_connects_to_a_scheduler_by_address(serial):
    from dask.distributed import LocalCluster

    # A scheduler and two single-threaded workers of its own, as a user's cluster would be;
    # the study only gets the address.
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      host="127.0.0.1") as cluster:
        res = run_study(MODEL, executor="dask", dask_address=cluster.scheduler_address, **SMALL)
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    assert res.success and res.complete
    assert_same_responses(serial, res)
