"""Where the smooth fit's last bits first differ between processes (issue 13, fit_smooth).

Runs the Levenberg-Marquardt smooth fit of Sec. 5.1 as it was before smoothfit.py
(``legacy_fit``: a copy of the old ``metrics.fit_smooth`` with a log of the bits of every
intermediate: the greedy stage's coefficients and residuals, and every residual and Jacobian
evaluation's parameters, basis and output) on one tracking run, in this process, in a spawned
and a forked pool worker and in a Dask worker, and prints the first logged step whose bits
differ from this process's, with what differed.

Run: .venv/bin/python scripts/fit_bits.py [RUN.csv] [--repeat N]
"""

import argparse
import hashlib
import math
import multiprocessing as mp
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracking-cphs2017" / "dp"


def _h(a):
    return hashlib.sha1(np.ascontiguousarray(a).tobytes()).hexdigest()[:12]


def legacy_fit(t, x, n_sines=13, poly_order=4, log=None):
    """The old metrics.fit_smooth (greedy frequencies, then least_squares(method="lm",
    max_nfev=30)); returns ``(w, coef, r)``. ``log(step, **arrays)`` gets every
    intermediate."""
    from delaycomp.metrics import _basis
    from delaycomp.smoothfit import _peak_frequency

    log = log or (lambda *a, **k: None)
    frame_s = float(np.median(np.diff(t)))
    t_mid = 0.5 * (t[0] + t[-1])
    t_half = max(0.5 * (t[-1] - t[0]), frame_s)
    span = t[-1] - t[0]
    f_lo, f_hi, min_sep = 0.75 / span, 0.4 / frame_s, 0.5 / span
    freqs = []
    B = _basis(t, np.zeros(0), poly_order, t_mid, t_half)
    c = np.linalg.lstsq(B, x, rcond=None)[0]
    r = x - B @ c
    log("greedy0", B=B, c=c, r=r)
    # the greedy search's spectrum: Hann window, 8x zero padding (the new fit's, unchanged)
    window = np.hanning(t.size)
    nfft = int(2 ** math.ceil(math.log2(t.size * 8)))
    for i in range(n_sines):
        f = _peak_frequency(r, window, nfft, frame_s, f_lo, f_hi, freqs, min_sep)
        freqs.append(f)
        B = _basis(t, 2 * np.pi * np.array(freqs), poly_order, t_mid, t_half)
        c = np.linalg.lstsq(B, x, rcond=None)[0]
        r = x - B @ c
        log(f"greedy{i + 1}", f=np.array([f]), B=B, c=c, r=r)
    w = 2 * np.pi * np.array(freqs)
    q = poly_order + 1
    tp = t - t_mid
    n = {"f": 0, "j": 0}

    def resid(p):
        Bm = _basis(t, p[:w.size], poly_order, t_mid, t_half)
        out = Bm @ p[w.size:] - x
        n["f"] += 1
        log(f"resid{n['f']}", p=p, B=Bm, out=out)
        return out

    def jac(p):
        ww, cc = p[:w.size], p[w.size:]
        Bm = _basis(t, ww, poly_order, t_mid, t_half)
        a, b = cc[q::2], cc[q + 1::2]
        J = np.hstack([tp[:, None] * (a * Bm[:, q + 1::2] - b * Bm[:, q::2]), Bm])
        n["j"] += 1
        log(f"jac{n['j']}", p=p, B=Bm, J=J)
        return J

    sol = least_squares(resid, np.concatenate([w, c]), jac=jac, method="lm", max_nfev=30, xtol=1e-10)
    log("solution", x=sol.x, nfev=np.array([sol.nfev]), status=np.array([sol.status]))
    return sol.x[:w.size], sol.x[w.size:], -sol.fun


def synthetic(seed, seconds=10.0):
    """``(t, y)`` of the tests' synthetic plant run ``seed`` (``tests/plant_runs.py``)."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from plant_runs import plant_run

    run = plant_run(seed, seconds)
    return run.t, run.y


def load(source):
    """``(t, y)`` of a run file or of ``syn:SEED``."""
    if source.startswith("syn:"):
        return synthetic(int(source[4:]))
    from delaycomp.readers import read_run

    run = read_run(source)
    return np.asarray(run.t, float), np.asarray(run.y, float)


def logged_fits(sources, junk=0):
    """The logs ``[(step, {name: hash})]`` of the legacy fit of each run; ``junk`` arrays of
    odd sizes are allocated first (to move the heap's state)."""
    from delaycomp.threads import single_thread_blas

    keep = [np.empty(1000 + 37 * i) for i in range(junk)]
    logs = []
    with single_thread_blas():
        for s in sources:
            t, y = load(s)
            out = []
            legacy_fit(t, y, log=lambda step, **arr: out.append((step, {k: _h(v) for k, v in arr.items()})))
            logs.append(out)
    del keep
    return logs


def _pool(method, sources):
    with mp.get_context(method).Pool(1) as pool:
        return pool.apply(logged_fits, (sources,))


def _dask(sources):
    import distributed

    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=40) as cluster, distributed.Client(cluster) as client:
        return client.submit(logged_fits, sources).result()


def first_difference(ref, other):
    """``(step, names that differ)`` of the first differing step, or None."""
    for (s1, a), (s2, b) in zip(ref, other):
        if s1 != s2:
            return s1, ["step sequence"]
        bad = [k for k in a if a[k] != b[k]]
        if bad:
            return s1, bad
    return None if len(ref) == len(other) else ("length", [len(ref), len(other)])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="*", help="run files or syn:SEED (default: every run of ../shared/data and syn:0..2)")
    ap.add_argument("--repeat", type=int, default=3, help="repeats in this process with other allocations between")
    a = ap.parse_args()
    sources = a.runs or [str(p) for p in sorted(DATA.glob("*.csv"))] + ["syn:0", "syn:1", "syn:2"]
    ref = logged_fits(sources)
    results = [(f"this process, repeat {i}", logged_fits(sources, junk=7 * i)) for i in range(1, a.repeat)]
    results += [("spawned pool worker", _pool("spawn", sources)), ("forked pool worker", _pool("fork", sources))]
    try:
        results.append(("Dask worker", _dask(sources)))
    except ImportError:
        print("(no distributed: Dask worker skipped)")
    for label, logs in results:
        diffs = [(Path(s).name, first_difference(r, o)) for s, r, o in zip(sources, ref, logs)]
        diffs = [(s, d) for s, d in diffs if d is not None]
        print(f"{label}: {len(diffs)} of {len(sources)} fits differ from this process's")
        for s, d in diffs:
            print(f"    {s}: first difference at {d[0]} in {d[1]}")


if __name__ == "__main__":
    sys.exit(main())
