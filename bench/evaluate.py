"""The offline evaluation sweep against its goals (issue 13), with baselines from the same run.

Goal 1, the Table-5.6-sized sweep: 16 tracking runs x 16 delays (3..18 frames) x every
available predictor x 45 s at 60 Hz, all metrics (Eq. (5.1) E and its normalized and RMS
forms, both effective-prediction methods, spikes, and the frequency-domain gain/phase
error with coherence), in a process pool of 2 workers (``--jobs``), per-run smooth fits
and worker start-up included: <= 5 s on 2 quiet cores, <= 10 s under load. Which of the
two applies is read from the 1-minute load average at the start of the round (quiet:
below 0.5); both are printed beside the load.

Goal 2, per-evaluation fixed overhead below 0.3 ms: the CPU time of one evaluation
(predictor x delay, the run's smooth fit shared) at several durations of the same runs,
fitted as ``a + b * samples``; the intercept ``a`` is the fixed overhead, so that cost is
linear in samples.

Baselines, timed in the same rounds, interleaved with the measured configurations:

* for goal 1, the predictions alone (every ``predict()`` of the sweep, serial, in this
  process: the Rust core's work that no metric can remove), so the sweep's ratio to it is
  independent of the machine's speed and load;
* for goal 2, the same fit for the predictions alone (their own fixed cost per call).

Rounds are interleaved (sweep, baseline, sweep, ...), min and median are printed, and
the verdicts read the median. No verdict from ``--quick`` (4 runs x 4 delays) or from
synthetic runs standing in for ../shared/data (``--synthetic``, or when the data is
absent: the bench says which data it used).

Run: .venv/bin/python bench/evaluate.py [--jobs N] [--rounds N] [--quick] [--synthetic] [--goal 1|2|both]
"""

import argparse
import os
import resource
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from _common import interleaved, load_average, load_line, stats, verdict

from delaycomp import predictors as P
from delaycomp.evaluate import RunContext, evaluate, evaluate_run, predict, warmup_frames
from delaycomp.readers import read_run
from delaycomp.runs import Run
from delaycomp.threads import single_thread_blas

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracking-cphs2017" / "dp"
T = 1 / 60
GOAL_QUIET_S, GOAL_LOADED_S, QUIET_LOAD = 5.0, 10.0, 0.5
GOAL_OVERHEAD_MS = 0.3


def synthetic(seed, seconds=45.0):
    """A 45-s run of the CPHS-2017 plant (a rate-integrating plant driven by 8 random
    sinusoids): the stand-in when the tracking data is absent."""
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


def load_runs(n_runs, force_synthetic):
    files = sorted(DATA.glob("*.csv"))[:n_runs] if DATA.exists() and not force_synthetic else []
    if len(files) == n_runs:
        return [read_run(f) for f in files], f"real: the first {n_runs} tracking runs of {DATA}", True
    why = "--synthetic" if force_synthetic else f"{DATA} absent or with fewer than {n_runs} runs"
    return [synthetic(s) for s in range(n_runs)], f"SYNTHETIC runs of the CPHS-2017 plant ({why})", False


def predictions_only(runs, preds, delays):
    """The baseline of goal 1: every prediction of the sweep, serial, nothing else."""
    def run():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            for r in runs:
                for n in delays:
                    w0 = warmup_frames(n, r.frame_s)
                    for p in preds:
                        predict(r, p, n, {"start": w0}, warmup=w0)
    return run


def sweep(runs, preds, delays, jobs, cpu):
    def run():
        ch0 = resource.getrusage(resource.RUSAGE_CHILDREN)
        c0 = time.process_time()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            ev = evaluate(runs, preds, delays_frames=delays, jobs=jobs, progress=False, spectra=True)
        ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu.append((time.process_time() - c0) + (ch1.ru_utime + ch1.ru_stime) - (ch0.ru_utime + ch0.ru_stime))
        assert len(ev.records) == len(runs) * len(delays) * len(preds)
    return run


def overhead(runs, preds, delays, durations_s, rounds):
    """CPU seconds per evaluation (metrics, context shared) and per prediction at each
    duration, min over interleaved rounds; returns ``{duration: (samples, eval_s, pred_s)}``."""
    cut = {d: [r.slice(0.0, d) for r in runs] for d in durations_s}
    ctx = {d: [RunContext(r) for r in rs] for d, rs in cut.items()}
    n_eval = len(runs) * len(delays) * len(preds)

    def ev(d):
        def f():
            c0 = time.process_time()
            for r, c in zip(cut[d], ctx[d]):
                evaluate_run(r, preds, delays, context=c, spectra=True)
            return (time.process_time() - c0) / n_eval
        return f

    def pr(d):
        base = predictions_only(cut[d], preds, delays)

        def f():
            c0 = time.process_time()
            base()
            return (time.process_time() - c0) / n_eval
        return f

    configs = {}
    for d in durations_s:
        configs[("eval", d)] = ev(d)
        configs[("pred", d)] = pr(d)
    with warnings.catch_warnings(), single_thread_blas():
        warnings.simplefilter("ignore")
        times = interleaved(configs, rounds, warmup=1, clock=time.process_time)
    out = {}
    for d in durations_s:
        samples = statistics.mean(r.n - warmup_frames(n, T) for r in cut[d] for n in delays)
        out[d] = (samples, min(times[("eval", d)]), min(times[("pred", d)]))
    return out


