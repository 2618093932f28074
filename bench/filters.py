"""ns/sample of every fixed runtime filter through Python (``Filter.process``, one
call for the whole record) beside baselines measured in the same run, in
interleaved rounds (min and median): scipy.signal.lfilter with the same taps, a
numpy-vectorized form where one exists, and a per-sample Python loop (timed on
fewer samples). Then the Rust floor: the Rust example
``core/examples/bench_filters.rs`` (run by this script when cargo is on PATH)
times each filter through the Rust API against the same arithmetic as a tight
Rust loop, also in interleaved rounds.

Goals: through Python, core <= 2x the faster of lfilter and numpy, and >= 100x
the Python loop (issue 2); through the Rust API, core <= 2x the Rust floor, and
state_space_coeff <= McFarland per sample (issue 13). ``--quick`` prints no
verdict.

Run: .venv/bin/python bench/filters.py [--samples N] [--rounds R] [--quick] [--no-rust]
"""

import argparse
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
from scipy import signal

import delaycomp as dc
from delaycomp.delay import discrete_pade
from delaycomp.leadlag import discretize_leadlag
from delaycomp.mcfarland import sinusoidal_tuning
from delaycomp.delay import pade_delay_filter
from delaycomp.leadlag import leadlag_filter

from _common import best_of, interleaved_rounds, load_average_text, min_median

T = 1 / 60
CORE_DIR = Path(__file__).resolve().parent.parent / "core"


def py_iir(b, a, x):
    # Transposed direct form II, one sample at a time in Python.
    n = len(a) - 1
    z = [0.0] * n
    out = []
    for xk in x:
        y = b[0] * xk + z[0]
        for i in range(n - 1):
            z[i] = b[i + 1] * xk - a[i + 1] * y + z[i + 1]
        z[n - 1] = b[n] * xk - a[n] * y
        out.append(y)
    return out


def py_fir_velocity(b, y, v):
    hist = [v[0]] * len(b)
    out = []
    for yk, vk in zip(y, v):
        hist = [vk] + hist[:-1]
        out.append(yk + sum(bi * hi for bi, hi in zip(b, hist)))
    return out


def py_delay(n, x):
    buf = [x[0]] * (n + 1)
    out = []
    for xk in x:
        buf = buf[1:] + [xk]
        out.append(buf[0])
    return out


def py_spike(b, mu, y, v):
    yp = py_fir_velocity(b, y, v)
    out, md, prev = [yp[0]], 0.0, yp[0]
    for k in range(1, len(y)):
        md = max(md, abs(y[k] - y[k - 1]))
        dp = yp[k] - prev
        prev = prev + (md if dp > 0 else -md) if dp != 0 and abs(dp) >= mu * md else yp[k]
        out.append(prev)
    return out


def verdict(ok, quick):
    return "(quick: no verdict)" if quick else ("met" if ok else "NOT met")


