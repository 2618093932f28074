"""Exceptions of delaycomp: subclasses of the built-in errors, so ``except
ValueError`` keeps working."""

__all__ = ["DelaycompError", "DesignError", "DataError", "MissingDependencyError"]


class DelaycompError(Exception):
    """Base class of every error raised on purpose by delaycomp."""


class DesignError(DelaycompError, ValueError):
    """A design parameter is out of its domain; the message names it."""


class DataError(DelaycompError, ValueError):
    """A recorded run or file is malformed; the message names file and line."""


class MissingDependencyError(DelaycompError, ImportError):
    """An optional dependency is not installed; the message names the ``pip install``
    that brings it (see :func:`delaycomp.optional.require`)."""
