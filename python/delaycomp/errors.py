"""Exceptions of delaycomp: subclasses of the built-in errors, so ``except
ValueError`` keeps working."""

import functools
from contextlib import contextmanager

__all__ = ["DelaycompError", "DesignError", "DataError", "MissingDependencyError", "with_source", "naming", "naming_run"]


class DelaycompError(Exception):
    """Base class of every error raised on purpose by delaycomp."""


class DesignError(DelaycompError, ValueError):
    """A design parameter is out of its domain; the message names it."""


class DataError(DelaycompError, ValueError):
    """A recorded run or file is malformed; the message names file and line."""


def with_source(error, source):
    """``error`` with ``source`` in front of its message, unless the message names it.

    Errors of a computation derived from a run (a fit, a warm-up, an identification)
    name the file the run came from, as the readers' errors do.

    Parameters
    ----------
    error : DelaycompError
        The error raised.
    source : str
        The file (or run name).

    Returns
    -------
    DelaycompError
        ``error`` itself if it names ``source`` (or ``source`` is empty), else a new
        error of the same type.
    """
    msg = str(error)
    if not source or str(source) in msg:
        return error
    try:
        return type(error)(f"{source}: {msg}")
    except Exception:  # a subclass with another signature: keep it as it is
        return error


@contextmanager
def naming(source):
    """Inside, a :class:`DelaycompError` that does not name ``source`` gets it in front.

    Parameters
    ----------
    source : str
        The file (or run name).
    """
    try:
        yield
    except DelaycompError as e:
        new = with_source(e, source)
        if new is e:
            raise
        raise new.with_traceback(e.__traceback__) from None


def naming_run(func):
    """Decorator: errors of ``func(run, ...)`` name ``run.source`` (see :func:`naming`).

    Parameters
    ----------
    func : callable
        Its first argument is a :class:`delaycomp.runs.Run` (or has ``.source``).

    Returns
    -------
    callable
    """
    @functools.wraps(func)
    def wrapper(run, *args, **kwargs):
        with naming(getattr(run, "source", "")):
            return func(run, *args, **kwargs)

    return wrapper
class MissingDependencyError(DelaycompError, ImportError):
    """An optional dependency is not installed; the message names the ``pip install``
    that brings it (see :func:`delaycomp.optional.require`)."""
