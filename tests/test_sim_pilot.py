"""Pilot models of delaycomp.sim.pilot: Eq. (2.10) discretized, crossover tuning, remnant."""

import math

import control
import numpy as np
import pytest

from delaycomp.errors import DesignError
from delaycomp.sim.pilot import LinearPilot, crossover_pilot, report_pilot, tune_crossover

T = 1 / 60


def eq_2_10_step(t):
    """Closed-form step response of 18 (s + 1)/((s + 3)(s + 9)) (partial fractions):
    18 (1/27 + e^{-3t}/9 - 4 e^{-9t}/27)."""
    t = np.asarray(t, dtype=float)
    return np.where(t >= 0, 18 * (1 / 27 + np.exp(-3 * t) / 9 - 4 * np.exp(-9 * t) / 27), 0.0)


def test_report_pilot_step_matches_closed_form_with_its_delay():
    # A step of 1 deg of error (the model takes degrees): ZOH is exact for a step, so the
    # samples equal the continuous response delayed by 0.3 s = 18 frames.
    p = report_pilot(T)
    e = math.radians(1.0)
    u = np.array([p.step(e) for _ in range(240)])
    t = np.arange(240) * T
    np.testing.assert_allclose(u, eq_2_10_step(t - 0.3), atol=1e-12)
    assert np.all(u[:19] == 0.0) and u[19] != 0.0  # strictly proper: 0 at the step itself


def test_report_pilot_fractional_delay_16ms():
    # 0.3 s = 18.75 frames of 16 ms: linear interpolation between frames 18 and 19.
    p = report_pilot(0.016)
    u = np.array([p.step(math.radians(1.0)) for _ in range(100)])
    t = np.arange(100) * 0.016
    ref = 0.25 * eq_2_10_step(t - 18 * 0.016) + 0.75 * eq_2_10_step(t - 19 * 0.016)
    np.testing.assert_allclose(u, ref, atol=1e-12)


def test_report_pilot_matches_python_control_sample_system():
    # Independent discretization: control.sample_system (ZOH) of Eq. (2.10)'s rational part.
    p = report_pilot(T, gain=1.0)
    hd = control.sample_system(control.tf([18, 18], [1, 12, 27]), T, method="zoh")
    rng = np.random.default_rng(3)
    e_deg = rng.standard_normal(300)
    _, ref = control.forced_response(hd, np.arange(300) * T, e_deg)
    ref = np.concatenate([np.zeros(18), ref[:-18]])
    u = np.array([p.step(math.radians(x)) for x in e_deg])
    np.testing.assert_allclose(u, ref, atol=1e-10)


def test_tune_crossover_lead_for_type1_plant():
    # G = 1/(s (s + 1)): angle G(j w_c) = -90 - atan(w_c), so the crossover model asks for
    # T_L = 1 s (cancelling the lag) and K with |Y_p G| = 1 at w_c.
    g = control.tf([1], [1, 1, 0])
    t = tune_crossover(g, wc_rad_s=2.2, delay_s=0.2, neuromuscular_s=0.1)
    assert t.lead_s == pytest.approx(1.0, rel=1e-12)
    assert t.lag_s == 0.0
    p = crossover_pilot(T, t.gain, t.lead_s, t.lag_s, delay_s=0.2, neuromuscular_s=0.1)
    L = p.frequency_response(2.2) * complex(control.evalfr(g, 2.2j))
    assert abs(L) == pytest.approx(1.0, rel=1e-12)
    # Phase margin: 90 - w_c tau_e - atan(w_c T_N), in degrees.
    pm = 90 - math.degrees(2.2 * 0.2) - math.degrees(math.atan(0.22))
    assert t.predicted_phase_margin_deg == pytest.approx(pm, abs=1e-9)


def test_tune_crossover_lag_for_gain_plant():
    # G = 1 (no lag): the pilot adopts a lag so that Y_p ~ 1/(j w) near w_c.
    t = tune_crossover(1.0, wc_rad_s=2.0, delay_s=0.0, neuromuscular_s=0.0)
    assert t.lead_s == 0.0 and t.lag_s > 0
    assert math.degrees(math.atan(t.lag_s * 2.0)) == pytest.approx(75.0)  # capped at 75 deg


def test_remnant_level_is_the_stated_fraction_and_seeded():
    n = 60 * 200
    e = 0.05 * np.sin(2 * np.pi * 0.3 * np.arange(n) * T)

    def run(seed, ratio):
        p = crossover_pilot(T, 2.0, 0.5, 0.0, remnant_ratio=ratio, rng=seed)
        return np.array([p.step(x) for x in e])

    clean = run(1, 0.0)
    noisy = run(1, 0.25)
    again = run(1, 0.25)
    other = run(2, 0.25)
    assert np.array_equal(noisy, again)
    assert not np.array_equal(noisy, other)
    rem = (noisy - clean)[60 * 20:]
    ratio = np.mean(rem**2) / np.mean(clean[60 * 20:] ** 2)
    assert ratio == pytest.approx(0.25, rel=0.15)


def test_bad_parameters_raise_design_error():
    with pytest.raises(DesignError, match="frame_s"):
        report_pilot(0.0)
    with pytest.raises(DesignError, match="remnant_ratio"):
        crossover_pilot(T, 1.0, remnant_ratio=-1)
    with pytest.raises(DesignError, match="proper"):
        LinearPilot([1, 0, 0], [1, 1], 0.1, T)


@pytest.mark.parametrize("frame_s, lag_s", [(T, 0.0), (0.016, 0.0), (T, 0.4), (0.016, 0.4)])
def test_crossover_pilot_step_matches_python_control_zoh_and_delay(frame_s, lag_s):
    # First order (no lag) and second order (lag), whole (12 frames at 60 Hz) and
    # fractional (12.5 frames at 16 ms) delay: the per-frame step against python-control's
    # ZOH discretization filtered by scipy, delayed by interpolation between frames.
    from scipy.signal import lfilter

    p = crossover_pilot(frame_s, 1.7, lead_s=0.8, lag_s=lag_s, delay_s=0.2, neuromuscular_s=0.1)
    e = np.random.default_rng(2).normal(size=400)
    got = np.array([p.step(x) for x in e])
    h = control.sample_system(control.tf(p.num.tolist(), p.den.tolist()), frame_s, method="zoh")
    b, a = np.asarray(h.num[0][0], float), np.asarray(h.den[0][0], float)
    y = lfilter(np.r_[np.zeros(a.size - b.size), b], a, e)  # a strictly proper H: b0 = 0
    nd = round(0.2 / frame_s, 9)
    k = np.arange(e.size)
    want = np.interp(k - nd, np.r_[-1, k], np.r_[0.0, y], left=0.0)  # zero history before frame 0
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    assert np.all(got[: int(nd)] == 0.0)  # causal: nothing before the pilot's delay
    # A second pilot of the same parameters (memoized discretization) steps identically.
    q = crossover_pilot(frame_s, 1.7, lead_s=0.8, lag_s=lag_s, delay_s=0.2, neuromuscular_s=0.1)
    assert np.array_equal([q.step(x) for x in e], got)
