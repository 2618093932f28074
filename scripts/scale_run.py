"""The scale run of issue 13: 1,000 synthetic recordings x 16 delays x every
predictor of evaluate's default set, through ``delaycomp.evaluate.evaluate`` on a
Dask LocalCluster of 2 workers and of 1 worker, records streamed to Parquet
(``records_parquet``, ``keep_records=False``); then the same sweep's results on
fewer recordings compared bit for bit across serial, process pool and Dask
(every field except the four from the smooth fit, whose differences are printed:
see docs/distributed.md, "Bit for bit").

The recordings (stated model, deterministic from the seed = the recording's
index): the plant of the CPHS 2017 tracking runs, y'' = u - y' (Euler at
T = 1/60 s, y(0) = y'(0) = 0), driven by u = a sum of 8 sines with amplitudes
U(0.05, 1), frequencies U(0.05, 1.5) Hz and phases U(0, 6) rad plus 5 % white
noise (numpy default_rng(seed)); ``dy`` = y', ``ddy`` = u - y', reference model
``cphs2017-plant`` for the state-space predictor. Duration ``--duration-s``
(default 10 s = 600 frames: the longest warm-up, 2 x 18 + 60 frames, leaves 504
frames scored).

Printed per cluster size: cluster start-up, sweep wall time, throughput
(evaluations per second; an evaluation is one recording x delay x predictor),
the client's peak memory (peak RSS of this process during the sweep, and the
peak of Python allocations by tracemalloc) and the load average before and
after. The machine may be shared: the load is printed beside every figure, and
the ratio of 1 to 2 workers is measured in the same run.

The recordings of the sweep are run sources (:class:`ScaleRecording`): each task makes its
recording in the worker, so the client holds no run (docs/distributed.md, "Flat client memory").
``--memory 100,300,1000`` measures instead the client's peak RSS against the number of
recordings on cheap tasks; ``--ship-runs`` does the same the old way (runs made in the client
and shipped with their tasks, Dask's default message logs), for the comparison.

Run: .venv/bin/python scripts/scale_run.py [--recordings 1000] [--duration-s 10]
     [--workers 2,1] [--compare 8]
     .venv/bin/python scripts/scale_run.py --memory 100,300,1000,3000 --duration-s 3 [--ship-runs]
"""

import argparse
import os
import resource
import shutil
import sys
import tempfile
import threading
import time
import tracemalloc
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from delaycomp import predictors as P
from delaycomp import recordstore
from delaycomp.evaluate import RECORD_KEYS, evaluate
from delaycomp.runs import Run

T = 1 / 60
DELAYS_FRAMES = tuple(range(3, 19))  # 16 delays, 50 to 300 ms at 60 Hz

#: Fields from the smooth fit, whose Levenberg-Marquardt refine is not reproducible bit for bit
#: even within one process (delaycomp.backends, docs/distributed.md): reported, not required.
FIT_FIELDS = ("fit_floor", "fit_r2", "gain_error_fit", "effective_prediction_ms")


