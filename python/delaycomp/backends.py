"""Execution backends of the sweeps (evaluate, tune, experiment): in this
process, a local process pool, or a Dask cluster (``distributed``).

Every backend runs the same module-level task function on the same arguments
and yields ``(index, result)`` as tasks finish; the workflows put each result
back at its index, so the output does not depend on the backend or on the order
in which tasks finish (bit for bit, with the one exception said below).

A task that raises is retried once (on Dask: ``retries=1``, and Dask itself
reschedules the tasks of a worker that died); if it fails again the sweep stops
with :class:`TaskFailed`, which names the task (the run) and the cause. An
error of the input (a :class:`~delaycomp.errors.DelaycompError` raised by the
task: a run too short, a bad option) would fail again the same way: it is not
retried and is raised as it is, on every backend, as if the task had run in
this process (its message names the file or parameter). Nothing is dropped
silently.

What "bit for bit" can mean here: every backend runs the same code on the same
data, and the results are put back in the sweep's order, so nothing depends
on the backend itself. One step of the metrics is not reproducible even in a
single process, however: the Levenberg-Marquardt refine of
:func:`delaycomp.metrics.fit_smooth` (``scipy.optimize.least_squares``, method
``'lm'``) gives results that depend on the heap's state, i.e. on what the
process allocated before (most likely through the memory alignment of its
temporaries; measured: the same fit repeated 100 times in one process with
other allocations in between gives 9 to 18 distinct results, without the
refine 1; fixing glibc's mmap threshold reduces it). The fields derived from the smooth fit (``fit_floor``, ``fit_r2``,
``gain_error_fit``, ``effective_prediction_ms``) can therefore differ in the
6th digit between two evaluations of the same run, on any backend; every other
field is identical bit for bit (tests/test_backends.py, docs/distributed.md).

The cluster is chosen by :func:`parse_cluster`: ``None`` (a process pool of
``jobs`` workers, or this process for ``jobs=1``), ``'local:N'`` (a
``distributed.LocalCluster`` of N single-threaded worker processes, started and
closed here), ``'tcp://HOST:PORT'`` (a running scheduler, e.g. ``dask
scheduler``), or a ``distributed.Client`` or cluster object (``LocalCluster``,
dask-jobqueue's ``SLURMCluster``), used as given and left open. See
docs/distributed.md.
"""

import functools
import itertools
import re
import time
from dataclasses import dataclass

from .errors import DelaycompError, DesignError

__all__ = ["TaskFailed", "ClusterSpec", "parse_cluster", "describe", "runs_here", "run_tasks", "DASK_HINT"]

#: What to install when ``distributed`` is missing.
DASK_HINT = "install the Dask extra: pip install 'delaycomp[dask]'"

_RETRIES = 1

#: How long to try to reach a scheduler at an address, s.
CONNECT_TIMEOUT_S = 10.0

def _worker_setup(initializer):
    if initializer is not None:
        initializer()


class TaskFailed(DelaycompError, RuntimeError):
    """A task failed on its retry too (or its worker died): names the task
    (its run) and the cause, which is also ``__cause__`` and ``cause``;
    ``attempts`` is how often it ran (None when Dask lost its workers, the
    cause's message says how often, or cancelled it)."""

    def __init__(self, name, cause, attempts):
        self.name = name
        self.cause = cause
        self.attempts = attempts
        what = f"{type(cause).__name__}: {cause}" if str(cause) else type(cause).__name__
        tries = f" after {attempts} attempt{'s' if attempts != 1 else ''}" if attempts else ""
        super().__init__(f"task {name!r} failed{tries}: {what}")

    def __reduce__(self):
        return (type(self), (self.name, self.cause, self.attempts))


@dataclass(frozen=True)
class ClusterSpec:
    """Where tasks run: ``kind`` is ``'pool'`` (``jobs`` processes, 1 = this
    process), ``'local'`` (a LocalCluster of ``workers``), ``'address'`` (a
    running scheduler at ``address``) or ``'object'`` (a Client or cluster
    object in ``obj``)."""

    kind: str
    jobs: int = 1
    workers: int = 0
    address: str = ""
    obj: object = None


_ADDRESS = re.compile(r"^(tcp|tls|ucx|inproc)://[^\s/]+$")


