"""Timing helper shared by the benchmark scripts (not a benchmark itself)."""

import math
import time

__all__ = ["best_of"]


def best_of(fn, repeat, number=1):
    """Seconds per call of ``fn()``: the fastest of ``repeat`` timings of ``number`` calls each.

    The minimum, not the mean, is what a shared, loaded machine lets us measure reliably.
    """
    best = math.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(number):
            fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return best
