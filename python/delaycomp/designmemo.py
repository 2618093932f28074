"""A bounded memo of the state-space predictor's design, shared by the runs of a sweep.

The reference-model design of Sec. 4.5 (:func:`delaycomp.statespace.reference_model_predictor`:
the observable form, Van Loan's block exponential for ``Phi`` and ``Psi B`` with its
semigroup check, the Taylor coefficients of Tables 4.6/4.8) depends on the reference
model, the frame and the delay only, not on the run; a sweep of R runs at D delays
designed it R x D times (2-3 ms each), the largest fixed cost of the predictions. This
memo designs each (model, frame, delay, options) once per process.

It is a pure function of hashable inputs behind :func:`functools.lru_cache` (bounded to
:data:`MAXSIZE` designs): a model given by library name is keyed by the name; one given
by a JSON file by its path, absolute path, modification time and size (an edited file is
designed again); any other model (a ``RefModel`` object, a transfer function, an
identification) is designed every time, as before. The cached
:class:`~delaycomp.statespace.ReferenceModelPredictor` is shared by the callers: they
only read it (``to_filter()`` builds a fresh runtime filter each time).
"""

import functools
import os

__all__ = ["MAXSIZE", "reference_model_predictor", "cache_clear", "cache_info"]

#: Designs kept (a sweep of 16 delays and one model needs 16; evaluate's default 4).
MAXSIZE = 256


def _model_key(model):
    """A hashable key naming ``model``, or None when it cannot be keyed safely."""
    if not isinstance(model, str):
        return None
    try:
        st = os.stat(model)
    except OSError:
        return ("name", model)  # a library name (refmodels.load resolves it)
    return ("file", model, os.path.abspath(model), st.st_mtime_ns, st.st_size)


@functools.lru_cache(maxsize=MAXSIZE)
def _design(key, delay_s, frame_s, options):
    from .statespace import reference_model_predictor as design

    return design(key[1], delay_s, frame_s=frame_s, **dict(options))


def reference_model_predictor(model, delay_s, frame_s, **options):
    """:func:`delaycomp.statespace.reference_model_predictor`, memoized on (model,
    delay, frame, options) where the model is a library name or a file.

    Parameters
    ----------
    model : str or object
        The reference model (a name or JSON file is memoized; anything else is designed
        afresh).
    delay_s : float
        Prediction time t_d, s.
    frame_s : float
        Frame period, s.
    **options
        Keyword options of the design (``x4``, ``approx``, ``method``).

    Returns
    -------
    delaycomp.statespace.ReferenceModelPredictor
        Shared between callers with equal arguments: do not modify its arrays.
    """
    key = _model_key(model)
    opts = tuple(sorted(options.items()))
    try:
        hash(opts)
    except TypeError:
        key = None
    if key is None:
        from .statespace import reference_model_predictor as design

        return design(model, delay_s, frame_s=frame_s, **options)
    return _design(key, float(delay_s), float(frame_s), opts)


def cache_clear():
    """Forget every memoized design."""
    _design.cache_clear()


def cache_info():
    """The memo's hits, misses and size (:func:`functools.lru_cache`'s ``cache_info``)."""
    return _design.cache_info()