def parse_cluster(cluster=None, jobs=1):
    """The backend for ``cluster`` (and ``jobs`` when it is None).

    Parameters
    ----------
    cluster : None, str, distributed.Client or cluster object
        None: a process pool of ``jobs`` workers (``jobs=1``: this process);
        ``'local:N'``: a LocalCluster of N single-threaded worker processes;
        ``'tcp://HOST:PORT'`` (or ``tls://``): the scheduler at that address;
        a Client or a cluster object (anything with ``scheduler_address``).
    jobs : int, optional
        Worker processes of the pool when ``cluster`` is None.

    Returns
    -------
    ClusterSpec

    Raises
    ------
    DesignError
        A malformed ``cluster`` or ``jobs``, naming the parameter.
    """
    if cluster is None:
        j = int(jobs)
        if j != jobs or j < 1:
            raise DesignError(f"jobs must be a whole number >= 1, got {jobs!r}")
        return ClusterSpec("pool", jobs=j)
    if isinstance(cluster, str):
        text = cluster.strip()
        if text.lower().startswith("local:"):
            n = text.split(":", 1)[1]
            if not n.isdigit() or int(n) < 1:
                raise DesignError(f"cluster {cluster!r}: 'local:N' needs a whole number of workers N >= 1")
            return ClusterSpec("local", workers=int(n))
        if _ADDRESS.match(text):
            return ClusterSpec("address", address=text)
        raise DesignError(f"cluster must be 'local:N' or a scheduler address 'tcp://HOST:PORT', got {cluster!r}")
    if hasattr(cluster, "submit") or hasattr(cluster, "scheduler_address"):
        return ClusterSpec("object", obj=cluster)
    raise DesignError(f"cluster must be None, 'local:N', 'tcp://HOST:PORT' or a distributed Client/cluster, "
                      f"got {type(cluster).__name__}")


def describe(cluster=None, jobs=1):
    """A short label of the backend (``'serial'``, ``'process pool (2)'``,
    ``'dask local:2'``, ``'dask tcp://...'``) for logs and reports.

    Parameters
    ----------
    cluster, jobs
        As for :func:`parse_cluster`.

    Returns
    -------
    str
    """
    s = parse_cluster(cluster, jobs)
    if s.kind == "pool":
        return "serial" if s.jobs == 1 else f"process pool ({s.jobs})"
    if s.kind == "local":
        return f"dask local:{s.workers}"
    if s.kind == "address":
        return f"dask {s.address}"
    return f"dask {type(s.obj).__name__}"


def runs_here(cluster=None, jobs=1, n_tasks=2):
    """Whether :func:`run_tasks` runs the tasks in this process (no cluster,
    and ``jobs`` 1 or a single task).

    Parameters
    ----------
    cluster, jobs
        As for :func:`parse_cluster`.
    n_tasks : int
        The number of tasks.

    Returns
    -------
    bool
    """
    s = parse_cluster(cluster, jobs)
    return s.kind == "pool" and (s.jobs == 1 or n_tasks <= 1)


