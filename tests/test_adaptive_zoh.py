"""Issue 14 item 17: the ZOH responses of the frequency-domain least squares
(`adaptive.fd_responses`, `adaptive.zoh_response`) against an independent
reference: the continuous models' partial fractions sampled exactly.

For a strictly proper H(s), ZOH gives H(z) = (1 - z^-1) Z{g(kT)} with
g = L^-1[H(s)/s]. Writing H(s)/s = sum_i r_i/(s - p_i) + a1/s + a2/s^2,
H(z) = sum_i r_i (z - 1)/(z - e^{p_i T}) + a1 + a2 T/(z - 1), evaluated with
z - 1 = expm1(j w T) and z - e^{pT} = expm1(j w T) - expm1(p T), so nothing
cancels near z = 1. The transfer-function form that fd_responses used before
(control.sample_system, polynomials in z) was off by 6e-3 at 0.1 rad/s.

Planted fault (checked once): fd_responses back on control.sample_system of
the transfer functions fails both tests (H0 off by 3e-3 relative at 0.01 rad/s
and 1e-4 at 0.35 rad/s; b off beyond 1e-7)."""

import numpy as np
import pytest

from delaycomp.adaptive import fd_cost, fd_least_squares, fd_responses, zoh_response
from delaycomp.loop import aircraft_model, pade_tf, pilot_model

T16 = 0.016


def _poly(tf):
    return np.asarray(tf.num[0][0], float), np.asarray(tf.den[0][0], float)


def _zoh_closed_form(num, den, frame_s, w, poles):
    """Exact ZOH response of num/den (strictly proper, simple nonzero poles
    ``poles`` -- found factor by factor, not from the product polynomial --
    and a pole at 0 of multiplicity m <= 1) at z = e^{j w T}, by partial fractions."""
    num, den = np.trim_zeros(num, "f"), np.trim_zeros(den, "f")
    # H(s)/s = num / (s^(m+1) d1), d1(0) != 0.
    m = 0
    while abs(den[-1]) < 1e-300:
        den, m = den[:-1], m + 1
    assert m <= 1
    d1 = den
    dd1 = np.polyder(d1)
    p = np.asarray(poles, dtype=complex)
    assert p.size == d1.size - 1
    # d1'(p_i) = lead * prod_{j != i} (p_i - p_j): no cancellation in the product form
    dprime = np.array([d1[0] * np.prod([pi - pj for j, pj in enumerate(p) if j != i]) for i, pi in enumerate(p)])
    r = np.polyval(num, p) / (p ** (m + 1) * dprime)
    n0, d0 = np.polyval(num, 0.0), np.polyval(d1, 0.0)
    if m == 0:
        a1, a2 = n0 / d0, 0.0
    else:
        a2 = n0 / d0
        a1 = (np.polyval(np.polyder(num), 0.0) * d0 - n0 * np.polyval(dd1, 0.0)) / d0**2
    e1 = np.expm1(1j * w * frame_s)
    H = a1 + a2 * frame_s / e1 + 0j
    for ri, pi in zip(r, p):
        H = H + ri * e1 / (e1 - np.expm1(pi * frame_s))
    return H


def _models(delay_s):
    hac, hop, htd = aircraft_model(), pilot_model(delay="pade"), pade_tf(delay_s, 2)
    n_ac, d_ac = _poly(hac)
    n_op, d_op = _poly(hop)
    n_td, d_td = _poly(htd)
    # H0 = H_ac H_op; H_d = s H_ac H_op H_td.
    h0 = (np.polymul(n_ac, n_op), np.polymul(d_ac, d_op))
    hd = (np.polymul(np.polymul([1.0, 0.0], n_ac), np.polymul(n_op, n_td)), np.polymul(np.polymul(d_ac, d_op), d_td))
    # cancel the s of s H_ac against H_ac's integrator
    assert hd[1][-1] == 0 and hd[0][-1] == 0
    hd = (hd[0][:-1], hd[1][:-1])
    nonzero = lambda d: [x for x in np.roots(d) if abs(x) > 1e-9]  # noqa: E731
    poles = np.concatenate([nonzero(d_ac), np.roots(d_op), np.roots(d_td)])
    return hd + (poles,), h0 + (poles[: -len(d_td) + 1],)


