"""ns/sample of each adaptive predictor (Sec. 4.4) beside padasip's FilterRLS and
FilterLMS (n = 3) and a per-sample Python loop, all measured in the same run;
and the state_space_coeff kind beside McFarland. With --windup, the 10^7-sample
RLS wind-up check of issue 3 (5 minutes of zero velocity with lambda = 0.99).

The speed-up over padasip is timed in interleaved rounds on the same samples
(each round runs the core and padasip once on the first ``--padasip-samples``
samples, in alternating order) and printed per round as min and median; so is
state_space_coeff against McFarland. ``--quick`` prints no verdict.

Run: .venv/bin/python bench/adaptive.py [--samples N] [--rounds R] [--quick] [--windup]
Goals: RLS <= 50 ns/sample/channel and >= 100x faster than padasip (issue 3);
state_space_coeff <= McFarland per sample (issue 13).
"""

import argparse
import time

import numpy as np

import delaycomp as dc
from delaycomp.mcfarland import sinusoidal_filter

from _common import best_of, interleaved_rounds, load_average_text, min_median

T = 1 / 60
ALGS = ["rls", "rls_forgetting", "kaczmarz", "sa", "sa_forgetting", "lms", "robbins_monro"]


def core_ns(filt, signals, total, chunk=100_000):
    """ns/sample of a core filter: `total` samples processed as repeated runs of
    `chunk` samples, keeping the fastest run (robust on a shared machine)."""
    chunk = min(chunk, total)
    part = [s[:chunk] for s in signals]
    reps = max(5, 2 * total // chunk)
    return best_of(lambda: (filt.reset(), filt.process(*part)), reps) / part[0].shape[0] * 1e9 / (
        part[0].shape[1] if part[0].ndim == 2 else 1
    )


def signal(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    y = np.sin(0.7 * t) + 0.3 * np.sin(2.3 * t + 1) + 1e-3 * rng.normal(size=n).cumsum()
    v = np.gradient(y, T)
    return y, v


def padasip_loop(cls, y, v, n, **kw):
    # The same causal regression: target y(k) - y(k-n), regressor j(k-n).
    f = cls(n=3, w="zeros", **kw)
    out = np.empty(len(y))
    for k in range(n + 2, len(y)):
        f.adapt(y[k] - y[k - n], np.array([v[k - n], v[k - n - 1], v[k - n - 2]]))
        out[k] = y[k] + f.w @ np.array([v[k], v[k - 1], v[k - 2]])
    return out


def python_rls_loop(y, v, n, lam=0.99, delta=1e-3):
    theta = np.zeros(3)
    P = np.eye(3) / delta
    out = np.empty(len(y))
    for k in range(n + 2, len(y)):
        g = np.array([v[k - n], v[k - n - 1], v[k - n - 2]])
        pg = P @ g
        K = pg / (lam + g @ pg)
        theta += K * (y[k] - y[k - n] - g @ theta)
        P = (P - np.outer(K, pg)) / lam
        out[k] = y[k] + theta @ np.array([v[k], v[k - 1], v[k - 2]])
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--quick", action="store_true", help="100k samples, 3 rounds, no verdict")
    ap.add_argument("--rounds", type=int, default=7, help="interleaved rounds against padasip and McFarland (default 7)")
    ap.add_argument("--padasip-samples", type=int, default=20_000,
                    help="samples of each interleaved core/padasip round (default 20000)")
    ap.add_argument("--windup", action="store_true", help="also run the 10^7-sample wind-up check")
    args = ap.parse_args()
    N = 100_000 if args.quick else args.samples
    n_slow = 5_000 if args.quick else args.padasip_samples
    rounds = 3 if args.quick else args.rounds
    load_before = load_average_text()
    n = 12
    y, v = signal(N)
    rows = []
    for alg in ALGS:
        rows.append((f"core {alg}", core_ns(dc.AdaptivePredictor(alg, n), (y, v), N), 1))
    for ch in (8,):
        f = dc.AdaptivePredictor("rls_forgetting", n, channels=ch)
        Y = np.ascontiguousarray(np.tile(y[: N // ch, None], (1, ch)))
        V = np.ascontiguousarray(np.tile(v[: N // ch, None], (1, ch)))
        rows.append((f"core rls_forgetting, {ch} channels (per sample per channel)", core_ns(f, (Y, V), N, chunk=100_000 // ch), 1))
    f = dc.AdaptivePredictor("rls_forgetting", n)
    ys, vs = y[:n_slow], v[:n_slow]

    def py_step():
        f.reset()
        for a, b in zip(ys.tolist(), vs.tolist()):
            f.step(a, b)

    rows.append(("core rls_forgetting via per-sample Python step()", best_of(py_step, 1) / n_slow * 1e9, 0))
    rows.append(("pure-Python/numpy RLS loop", best_of(lambda: python_rls_loop(ys, vs, n), 1) / n_slow * 1e9, 0))
    # state-space coefficient form beside McFarland: same samples, interleaved rounds
    ddy = np.gradient(v, T)
    u = np.cos(1.1 * np.arange(N) * T)
    ssc = dc.StateSpaceCoefficients([1.0, 0.19, 0.0169, 4.4e-4, 3.5e-5], T)
    mcf = sinusoidal_filter(0.2, T)
    m = min(N, 200_000)
    sig4 = [s[:m] for s in (y, v, ddy, u)]
    ts = interleaved_rounds({"ssc": lambda: (ssc.reset(), ssc.process(*sig4)),
                             "mcf": lambda: (mcf.reset(), mcf.process(*sig4[:2]))}, rounds, number=3)
    rows.append(("core state_space_coeff", min(ts["ssc"]) / m * 1e9, 1))
    rows.append(("core mcfarland", min(ts["mcf"]) / m * 1e9, 1))
    ssc_ratio = min_median([a / b for a, b in zip(ts["ssc"], ts["mcf"])])
    # padasip beside the core, on the same n_slow samples, in interleaved rounds
    speedups = {}
    try:
        import padasip

        core_rls = dc.AdaptivePredictor("rls_forgetting", n)
        core_lms = dc.AdaptivePredictor("lms", n)
        fns = {
            "core rls": lambda: (core_rls.reset(), core_rls.process(ys, vs)),
            "padasip rls": lambda: padasip_loop(padasip.filters.FilterRLS, ys, vs, n, mu=0.99),
            "core lms": lambda: (core_lms.reset(), core_lms.process(ys, vs)),
            "padasip lms": lambda: padasip_loop(padasip.filters.FilterLMS, ys, vs, n, mu=0.05),
        }
        tp = interleaved_rounds(fns, rounds)
        rows.append(("padasip FilterRLS (n=3, mu=0.99)", min(tp["padasip rls"]) / n_slow * 1e9, 0))
        rows.append(("padasip FilterLMS (n=3, mu=0.05)", min(tp["padasip lms"]) / n_slow * 1e9, 0))
        for alg in ("rls", "lms"):
            speedups[alg] = min_median([p / c for p, c in zip(tp[f"padasip {alg}"], tp[f"core {alg}"])])
    except ImportError:
        print("padasip not installed (pip install delaycomp[bench]): skipped")
    load_after = load_average_text()
    print(f"{N} samples per core filter (fastest of repeated 100k-sample runs); Python loops {n_slow} samples; delay_frames = {n}")
    print(f"{load_before} before, {load_after} after\n")
    print(f"{'filter':58s} {'ns/sample':>10s}")
    for name, ns, _ in rows:
        print(f"{name:58s} {ns:10.1f}")
    d = dict((r[0], r[1]) for r in rows)
    verdict = lambda ok: "(quick: no verdict)" if args.quick else ("met" if ok else "NOT met")
    print(f"\n{rounds} interleaved rounds on the same samples, ratio per round (min / median):")
    if speedups:
        for alg, label in (("rls", "RLS (forgetting) over padasip FilterRLS"), ("lms", "LMS over padasip FilterLMS")):
            lo, med = speedups[alg]
            print(f"  speed-up of the core {label} on {n_slow} samples: {lo:.0f}x / {med:.0f}x (goal >= 100x): {verdict(lo >= 100)}")
    print(f"  core RLS {d['core rls']:.1f} ns/sample (goal <= 50): {verdict(d['core rls'] <= 50)}")
    print(f"  state_space_coeff / mcfarland on {m} samples: {ssc_ratio[0]:.2f} / {ssc_ratio[1]:.2f} (goal <= 1): "
          f"{verdict(ssc_ratio[1] <= 1)}")
    if args.windup:
        windup(10_000_000)


def windup(total, stretch=18000, n=12):
    """RLS lambda = 0.99 over `total` samples with a 5-minute zero-velocity stretch in the middle."""
    L = (total - stretch) // 2
    f = dc.AdaptivePredictor("rls_forgetting", n, **{"lambda": 0.99})
    chunk = 1_000_000
    worst_sym = 0.0
    min_eig = np.inf
    errs = []
    t0 = time.perf_counter()
    pos = 0
    y_last = 0.0

    def feed(y, v):
        nonlocal worst_sym, min_eig
        yp = f.process(y, v)
        P = f.covariance()
        worst_sym = max(worst_sym, float(np.max(np.abs(P - P.T))))
        min_eig = min(min_eig, float(np.linalg.eigvalsh(P).min()))
        assert np.all(np.isfinite(P)) and np.all(np.isfinite(yp))
        return yp

    for part in ("pre", "stretch", "post"):
        if part == "stretch":
            yp = feed(np.full(stretch, y_last), np.zeros(stretch))
            continue
        done = 0
        while done < L:
            m = min(chunk, L - done)
            y, v = signal(m + n, seed=pos)
            y = y + (y_last - y[0])
            yp = feed(y[:m], v[:m])
            e = yp[: m - n] - y[n:m]
            if part == "post" and done == 0:
                errs.append(("post first 1200 frames", float(np.sqrt(np.mean(e[:1200] ** 2)))))
                errs.append(("post frames 1200..21200", float(np.sqrt(np.mean(e[1200:21200] ** 2)))))
            if part == "pre" and done + m == L:
                errs.append(("pre last 20000 frames", float(np.sqrt(np.mean(e[-20000:] ** 2)))))
            y_last = y[m - 1]
            done += m
            pos += 1
    print(f"\nwind-up: {total} samples incl. {stretch} frames of zero velocity, lambda = 0.99, {time.perf_counter() - t0:.1f} s")
    print(f"  max |P - P^T| = {worst_sym:.3g}; min eigenvalue of P at chunk ends = {min_eig:.3g} (> 0: positive definite)")
    for name, r in errs:
        print(f"  RMS prediction error, {name}: {r:.3g}")


if __name__ == "__main__":
    main()
