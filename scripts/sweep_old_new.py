"""CPU and wall time of a 4-run sweep (16 delays, every predictor, spectra, jobs=2, children
included) by two source trees of delaycomp, interleaved (old, new, old, new, ...), 3 rounds:
the speed-up of a change measured as a ratio in one run.

Usage: .venv/bin/python scripts/sweep_old_new.py OLD_PYTHON_DIR NEW_PYTHON_DIR

Each directory is a tree's ``python/`` folder with its ``delaycomp/_core*.so`` built (for an
old commit: ``git worktree add /tmp/old <commit>``, then copy this tree's
``python/delaycomp/_core*.so`` into ``/tmp/old/python/delaycomp/`` if the core is unchanged).
"""
import json
import statistics
import subprocess
import sys
code = r'''
import sys, time, resource, warnings, json
sys.path.insert(0, sys.argv[1])
from pathlib import Path
import delaycomp
from delaycomp import predictors as P
from delaycomp.evaluate import evaluate
from delaycomp.readers import read_run
import delaycomp.mcfarland, delaycomp.statespace
warnings.simplefilter("ignore")
runs = [read_run(f) for f in sorted(Path(sys.argv[2]).glob("*.csv"))[:4]]
preds = [p for p in P.names() if P.available(p, runs[0].frame_s, 6, runs[0])[0]]
c0 = time.process_time(); ch0 = resource.getrusage(resource.RUSAGE_CHILDREN); t0 = time.perf_counter()
ev = evaluate(runs, preds, delays_frames=list(range(3, 19)), jobs=2, progress=False, spectra=True)
w = time.perf_counter() - t0; ch1 = resource.getrusage(resource.RUSAGE_CHILDREN)
cpu = time.process_time() - c0 + (ch1.ru_utime + ch1.ru_stime) - (ch0.ru_utime + ch0.ru_stime)
print(json.dumps({"cpu": cpu, "wall": w, "n": len(ev.records), "file": delaycomp.__file__}))
'''
from pathlib import Path

DATA = str(Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracking-cphs2017" / "dp")
res = {"old": [], "new": []}
for i in range(3):
    for name, path in (("old", sys.argv[1]), ("new", sys.argv[2])):
        out = subprocess.run([sys.executable, "-c", code, path, DATA], capture_output=True, text=True, check=True).stdout
        d = json.loads(out.strip().splitlines()[-1]); res[name].append(d); print(name, d, flush=True)
for k in res:
    print(k, "cpu min/median", min(d["cpu"] for d in res[k]), statistics.median(d["cpu"] for d in res[k]),
          "wall min/median", min(d["wall"] for d in res[k]), statistics.median(d["wall"] for d in res[k]))
r = [n["cpu"] / o["cpu"] for o, n in zip(res["old"], res["new"])]
print("new/old CPU per round", r)
import os; print("load", os.getloadavg())
