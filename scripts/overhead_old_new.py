"""Per-evaluation CPU, old against new in one interleaved run (docs/performance.md): the
second round's evaluate_run/metrics changes switched off by monkeypatching (the Welch
set-up per predictor, the run's signals per predict()). Run: .venv/bin/python
scripts/overhead_old_new.py (from the worktree; reads ../shared/data)."""
import sys, time, statistics, warnings
sys.path.insert(0, str(__import__("pathlib").Path(__file__).resolve().parents[1] / "bench")); warnings.simplefilter("ignore")
import numpy as np
import evaluate as B
from _common import load_line
from delaycomp import predictors as P, metrics as M, evaluate as E
from delaycomp.threads import single_thread_blas
runs, *_ = B.load_runs(4, False)
preds = [p for p in P.names() if P.available(p, B.T, 6, runs[0])[0]]
delays = [3, 7, 11, 15]
new_fe, new_sig = M._WelchReference.frequency_error, E.RunContext.signals
def old_fe(self, y_c):
    yc = M._clean(np.asarray(y_c, dtype=float).reshape(-1))
    return M._frequency_error_of(self.f, self.Y, self.pyy, yc, self.frame_s, self.nper)
old_sig = property(lambda self: None)
print(load_line())
res = {}
with single_thread_blas():
    for d in (10.0, 45.0):
        cut = [r.slice(0.0, d) for r in runs]
        ctx = [E.RunContext(r) for r in cut]
        for rnd in range(4):
            for tree in ("old", "new"):
                M._WelchReference.frequency_error = old_fe if tree == "old" else new_fe
                E.RunContext.signals = old_sig if tree == "old" else new_sig
                t0 = time.process_time()
                for r, c in zip(cut, ctx):
                    E.evaluate_run(r, preds, delays, context=c, spectra=True)
                el = (time.process_time() - t0) / (len(cut) * len(delays) * len(preds))
                if rnd: res.setdefault((tree, d), []).append(el)
for d in (10.0, 45.0):
    o, n = res[("old", d)], res[("new", d)]
    print(f"{d:.0f} s: old {1e3*min(o):.3f} ms (median {1e3*statistics.median(o):.3f}), new {1e3*min(n):.3f} ms "
          f"(median {1e3*statistics.median(n):.3f}); new/old per round {' '.join(f'{b/a:.2f}' for a, b in zip(o, n))}")
print(load_line())
