"""Tests of delaycomp.statefeedback (Appendices B and C)."""

import warnings

import control
import numpy as np
import pytest

from delaycomp.errors import DesignError
from delaycomp.loop import aircraft_model, pilot_model
from delaycomp.statefeedback import (
    acker,
    compensated_open_loop,
    delayed_system,
    equivalent_closed_loop,
    equivalent_observer_closed_loop,
    feedback_closed_loop,
    five_point_gain,
    least_squares_gain,
    observer_closed_loop,
    observer_gain,
    pade_state_space,
    place_poles,
    pole_placement_gain,
    prediction_before_delay,
    prediction_matrices,
    sobiski_poles,
    state_predictor,
)

W = np.logspace(-1, 1, 25)


def _fr(sys, w=W, out=0):
    return np.array([complex(np.atleast_2d(sys(1j * x))[out, 0]) for x in w])


@pytest.fixture(scope="module")
def plant():
    # The report's 10th-order model (App. B.1): pilot with Pade-2 delay (4), aircraft (4), Pade-2 of t_d (2).
    return control.ss(pilot_model(delay="pade") * aircraft_model())


def _sorted(p):
    p = np.asarray(p, dtype=complex)
    return p[np.lexsort((p.imag, p.real))]


# --------------------------------------------------------------------------- pole placement


def test_acker_and_place_poles_match_control_on_distinct_poles():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(4, 4))
    B = rng.normal(size=(4, 1))
    poles = [-1.0, -2.0, -3 + 1j, -3 - 1j]
    k_ref = np.asarray(control.place(A, B, poles))
    assert np.allclose(acker(A, B, poles), np.asarray(control.acker(A, B, poles)), rtol=1e-8)
    assert np.allclose(acker(A, B, poles), k_ref, rtol=1e-7)
    assert np.allclose(place_poles(A, B, poles), k_ref, rtol=1e-7)


def test_repeated_poles_are_placed():
    A = np.array([[0.0, 1, 0], [0, 0, 1], [-1, -2, -3]])
    B = np.array([[0.0], [0], [1]])
    poles = [-2.0, -2.0, -2.0]
    for f in (acker, place_poles):
        K = f(A, B, poles)
        # Characteristic polynomial (s + 2)^3: compare coefficients, not the sensitive roots.
        assert np.allclose(np.poly(A - B @ K), np.poly(poles), atol=1e-9)
    with pytest.raises(ValueError, match="repeated"):  # the Schur-based place refuses them (why the report wrote its own)
        control.place(A, B, poles)


def test_bad_pole_inputs():
    A = np.diag([-1.0, -2.0])
    B = np.array([[1.0], [1.0]])
    for f in (acker, place_poles):
        with pytest.raises(DesignError, match="poles must have 2 elements"):
            f(A, B, [-1.0])
    with pytest.raises(DesignError, match="conjugation"):
        place_poles(A, B, [-1 + 1j, -3.0])
    with pytest.raises(DesignError, match="eigenvalue of A"):
        place_poles(A, B, [-2.0, -3.0])
    with pytest.raises(DesignError, match="controllable"):
        acker(np.diag([-1.0, -1.0]), B, [-3.0, -4.0])


def test_sobiski_pole_placement_with_repeated_pade_real_parts(plant):
    """App. B.1: poles = undelayed closed-loop poles + real parts of the Pade poles (repeated -3/t_d)."""
    td = 0.2
    S = delayed_system(plant, td)
    A, B, C = (np.asarray(m) for m in (S.A, S.B, S.C))
    poles = sobiski_poles(control.feedback(plant, 1).poles(), td)
    assert np.sum(np.isclose(poles, -3 / td)) == 2
    d = pole_placement_gain(A, B, td, poles)
    assert np.allclose(d.G * d.K @ d.phi, d.K_fdbk)  # K_fdbk = G K Phi
    assert d.G == pytest.approx(1 / (1 + (d.K @ d.psi_b).item()))
    cl = feedback_closed_loop(A, B, C, d)
    assert np.allclose(_sorted(cl.poles()), _sorted(poles), rtol=1e-4, atol=1e-4)
    # Ackermann's Krylov matrix is singular to working precision for this model.
    with pytest.raises(DesignError, match="controllable"):
        acker(A, B, poles)


# --------------------------------------------------------------------------- frequency methods


@pytest.fixture(scope="module")
def ls200(plant):
    td = 0.2
    S = delayed_system(plant, td)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        d = least_squares_gain(S.A, S.B, td, plant, np.linspace(0.2, 10, 50))
    return S, d


def test_least_squares_feedforward_gain_is_unity_within_1_percent(ls200):
    """Sec. B.1: with the LS K the forward gain G = (1 + K Psi B)^-1 is close to unity.

    Threshold 1 % at t_d = 200 ms with 50 points up to 10 rad/s (docs/loop.md
    lists 400 and 800 ms, where a wider band is needed).
    """
    _, d = ls200
    assert abs(d.G - 1) < 0.01


def test_least_squares_compensation_matches_undelayed(ls200, plant):
    S, d = ls200
    r = _fr(compensated_open_loop(S.A, S.B, d)) / _fr(plant)
    assert np.max(np.abs(20 * np.log10(np.abs(r)))) < 0.05
    assert np.max(np.abs(np.degrees(np.angle(r)))) < 0.5


