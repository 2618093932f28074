"""The sweep's fast paths of :mod:`delaycomp.metrics` (issue 13) against the direct
computations they replace: all shifts' alignment costs at once, the batched spline-cost
minima, window bases from one full-run basis, the Welch reference spectra shared across
predictors, and the BLAS thread limits."""

import numpy as np
import pytest

from delaycomp import metrics as M
from delaycomp import threads


def _signal(n=1500, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 60.0
    y = sum(a * np.sin(2 * np.pi * f * t + p) for a, f, p in
            zip(rng.uniform(0.2, 1, 6), rng.uniform(0.05, 1.2, 6), rng.uniform(0, 6, 6)))
    return t, y + 0.01 * rng.normal(size=n)


def test_shift_costs_equal_the_shift_at_a_time_sums():
    t, y = _signal()
    yc = np.roll(y, 4) + 0.003 * np.cos(t)
    i0, i1 = 60, 1400
    ms = np.arange(-9, 30)
    target = yc[i0:i1]
    loop = np.array([np.sum((target - y[i0 - m:i1 - m]) ** 2) for m in ms])
    fast = M._shift_costs(target, y, i0, i1, ms, True)
    k = int(np.argmin(loop))
    assert int(np.argmin(fast)) == k and ms[k] == 4
    # the minimum and its neighbours are the same sums of squared differences
    np.testing.assert_allclose(fast[k - 1:k + 2], loop[k - 1:k + 2], rtol=1e-13)
    assert np.all(np.isinf(np.delete(fast, [k - 1, k, k + 1])))


def test_spline_cost_minima_equal_polyroots_reference():
    t, y = _signal()
    sp = M.index_spline(y)
    i0, i1 = 80, 1300
    target = np.interp(np.arange(i0, i1) - 5.3, np.arange(y.size), y)  # y delayed 5.3 frames
    got = M._spline_cost_mins(sp.c, target, i0, i1, (4, 5, 6))
    P = np.polynomial.polynomial
    for m, (u, cost) in zip((4, 5, 6), got):
        j = np.arange(i0, i1) - m - 1
        B = np.vstack([target - sp.c[3, j], -sp.c[2, j], -sp.c[1, j], -sp.c[0, j]])
        G = B @ B.T
        poly = np.zeros(7)
        for p in range(4):
            for q in range(4):
                poly[p + q] += G[p, q]
        cand = [0.0, 1.0] + [r.real for r in P.polyroots(P.polyder(poly)) if abs(r.imag) < 1e-9 and 0 < r.real < 1]
        vals = P.polyval(np.array(cand), poly)
        assert u == pytest.approx(cand[int(np.argmin(vals))], abs=1e-12)
        assert cost == pytest.approx(max(vals.min(), 0.0), rel=1e-12, abs=1e-15)
    # the alignment finds the delay between the frames
    a = M.time_alignment(np.interp(np.arange(y.size) - 5.3, np.arange(y.size), y), y, 5, 40, spline=sp)
    assert a.shift_frames == pytest.approx(5.3, abs=0.02)


def test_window_bases_from_one_run_basis_equal_direct_least_squares():
    t, y = _signal()
    fit = M.fit_smooth(t, y, n_sines=6, refine=False)
    rb = M._RunBasis(fit, t)
    for start in (0, 66, 97):
        wb = rb.window(start)
        direct = fit.basis(t[start:])
        assert np.array_equal(wb.B, direct)
        np.testing.assert_allclose(wb.G, direct.T @ direct, rtol=1e-12, atol=1e-9)
        yc = np.roll(y, 3)[start:]
        coef, e = wb.lstsq(yc)
        ref, res = np.linalg.lstsq(direct, yc, rcond=None)[:2]
        np.testing.assert_allclose(coef, ref, rtol=1e-10, atol=1e-12)
        assert e == pytest.approx(float(res[0]), rel=1e-10)


def test_rank_deficient_window_basis_falls_back_to_lstsq():
    t, y = _signal(400)
    fit = M.fit_smooth(t, y, n_sines=2, refine=False)
    B = fit.basis(t)
    B = np.hstack([B, B[:, :1]])  # a repeated column: G is singular
    wb = M._WindowBasis(fit, None, B=B)
    assert wb._cho is None
    coef, e = wb.lstsq(y)
    assert e == pytest.approx(float(np.sum((y - B @ np.linalg.lstsq(B, y, rcond=None)[0]) ** 2)), rel=1e-9)


def test_welch_reference_equals_frequency_error_and_scipy():
    signal = pytest.importorskip("scipy.signal")
    t, y = _signal(2000)
    yc = np.roll(y, 5) * 1.1
    ref = M._WelchReference(y, 1 / 60)
    a, b = ref.frequency_error(yc), M.frequency_error(yc, y, 1 / 60)
    for k in ("f_hz", "gain", "phase_deg", "coherence"):
        assert np.array_equal(getattr(a, k), getattr(b, k))
    opts = dict(fs=60.0, window="hann", nperseg=512, detrend="linear")
    f, pyc = signal.csd(y, yc, **opts)
    _, pyy = signal.welch(y, **opts)
    np.testing.assert_allclose(a.gain, np.abs(pyc / pyy), rtol=1e-9)
    with pytest.raises(M.DataError):
        ref.frequency_error(yc[:-1])


def test_shifted_coef_matches_the_shifted_curve_for_many_shifts():
    t, y = _signal(900)
    fit = M.fit_smooth(t, y, n_sines=5, poly_order=4, refine=False)
    shifts = np.linspace(-0.4, 0.7, 12)
    C = fit.shifted_coef(shifts)
    for s, c in zip(shifts, C):
        np.testing.assert_allclose(fit(t, c), fit(t - s), rtol=1e-9, atol=1e-9)


def test_single_thread_blas_limits_every_pool_and_restores():
    tp = pytest.importorskip("threadpoolctl")
    before = {d["filepath"]: d["num_threads"] for d in tp.threadpool_info()}
    with threads.single_thread_blas():
        inside = threads.blas_pools()
        assert inside and all(n == 1 for _, api, n in inside if api in ("openblas", "blis", "mkl"))
        # numpy's and scipy's own OpenBLAS are both there and both limited
        assert len({p for p, api, _ in inside if api == "openblas"}) >= 1
    after = {d["filepath"]: d["num_threads"] for d in tp.threadpool_info()}
    assert {k: after[k] for k in before} == before


def test_evaluate_keeps_its_thread_helpers():
    from delaycomp import evaluate as E

    assert callable(E._worker_init)
    with E._single_thread_blas():
        assert all(n == 1 for _, api, n in threads.blas_pools() if api == "openblas")


def test_welch_segments_kept_across_signals_equal_the_welch_path():
    # The reference keeps the segment indices, window and detrend abscissa after its
    # first signal; every later signal must give _welch's numbers bit for bit.
    t, y = _signal(1700)
    ref = M._WelchReference(y, 1 / 60)
    for shift, g in ((3, 1.0), (7, 0.9), (12, 1.3)):
        yc = np.roll(y, shift) * g
        a = ref.frequency_error(yc)
        b = M._frequency_error_of(ref.f, ref.Y, ref.pyy, yc, 1 / 60, ref.nper)
        for k in ("f_hz", "gain", "phase_deg", "coherence"):
            assert np.array_equal(getattr(a, k), getattr(b, k)), (shift, k)
