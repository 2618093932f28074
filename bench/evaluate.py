"""Wall time of the offline evaluation sweep: 16 runs x 16 delays x every
predictor x 45 s at 60 Hz, with all metrics (Eq. (5.1) E and its normalized and
RMS forms, both effective-prediction methods, spikes, and the frequency-domain
gain/phase error with coherence). Goal: under 30 s on 2 cores.

Uses the first 16 tracking runs of ../shared/data if present, else synthetic
45-s runs of the same plant. The time includes reading nothing (runs are in
memory) but includes the per-run smooth fits and the worker start-up.

Run: .venv/bin/python bench/evaluate.py [--jobs N] [--quick]
"""

import argparse
import os
import resource
import time
import warnings
from pathlib import Path

import numpy as np

from delaycomp import predictors as P
from delaycomp.evaluate import evaluate
from delaycomp.readers import read_run
from delaycomp.runs import Run

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracking-cphs2017" / "dp"
T = 1 / 60


def synthetic(seed, seconds=45.0):
    rng = np.random.default_rng(seed)
    n = int(round(seconds / T)) + 1
    t = np.arange(n) * T
    comps = [(rng.uniform(0.05, 1.0), rng.uniform(0.05, 1.5)) for _ in range(8)]
    u = sum(a * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for a, f in comps) + 0.05 * rng.normal(size=n)
    y = np.zeros(n)
    dy = np.zeros(n)
    for k in range(1, n):
        dy[k] = dy[k - 1] + T * (u[k - 1] - dy[k - 1])
        y[k] = y[k - 1] + T * dy[k - 1]
    return Run(t, y, dy, u - dy, u, frame_s=T, name=f"synthetic-{seed}",
               meta={"source": f"synthetic-{seed}", "reference_model": "cphs2017-plant"})


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="4 runs x 4 delays")
    ap.add_argument("--synthetic", action="store_true", help="use synthetic runs even if the data is present")
    args = ap.parse_args()
    n_runs, delays = (4, [3, 6, 12, 17]) if args.quick else (16, list(range(3, 19)))
    files = sorted(DATA.glob("*.csv"))[:n_runs] if DATA.exists() and not args.synthetic else []
    if len(files) == n_runs:
        runs = [read_run(f) for f in files]
        source = f"tracking runs from {DATA}"
    else:
        runs = [synthetic(s) for s in range(n_runs)]
        source = "synthetic runs (tracking data absent)"
    preds = [p for p in P.names() if P.available(p, T, 6, runs[0])[0]]
    missing = [p for p in P.names() if p not in preds]
    n_eval = len(runs) * len(delays) * len(preds)
    print(f"{len(runs)} runs x {len(delays)} delays ({delays[0]}..{delays[-1]} frames) x {len(preds)} predictors "
          f"= {n_eval} evaluations; {source}; {runs[0].duration_s:.0f} s at {1 / T:.0f} Hz; jobs={args.jobs}; "
          f"{os.cpu_count()} CPUs")
    if missing:
        print(f"not available (skipped): {', '.join(missing)}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        load0 = os.getloadavg()[0]
        ev = evaluate(runs, preds, delays_frames=delays, jobs=args.jobs, progress=False, spectra=True)
        wall = time.perf_counter() - t0
    ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    workers_cpu = (ch1.ru_utime + ch1.ru_stime) - (ch0.ru_utime + ch0.ru_stime)
    parent_cpu = time.process_time() - cpu0
    bad = ev.unavailable()
    print()
    print(f"{'what':<44}{'value':>14}")
    print(f"{'wall time (s)':<44}{wall:>14.2f}")
    print(f"{'evaluations':<44}{len(ev.records):>14d}")
    print(f"{'ms per evaluation (wall)':<44}{1e3 * wall / len(ev.records):>14.2f}")
    print(f"{'samples predicted per second (wall)':<44}{sum(r['n_samples'] for r in ev.records) / wall:>14.3g}")
    print(f"{'parent CPU time (s)':<44}{parent_cpu:>14.2f}")
    print(f"{'worker CPU time, all workers (s)':<44}{workers_cpu:>14.2f}")
    idle = (workers_cpu + parent_cpu) / max(1, min(args.jobs, os.cpu_count() or 1))
    print(f"{'CPU time / jobs: wall on idle cores (s)':<44}{idle:>14.2f}")
    print(f"{'load average at start (other processes)':<44}{load0:>14.2f}")
    print(f"{'goal: under 30 s (wall)':<44}{'met' if wall < 30 else 'NOT met':>14}")
    if bad:
        print(f"unavailable during the run: {bad}")


if __name__ == "__main__":
    main()
