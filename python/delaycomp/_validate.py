"""Small validators shared by the design functions: each raises DesignError
naming the parameter and quoting the value."""

import math

from .errors import DesignError

__all__ = ["positive", "nonnegative", "finite", "in_open_interval", "array1d"]


def finite(name, value):
    """Return ``float(value)``; raise if it is not a finite number."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DesignError(f"{name} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise DesignError(f"{name} must be finite, got {value!r}")
    return x


def positive(name, value):
    """A finite number > 0."""
    x = finite(name, value)
    if x <= 0:
        raise DesignError(f"{name} must be > 0, got {value!r}")
    return x


def nonnegative(name, value):
    """A finite number >= 0."""
    x = finite(name, value)
    if x < 0:
        raise DesignError(f"{name} must be >= 0, got {value!r}")
    return x


def in_open_interval(name, value, lo, hi):
    """A finite number in (lo, hi)."""
    x = finite(name, value)
    if not lo < x < hi:
        raise DesignError(f"{name} must be in ({lo}, {hi}), got {value!r}")
    return x


def array1d(name, value, length=None):
    """A 1-D float array of finite values (of the given length)."""
    import numpy as np  # the scalar validators above serve commands that start without numpy

    a = np.asarray(value, dtype=float)
    if a.ndim != 1:
        raise DesignError(f"{name} must be 1-D, got shape {a.shape}")
    if length is not None and a.size != length:
        raise DesignError(f"{name} must have {length} elements, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise DesignError(f"{name} must be finite, got {a.tolist()}")
    return a
