"""Goal 2 of issue 13 (per-evaluation fixed overhead), two source trees in one interleaved
run: each round runs bench/evaluate.py's ``overhead()`` (4 tracking runs x 4 delays x every
predictor, spectra, durations 10/20/30/45 s, CPU time, min of 3 repetitions) in a fresh
process of each tree in turn (old, new, old, new, ...), fits the intercept of CPU per
evaluation against samples, and prints min and median per tree and the new/old ratio per
round, with the load average.

Usage: .venv/bin/python scripts/overhead_trees.py OLD_TREE NEW_TREE [--rounds N]

A tree is a checkout with ``python/`` (its ``delaycomp/_core*.so`` built: for an old commit
``git archive COMMIT python bench | tar -x -C /tmp/old`` and copy this tree's
``python/delaycomp/_core*.so`` there when the core is unchanged) and ``bench/``.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys

from pathlib import Path

import numpy as np

DATA = str(Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracking-cphs2017" / "dp")

CODE = r'''
import sys, json, warnings
sys.dont_write_bytecode = True
tree = sys.argv[1]
sys.path[:0] = [tree + "/python", tree + "/bench"]
warnings.simplefilter("ignore")
import evaluate as B
B.DATA = __import__("pathlib").Path(sys.argv[2])  # the data of the tree this script is in
from delaycomp import predictors as P
import delaycomp.mcfarland, delaycomp.statespace
runs, source, real = B.load_runs(4, False)
preds = [p for p in P.names() if P.available(p, B.T, 6, runs[0])[0]]
durations = [10.0, 20.0, 30.0, 45.0]
res = B.overhead(runs, preds, list(range(3, 19))[::4], durations, 3)
print(json.dumps({"real": real, "file": delaycomp.__file__,
                  "rows": [[res[d][0], res[d][1], res[d][2]] for d in durations]}))
'''


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("old")
    ap.add_argument("new")
    ap.add_argument("--rounds", type=int, default=3)
    a = ap.parse_args()
    out = {"old": [], "new": []}
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    print("load average", " / ".join(f"{x:.2f}" for x in os.getloadavg()), "(start)", flush=True)
    for i in range(a.rounds):
        for name, tree in (("old", a.old), ("new", a.new)):
            txt = subprocess.run([sys.executable, "-c", CODE, tree, DATA], capture_output=True, text=True, check=True,
                                 env=env).stdout.strip().splitlines()[-1]
            d = json.loads(txt)
            rows = np.array(d["rows"])
            b, icpt = np.polyfit(rows[:, 0], rows[:, 1], 1)
            bp, ip = np.polyfit(rows[:, 0], rows[:, 2], 1)
            out[name].append((icpt, b, ip, bp))
            print(f"round {i} {name}: evaluation {1e3 * icpt:.3f} ms + {1e9 * b:.1f} ns/sample; predictions "
                  f"{1e3 * ip:.3f} ms + {1e9 * bp:.1f} ns/sample ({'real' if d['real'] else 'SYNTHETIC'} data, "
                  f"{d['file']}); load {os.getloadavg()[0]:.2f}", flush=True)
    for name in out:
        ic = [x[0] for x in out[name]]
        sl = [x[1] for x in out[name]]
        ip = [x[2] for x in out[name]]
        print(f"{name}: intercept min {1e3 * min(ic):.3f} ms, median {1e3 * statistics.median(ic):.3f} ms; slope median "
              f"{1e9 * statistics.median(sl):.1f} ns/sample; predictions' intercept median {1e3 * statistics.median(ip):.3f} ms")
    print("new/old intercept per round", " ".join(f"{n[0] / o[0]:.2f}" for o, n in zip(out["old"], out["new"])))
    print("load average", " / ".join(f"{x:.2f}" for x in os.getloadavg()), "(end)")


if __name__ == "__main__":
    main()
