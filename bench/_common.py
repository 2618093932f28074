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


def interleaved_rounds(fns, rounds, number=1):
    """Seconds per call of each of ``fns`` (a dict name -> callable), timed in
    ``rounds`` interleaved rounds: every round times every function once, in an
    order rotated from round to round, so that a change of the machine's load
    hits all of them alike. Returns ``{name: [seconds of round 0, 1, ...]}``.
    """
    names = list(fns)
    out = {k: [] for k in names}
    for r in range(rounds):
        shift = r % len(names)
        for k in names[shift:] + names[:shift]:
            t0 = time.perf_counter()
            for _ in range(number):
                fns[k]()
            out[k].append((time.perf_counter() - t0) / number)
    return out


def min_median(values):
    """(min, median) of a sequence of timings or ratios."""
    s = sorted(values)
    m = len(s)
    return s[0], (s[m // 2] if m % 2 else 0.5 * (s[m // 2 - 1] + s[m // 2]))


def load_average_text():
    """The 1, 5 and 15 minute load averages and the CPU count, for a bench's header."""
    import os

    try:
        a = os.getloadavg()
    except OSError:
        return "load average unknown"
    return f"load average {a[0]:.2f} {a[1]:.2f} {a[2]:.2f} on {os.cpu_count()} CPUs"