def recording(seed, seconds):
    """The synthetic recording of ``seed`` (model in the module docstring)."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds / T))
    t = np.arange(n) * T
    comps = [(rng.uniform(0.05, 1.0), rng.uniform(0.05, 1.5), rng.uniform(0, 6)) for _ in range(8)]
    u = sum(a * np.sin(2 * np.pi * f * t + ph) for a, f, ph in comps) + 0.05 * rng.normal(size=n)
    y = np.zeros(n)
    dy = np.zeros(n)
    for k in range(1, n):
        dy[k] = dy[k - 1] + T * (u[k - 1] - dy[k - 1])
        y[k] = y[k - 1] + T * dy[k - 1]
    return Run(t, y, dy, u - dy, u, frame_s=T, name=f"scale-{seed:05d}",
               meta={"source": f"scale-{seed:05d}", "reference_model": "cphs2017-plant"})


@dataclass(frozen=True)
class ScaleRecording:
    """The run source of recording ``seed`` (:mod:`delaycomp.runsource`): the task makes the
    run in the worker, so the client holds about 100 bytes per recording instead of the run."""

    seed: int
    seconds: float

    @property
    def name(self):
        return f"scale-{self.seed:05d}"

    def load(self):
        return recording(self.seed, self.seconds)


def rss_mb():
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


class RssSampler:
    """The peak resident set size of this process while running (sampled every 50 ms)."""

    def __enter__(self):
        self.peak = rss_mb()
        self.samples = [(time.perf_counter(), self.peak)]
        self._stop = threading.Event()
        self._t = threading.Thread(target=self._run, daemon=True)
        self._t.start()
        return self

    def _run(self):
        while not self._stop.wait(0.05):
            r = rss_mb()
            self.peak = max(self.peak, r)
            self.samples.append((time.perf_counter(), r))

    def at_fractions(self, fractions=(0.25, 0.5, 0.75, 1.0)):
        """RSS (MB) at these fractions of the sampled time: flat if the records are not kept."""
        t0, t1 = self.samples[0][0], self.samples[-1][0]
        out = []
        for f in fractions:
            t = t0 + f * (t1 - t0)
            out.append(next(r for tt, r in self.samples if tt >= t - 1e-9))
        return out

    def __exit__(self, *exc):
        self._stop.set()
        self._t.join()
        self.peak = max(self.peak, rss_mb())
        return False


def load():
    return "/".join(f"{x:.2f}" for x in os.getloadavg())


def trimmed_rss_mb():
    """RSS (MB) after a garbage collection, pyarrow's pool releasing its unused memory and
    glibc's ``malloc_trim(0)`` (which returns malloc's free pages to the system): what is left
    is held, not merely retained by an allocator. Also prints pyarrow's pool
    (bytes allocated, backend). NaN where glibc is not the C library."""
    import ctypes
    import gc

    import pyarrow

    gc.collect()
    pool = pyarrow.default_memory_pool()
    before = rss_mb()
    pool.release_unused()
    after_pool = rss_mb()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        return float("nan")
    after = rss_mb()
    print(f"  (after the sweep: RSS {before:.1f} MB; pyarrow pool '{pool.backend_name}' holds "
          f"{pool.bytes_allocated() / 2**20:.2f} MB, its release_unused -> {after_pool:.1f} MB; "
          f"malloc_trim -> {after:.1f} MB)", flush=True)
    return after


def scale(items, preds, workers, out_dir, delays=DELAYS_FRAMES, message_log=None):
    """One sweep of ``items`` (run sources, or runs made here) on a LocalCluster of ``workers``,
    its Dask message logs ``message_log`` long (default: what delaycomp's backend sets)."""
    import logging

    import dask
    import distributed

    from delaycomp import backends

    log = backends.MESSAGE_LOG_LENGTH if message_log is None else message_log
    t0 = time.perf_counter()
    with dask.config.set({"distributed.admin.low-level-log-length": log}):
        cluster = distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                           dashboard_address=None, silence_logs=logging.WARNING)
        client = distributed.Client(cluster)
    startup = time.perf_counter() - t0
    try:
        # what the first Parquet write imports (pyarrow, pandas) and what evaluate imports
        # (the design modules) are counted before the sweep
        import pandas  # noqa: F401
        import pyarrow.parquet  # noqa: F401

        from delaycomp import mcfarland, statespace  # noqa: F401

        load0 = load()
        rss0 = rss_mb()
        tracemalloc.start()
        with RssSampler() as rs:
            t1 = time.perf_counter()
            ev = evaluate(items, preds, delays_frames=delays, cluster=client, progress=sys.stderr.isatty(),
                          records_parquet=out_dir, keep_records=False)
            wall = time.perf_counter() - t1
        _, py_peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rss_trim = trimmed_rss_mb()
    finally:
        client.close()
        cluster.close()
    files = recordstore.part_files(out_dir)
    import pyarrow.parquet as pq

    n_rec = sum(pq.read_metadata(f).num_rows for f in files)
    n_eval = len(items) * len(delays) * len(preds)
    assert n_rec == n_eval and ev.records == (), (n_rec, n_eval)
    size_mb = sum(f.stat().st_size for f in files) / 2**20
    return dict(workers=workers, startup_s=startup, wall_s=wall, eval_per_s=n_eval / wall, rss0_mb=rss0,
                rss_peak_mb=rs.peak, rss_quarters=rs.at_fractions(), rss_trim_mb=rss_trim, py_peak_mb=py_peak / 2**20,
                load_before=load0, load_after=load(),
                parts=len(files), parquet_mb=size_mb, n_eval=n_eval)


