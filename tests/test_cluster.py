"""Scale-out: the same study split into chunks, locally and on a Dask LocalCluster, gives
the same numbers as one batch (every run has its own seeded streams)."""

import numpy as np
import pytest

from kiseki.simulation.study import run_study

ARGS = {"runs": 5, "rates_hz": [1.0], "site_counts": [2], "estimators": ("ekf", "smoother")}


def _same(a, b):
    for ca, cb in zip(a.configurations, b.configurations, strict=True):
        assert ca.runs == cb.runs
        for name in ca.estimators:
            ea, eb = ca.estimators[name], cb.estimators[name]
            np.testing.assert_allclose(ea.x, eb.x, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(ea.nees, eb.nees, rtol=1e-9)
            np.testing.assert_allclose(ea.rms_position_m, eb.rms_position_m, rtol=1e-10)
        np.testing.assert_allclose(ca.bound.trace_filter, cb.bound.trace_filter, rtol=1e-10)


@pytest.fixture(scope="module")
def whole(hayabusa):
    return run_study(hayabusa, **ARGS)


def test_local_chunks_equal_one_batch(hayabusa, whole):
    _same(whole, run_study(hayabusa, chunk_runs=2, **ARGS))


def test_dask_local_cluster_equals_one_batch(hayabusa, whole):
    import distributed

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        result = run_study(hayabusa, chunk_runs=2, scheduler=cluster.scheduler_address,
                           **ARGS)
    _same(whole, result)