# Delays other than the pilot's 0.3 s: its Pade poles would repeat.
@pytest.mark.parametrize("delay_s", [0.2, 0.4])
def test_zoh_responses_match_the_sampled_closed_form_at_low_frequency(delay_s):
    w = np.logspace(-2, np.log10(0.9 * np.pi / T16), 80)
    _, z, hd, h0 = fd_responses(delay_s, T16, w)
    (nd, dd, pd), (n0, d0, p0) = _models(delay_s)
    ref_d = _zoh_closed_form(nd, dd, T16, w, pd)
    ref_0 = _zoh_closed_form(n0, d0, T16, w, p0)
    band = w <= 10.0  # the design band of fd_least_squares (DEFAULT_W_RAD_S)
    err_0 = np.abs(h0 - ref_0) / np.abs(ref_0)
    err_d = np.abs(hd - ref_d) / np.abs(ref_d)
    assert err_0[band].max() < 1e-9, (w[err_0.argmax()], err_0.max())
    assert err_d[band].max() < 1e-9, (w[err_d.argmax()], err_d.max())
    # Above it |H| falls (H0 to 3e-5 at Nyquist) and the partial-fraction sum
    # (terms of order 1) cancels: compare against the peak there.
    assert np.abs(h0 - ref_0).max() < 1e-10 * np.abs(ref_0).max()
    assert np.abs(hd - ref_d).max() < 1e-9 * np.abs(ref_d).max()
    # the closed form itself: the integrator's T/(z-1) dominates H0 at 0.01 rad/s
    assert abs(ref_0[0]) > 100


@pytest.mark.parametrize("delay_s", [0.2, 0.4])
def test_fd_least_squares_is_the_optimum_of_the_exact_responses(delay_s):
    fd = fd_least_squares(delay_s, T16)
    w = fd.w_rad_s
    (nd, dd, pd), (n0, d0, p0) = _models(delay_s)
    z = np.exp(1j * w * T16)
    hd, h0 = _zoh_closed_form(nd, dd, T16, w, pd), _zoh_closed_form(n0, d0, T16, w, p0)
    ht = h0 - hd * T16 / 2 * (1 + 1 / z) / (1 - 1 / z)
    cols = np.stack([hd * z ** (-k) for k in range(3)], axis=1)
    b_ref, *_ = np.linalg.lstsq(np.vstack([cols.real, cols.imag]), np.concatenate([ht.real, ht.imag]), rcond=None)
    np.testing.assert_allclose(fd.b, b_ref, rtol=1e-7)
    cost_ref = 0.5 * np.sum(np.abs(hd * (T16 / 2 * (z + 1) / (z - 1) + b_ref[0] + b_ref[1] / z + b_ref[2] / z**2) - h0) ** 2)
    assert fd.cost == pytest.approx(cost_ref, rel=1e-7)
    assert fd_cost(fd.b, delay_s, T16) == pytest.approx(fd.cost, rel=1e-12)


def test_zoh_response_of_a_first_order_lag_and_errors():
    import control

    # 1/(s + 1): H(z) = (1 - e^-T)/(z - e^-T), exactly
    w = np.array([1e-3, 0.1, 10.0])
    z = np.exp(1j * w * T16)
    h = zoh_response(control.tf([1.0], [1.0, 1.0]), T16, z)
    np.testing.assert_allclose(h, -np.expm1(-T16) / (z - np.exp(-T16)), rtol=1e-12)
    from delaycomp.errors import DesignError

    with pytest.raises(DesignError, match="sys"):
        zoh_response("x", T16, z)
    with pytest.raises(DesignError, match="frame_s"):
        zoh_response(control.tf([1.0], [1.0, 1.0]), 0.0, z)
    with pytest.raises(DesignError, match="plant"):
        fd_least_squares(0.2, T16, plant=control.tf([1.0, 0.0], [1.0, 1.0]))
