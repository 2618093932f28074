"""Lead/lag designs of Sec. 3.1 against Tables 3.1-3.2, and Eq. (3.8)'s discretization."""

import control
import numpy as np
import pytest
from scipy import signal

import delaycomp as dc
from delaycomp.errors import DesignError
from delaycomp.leadlag import (
    NoPhaseLeadSolution,
    crane,
    crane_modified,
    crossover_design,
    discretize_leadlag,
    ricard,
)

# Table 3.1: t_d, tau_d, w_m, Phi_m (modified Crane, w_c = 2 rad/s, eta = 0.5).
TABLE_3_1 = [(0.2, 0.0912, 7.4044, 21.94), (0.4, 0.1410, 4.2108, 28.60), (0.8, 0.1080, 3.4021, 49.65)]
# Table 3.2: t_d, tau_d, w_m, phi_m (Ricard).
TABLE_3_2 = [(0.2, 0.1859, 5.2, 2), (0.4, 0.2105, 3.5, 18), (0.8, 0.1695, 2.5, 40)]


@pytest.mark.parametrize("td, tau_d, w_m, phi_m", TABLE_3_1)
def test_modified_crane_reproduces_table_3_1(td, tau_d, w_m, phi_m):
    d = crane_modified(td, 2.0, 0.5)
    assert d.tau_n == td
    # The 0.8 s row's tau_d solves to 0.1077 s; the table's 0.1080 (and the w_m,
    # Phi_m computed from it) differ by 0.3% (NOTES.md).
    tol = 0.004 if td == 0.8 else 0.001
    assert d.tau_d == pytest.approx(tau_d, rel=tol)
    assert d.w_m == pytest.approx(w_m, rel=tol)
    assert d.phi_m_deg == pytest.approx(phi_m, rel=tol)
    # The table's w_m and Phi_m follow from its rounded tau_d exactly.
    from delaycomp.leadlag import max_phase_lead

    wm, ph = max_phase_lead(td, tau_d)
    assert wm == pytest.approx(w_m, abs=6e-5)
    assert ph == pytest.approx(phi_m, abs=6e-3)
    # The design equation (3.7) itself holds.
    assert np.arctan(2 * td) - np.arctan(2 * d.tau_d) == pytest.approx(0.5 * 2 * td, abs=1e-14)


@pytest.mark.parametrize("td, tau_d, w_m, phi_m", TABLE_3_2)
def test_ricard_reproduces_table_3_2_within_its_rounding(td, tau_d, w_m, phi_m):
    d = ricard(td, tau_d)
    # Table 3.2 prints phi_m truncated to whole degrees, and w_m to 0.1 rad/s
    # except the 0.8 s row: Eq. (3.3) gives 2.72 rad/s there, printed as 2.5.
    assert phi_m <= d.phi_m_deg < phi_m + 1
    if td < 0.8:
        assert d.w_m == pytest.approx(w_m, abs=0.06)
    else:
        assert d.w_m == pytest.approx(2.7156, abs=1e-4)


def test_crane_has_no_phase_lead_solution():
    for td in (0.1, 0.2, 0.4, 0.8):
        with pytest.raises(NoPhaseLeadSolution, match="no phase-lead solution"):
            crane(td, 2.0)


def test_modified_crane_without_solution_says_so():
    with pytest.raises(NoPhaseLeadSolution, match="lower eta"):
        crane_modified(2.0, 2.0, 0.9)


def test_crossover_design_puts_max_lead_at_wc_with_unity_gain():
    d = crossover_design(0.2, 2.0)
    assert d.w_m == pytest.approx(2.0)
    assert d.phi_m_deg == pytest.approx(np.degrees(0.4))
    h = d.tf()(2j)
    assert abs(h) == pytest.approx(1.0, abs=1e-12)
    assert np.degrees(np.angle(h)) == pytest.approx(np.degrees(0.4), abs=1e-9)
    with pytest.raises(NoPhaseLeadSolution):
        crossover_design(0.8, 2.0)  # 91.7 deg


def test_unity_gain_at_wc_option():
    d = crane_modified(0.4, 2.0, 0.5, gain="wc")
    assert abs(d.tf()(2j)) == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("T", [1 / 60, 0.016, 0.05])
def test_tustin_discretization_equals_scipy_bilinear(T):
    d = crane_modified(0.4, 2.0, 0.5)
    b, a = discretize_leadlag(d.tau_n, d.tau_d, T, k=1.3)
    bd, ad, _ = signal.cont2discrete(([1.3 * d.tau_n, 1.3], [d.tau_d, 1.0]), T, method="bilinear")
    np.testing.assert_allclose(b, np.ravel(bd), atol=1e-13)
    np.testing.assert_allclose(a, ad, atol=1e-13)


def test_matched_discretization_keeps_dc_gain_and_maps_pole_zero():
    T = 1 / 60
    b, a = discretize_leadlag(0.4, 0.14, T, k=2.0, method="matched")
    assert (b.sum() / a.sum()) == pytest.approx(2.0)
    assert -b[1] / b[0] == pytest.approx(np.exp(-T / 0.4))
    assert -a[1] == pytest.approx(np.exp(-T / 0.14))


def test_discrete_leadlag_tracks_continuous_response_at_low_frequency():
    d = crane_modified(0.2, 2.0, 0.5)
    T = 1 / 240
    f = d.to_filter(T)
    t = np.arange(4000) * T
    y = np.sin(2.0 * t)
    out = f.process(y)
    _, yc = control.forced_response(d.tf(), t, y)
    np.testing.assert_allclose(out[2000:], yc[2000:], atol=2e-3)


@pytest.mark.parametrize(
    "call, name",
    [
        (lambda: crane_modified(0.2, 2.0, 1.0), "eta"),
        (lambda: crane_modified(0.2, 2.0, 0.0), "eta"),
        (lambda: crane_modified(-0.2, 2.0, 0.5), "delay_s"),
        (lambda: crane_modified(0.2, 0.0, 0.5), "wc_rad_s"),
        (lambda: ricard(0.2, 0.3), "tau_d_s"),
        (lambda: discretize_leadlag(0.2, 0.1, 0.016, method="euler"), "Unknown discretization"),
        (lambda: discretize_leadlag(0.2, 0.0, 0.016), "tau_d"),
    ],
)
def test_bad_parameters(call, name):
    with pytest.raises(DesignError, match=name):
        call()