def same(a, b):
    if isinstance(a, (float, np.floating)) or isinstance(b, (float, np.floating)):
        return np.float64(a).tobytes() == np.float64(b).tobytes()
    return type(a) is type(b) and a == b


def compare(runs, preds):
    """The same sweep on serial, process pool (2) and LocalCluster(2): every field of every record."""
    out = {}
    for label, kw in (("serial", dict(jobs=1)), ("process pool (2)", dict(jobs=2)), ("dask local:2", dict(cluster="local:2"))):
        t0 = time.perf_counter()
        out[label] = evaluate(runs, preds, delays_frames=DELAYS_FRAMES, progress=False, **kw).records
        print(f"  {label:<17} {time.perf_counter() - t0:6.1f} s  ({len(out[label])} records; load {load()})", flush=True)
    ref = out["serial"]
    verdict = {}
    for label, recs in out.items():
        diff = [(r["run"], r["predictor"], r["delay_frames"], k) for a, r in zip(ref, recs) for k in RECORD_KEYS
                if k not in FIT_FIELDS and not same(a[k], r[k])]
        rel = [abs(a[k] - r[k]) / max(abs(a[k]), 1e-300) for a, r in zip(ref, recs) for k in FIT_FIELDS
               if isinstance(a[k], float) and a[k] == a[k] and not same(a[k], r[k])]
        verdict[label] = (len(recs) == len(ref) and not diff, diff[:3], len(rel), max(rel, default=0.0))
    return ref, verdict