def test_five_point_is_exact_at_its_points_and_ls_is_optimal(plant):
    td, w0 = 0.4, 10.0
    S = delayed_system(plant, td)
    d5 = five_point_gain(S.A, S.B, td, plant, w0)
    pts = w0 * np.arange(1, 6) / 5
    lc = compensated_open_loop(S.A, S.B, d5)
    assert np.allclose(_fr(lc, pts), _fr(plant, pts), rtol=1e-7)
    grid = np.linspace(0.2, 10, 50)
    dl = least_squares_gain(S.A, S.B, td, plant, grid)

    def cost(d):
        return np.sum(np.abs(_fr(compensated_open_loop(S.A, S.B, d), grid) - _fr(plant, grid)) ** 2)

    assert cost(dl) <= cost(d5)
    with pytest.raises(DesignError, match="five-point"):
        five_point_gain(S.A, S.B, td, plant, w0, n_points=4)


def test_state_feedback_closed_loop_against_control_feedback(ls200):
    S, d = ls200
    A, B, C = S.A, S.B, S.C
    cl = feedback_closed_loop(A, B, C, d)
    # Independent: unity negative feedback around u -> y_c (Fig. B.3).
    ref = control.feedback(compensated_open_loop(A, B, d), 1)
    assert np.allclose(_fr(cl, out=1), _fr(ref), rtol=1e-8)


def test_equivalent_system_of_fig_b4(plant):
    td = 0.4
    S = delayed_system(plant, td)
    A, B, C = S.A, S.B, S.C
    d = pole_placement_gain(A, B, td, sobiski_poles(control.feedback(plant, 1).poles(), td))
    cl = feedback_closed_loop(A, B, C, d)
    eq = equivalent_closed_loop(A, B, C, d)
    assert np.allclose(_fr(eq, out=0), _fr(cl, out=0), rtol=1e-6)
    eq_noG = equivalent_closed_loop(A, B, C, d, feedforward=False)
    assert abs(d.G - 1) > 0.1  # pole placement: G far from 1 (App. B.1)
    assert np.allclose(_fr(eq_noG, out=0) * d.G, _fr(cl, out=0), rtol=1e-6)


# --------------------------------------------------------------------------- observers


def test_observer_poles_separate_eq_b11_and_input_output_is_unchanged(ls200):
    S, d = ls200
    A, B, C = (np.asarray(m) for m in (S.A, S.B, S.C))
    ctrl = np.linalg.eigvals(A - d.G * B @ d.K @ d.phi)
    obs_poles = 1.5 * np.real(ctrl) + 1j * np.imag(ctrl) - 1.0  # a little farther left (Brogan)
    L = observer_gain(A, C, obs_poles)
    assert np.allclose(_sorted(np.linalg.eigvals(A - L @ C)), _sorted(obs_poles), rtol=1e-5, atol=1e-5)
    ocl = observer_closed_loop(A, B, C, d, L)
    assert np.allclose(_sorted(ocl.poles()), _sorted(np.concatenate([ctrl, obs_poles])), rtol=1e-4, atol=1e-4)
    # The observer error is uncontrollable from v: the transfer functions are those without observer.
    cl = feedback_closed_loop(A, B, C, d)
    assert np.allclose(_fr(ocl, out=0), _fr(cl, out=0), rtol=1e-5)
    assert np.allclose(_fr(ocl, out=1), _fr(cl, out=1), rtol=1e-5)


def test_equivalent_observer_error_obeys_eq_b14(ls200):
    S, d = ls200
    A, B, C = (np.asarray(m) for m in (S.A, S.B, S.C))
    n = A.shape[0]
    L = observer_gain(A, C, np.linspace(-20, -29, n))
    sysc = equivalent_observer_closed_loop(A, B, C, d, L)
    rng = np.random.default_rng(0)
    for _ in range(3):
        z = rng.normal(size=2 * n)
        v = rng.normal()
        dz = sysc.A @ z + sysc.B.ravel() * v
        x, xt = z[:n], z[n:]
        u = v - (d.K @ d.phi @ xt).item()  # Eq. (B.13)
        de = dz[:n] - dz[n:]
        assert np.allclose(de, (A - L @ C) @ (x - xt) + B.ravel() * (1 - d.G) * u, rtol=1e-9, atol=1e-9)


# --------------------------------------------------------------------------- Appendix C


def test_pade_state_space_is_eq_2_4_and_stable():
    td = 0.3
    t = pade_state_space(td)
    num, den = control.pade(td, 2)
    assert np.allclose(_fr(t), _fr(control.tf(num, den)), rtol=1e-10)
    assert np.all(np.real(t.poles()) < 0)  # Eq. (C.1) as printed (+12/t_d^2) is not


@pytest.mark.parametrize("td", [0.2, 0.4])
def test_prediction_before_delay_eq_c5_against_control_feedback(plant, td):
    cl, G = prediction_before_delay(plant, td)
    pred = state_predictor(plant, td)  # Eq. (C.3)
    fwd = pade_state_space(td) * pred  # Eq. (C.4): u -> y_c
    ref_yc = control.feedback(fwd, 1)
    assert np.allclose(_fr(cl, out=1), _fr(ref_yc), rtol=1e-7)
    ref_ya = plant * control.feedback(control.ss([], [], [], [[1.0]]), fwd)
    assert np.allclose(_fr(cl, out=0), _fr(ref_ya), rtol=1e-6)
    phi, psib = prediction_matrices(plant.A, plant.B, td)
    assert G == pytest.approx(1 / (1 + (plant.C @ psib).item()))


def test_state_predictor_is_ideal_for_a_pure_integrator_chain():
    # y = x1, x1' = x2, x2' = u: with u constant the prediction is exact (Eq. (3.18) with held u).
    sys = control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]])
    td = 0.5
    pred = state_predictor(sys, td)
    assert np.allclose(pred.C, [[1, td]]) and pred.D.item() == pytest.approx(td**2 / 2)
