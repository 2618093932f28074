"""Tests of delaycomp.smoothfit (the smooth fit of Sec. 5.1 by variable projection): known
sinusoids recovered, the optimum checked by scipy's least_squares run to convergence from
it, and the fit the same bit for bit in a spawned process and in another thread."""

import multiprocessing as mp
import threading
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from delaycomp import metrics as M
from delaycomp import smoothfit as S
from delaycomp.threads import single_thread_blas

T = 1 / 60
DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TRACKING = sorted((DATA / "tracking-cphs2017" / "dp").glob("*.csv"))
needs_tracking = pytest.mark.skipif(not TRACKING, reason=f"tracking data not found in {DATA}")


def _plant(seed, seconds=20.0):
    """y'' = u - y' (Euler, T = 1/60 s) driven by 8 random sines plus 2 % white noise: a
    stand-in for a tracking run (a broadband signal the 13 sinusoids cannot fit exactly)."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds / T))
    t = np.arange(n) * T
    u = sum(a * np.sin(2 * np.pi * f * t + rng.uniform(0, 6))
            for a, f in [(rng.uniform(0.05, 1), rng.uniform(0.05, 1.5)) for _ in range(8)])
    u = u + 0.02 * rng.normal(size=n)
    y = np.zeros(n)
    dy = np.zeros(n)
    for k in range(1, n):
        dy[k] = dy[k - 1] + T * (u[k - 1] - dy[k - 1])
        y[k] = y[k - 1] + T * dy[k - 1]
    return t, y


def _fit_bits(t, y):
    with single_thread_blas():
        f = M.fit_smooth(t, y)
    return np.concatenate([f.w_rad_s, f.coef, [f.r2, f.residual_rms]]).tobytes()


def test_known_sinusoids_recovered_exactly():
    """13 sinusoids 3 to 4 bins apart (a bin is 1 / span), on a cubic: the refine goes
    from the greedy spectral estimates to the exact frequencies."""
    rng = np.random.default_rng(4)
    t = np.arange(2700) * T
    span = t[-1] - t[0]
    f_hz = 0.05 + np.cumsum(rng.uniform(3.0, 4.0, 13)) / span
    amp = rng.uniform(0.1, 1.0, 13)
    ph = rng.uniform(0, 6, 13)
    tau = (t - t.mean()) / (0.5 * span)
    x = sum(a * np.sin(2 * np.pi * f * t + p) for a, f, p in zip(amp, f_hz, ph)) + 0.2 - 0.3 * tau + 0.1 * tau**3
    greedy = M.fit_smooth(t, x, refine=False)
    fit = M.fit_smooth(t, x)
    err_greedy = np.max(np.abs(np.sort(greedy.w_rad_s) - 2 * np.pi * f_hz))
    err = np.max(np.abs(np.sort(fit.w_rad_s) - 2 * np.pi * f_hz))
    assert err_greedy > 1e-4  # the spectral estimates alone are off
    assert err < 1e-9
    assert fit.r2 > 1 - 1e-14
    np.testing.assert_allclose(fit(t), x, atol=1e-9)


def test_noisy_sinusoids_within_the_cramer_rao_scale():
    """One well-separated sinusoid set with white noise sigma: each frequency within 5
    standard deviations of the Cramer-Rao bound sqrt(12 sigma^2 / (A^2 N span^2))."""
    rng = np.random.default_rng(7)
    t = np.arange(3000) * T
    span = t[-1] - t[0]
    f_hz = 0.1 + 3.5 * np.arange(13) / span
    amp = rng.uniform(0.3, 1.0, 13)
    sigma = 0.05
    x = sum(a * np.cos(2 * np.pi * f * t + 1.0) for a, f in zip(amp, f_hz)) + sigma * rng.normal(size=t.size)
    fit = M.fit_smooth(t, x)
    crb = np.sqrt(12 * sigma**2 / (amp**2 * t.size * span**2))
    assert np.all(np.abs(np.sort(fit.w_rad_s) - 2 * np.pi * f_hz) < 5 * crb)


def _scipy_converged(t, y, res):
    """scipy's trust-region-reflective least_squares on the joint problem (frequencies and
    amplitudes, analytic Jacobian, the same boxes), started from the fit, run to tight
    tolerances."""
    m = res["w_rad_s"].size
    tm, th = res["t_mid_s"], res["t_half_s"]
    q = res["coef"].size - 2 * m
    tp = t - tm

    def fun(p):
        return M._basis(t, p[:m], q - 1, tm, th) @ p[m:] - y

    def jac(p):
        B = M._basis(t, p[:m], q - 1, tm, th)
        a, b = p[m + q::2], p[m + q + 1::2]
        return np.hstack([tp[:, None] * (a * B[:, q + 1::2] - b * B[:, q::2]), B])

    lo = np.concatenate([res["lo_rad_s"], np.full(res["coef"].size, -np.inf)])
    hi = np.concatenate([res["hi_rad_s"], np.full(res["coef"].size, np.inf)])
    p0 = np.concatenate([res["w_rad_s"], res["coef"]])
    return least_squares(fun, p0, jac=jac, bounds=(lo, hi), method="trf", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                         max_nfev=200)


def _check_optimum(t, y):
    res = S.fit(t, y)
    ss = float(res["residual"] @ res["residual"])
    ref = _scipy_converged(t, y, res)
    m = res["w_rad_s"].size
    # scipy finds no lower cost near the fit, and stays at its frequencies
    assert 2 * ref.cost >= ss * (1 - 1e-12)
    np.testing.assert_allclose(ref.x[:m], res["w_rad_s"], rtol=0, atol=1e-6)
    return res


def test_optimum_agrees_with_scipy_least_squares():
    for seed in (1, 2):
        t, y = _plant(seed)
        res = _check_optimum(t, y)
        assert res["evaluations"] < S.MAX_EVALUATIONS  # converged by the step rule, not the cap


@needs_tracking
def test_optimum_agrees_with_scipy_least_squares_on_a_tracking_run():
    from delaycomp.readers import read_run

    run = read_run(TRACKING[2])
    _check_optimum(np.asarray(run.t, float), np.asarray(run.y, float))


def test_same_bits_in_a_spawned_process_and_in_a_thread():
    """The fit of the same data is bit-identical in this process's main thread, in another
    thread (where a Dask worker runs its tasks) and in a spawned process."""
    t, y = _plant(3, seconds=45.0)
    want = _fit_bits(t, y)
    got = []
    th = threading.Thread(target=lambda: got.append(_fit_bits(t, y)))
    th.start()
    th.join()
    with mp.get_context("spawn").Pool(1) as pool:
        got.append(pool.apply(_fit_bits, (t, y)))
    assert got == [want, want]


def _at_depth(k, f):
    """``f()`` called under ``k`` more C-level frames (each ``map`` calls back into Python
    from C), which moves the C stack the fit's native code runs on."""
    if k == 0:
        return f()
    return next(map(lambda _: _at_depth(k - 1, f), [0]))