def line_fit(x, y):
    b, a = np.polyfit(np.asarray(x, float), np.asarray(y, float), 1)
    return a, b


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=None, help="counted rounds of the sweep (default 3, --quick 1)")
    ap.add_argument("--quick", action="store_true", help="4 runs x 4 delays, 1 round (no verdict)")
    ap.add_argument("--synthetic", action="store_true", help="use synthetic runs even if the data is present")
    ap.add_argument("--goal", choices=("1", "2", "both"), default="both",
                    help="which goal to measure (default both; 2 alone skips the sweep's minutes)")
    args = ap.parse_args(argv)
    n_runs, delays = (4, [3, 6, 12, 17]) if args.quick else (16, list(range(3, 19)))
    rounds = args.rounds or (1 if args.quick else 3)
    runs, source, real = load_runs(n_runs, args.synthetic)
    preds = [p for p in P.names() if P.available(p, T, 6, runs[0])[0]]
    missing = [p for p in P.names() if p not in preds]
    n_eval = len(runs) * len(delays) * len(preds)
    print(f"goal 1: the sweep <= {GOAL_QUIET_S:g} s on 2 quiet cores (load < {QUIET_LOAD}), <= {GOAL_LOADED_S:g} s "
          "under load; baseline: the predictions alone, serial")
    print(f"goal 2: per-evaluation fixed overhead < {GOAL_OVERHEAD_MS} ms (intercept of CPU per evaluation against "
          "samples); baseline: the same fit for the predictions alone")
    print(f"data: {source}")
    print(f"{len(runs)} runs x {len(delays)} delays ({delays[0]}..{delays[-1]} frames) x {len(preds)} predictors = "
          f"{n_eval} evaluations, {runs[0].duration_s:.0f} s at {1 / T:.0f} Hz, all metrics with spectra; "
          f"jobs={args.jobs}; {os.cpu_count()} CPUs")
    if missing:
        print(f"not available (skipped): {', '.join(missing)}")

    if args.goal != "2":
        goal_1(args, runs, preds, delays, rounds, n_eval, real)
    if args.goal != "1":
        goal_2(args, runs, preds, delays, real)
    return 0


def goal_1(args, runs, preds, delays, rounds, n_eval, real):
    """The sweep against the predictions alone, interleaved rounds."""
    cpu = []
    loads = []

    def sweep_round():
        loads.append(load_average()[0])
        return None

    configs = {
        "load": lambda: sweep_round() or 0.0,
        "sweep": sweep(runs, preds, delays, args.jobs, cpu),
        "predictions alone (baseline)": predictions_only(runs, preds, delays),
    }
    # warm-up: a one-run sweep (imports, the first fork), not counted
    sweep(runs[:1], preds, delays[:1], 1, [])()
    print(f"{load_line()} (at start)")
    times = interleaved(configs, rounds, warmup=0)
    cpu_sweep = cpu
    s = stats(times["sweep"], times["predictions alone (baseline)"])
    b = stats(times["predictions alone (baseline)"])
    print()
    print(f"{'goal 1 (wall s)':<34}{'min':>8}{'median':>8}   {rounds} interleaved rounds")
    print(f"{'sweep, jobs=' + str(args.jobs):<34}{s['min']:8.2f}{s['median']:8.2f}")
    print(f"{'predictions alone (baseline)':<34}{b['min']:8.2f}{b['median']:8.2f}")
    print(f"{'sweep / baseline (per round)':<34}{s['ratio_min']:8.2f}{s['ratio_median']:8.2f}")
    print(f"{'sweep CPU, all processes (s)':<34}{min(cpu_sweep):8.2f}{statistics.median(cpu_sweep):8.2f}")
    print(f"{'ms per evaluation (wall, median)':<34}{1e3 * s['median'] / n_eval:8.3f}")
    print(f"{'load average (1 min) per round':<34}{' '.join(f'{x:.2f}' for x in loads)}")
    load0 = statistics.median(loads)
    goal = GOAL_QUIET_S if load0 < QUIET_LOAD else GOAL_LOADED_S
    kind = "quiet" if load0 < QUIET_LOAD else "loaded"
    print(f"goal 1 ({kind}: <= {goal:g} s, median {s['median']:.2f} s at load {load0:.2f}): "
          f"{verdict(s['median'] <= goal, quick=args.quick, data_ok=real)}")


def goal_2(args, runs, preds, delays, real):
    """The per-evaluation fixed overhead against the predictions' own, interleaved rounds."""
    print(f"{load_line()} (goal 2, at start)")
    durations = [10.0, 20.0, 30.0, 45.0]
    o_runs = runs[:2] if args.quick else runs[:4]
    o_delays = delays[:2] if args.quick else delays[::4]
    res = overhead(o_runs, preds, o_delays, durations, 1 if args.quick else 3)
    xs = [res[d][0] for d in durations]
    a_e, b_e = line_fit(xs, [res[d][1] for d in durations])
    a_p, b_p = line_fit(xs, [res[d][2] for d in durations])
    print()
    print(f"goal 2: CPU per evaluation ({len(o_runs)} runs x {len(o_delays)} delays x {len(preds)} predictors, "
          "min of interleaved rounds)")
    print(f"{'duration (s)':<14}{'samples':>9}{'evaluation (ms)':>17}{'prediction (ms)':>17}")
    for d in durations:
        n, e, p_ = res[d]
        print(f"{d:<14.0f}{n:9.0f}{1e3 * e:17.3f}{1e3 * p_:17.3f}")
    print(f"fit a + b*samples: evaluation a = {1e3 * a_e:.3f} ms, b = {1e9 * b_e:.1f} ns/sample; "
          f"predictions alone (baseline) a = {1e3 * a_p:.3f} ms, b = {1e9 * b_p:.1f} ns/sample")
    print(f"{load_line()} (at end)")
    print(f"goal 2 (intercept < {GOAL_OVERHEAD_MS} ms, {1e3 * a_e:.3f} ms): "
          f"{verdict(1e3 * a_e < GOAL_OVERHEAD_MS, quick=args.quick, data_ok=real)}")


if __name__ == "__main__":
    sys.exit(main())
