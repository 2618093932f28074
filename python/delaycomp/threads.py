"""Thread pools of the linear-algebra libraries: run them single-threaded.

numpy and scipy each bundle their own OpenBLAS (``libscipy_openblas`` of numpy and a
second copy in scipy's wheel), each with its own thread pool. The dense solves of the
evaluation are small (a few dozen columns), where a BLAS worker thread only spins: with
both pools limited the Table-5.6-sized sweep ran in 4.7 s instead of 8.5 s on 2 cores
(issue 13). Limiting only the first library found, as a ``ctypes`` call does, leaves
scipy's pool spinning; :mod:`threadpoolctl` limits every library that is loaded, so the
libraries are loaded first (importing ``scipy.linalg`` loads scipy's copy).
"""

from contextlib import contextmanager

__all__ = ["single_thread_blas", "limit_blas_threads", "blas_pools"]


def _load_blas():
    # numpy's BLAS is loaded with numpy; scipy's own copy only with scipy.linalg
    import numpy  # noqa: F401

    try:
        import scipy.linalg  # noqa: F401
    except ImportError:  # scipy is a dependency; without it only numpy's pool exists
        pass


@contextmanager
def single_thread_blas():
    """Every loaded BLAS/OpenMP pool limited to one thread inside, restored after.

    For sweeps that run in the calling process (the process pool's workers are
    limited once by :func:`limit_blas_threads` instead).
    """
    from threadpoolctl import threadpool_limits

    _load_blas()
    with threadpool_limits(limits=1):
        yield


def limit_blas_threads(n_threads=1):
    """Limit every loaded BLAS/OpenMP pool of this process to ``n_threads`` for good
    (a worker process's initializer); returns the :mod:`threadpoolctl` limiter.

    Parameters
    ----------
    n_threads : int, optional
        Threads per pool (default 1).
    """
    from threadpoolctl import threadpool_limits

    _load_blas()
    return threadpool_limits(limits=int(n_threads))


def blas_pools():
    """``[(library, internal_api, num_threads), ...]`` of every loaded pool (for
    benchmarks and tests that check the limit took)."""
    from threadpoolctl import threadpool_info

    return [(d.get("filepath"), d.get("internal_api"), d.get("num_threads")) for d in threadpool_info()]