def run_tasks(fn, args, names=None, *, cluster=None, jobs=1, initializer=None, window=None):
    """Run ``fn(*a)`` for each ``a`` in ``args`` on a backend; use as a context
    manager that yields ``(index, result)`` pairs as tasks finish (in any order)::

        with run_tasks(fn, args, names, cluster="local:2") as tasks:
            for i, result in tasks:
                ...

    Entering starts the backend (the pool's workers, a LocalCluster, the
    connection to a scheduler) and submits the first ``window`` tasks; leaving
    cancels what is left and closes what was started here.

    Parameters
    ----------
    fn : callable
        A module-level function (pickled by reference to the workers).
    args : sequence of tuple
        The arguments of each task.
    names : sequence of str, optional
        A name per task (its run), said by :class:`TaskFailed` and used as the
        prefix of the Dask task key. Default ``'task-<i>'``.
    cluster, jobs
        The backend (:func:`parse_cluster`).
    initializer : callable, optional
        Called once in every worker process before its first task (on Dask, by
        a worker plugin, also on workers that join later). Not called when the
        tasks run in this process (:func:`runs_here`): the caller sets up its
        own process.
    window : int, optional
        Tasks in flight at a time (submitted ahead of the results), so that the
        arguments of a long sweep are not all serialized at once. Default: four
        per worker, at least 8.

    Returns
    -------
    context manager
        Iterating it yields ``(int, object)``: the task's index in ``args`` and
        its result.

    Raises
    ------
    TaskFailed
        While iterating: a task failed twice, or a worker process died (the
        process pool) or was lost too often (Dask's ``KilledWorker``).
    DesignError
        A malformed ``cluster``, ``jobs``, ``names`` or ``window``; on entering,
        an unreachable scheduler or a missing ``distributed``.
    """
    args = list(args)
    names = [f"task-{i}" for i in range(len(args))] if names is None else [str(n) for n in names]
    if len(names) != len(args):
        raise DesignError(f"names must have one entry per task: {len(names)} names for {len(args)} tasks")
    spec = parse_cluster(cluster, jobs)
    if window is not None and (int(window) != window or window < 1):
        raise DesignError(f"window must be a whole number >= 1, got {window!r}")
    if not args:
        gen = _serial(fn, args, names)
    elif runs_here(cluster, jobs, len(args)):
        gen = _serial(fn, args, names)
    elif spec.kind == "pool":
        gen = _pool(fn, args, names, spec.jobs, initializer, window)
    else:
        gen = _dask(fn, args, names, spec, initializer, window)
    return _TaskRun(gen)


_STARTED = object()


class _TaskRun:
    """The context manager of :func:`run_tasks`: each backend is a generator
    that yields ``_STARTED`` once its first tasks are submitted, then the
    results; closing the generator runs its clean-up."""

    def __init__(self, gen):
        self._gen = gen

    def __enter__(self):
        if next(self._gen, _STARTED) is not _STARTED:
            raise AssertionError("a backend yielded a result before it started")
        return self

    def __iter__(self):
        return self._gen

    def __exit__(self, *exc):
        self._gen.close()
        return False


class _InputError:
    """What :func:`_guarded` returns for an input error, re-raised by the client."""

    def __init__(self, error):
        self.error = error


def _guarded(fn, *args):
    # an input error fails the same way on a retry: hand it back instead of raising it
    try:
        return fn(*args)
    except DelaycompError as e:
        return _InputError(e)


def _result(r):
    if isinstance(r, _InputError):
        raise r.error
    return r


def _serial(fn, args, names):
    yield _STARTED
    for i, a in enumerate(args):
        for attempt in range(_RETRIES + 1):
            try:
                r = fn(*a)
                break
            except DelaycompError:
                raise
            except Exception as e:  # noqa: BLE001 - any other task error is retried once, then reported
                if attempt == _RETRIES:
                    raise TaskFailed(names[i], e, attempt + 1) from e
        yield i, r


def _pool(fn, args, names, jobs, initializer, window):
    # imported here: the CLI imports this module for TaskFailed on every command
    import multiprocessing as mp
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    # fork (where there is one) shares the parent's imported modules; the workers
    # are all forked by the first submissions, before the caller starts threads
    ctx = mp.get_context("fork") if "fork" in mp.get_all_start_methods() else None
    workers = min(jobs, len(args))
    window = max(int(window or 4 * workers), workers)
    todo = iter(range(len(args)))
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                             initializer=functools.partial(_worker_setup, initializer)) as ex:
        live = {}  # future -> (index, attempt)
        try:
            for i in itertools.islice(todo, window):
                live[ex.submit(_guarded, fn, *args[i])] = (i, 1)
            yield _STARTED
            while live:
                finished, _ = wait(live, return_when=FIRST_COMPLETED)
                for fut in finished:
                    i, attempt = live.pop(fut)
                    e = fut.exception()
                    if e is None:
                        yield i, _result(fut.result())
                        for j in itertools.islice(todo, 1):
                            live[ex.submit(_guarded, fn, *args[j])] = (j, 1)
                    elif isinstance(e, BrokenProcessPool):
                        # the pool cannot run anything more: name a task that was in flight
                        raise TaskFailed(names[i], RuntimeError(f"a worker process died ({e})"), attempt) from e
                    elif attempt <= _RETRIES:
                        live[ex.submit(_guarded, fn, *args[i])] = (i, attempt + 1)
                    else:
                        raise TaskFailed(names[i], e, attempt) from e
        finally:
            for fut in live:
                fut.cancel()


