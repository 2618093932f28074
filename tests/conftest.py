"""Fixtures shared by the test modules."""

import pytest


@pytest.fixture(scope="module")
def client(request):
    """One Dask LocalCluster of 2 single-threaded worker processes per requesting module.

    The workers do not have tests/ on their path, so the requesting module and the
    synthetic runs it may make in a worker (:mod:`plant_runs`) are pickled by value."""
    distributed = pytest.importorskip("distributed", reason="the Dask backend needs distributed: pip install 'delaycomp[dask]'")
    import cloudpickle

    import plant_runs

    by_value = (request.module, plant_runs)
    for m in by_value:
        cloudpickle.register_pickle_by_value(m)
    cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                       silence_logs=40)
    c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()
    for m in by_value:
        cloudpickle.unregister_pickle_by_value(m)
