"""The smooth fit of Sec. 5.1 before and after smoothfit.py, on every tracking run.

For each run of ../shared/data/tracking-cphs2017: the old fit (``fit_bits.legacy_fit``:
greedy frequencies, then ``least_squares(method="lm", max_nfev=30)``, unconverged) and the
new one (``metrics.fit_smooth``: variable projection, converged), each timed as CPU in
interleaved rounds; then every record of the sweep (16 delays x the default predictors)
computed with each fit, and the four fields derived from it compared: fit_floor, fit_r2,
gain_error_fit, effective_prediction_ms (per run: the largest and the median difference
over predictors and delays). Runs 0-7 (file order) are the ones the refine's box was chosen
on; the others are held out and summarized apart.

Run: .venv/bin/python scripts/fit_old_new.py [--runs N] [--rounds R] [--json OUT]
"""

import argparse
import json
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fit_bits  # noqa: E402

from delaycomp import metrics as M  # noqa: E402
from delaycomp.evaluate import RunContext, evaluate_run  # noqa: E402
from delaycomp.readers import read_run  # noqa: E402
from delaycomp.threads import single_thread_blas  # noqa: E402

FIELDS = ("fit_floor", "fit_r2", "gain_error_fit", "effective_prediction_ms")
TUNED = 8


def legacy_smoothfit(t, x, n_sines=13, poly_order=4):
    """The old fit as a :class:`metrics.SmoothFit` (the old fit_smooth's own result)."""
    w, c, r = fit_bits.legacy_fit(t, x, n_sines, poly_order)
    t_mid = 0.5 * (t[0] + t[-1])
    t_half = max(0.5 * (t[-1] - t[0]), float(np.median(np.diff(t))))
    ss = float(r @ r)
    var = float(np.var(x))
    return M.SmoothFit(w_rad_s=w, coef=c, poly_order=poly_order, t_mid_s=t_mid, t_half_s=t_half,
                       residual_rms=math.sqrt(ss / x.size), r2=1.0 - ss / (var * x.size))


def records_with(run, fit, delays):
    ctx = RunContext(run)
    ctx.fit = fit
    return evaluate_run(run, delays_frames=delays, context=ctx)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=0, help="first N runs only (default all)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved timing rounds per run")
    ap.add_argument("--json", help="write the per-run figures here")
    a = ap.parse_args()
    files = sorted(fit_bits.DATA.glob("*.csv"))
    if a.runs:
        files = files[:a.runs]
    delays = list(range(3, 19))
    rows = []
    t_old, t_new = [], []
    import os

    print(f"load average {os.getloadavg()[0]:.2f}; {len(files)} runs x {len(delays)} delays")
    with single_thread_blas():
        for i, f in enumerate(files):
            run = read_run(f)
            t, y = np.asarray(run.t, float), np.asarray(run.y, float)
            to, tn = [], []
            for _ in range(a.rounds):  # interleaved: old, new, old, new, ...
                c0 = time.process_time()
                old = legacy_smoothfit(t, y)
                c1 = time.process_time()
                new = M.fit_smooth(t, y)
                c2 = time.process_time()
                to.append(c1 - c0)
                tn.append(c2 - c1)
            t_old += to
            t_new += tn
            ro, rn = records_with(run, old, delays), records_with(run, new, delays)
            diffs = {}
            for k in FIELDS:
                d = [abs(p[k] - q[k]) for p, q in zip(ro, rn) if p[k] == p[k] and q[k] == q[k]]
                rel = [abs(p[k] - q[k]) / max(abs(p[k]), 1e-300) for p, q in zip(ro, rn) if p[k] == p[k] and q[k] == q[k]]
                diffs[k] = {"max": max(d), "median": statistics.median(d), "max_rel": max(rel),
                            "median_rel": statistics.median(rel)}
            row = {"run": f.name, "tuned": i < TUNED, "old_r2": old.r2, "new_r2": new.r2,
                   "old_cpu_s": min(to), "new_cpu_s": min(tn), "diff": diffs}
            rows.append(row)
            print(f"{i:2d} {'tuned' if i < TUNED else 'held '} r2 {old.r2:.6f} -> {new.r2:.6f}  fit CPU {min(to) * 1e3:6.1f} -> "
                  f"{min(tn) * 1e3:5.1f} ms  floor rel max {diffs['fit_floor']['max_rel']:.3g}  gef rel max "
                  f"{diffs['gain_error_fit']['max_rel']:.3g} (median {diffs['gain_error_fit']['median_rel']:.3g})  "
                  f"eff.pred max {diffs['effective_prediction_ms']['max']:.4f} ms (median "
                  f"{diffs['effective_prediction_ms']['median']:.4f})", flush=True)
    for label, sel in (("tuned-on runs", [r for r in rows if r["tuned"]]), ("held-out runs", [r for r in rows if not r["tuned"]]),
                       ("all runs", rows)):
        if not sel:
            continue
        print(f"\n{label} ({len(sel)}):")
        for k in FIELDS:
            mx = max(r["diff"][k]["max"] for r in sel)
            md = statistics.median(r["diff"][k]["median"] for r in sel)
            mxr = max(r["diff"][k]["max_rel"] for r in sel)
            mdr = statistics.median(r["diff"][k]["median_rel"] for r in sel)
            print(f"  {k:<24} max |diff| {mx:.4g} (relative {mxr:.3g}); median of per-run medians {md:.4g} (relative {mdr:.3g})")
        print(f"  fit_r2 old {min(r['old_r2'] for r in sel):.6f}..{max(r['old_r2'] for r in sel):.6f}, "
              f"new {min(r['new_r2'] for r in sel):.6f}..{max(r['new_r2'] for r in sel):.6f}")
    print(f"\nfit CPU per run (all rounds, interleaved): old min {min(t_old) * 1e3:.1f} ms median "
          f"{statistics.median(t_old) * 1e3:.1f} ms; new min {min(t_new) * 1e3:.1f} ms median "
          f"{statistics.median(t_new) * 1e3:.1f} ms; ratio of medians {statistics.median(t_old) / statistics.median(t_new):.2f}; "
          f"load average {os.getloadavg()[0]:.2f}")
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1))


if __name__ == "__main__":
    sys.exit(main())