def rust_floor(samples, rounds, quick):
    """The Rust example's measurements (parsed from its --json), or None with a reason."""
    cargo = shutil.which("cargo")
    if cargo is None:
        return None, "cargo is not on PATH: the Rust floor (core/examples/bench_filters.rs) was not run"
    cmd = [cargo, "run", "--release", "--quiet", "--example", "bench_filters", "--", "--json",
           "--samples", str(samples), "--rounds", str(rounds)] + (["--quick"] if quick else [])
    r = subprocess.run(cmd, cwd=CORE_DIR, capture_output=True, text=True)
    if r.returncode:
        return None, f"the Rust floor failed ({' '.join(cmd)}): {r.stderr.strip().splitlines()[-1:]}"
    return json.loads(r.stdout.strip().splitlines()[-1]), None


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--samples", type=int, default=2_000_000)
    ap.add_argument("--rounds", type=int, default=9, help="interleaved rounds (default 9)")
    ap.add_argument("--quick", action="store_true", help="2*10^5 samples, 3 rounds, no verdict")
    ap.add_argument("--no-rust", action="store_true", help="skip the Rust floor (needs cargo)")
    args = ap.parse_args(argv)
    n = 200_000 if args.quick else args.samples
    rounds = 3 if args.quick else args.rounds
    n_py = 20_000 if args.quick else 100_000
    rng = np.random.default_rng(0)
    y = np.cumsum(rng.normal(size=n)) * 1e-3
    v = rng.normal(size=n)
    mc = sinusoidal_tuning(0.2, T).b
    pb, pa = discrete_pade(0.025, T)
    lb, la = discretize_leadlag(0.2, 0.0912, T)
    db = np.zeros(6)
    db[5] = 1.0
    cases = [
        # name, filter, core inputs, lfilter form, numpy form, python loop
        ("delay_line (5 frames)", dc.DelayLine(5), (y,),
         lambda: signal.lfilter(db, [1.0], y), lambda: np.concatenate([np.full(5, y[0]), y[:-5]]),
         lambda m: py_delay(5, y[:m].tolist())),
        ("fractional_delay (2.4)", dc.FractionalDelay(2.4), (y,),
         lambda: signal.lfilter([0, 0, 0.6, 0.4], [1.0], y), lambda: 0.6 * np.r_[y[:2], y[:-2]] + 0.4 * np.r_[y[:3], y[:-3]],
         None),
        ("pade_delay (25 ms)", pade_delay_filter(0.025, T), (y,),
         lambda: signal.lfilter(pb, pa, y), None, lambda m: py_iir(pb, pa, y[:m].tolist())),
        ("leadlag (Tustin)", leadlag_filter(0.2, 0.0912, T), (y,),
         lambda: signal.lfilter(lb, la, y), None, lambda m: py_iir(lb, la, y[:m].tolist())),
        ("extrapolator", dc.Extrapolator(0.2), (y, v),
         lambda: y + signal.lfilter([0.2], [1.0], v), lambda: y + 0.2 * v, None),
        ("mcfarland", dc.McFarland(mc), (y, v),
         lambda: y + signal.lfilter(mc, [1.0], v), lambda: y + np.convolve(v, mc)[: len(v)],
         lambda m: py_fir_velocity(mc, y[:m].tolist(), v[:m].tolist())),
        ("mcfarland + spike reduction", dc.SpikeReduction(dc.McFarland(mc)), (y, v),
         None, None, lambda m: py_spike(mc, 2.5, y[:m].tolist(), v[:m].tolist())),
    ]
    load_before = load_average_text()
    fns = {}
    for name, f, ins, lf, npf, _ in cases:
        fns[(name, "core")] = (lambda f=f, ins=ins: (f.reset(), f.process(*ins)))
        if lf:
            fns[(name, "lfilter")] = lf
        if npf:
            fns[(name, "numpy")] = npf
    times = interleaved_rounds(fns, rounds)
    ns = {k: [t / n * 1e9 for t in ts] for k, ts in times.items()}
    # The Python loops are 10^3-10^4x slower: one timing each on n_py samples.
    py = {name: best_of(lambda pyf=pyf: pyf(n_py), 1) / n_py * 1e9 for name, _, _, _, _, pyf in cases if pyf}
    load_after = load_average_text()
    print(f"runtime filters through Python, {n:.0e} samples per call, {rounds} interleaved rounds (ns/sample, min / median)")
    print(f"{load_before} before, {load_after} after")
    print("baselines measured in the same rounds: scipy.signal.lfilter with the same taps, a numpy-vectorized form; "
          f"per-sample Python loop on {n_py} samples (one timing)")
    hdr = (f"{'filter':<30}{'core':>15}{'lfilter':>15}{'numpy':>15}{'py loop':>10}"
           f"{'core/fastest np-scipy':>23}{'py/core':>9}")
    print(hdr)
    print("-" * len(hdr))
    fmt = lambda mm: f"{mm[0]:.1f} / {mm[1]:.1f}" if mm else "-"
    all_ok = True
    for name, *_ in cases:
        c = ns[(name, "core")]
        base = [ns[(name, b)] for b in ("lfilter", "numpy") if (name, b) in ns]
        # Per round: core over the faster baseline of that round.
        ratio = [ci / min(b[r] for b in base) for r, ci in enumerate(c)] if base else None
        speedup = py[name] / min(c) if name in py else None
        ok = (ratio is None or min_median(ratio)[1] <= 2) and (speedup is None or speedup >= 100)
        all_ok &= ok
        print(f"{name:<30}{fmt(min_median(c)):>15}{fmt(min_median(ns[(name, 'lfilter')]) if (name, 'lfilter') in ns else None):>15}"
              f"{fmt(min_median(ns[(name, 'numpy')]) if (name, 'numpy') in ns else None):>15}"
              f"{(f'{py[name]:.0f}' if name in py else '-'):>10}{fmt(min_median(ratio) if ratio else None):>23}"
              f"{(f'{speedup:.0f}' if speedup else '-'):>9}")
    print("core = delaycomp Filter.process through Python (one call for the whole record). The baseline is the faster "
          "of lfilter and numpy in each round: a fast library, not a floor (see the Rust floor below).")
    print(f"goal (issue 2): core/fastest np-scipy <= 2 (median) and py/core >= 100: {verdict(all_ok, args.quick)}")
    if args.no_rust:
        return
    doc, why = rust_floor(n, rounds, args.quick)
    print()
    if doc is None:
        print(why)
        return
    print(f"Rust floor (core/examples/bench_filters.rs): Filter::process through the Rust API against the same arithmetic "
          f"as a tight Rust loop, {doc['rounds']} interleaved rounds; load average {doc['load_before']} before, "
          f"{doc['load_after']} after")
    print(f"{'filter':<32}{'samples x calls':>17}{'floor ns':>15}{'core ns':>15}{'core/floor':>13}")
    ok_rust = True
    by = {}
    for r in doc["rows"]:
        by[(r["filter"], r["samples"])] = r
        ok_rust &= r["ratio_median"] <= 2
        print(f"{r['filter']:<32}{str(r['samples']) + ' x ' + str(r['calls']):>17}{r['floor_ns_min']:>7.2f} / {r['floor_ns_median']:<6.2f}"
              f"{r['core_ns_min']:>7.2f} / {r['core_ns_median']:<6.2f}{r['ratio_min']:>6.2f} / {r['ratio_median']:<5.2f}")
    print(f"goal (issue 13): core/floor <= 2 (median) for every fixed filter: {verdict(ok_rust, doc['quick'] or args.quick)}")
    for r in doc.get("ssc_vs_mcfarland", []):
        print(f"state_space_coeff / mcfarland, {r['samples']} samples: {r['ratio_min']:.2f} / {r['ratio_median']:.2f} "
              f"(goal <= 1): {verdict(r['ratio_median'] <= 1, doc['quick'] or args.quick)}")


if __name__ == "__main__":
    main()
