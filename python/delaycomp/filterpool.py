"""Built predictors reused across the runs of a sweep.

Building a registry predictor (:func:`delaycomp.predictors.make`: the factory's design,
e.g. McFarland's coefficients or the state-space design, the design's validation and JSON
text, the Rust core's parse) costs 20-250 us, as much as running it over a 45-s run; a
sweep built every predictor once per run and delay. The filters whose design does not
depend on the run (every causal predictor of the registry; the state-space predictor
when its reference model is a library name or a file) are the same for every run of equal
frame, delay and options, so :func:`make` keeps the one it built and hands it out again.

A kept filter carries the state of its last record: the caller resets it before use
(:func:`delaycomp.evaluate.predict` does, and a reset filter equals a fresh one, bit for
bit: ``tests/test_metrics_batch.py``). The pool is bounded (:data:`MAXSIZE` filters,
least recently used dropped) and kept per thread, so that two threads of one process
(Dask workers with several threads) never share a filter. The non-causal oracles (fitted
on the run) and anything the pool cannot key safely (a saved design, options that are not
JSON, a reference model given as an object) are built afresh every time.
"""

import json
import threading
from collections import OrderedDict

from . import predictors as P
from .errors import DesignError

__all__ = ["MAXSIZE", "RUN_FREE", "make", "clear"]

#: Filters kept per thread (a sweep of 16 delays x 13 causal predictors needs 208).
MAXSIZE = 512

#: Registry predictors whose factory does not read the run.
RUN_FREE = frozenset({
    "none", "extrapolator", "mcfarland", "mcfarland-sr", "rls", "rls-forgetting", "kaczmarz", "sa",
    "sa-forgetting", "lms", "robbins-monro", "rls-cusum",
})

_local = threading.local()


def _pool():
    pool = getattr(_local, "pool", None)
    if pool is None:
        pool = _local.pool = OrderedDict()
    return pool


_SCALARS = (str, int, float, bool, type(None))


def _options_key(options):
    """Options as a hashable key: flat scalar options (the sweep's ``{"start": w0}``) as
    a sorted tuple of items, anything else as its canonical JSON text; None when the
    options are not JSON."""
    if not options:
        return ()
    if all(type(v) in _SCALARS for v in options.values()):
        # the value's type is part of the key: 1 and 1.0 and True give one JSON text each
        return tuple(sorted((str(k), type(v).__name__, v) for k, v in options.items()))
    try:
        return json.dumps(options, sort_keys=True)
    except (TypeError, ValueError):
        return None


def _key(name, frame_s, delay_frames, run, options):
    """The pool's key of a predictor, or None when it must be built afresh."""
    spec = P.REGISTRY.get(name)
    if spec is None or not spec.causal:
        return None
    extra = None
    if name == "state-space":
        from .designmemo import _model_key

        try:
            ref = P.default_reference_model(run, P.own_options(name, options))
        except DesignError:
            return None
        extra = _model_key(ref)
        if extra is None:
            return None
    elif name not in RUN_FREE:
        return None
    opts = _options_key(options)
    if opts is None:
        return None
    # the factory itself is part of the key: a replaced registry entry is not confused
    return (name, spec.factory, float(frame_s), delay_frames, extra, opts)


def make(name, frame_s, delay_frames, run=None, options=None):
    """:func:`delaycomp.predictors.make`, returning the filter built earlier in this thread
    for the same predictor, frame, delay and options where its design does not depend on
    the run.

    Parameters
    ----------
    name : str
        A registry name.
    frame_s : float
        Frame period, s.
    delay_frames : int
        The delay in frames.
    run : Run, optional
        The run (read by the factories that need it).
    options : dict, optional
        As for :func:`delaycomp.predictors.make`.

    Returns
    -------
    filter
        A filter that may have run before: reset it before use.
    """
    key = _key(name, frame_s, delay_frames, run, options)
    if key is None:
        return P.make(name, frame_s, delay_frames, run, options)
    pool = _pool()
    f = pool.get(key)
    if f is None:
        f = P.make(name, frame_s, delay_frames, run, options)
        pool[key] = f
        if len(pool) > MAXSIZE:
            pool.popitem(last=False)
    else:
        pool.move_to_end(key)
    return f


def clear():
    """Drop the filters kept by this thread."""
    _pool().clear()