def memory(counts, seconds, ship_runs):
    """Client peak RSS against the number of recordings: cheap tasks (one delay, the ``none``
    predictor, short recordings), so that what the client does per task dominates."""
    from delaycomp.backends import MESSAGE_LOG_LENGTH

    how = ("runs made in the client and shipped with their tasks, Dask's message logs 1000 (the old way)"
           if ship_runs else f"run sources made in the workers (ScaleRecording), message logs {MESSAGE_LOG_LENGTH}")
    print(f"client memory against recordings: LocalCluster(2), {seconds:g}-s recordings x 1 delay (3 frames) x "
          f"'none'; {how}; "
          f"load {load()}", flush=True)
    print("| recordings | sweep (s) | client RSS before / peak (MB) | peak - before (MB) | RSS at 1/4, 1/2, 3/4, end (MB) "
          "| after gc + malloc_trim (MB) | client Python peak (MB) | load before -> after |")
    print("|---|---|---|---|---|---|---|---|")
    for n in counts:
        base = Path(tempfile.mkdtemp(prefix="delaycomp-mem-"))
        try:
            items = ([recording(s, seconds) for s in range(n)] if ship_runs else
                     [ScaleRecording(s, seconds) for s in range(n)])
            r = scale(items, ("none",), 2, base / "r", delays=(3,), message_log=1000 if ship_runs else None)
            del items
        finally:
            shutil.rmtree(base, ignore_errors=True)
        print(f"| {n} | {r['wall_s']:.1f} | {r['rss0_mb']:.0f} / {r['rss_peak_mb']:.0f} | "
              f"{r['rss_peak_mb'] - r['rss0_mb']:.1f} | {', '.join(f'{x:.0f}' for x in r['rss_quarters'])} | "
              f"{r['rss_trim_mb']:.0f} | {r['py_peak_mb']:.1f} | {r['load_before']} -> {r['load_after']} |", flush=True)
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--recordings", type=int, default=1000)
    ap.add_argument("--duration-s", type=float, default=10.0)
    ap.add_argument("--workers", default="2,1", help="LocalCluster sizes, comma-separated (default 2,1)")
    ap.add_argument("--compare", type=int, default=8, help="recordings of the bit-for-bit comparison (default 8)")
    ap.add_argument("--keep", default=None, metavar="DIR", help="keep the Parquet datasets under DIR")
    ap.add_argument("--memory", default=None, metavar="N,...",
                    help="instead: client peak RSS against these numbers of recordings (cheap tasks)")
    ap.add_argument("--ship-runs", action="store_true",
                    help="with --memory: make the runs in the client and ship them (the old way), Dask's default logs")
    args = ap.parse_args()
    if args.memory:
        return memory([int(x) for x in args.memory.split(",")], args.duration_s, args.ship_runs)
    workers = [int(w) for w in args.workers.split(",") if w.strip()]
    t0 = time.perf_counter()
    # the sweep's recordings as sources, made by the workers; the comparison's made here
    items = [ScaleRecording(s, args.duration_s) for s in range(args.recordings)]
    runs = [recording(s, args.duration_s) for s in range(min(args.compare, args.recordings) or 1)]
    preds = [p for p in P.names() if P.available(p, T, 6, runs[0])[0]]
    missing = [p for p in P.names() if p not in preds]
    print(f"scale run: {len(items)} recordings x {len(DELAYS_FRAMES)} delays ({DELAYS_FRAMES[0]}..{DELAYS_FRAMES[-1]} "
          f"frames) x {len(preds)} predictors = {len(items) * len(DELAYS_FRAMES) * len(preds)} evaluations; "
          f"{args.duration_s:g} s at 60 Hz each (made in {time.perf_counter() - t0:.1f} s); {os.cpu_count()} CPUs; "
          f"load {load()}")
    if missing:
        print(f"not in the default set's available predictors: {', '.join(missing)}")
    base = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="delaycomp-scale-"))
    rows = []
    try:
        for w in workers:
            d = base / f"workers-{w}"
            if d.exists():
                shutil.rmtree(d)
            r = scale(items, preds, w, d)
            rows.append(r)
            print(f"LocalCluster({w}): start-up {r['startup_s']:.1f} s, sweep {r['wall_s']:.1f} s, "
                  f"{r['eval_per_s']:.0f} evaluations/s; client RSS {r['rss0_mb']:.0f} MB before, peak "
                  f"{r['rss_peak_mb']:.0f} MB (at 1/4, 1/2, 3/4, end of the sweep: "
                  f"{', '.join(f'{x:.0f}' for x in r['rss_quarters'])}); Python allocations peak {r['py_peak_mb']:.1f} MB; {r['parts']} Parquet "
                  f"parts, {r['parquet_mb']:.1f} MB; load {r['load_before']} -> {r['load_after']}", flush=True)
        by = {r["workers"]: r for r in rows}
        if 1 in by and 2 in by:
            print(f"speed-up 2 workers / 1 worker: {by[1]['wall_s'] / by[2]['wall_s']:.2f}x (ideal 2 on 2 idle cores)")
        print(f"\nbit for bit: {args.compare} recordings x {len(DELAYS_FRAMES)} delays x {len(preds)} predictors")
        ref, verdict = compare(runs[:args.compare], preds)
        # what the records would cost in the client's memory if kept (scaled from the comparison sweep)
        tracemalloc.start()
        kept = evaluate(runs[:args.compare], preds, delays_frames=DELAYS_FRAMES, jobs=2, progress=False).records
        cur, _ = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        per = cur / len(kept)
        for label, (ok, diff, n_fit, rel) in verdict.items():
            what = (f"identical to serial in the {len(RECORD_KEYS) - len(FIT_FIELDS)} other fields of every record"
                    if ok else "DIFFERS: " + str(diff))
            print(f"  {label:<17} {what}; smooth-fit fields: {n_fit} of {len(ref) * len(FIT_FIELDS)} differ, "
                  f"largest relative difference {rel:.1e}")
        n_full = len(items) * len(DELAYS_FRAMES) * len(preds)
        print(f"records kept in memory: {per:.0f} bytes each (tracemalloc) -> {per * n_full / 2**20:.0f} MB for "
              f"this sweep, {per * 1e4 * len(DELAYS_FRAMES) * len(preds) / 2**20:.0f} MB for 10^4 recordings; "
              f"streamed to Parquet instead")
        print(f"| workers | evaluations | sweep (s) | evaluations/s | client RSS before / peak (MB) | RSS at 1/4, 1/2, "
              f"3/4, end (MB) | client Python peak (MB) | load before -> after |")
        print("|---|---|---|---|---|---|---|---|")
        for r in rows:
            print(f"| {r['workers']} | {r['n_eval']} | {r['wall_s']:.1f} | {r['eval_per_s']:.0f} | {r['rss0_mb']:.0f} / "
                  f"{r['rss_peak_mb']:.0f} | {', '.join(f'{x:.0f}' for x in r['rss_quarters'])} | {r['py_peak_mb']:.1f} | "
                  f"{r['load_before']} -> {r['load_after']} |")
        print(f"peak RSS of this process since start (getrusage): "
              f"{resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024:.0f} MB")
        return 0 if all(v[0] for v in verdict.values()) else 1
    finally:
        if not args.keep:
            shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
