"""Tests of delaycomp.metrics against closed forms and independent computations."""

import math

import numpy as np
import pytest
from scipy import signal

from delaycomp import metrics as M
from delaycomp.errors import DataError, DesignError

T = 1 / 60
FREQS_HZ = (0.11, 0.23, 0.37, 0.52, 0.81)
AMPS = (1.0, 0.6, 0.4, 0.25, 0.1)


def _sines(t):
    return sum(a * np.sin(2 * np.pi * f * t + k) for k, (a, f) in enumerate(zip(AMPS, FREQS_HZ)))


def test_error_index_closed_form_for_a_pure_delay():
    """E of y(t - td) against y(t) for a sinusoid, per sample
    4 A^2 sin^2(w td / 2) cos^2(w t - w td / 2); about N 2 A^2 sin^2(w td/2)."""
    A, w, td = 1.3, 2 * np.pi * 0.4, 0.2
    t = np.arange(6000) * T
    y = A * np.sin(w * t)
    yc = A * np.sin(w * (t - td))
    exact = np.sum(4 * A**2 * np.sin(w * td / 2) ** 2 * np.cos(w * t - w * td / 2) ** 2)
    assert M.error_index(yc, y) == pytest.approx(exact, rel=1e-10)
    assert M.error_index(yc, y) == pytest.approx(t.size * 2 * A**2 * np.sin(w * td / 2) ** 2, rel=2e-3)
    assert M.rmse(yc, y) == pytest.approx(math.sqrt(M.error_index(yc, y) / t.size))


def test_error_index_skips_nonfinite_and_checks_length():
    y = np.arange(5.0)
    yc = y + 1
    yc[2] = np.nan
    assert M.error_index(yc, y) == 4.0
    with pytest.raises(DataError, match="same length"):
        M.error_index(y, y[:3])


def test_fit_smooth_recovers_polynomial_plus_sinusoids():
    t = np.arange(2700) * T
    tau = (t - t.mean()) / (t[-1] - t.mean())
    x = _sines(t) + 0.3 - 0.2 * tau + 0.1 * tau**4
    fit = M.fit_smooth(t, x, n_sines=5)
    np.testing.assert_allclose(np.sort(fit.w_rad_s) / (2 * np.pi), FREQS_HZ, atol=1e-6)
    assert fit.r2 > 1 - 1e-12
    np.testing.assert_allclose(fit(t), x, atol=1e-7)


def test_fit_smooth_default_is_poly4_plus_13_sines():
    t = np.arange(1500) * T
    fit = M.fit_smooth(t, np.random.default_rng(0).normal(size=t.size), refine=False)
    assert fit.poly_order == 4 and fit.w_rad_s.size == 13 and fit.n_coef == 31
    with pytest.raises(DesignError, match="n_sines"):
        M.fit_smooth(t, t, n_sines=-1)


def test_shifted_coef_is_exact():
    t = np.arange(900) * T
    x = _sines(t) + 0.05 * t**2
    fit = M.fit_smooth(t, x, n_sines=5)
    for s in (-0.31, 0.0, 0.137, 0.5):
        np.testing.assert_allclose(fit(t, fit.shifted_coef(s)), fit(t - s), atol=1e-10)
    many = fit.shifted_coef(np.array([0.1, 0.2]))
    assert many.shape == (2, fit.n_coef)


def test_fit_shift_and_both_effective_prediction_methods():
    """A compensated signal that is y shifted by a known amount: both methods
    give t_d minus that lag to sub-frame accuracy, and the gain errors are ~0."""
    t = np.arange(2700) * T
    y = _sines(t)
    fit = M.fit_smooth(t, y, n_sines=5)
    n = 12
    td = n * T
    w0 = 2 * n + 60
    for lag_frames in (0.0, 2.37, 12.0, -1.5):
        yc = _sines(t - lag_frames * T)
        p_fit, fs = M.effective_prediction_fit(t[w0:], yc[w0:], fit, td, T)
        assert p_fit == pytest.approx(td - lag_frames * T, abs=1e-5)
        assert fs.gain_error_index < 1e-9
        p_al = M.effective_prediction_align(yc, y, n, T, w0)
        assert p_al == pytest.approx(td - lag_frames * T, abs=2e-3 * T)
        al = M.time_alignment(yc, y, n, w0)
        assert al.residual_index < 1e-6