@needs_tracking
def test_same_bits_in_a_thread_and_deeper_on_the_stack_on_a_tracking_run():
    """The old MINPACK refine gave other bits for the third tracking run in a thread and
    under one more level of calls (scripts/fit_bits.py); the fit must not."""
    from delaycomp.readers import read_run

    run = read_run(TRACKING[2])
    want = _fit_bits(run.t, run.y)
    got = [_at_depth(k, lambda: _fit_bits(run.t, run.y)) for k in range(1, 4)]
    th = threading.Thread(target=lambda: got.append(_fit_bits(run.t, run.y)))
    th.start()
    th.join()
    assert got == [want] * 4


def test_without_refine_and_without_sines():
    t = np.arange(600) * T
    x = 0.5 + 0.1 * t + np.sin(2 * np.pi * 0.7 * t)
    r = S.fit(t, x, n_sines=0)
    assert r["w_rad_s"].size == 0 and r["evaluations"] == 0
    np.testing.assert_allclose(r["coef"], np.linalg.lstsq(M._basis(t, np.zeros(0), 4, r["t_mid_s"], r["t_half_s"]), x,
                                                          rcond=None)[0], rtol=1e-10)
    g = S.fit(t, x, n_sines=3, refine=False)
    assert g["evaluations"] == 0 and g["w_rad_s"].size == 3
    B = M._basis(t, g["w_rad_s"], 4, g["t_mid_s"], g["t_half_s"])
    np.testing.assert_allclose(g["coef"], np.linalg.lstsq(B, x, rcond=None)[0], rtol=1e-9, atol=1e-12)


def test_boxes_keep_order_and_separation():
    span = 45.0
    w = 2 * np.pi * np.array([0.5, 0.02, 0.031, 1.0, 0.04])
    lo, hi = S.boxes(w, 0.75 / span, 24.0, span)
    assert np.all(lo <= w) and np.all(w <= hi)
    o = np.argsort(w)
    # neighbours' boxes are at least 0.25 / span Hz apart, the lowest above half the band's edge
    assert np.all(lo[o][1:] - hi[o][:-1] >= 2 * np.pi * 0.25 / span - 1e-12)
    assert lo[o][0] >= 2 * np.pi * 0.5 * 0.75 / span - 1e-15
    assert np.all(hi - lo <= 2 * 2 * np.pi * S.BOX_HALF_WIDTH_CYCLES / span + 1e-12)