def _import_distributed():
    try:
        import distributed
    except ImportError:
        raise DesignError(f"cluster: the Dask backend needs the 'distributed' package; {DASK_HINT}") from None
    return distributed


def _plugin(initializer):
    # defined here so that this module imports without distributed
    distributed = _import_distributed()

    class InitPlugin(distributed.WorkerPlugin):
        def __init__(self, init):
            self.init = init
            self.name = (f"delaycomp-init-{getattr(init, '__module__', '')}.{getattr(init, '__qualname__', '')}"
                         if init is not None else "delaycomp-init")

        def setup(self, worker):
            _worker_setup(self.init)

    return InitPlugin(initializer)


#: Messages each of Dask's batched streams keeps for debugging (``distributed.admin.low-level-log-length``,
#: default 1000) in the clients and LocalClusters started here. Each kept message holds its task's
#: arguments (a run shipped with its task: 24-100 kB), so the default makes the client grow with the
#: sweep's first 1000 tasks per stream (measured: about 50 kB per task, scripts/scale_run.py);
#: docs/distributed.md, "Flat client memory".
MESSAGE_LOG_LENGTH = 100


def _client(spec):
    """A Client for ``spec`` and what to close afterwards (in order); the Client and the
    LocalCluster started here keep :data:`MESSAGE_LOG_LENGTH` messages per stream."""
    _import_distributed()
    import dask

    # read when the streams are made (the client's, the scheduler's per worker, the workers'),
    # i.e. while connecting and starting the cluster, within this block
    with dask.config.set({"distributed.admin.low-level-log-length": MESSAGE_LOG_LENGTH}):
        return _connect(spec)


def _connect(spec):
    distributed = _import_distributed()
    if spec.kind == "local":
        import logging

        cluster = distributed.LocalCluster(n_workers=spec.workers, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.WARNING)
        client = distributed.Client(cluster)
        return client, (client, cluster)
    if spec.kind == "address":
        try:
            client = distributed.Client(spec.address, timeout=f"{CONNECT_TIMEOUT_S}s")
        except OSError as e:
            raise DesignError(f"cluster {spec.address}: cannot reach the scheduler ({e})") from None
        return client, (client,)
    obj = spec.obj
    if isinstance(obj, distributed.Client):
        return obj, ()
    client = distributed.Client(obj)
    return client, (client,)


def _dask(fn, args, names, spec, initializer, window):
    distributed = _import_distributed()
    from dask.base import tokenize

    client, to_close = _client(spec)
    try:
        plugin = _plugin(initializer)
        reg = getattr(client, "register_plugin", None) or client.register_worker_plugin
        reg(plugin, name=plugin.name)
        nthreads = sum(client.nthreads().values()) or 1
        window = int(window or max(8, 4 * nthreads))
        # unique keys per call: a rerun of the same sweep is not served from an old result
        salt = tokenize(fn, len(args), id(args), time.time_ns())
        todo = iter(range(len(args)))
        index = {}

        def submit(i):
            key = f"{_key_name(names[i])}-{i}-{salt}"
            f = client.submit(_guarded, fn, *args[i], key=key, retries=_RETRIES, pure=False)
            index[f.key] = i
            return f

        ac = distributed.as_completed([submit(i) for i in itertools.islice(todo, window)])
        try:
            yield _STARTED
            for fut in ac:
                i = index.pop(fut.key)
                if fut.status == "cancelled":
                    raise TaskFailed(names[i], RuntimeError("cancelled on the cluster"), None)
                if fut.status != "finished":
                    e = fut.exception()
                    # Dask retried it already (retries=1), or the worker was lost too often
                    attempts = None if isinstance(e, distributed.KilledWorker) else 1 + _RETRIES
                    raise TaskFailed(names[i], e, attempts) from e
                r = fut.result()
                fut.release()
                yield i, _result(r)
                for j in itertools.islice(todo, 1):
                    ac.add(submit(j))
        finally:
            live = list(getattr(ac, "futures", ()))
            if live:
                client.cancel(live)
    finally:
        for c in to_close:
            c.close()


def _key_name(name):
    # Dask keys are strings shown in the dashboard; keep them short and plain
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name)[-40:] or "task"
