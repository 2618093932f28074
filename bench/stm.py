"""Cost of each Phi/Psi method of delaycomp.stm (App. A), microseconds per call, on a
4x4 (Model II, Eq. (2.11), t_d = 0.186 s) and a 12x12 (JSBSim 737 linear model if its
data file exists, else a fixed random stable 12x12; t_d = 0.192 s) state matrix, with
each method's relative error against the reference (Van Loan expm). Also the cost of a
full reference-model predictor design.

Each call includes the method's error estimate (eigenvalues, norms), which dominates
for the 4x4. Run: .venv/bin/python bench/stm.py [--quick]
"""

import argparse
import os

# Small matrices: a multi-threaded BLAS only adds contention (timings 100x worse on a
# loaded 2-core machine); measure single-threaded, as a simulator frame would run.
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import warnings  # noqa: E402

import numpy as np  # noqa: E402

from delaycomp import refmodels, statespace, stm  # noqa: E402
from delaycomp.errors import DesignError  # noqa: E402

from _common import best_of  # noqa: E402


def matrices():
    m = refmodels.get("model-ii")
    A4, B4, _ = statespace.observable_form(m.num, m.den)
    try:
        A12, B12, *_ = refmodels.jsbsim_linear_model("737")
        B12, name = B12[:, 0], "JSBSim 737 (12)"
    except DesignError:
        rng = np.random.default_rng(4)
        Q, _ = np.linalg.qr(rng.normal(size=(12, 12)))
        A12 = Q @ np.diag(-rng.uniform(0.1, 3, 12)) @ Q.T
        B12, name = rng.normal(size=12), "random stable (12)"
    return [("Model II (4)", A4, B4, 0.186), (name, A12, B12, 0.192)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions")
    args = ap.parse_args(argv)
    repeat, number = (3, 20) if args.quick else (5, 200)
    print(f"{'matrix':22s} {'method':16s} {'us/call':>10s} {'rel. error':>11s} {'estimate':>10s}  note")
    for name, A, B, t in matrices():
        ref = stm.transition(A, t, B)
        for m in stm.METHODS:
            note = ""
            with warnings.catch_warnings(record=True) as w:
                warnings.simplefilter("always")
                try:
                    r = stm.transition(A, t, B, method=m, on_inaccurate="ignore")
                except stm.AccuracyError as e:
                    print(f"{name:22s} {m:16s} {'-':>10s} {'-':>11s} {'-':>10s}  raises: {str(e)[:50]}")
                    continue
            if r.error_estimate > 1e-10:
                note = "would warn (estimate > 1e-10)"
            call = lambda: stm.transition(A, t, B, method=m, on_inaccurate="ignore")  # noqa: E731
            single = best_of(call, 1, 1)
            us = best_of(call, repeat, max(1, min(number, int(0.05 / single)))) * 1e6
            err = max(np.linalg.norm(r.phi - ref.phi, 1) / np.linalg.norm(ref.phi, 1),
                      np.linalg.norm(r.psi - ref.psi, 1) / np.linalg.norm(ref.psi, 1))
            print(f"{name:22s} {m:16s} {us:10.1f} {err:11.2e} {r.error_estimate:10.2e}  {note}")
    us = best_of(lambda: statespace.reference_model_predictor("model-ii", 0.186), repeat, max(1, number // 10)) * 1e6
    print(f"\nreference_model_predictor('model-ii', 0.186): {us:.0f} us per design (incl. bandwidth)")


if __name__ == "__main__":
    main()
