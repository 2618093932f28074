"""Timing helpers shared by the benchmark scripts (not a benchmark itself).

Every bench prints the goal it checks, a baseline measured in the same run, interleaved
rounds (min and median), and the machine's load average; a verdict of "met" needs a full
run (not ``--quick``) on the real data the goal names (see :func:`verdict`).
"""

import math
import os
import statistics
import time

__all__ = ["best_of", "interleaved", "stats", "load_average", "load_line", "verdict", "goal_line"]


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
    return min(values), statistics.median(values)


def load_average_text():
    """The 1, 5 and 15 minute load averages and the CPU count, for a bench's header."""
    return load_line()


def interleaved(configs, rounds, warmup=1, clock=time.perf_counter):
    """Time each of ``configs`` (name -> zero-argument callable) once per round, the
    configurations in turn within a round, for ``warmup`` uncounted rounds and then
    ``rounds`` counted ones. A change of load during the run then hits every
    configuration alike, and the ratio of two configurations in the same round cancels it.

    A callable may return a number: it is taken as its own measured time (for configurations
    that time only part of what they do); otherwise the call is timed with ``clock``.

    Returns
    -------
    dict
        name -> list of seconds, one per counted round.
    """
    out = {k: [] for k in configs}
    for i in range(warmup + rounds):
        for name, fn in configs.items():
            t0 = clock()
            r = fn()
            el = clock() - t0
            if isinstance(r, (int, float)) and not isinstance(r, bool):
                el = float(r)
            if i >= warmup:
                out[name].append(el)
    return out


def stats(times, base=None):
    """``{'min', 'median', 'ratio_min', 'ratio_median'}`` of a list of times; the ratios
    (to ``base``, a list of the same rounds) are per round, then min and median."""
    d = {"min": min(times), "median": statistics.median(times)}
    if base is not None:
        r = [a / b for a, b in zip(times, base)]
        d["ratio_min"], d["ratio_median"] = min(r), statistics.median(r)
    return d


def load_average():
    """The 1-, 5- and 15-minute load averages (NaN where the system has none)."""
    try:
        return os.getloadavg()
    except OSError:  # pragma: no cover - not on Linux/macOS
        return (math.nan, math.nan, math.nan)


def load_line(cpus=None):
    """``'load average 1.23 / 0.98 / 0.75 (1, 5, 15 min) on 2 CPUs'``."""
    a = load_average()
    return f"load average {a[0]:.2f} / {a[1]:.2f} / {a[2]:.2f} (1, 5, 15 min) on {cpus or os.cpu_count()} CPUs"


def goal_line(text):
    """Print the goal a bench checks (the figure of issue 13 it stands for)."""
    print(f"goal: {text}")


def verdict(ok, quick=False, data_ok=True, why_not=""):
    """The verdict word: 'met' / 'NOT met', or 'not judged (...)' when the run cannot judge
    the goal: a ``--quick`` run, or synthetic data standing in for the real data
    (``data_ok`` False), or ``why_not`` given."""
    reasons = []
    if quick:
        reasons.append("--quick run")
    if not data_ok:
        reasons.append("synthetic data, not the real data of the goal")
    if why_not:
        reasons.append(why_not)
    if reasons:
        return f"not judged ({'; '.join(reasons)})"
    return "met" if ok else "NOT met"
