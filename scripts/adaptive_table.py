"""Table 4.1 on the CPHS2017 tracking runs: converged coefficients, their sum and
spread, and the gain-error figure of Eq. (5.1) per algorithm.

    .venv/bin/python scripts/adaptive_table.py [--delay-frames 12] [--data DIR]

E/N = sum_k (y_c(k) - y(k))^2 / N with y_c(k) = y_p(k - n), the prediction
delayed by the transport delay it compensates, over the frames from
--skip-s seconds on (default 5 s, after the adaptive start-up). Printed per
algorithm: mean theta over the runs, mean sum, mean spread (max-min of theta
over |sum|), mean E/N, E/N relative to McFarland (mean of per-run ratios),
the number of runs on which the algorithm has the lowest E among the
adaptive ones, and the largest |y_c - y| (spikes).
"""

import argparse
from pathlib import Path

import numpy as np

from delaycomp.adaptive import td_least_squares
from delaycomp.filters import AdaptivePredictor, McFarland
from delaycomp.mcfarland import sinusoidal_tuning
from delaycomp.readers import read_run

ADAPTIVE = ["rls", "rls_forgetting", "kaczmarz", "sa", "sa_forgetting", "lms", "robbins_monro"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--delay-frames", type=int, default=12)
    ap.add_argument("--skip-s", type=float, default=5.0)
    ap.add_argument("--data", default=str(Path(__file__).resolve().parents[2] / "shared" / "data" / "tracking-cphs2017" / "dp"))
    args = ap.parse_args()
    n = args.delay_frames
    files = sorted(Path(args.data).glob("*.csv"))
    names = ["none", "mcfarland"] + ADAPTIVE + ["td-ls (offline)"]
    res = {k: {"theta": [], "E": [], "peak": []} for k in names}
    for f in files:
        run = read_run(f, format="cphs2017")
        y, v = run.y, run.dy
        k0 = n + int(round(args.skip_s / run.frame_s))
        yc_target = y[k0:]

        def score(name, yp, theta):
            yc = yp[k0 - n : len(y) - n]
            d = yc - yc_target
            res[name]["E"].append(float(d @ d) / d.size)
            res[name]["peak"].append(float(np.max(np.abs(d))))
            res[name]["theta"].append(np.asarray(theta, float))

        score("none", y, [0, 0, 0])
        d = sinusoidal_tuning(n * run.frame_s, run.frame_s)
        score("mcfarland", McFarland(d.b).process(y, v), d.b)
        for alg in ADAPTIVE:
            p = AdaptivePredictor(alg, n)
            score(alg, p.process(y, v), p.theta)
        td = td_least_squares(y, v, n)
        score("td-ls (offline)", McFarland(td.theta).process(y, v), td.theta)
    E_mc = np.array(res["mcfarland"]["E"])
    E_ad = np.array([res[a]["E"] for a in ADAPTIVE])
    best = np.argmin(E_ad, axis=0)
    print(f"{len(files)} runs, n = {n} frames ({n / 60 * 1000:.0f} ms at 60 Hz), E over frames from {args.skip_s} s\n")
    print(f"{'algorithm':18s} {'b0':>8s} {'b1':>8s} {'b2':>8s} {'sum':>7s} {'spread':>7s} {'E/N':>10s} {'E/E_McF':>8s} {'best':>5s} {'max|err|':>9s}")
    for k in names:
        th = np.array(res[k]["theta"])
        E = np.array(res[k]["E"])
        sums = th.sum(axis=1)
        ok = np.abs(sums) > 0
        spread = (th.max(axis=1) - th.min(axis=1))[ok] / np.abs(sums[ok])
        spread_s = f"{spread.mean():7.3f}" if spread.size else f"{'-':>7s}"
        nbest = int(np.sum(best == ADAPTIVE.index(k))) if k in ADAPTIVE else ""
        m = th.mean(axis=0)
        print(
            f"{k:18s} {m[0]:8.4f} {m[1]:8.4f} {m[2]:8.4f} {sums.mean():7.4f} {spread_s} "
            f"{E.mean():10.3e} {np.mean(E / E_mc):8.3f} {nbest!s:>5s} {np.mean(res[k]['peak']):9.4f}"
        )
    print("\nspread = (max - min of theta) / |sum|, mean over runs; best = runs on which the algorithm has the lowest E of the adaptive ones;")
    print("max|err| = mean over runs of the largest |y_c - y|. td-ls is fitted on the whole run (not causal): a lower bound for fixed coefficients.")


if __name__ == "__main__":
    main()