def test_perfect_predictor_and_pure_delay_metrics():
    t = np.arange(2000) * T
    y = _sines(t)
    n = 6
    perfect = y.copy()  # y_c(k) = y_p(k - n) = y(k)
    delayed = np.concatenate([np.full(n, y[0]), y[:-n]])
    fit = M.fit_smooth(t, y, n_sines=5)
    w0 = 2 * n + 60
    assert M.error_index(perfect[w0:], y[w0:]) == 0.0
    assert M.effective_prediction_fit(t[w0:], perfect[w0:], fit, n * T, T)[0] == pytest.approx(n * T, abs=1e-6)
    assert M.effective_prediction_align(perfect, y, n, T, w0) == pytest.approx(n * T, abs=1e-6)
    assert M.effective_prediction_fit(t[w0:], delayed[w0:], fit, n * T, T)[0] == pytest.approx(0.0, abs=1e-6)
    assert M.effective_prediction_align(delayed, y, n, T, w0) == pytest.approx(0.0, abs=1e-6)


def test_spikes_criterion_of_eq_4_1():
    y = np.sin(np.linspace(0, 6, 600))
    md = np.max(np.abs(np.diff(y)))
    yp = y.copy()
    assert M.spikes(yp, y).count == 0
    assert M.spikes(yp, y).max_ratio <= 1.0 + 1e-12
    yp[300] += 5 * md  # one jump up, one back down: two spike frames, one event
    s = M.spikes(yp, y, mu=2.5)
    assert s.count == 2 and s.events == 1
    r = M.spike_ratio(yp, y, reference="global")
    assert r[300] == pytest.approx(abs(yp[300] - yp[299]) / md)
    assert s.max_ratio >= 4.0
    # the running maximum of Eq. (4.1) only knows the past: early frames have a smaller md
    yp2 = y.copy()
    yp2[20] += 3 * md
    assert M.spike_ratio(yp2, y)[20] > M.spike_ratio(yp2, y, reference="global")[20]
    assert M.spikes(yp, y, start=302).count == 0
    with pytest.raises(DesignError, match="mu"):
        M.spikes(yp, y, mu=0)


def test_frequency_error_of_a_pure_delay():
    """y_c = y delayed by d frames: |H| = 1, phase = -360 f d T, coherence 1;
    coherence equal to scipy.signal.coherence."""
    rng = np.random.default_rng(2)
    x = signal.lfilter([1.0], [1.0, -0.9], rng.normal(size=8192))
    d = 3
    y, yc = x[d:], x[:-d]
    fe = M.frequency_error(yc, y, T, nperseg=512)
    sel = (fe.f_hz > 0) & (fe.f_hz < 5)
    np.testing.assert_allclose(fe.gain[sel], 1.0, atol=0.02)
    expect = -360 * fe.f_hz * d * T
    np.testing.assert_allclose(fe.phase_deg[sel], expect[sel], atol=1.0)
    _, coh = signal.coherence(y, yc, fs=1 / T, nperseg=512, detrend="linear")
    np.testing.assert_allclose(fe.coherence, coh, atol=1e-10)
    assert fe.to_pandas().shape[1] == 5


def test_psd_band_power_and_peak():
    rng = np.random.default_rng(4)
    x = rng.normal(0, 2.0, 60 * 600)
    f, p = M.psd(x, T, nperseg=1024)
    assert M.band_power(f, p, (0, 30)) == pytest.approx(4.0, rel=0.03)
    t = np.arange(60 * 100) * T
    s = 3 * np.sin(2 * np.pi * 0.25 * t) + 0.5 * np.sin(2 * np.pi * 2.0 * t)
    f, p = M.psd(s, T, nperseg=2048)
    assert M.peak_frequency(f, p) == pytest.approx(0.25, abs=f[1])
    assert M.peak_frequency(f, p, band_hz=(1, 5)) == pytest.approx(2.0, abs=f[1])
    # a sinusoid's power A^2/2 lies within a band around it
    assert M.band_power(f, p, (0.17, 0.4)) == pytest.approx(4.5, rel=0.05)
    with pytest.raises(DesignError, match="band_hz"):
        M.band_power(f, p, (1, 0.5))


def test_welch_equals_scipy():
    rng = np.random.default_rng(7)
    x = rng.normal(size=3001).cumsum()
    y = np.roll(x, 2) + rng.normal(size=x.size)
    for nper in (512, 257):
        f, p = M.psd(x, T, nperseg=nper)
        f2, p2 = signal.welch(x, fs=1 / T, nperseg=nper, detrend="linear")
        np.testing.assert_allclose(f, f2)
        np.testing.assert_allclose(p, p2, rtol=1e-10)
        fe = M.frequency_error(y, x, T, nperseg=nper)
        _, pxy = signal.csd(x, y, fs=1 / T, nperseg=nper, detrend="linear")
        np.testing.assert_allclose(fe.gain * np.exp(1j * np.radians(fe.phase_deg)), pxy / p2, rtol=1e-9)
