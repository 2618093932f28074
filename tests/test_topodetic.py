"""Tests of delaycomp.topodetic (App. F): sympy derivations, synthetic histories, JSBSim."""

import doctest
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from delaycomp import topodetic as T

ROOT = Path(__file__).resolve().parents[1]

# ----------------------------------------------------------------- symbolic checks

phi_s, th_s, psi_s = sp.symbols("phi theta psi", real=True)
p_s, q_s, r_s = sp.symbols("p q r", real=True)
u_s, v_s, w_s = sp.symbols("u v w", real=True)


def _p_b2e_a():
    # Eq. (F.2)
    return sp.Matrix([
        [1, sp.tan(th_s) * sp.sin(phi_s), sp.tan(th_s) * sp.cos(phi_s)],
        [0, sp.cos(phi_s), -sp.sin(phi_s)],
        [0, sp.sin(phi_s) / sp.cos(th_s), sp.cos(phi_s) / sp.cos(th_s)],
    ])


def _p_b2e_t():
    # Eq. (F.10)
    sf, cf, st, ct, ss, cs = (sp.sin(phi_s), sp.cos(phi_s), sp.sin(th_s), sp.cos(th_s),
                              sp.sin(psi_s), sp.cos(psi_s))
    return sp.Matrix([
        [ct * cs, sf * st * cs - cf * ss, cf * st * cs + sf * ss],
        [ct * ss, sf * st * ss + cf * cs, cf * st * ss - sf * cs],
        [st, -sf * ct, -cf * ct],
    ])


def test_q_matrix_of_eq_f5_is_the_jacobian_of_the_euler_rates():
    rates = _p_b2e_a() * sp.Matrix([p_s, q_s, r_s])
    jac = rates.jacobian([phi_s, th_s, psi_s])
    sf, cf, ct, tt = sp.sin(phi_s), sp.cos(phi_s), sp.cos(th_s), sp.tan(th_s)
    a = q_s * sf + r_s * cf
    b = q_s * cf - r_s * sf
    q_report = sp.Matrix([  # Eq. (F.5) as printed
        [tt * b, a / ct**2, 0],
        [-a, 0, 0],
        [b / ct, sp.sin(th_s) / ct**2 * a, 0],
    ])
    assert sp.simplify(jac - q_report) == sp.zeros(3, 3)


def test_t_matrix_of_table_4_2_is_the_jacobian_of_the_navigation_equations():
    vel = _p_b2e_t() * sp.Matrix([u_s, v_s, w_s])
    jac = vel.jacobian([phi_s, th_s, psi_s])
    sf, cf, st, ct, ss, cs = (sp.sin(phi_s), sp.cos(phi_s), sp.sin(th_s), sp.cos(th_s),
                              sp.sin(psi_s), sp.cos(psi_s))
    u, v, w = u_s, v_s, w_s
    table = sp.Matrix([  # Table 4.2 / F.1, third column = alpha_13, alpha_23, alpha_33
        [v * (cf * st * cs + sf * ss) + w * (cf * ss - sf * st * cs),
         -u * st * cs + v * sf * ct * cs + w * cf * ct * cs,
         -u * ct * ss - v * (sf * st * ss + cf * cs) + w * (sf * cs - cf * st * ss)],
        [v * (cf * st * ss - sf * cs) - w * (cf * cs + sf * st * ss),
         -u * st * ss + v * sf * ct * ss + w * cf * ct * ss,
         u * ct * cs + v * (sf * st * cs - cf * ss) + w * (sf * ss + cf * st * cs)],
        [-v * cf * ct + w * sf * ct, u * ct + v * sf * st + w * cf * st, 0],
    ])
    assert sp.simplify(jac - table) == sp.zeros(3, 3)
    # Eq. (4.37) as printed puts alpha_31, alpha_32 in column 3: that is not the Jacobian.
    assert sp.simplify(jac[0, 2] - table[2, 0]) != 0


# A smooth synthetic attitude history and the body rates that produce it.
t_s = sp.symbols("t", real=True)
PHI_T = 0.4 * sp.sin(1.1 * t_s) + 0.1
TH_T = 0.3 * sp.cos(0.7 * t_s) - 0.05
PSI_T = 0.5 * t_s + 0.2 * sp.sin(0.3 * t_s)


def _synthetic_attitude(times):
    phid, thd, psid = (sp.diff(x, t_s) for x in (PHI_T, TH_T, PSI_T))
    # inverse of Eq. (F.1)
    p = phid - psid * sp.sin(TH_T)
    q = thd * sp.cos(PHI_T) + psid * sp.cos(TH_T) * sp.sin(PHI_T)
    r = -thd * sp.sin(PHI_T) + psid * sp.cos(TH_T) * sp.cos(PHI_T)
    exprs = [PHI_T, TH_T, PSI_T, p, q, r, sp.diff(p, t_s), sp.diff(q, t_s), sp.diff(r, t_s),
             phid, thd, psid] + [sp.diff(x, t_s, 2) for x in (PHI_T, TH_T, PSI_T)]
    fs = [sp.lambdify(t_s, e, "numpy") for e in exprs]
    return [np.broadcast_to(f(times), times.shape).astype(float) for f in fs]


@pytest.fixture(scope="module")
def synthetic():
    return _synthetic_attitude(np.linspace(0.0, 10.0, 201))


def test_euler_rates_and_accelerations_match_sympy(synthetic):
    phi, th, psi, p, q, r, pd, qd, rd, phid, thd, psid, phidd, thdd, psidd = synthetic
    for got, ref in zip(T.euler_rates(phi, th, p, q, r), (phid, thd, psid)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-13)
    got = T.euler_accelerations(phi, th, p, q, r, pd, qd, rd)
    for g, ref in zip(got, (phidd, thdd, psidd)):
        np.testing.assert_allclose(g, ref, rtol=0, atol=1e-12)
    # The report's Eq. (F.8) (no Q term) misses exactly the Q term.
    approx = T.euler_accelerations(phi, th, p, q, r, pd, qd, rd, include_q_term=False)
    qterm = T.euler_q_term(phi, th, p, q, r)
    for a, g, qt in zip(approx, got, qterm):
        np.testing.assert_allclose(a + qt, g, rtol=0, atol=1e-13)
        assert np.max(np.abs(qt)) > 1e-2  # large rates here: the term is not negligible


def test_euler_accelerations_match_numerical_derivative_of_euler_rates():
    times = np.linspace(0.0, 5.0, 5001)
    phi, th, psi, p, q, r, pd, qd, rd, *_ = _synthetic_attitude(times)
    rates = T.euler_rates(phi, th, p, q, r)
    acc = T.euler_accelerations(phi, th, p, q, r, pd, qd, rd)
    for rate, a in zip(rates, acc):
        num = np.gradient(rate, times, edge_order=2)
        # central differences, h = 1 ms: error ~ h^2 |y'''| / 6 < 1e-6
        np.testing.assert_allclose(num, a, rtol=0, atol=1e-6)


def test_per_sample_forms_equal_batch_forms():
    rng = np.random.default_rng(4)
    for _ in range(50):
        phi, th, psi = rng.uniform(-1.2, 1.2, 3)
        p, q, r, pd, qd, rd = rng.normal(0, 0.5, 6)
        u, v, w, ud, vd, wd = rng.normal(0, 100, 6)
        assert np.allclose(T.euler_rates_step(phi, th, p, q, r),
                           T.euler_rates(phi, th, p, q, r), rtol=1e-14, atol=1e-15)
        for inc in (True, False):
            assert np.allclose(T.euler_accelerations_step(phi, th, p, q, r, pd, qd, rd, inc),
                               T.euler_accelerations(phi, th, p, q, r, pd, qd, rd, inc),
                               rtol=1e-13, atol=1e-14)
        assert np.allclose(T.neu_velocities_step(phi, th, psi, u, v, w),
                           T.neu_velocities(phi, th, psi, u, v, w), rtol=1e-13, atol=1e-12)
        er = T.euler_rates_step(phi, th, p, q, r)
        assert np.allclose(T.neu_accelerations_step(phi, th, psi, u, v, w, ud, vd, wd, *er),
                           T.neu_accelerations(phi, th, psi, u, v, w, ud, vd, wd, *er),
                           rtol=1e-13, atol=1e-11)
        lat, h = rng.uniform(-1.4, 1.4), rng.uniform(0, 4e4)
        assert np.allclose(T.latlon_accelerations_step(ud, vd, lat, h),
                           T.latlon_accelerations(ud, vd, lat, h), rtol=1e-13, atol=0)


def test_neu_accelerations_match_sympy():
    u_t = 700 + 20 * sp.sin(0.5 * t_s)
    v_t = 5 * sp.cos(0.9 * t_s)
    w_t = 30 + 4 * sp.sin(1.3 * t_s)
    vel = _p_b2e_t().subs({phi_s: PHI_T, th_s: TH_T, psi_s: PSI_T}) * sp.Matrix([u_t, v_t, w_t])
    acc = vel.diff(t_s)
    times = np.linspace(0.0, 8.0, 41)
    exprs = [PHI_T, TH_T, PSI_T, u_t, v_t, w_t] + [sp.diff(x, t_s) for x in
                                                   (u_t, v_t, w_t, PHI_T, TH_T, PSI_T)]
    vals = [np.broadcast_to(sp.lambdify(t_s, e, "numpy")(times), times.shape).astype(float)
            for e in exprs]
    got_v = T.neu_velocities(*vals[:6])
    got_a = T.neu_accelerations(*vals)
    for i in range(3):
        ref_v = np.array(sp.lambdify(t_s, vel[i], "numpy")(times), dtype=float)
        ref_a = np.array(sp.lambdify(t_s, acc[i], "numpy")(times), dtype=float)
        np.testing.assert_allclose(got_v[i], ref_v, rtol=1e-13, atol=1e-10)
        np.testing.assert_allclose(got_a[i], ref_a, rtol=1e-12, atol=1e-10)


def test_body_to_neu_is_a_rotation_with_the_up_row_negated():
    m = T.body_to_neu(np.array([0.3, -1.0]), np.array([0.2, 0.5]), np.array([2.0, -0.4]))
    assert m.shape == (2, 3, 3)
    ned = m.copy()
    ned[:, 2, :] *= -1
    for k in range(2):
        np.testing.assert_allclose(ned[k] @ ned[k].T, np.eye(3), atol=1e-15)
        assert np.linalg.det(ned[k]) == pytest.approx(1.0, abs=1e-14)


def test_earth_radii_and_constants():
    assert T.EARTH_B_FT == pytest.approx(2.092565e7 * (1 - 1 / 298.257), rel=1e-15)
    lat = np.linspace(-1.5, 1.5, 13)
    e2 = 1 - (T.EARTH_B_FT / T.EARTH_A_FT) ** 2
    m, n = T.earth_radii(lat)
    # textbook forms: M = a (1 - e^2) / (1 - e^2 sin^2)^1.5, N = a / sqrt(1 - e^2 sin^2)
    np.testing.assert_allclose(m, T.EARTH_A_FT * (1 - e2) / (1 - e2 * np.sin(lat) ** 2) ** 1.5,
                               rtol=1e-14)
    np.testing.assert_allclose(n, T.EARTH_A_FT / np.sqrt(1 - e2 * np.sin(lat) ** 2), rtol=1e-14)


def test_latlon_accelerations_exact_form_matches_sympy_and_report_form_is_close():
    lat_t = 0.8 + 2e-5 * t_s + 1e-6 * sp.sin(0.4 * t_s)
    lon_t = 2.1 + 3e-5 * t_s + 2e-6 * sp.cos(0.3 * t_s)
    h_t = 30000 + 50 * sp.sin(0.2 * t_s)
    a, b = T.EARTH_A_FT, T.EARTH_B_FT
    d = a**2 * sp.cos(lat_t) ** 2 + b**2 * sp.sin(lat_t) ** 2
    m_t, n_t = a**2 * b**2 / d**sp.Rational(3, 2), a**2 / sp.sqrt(d)
    vn_t = (m_t + h_t) * sp.diff(lat_t, t_s)
    ve_t = (n_t + h_t) * sp.cos(lat_t) * sp.diff(lon_t, t_s)
    vu_t = sp.diff(h_t, t_s)
    exprs = [vn_t.diff(t_s), ve_t.diff(t_s), lat_t, h_t, vn_t, ve_t, vu_t,
             sp.diff(lat_t, t_s, 2), sp.diff(lon_t, t_s, 2)]
    times = np.linspace(0, 30, 31)
    an, ae, lat, h, vn, ve, vu, latdd, londd = (
        np.broadcast_to(sp.lambdify(t_s, e, "numpy")(times), times.shape).astype(float)
        for e in exprs)
    ex = T.latlon_accelerations(an, ae, lat, h, vn, ve, vu)
    np.testing.assert_allclose(ex[0], latdd, rtol=1e-9, atol=1e-20)
    np.testing.assert_allclose(ex[1], londd, rtol=1e-9, atol=1e-20)
    rep = T.latlon_accelerations(an, ae, lat, h)
    # The dropped terms are products of rates, here a few percent of the accelerations.
    assert np.max(np.abs(rep[1] - londd)) < 0.1 * np.max(np.abs(londd))
    assert np.max(np.abs(rep[1] - londd)) > 1e-4 * np.max(np.abs(londd))
    with pytest.raises(ValueError, match="together"):
        T.latlon_accelerations(an, ae, lat, h, vn=vn)


def test_doctests():
    result = doctest.testmod(T, raise_on_error=False)
    assert result.attempted > 0 and result.failed == 0


# --------------------------------------------------------------------------- JSBSim

DT_S = 1.0 / 120.0
RUN_S = 6.0
PROPS = [
    "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
    "velocities/p-rad_sec", "velocities/q-rad_sec", "velocities/r-rad_sec",
    "accelerations/pdot-rad_sec2", "accelerations/qdot-rad_sec2", "accelerations/rdot-rad_sec2",
    "velocities/phidot-rad_sec", "velocities/thetadot-rad_sec", "velocities/psidot-rad_sec",
    "velocities/u-fps", "velocities/v-fps", "velocities/w-fps",
    "accelerations/udot-ft_sec2", "accelerations/vdot-ft_sec2", "accelerations/wdot-ft_sec2",
    "velocities/v-north-fps", "velocities/v-east-fps", "velocities/v-down-fps",
    "position/lat-geod-rad", "position/long-gc-rad", "position/geod-alt-ft",
]


def _load_script():
    spec = importlib.util.spec_from_file_location(
        "linearize_jsbsim", ROOT / "scripts" / "linearize_jsbsim.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run_737(dt_s):
    """The 737 trimmed at cruise_init, flown RUN_S s with aileron and elevator sines."""
    pytest.importorskip("jsbsim", reason="jsbsim (pip package) is not installed")
    fdm = _load_script().trim_737(dt_s)
    n = int(round(RUN_S / dt_s))
    rec = np.empty((n, len(PROPS)))
    for k in range(n):
        t = k * dt_s
        fdm["fcs/aileron-cmd-norm"] = 0.3 * math.sin(2.0 * t) + 0.2 * math.sin(5.3 * t)
        fdm["fcs/elevator-cmd-norm"] = 0.1 * math.sin(1.3 * t) + 0.05 * math.sin(4.1 * t)
        fdm.run()
        rec[k] = [fdm[p] for p in PROPS]
    integrators = {k: fdm[f"simulation/integrator/{k}"] for k in
                   ("rate/rotational", "rate/translational")}
    return dict(zip(PROPS, rec.T)), integrators


@pytest.fixture(scope="module")
def run737():
    return _run_737(DT_S)


def _euler_errors(rec, dt_s):
    g = rec.__getitem__
    args = [g(p) for p in PROPS[:9]]
    phi, th, psi = args[:3]
    acc = T.euler_accelerations(phi, th, *args[3:9])
    acc0 = T.euler_accelerations(phi, th, *args[3:9], include_q_term=False)
    rates = [g("velocities/phidot-rad_sec"), g("velocities/thetadot-rad_sec"),
             g("velocities/psidot-rad_sec")]
    skip = 10  # trim transient of the first frames
    out = []
    for rate, a, a0 in zip(rates, acc, acc0):
        # JSBSim integrates body rates and attitude with rectangular Euler (integrator 1):
        # x[k+1] = x[k] + dt f(x[k]), so the forward difference (rate[k+1] - rate[k])/dt is
        # the derivative at frame k, not at k + 1/2; its error is O(dt).
        fwd = np.diff(rate) / dt_s
        err = np.max(np.abs(fwd - a[:-1])[skip:])
        err0 = np.max(np.abs(fwd - a0[:-1])[skip:])
        qt = a - a0
        out.append((err, err0, np.max(np.abs(qt)), math.sqrt(np.mean(qt**2)),
                    np.max(np.abs(a))))
    return out


def test_jsbsim_euler_rates_are_eq_f1(run737):
    rec, _ = run737
    g = rec.__getitem__
    rates = T.euler_rates(*(g(p) for p in ("attitude/phi-rad", "attitude/theta-rad",
                                           "velocities/p-rad_sec", "velocities/q-rad_sec",
                                           "velocities/r-rad_sec")))
    for got, p in zip(rates, ("phidot", "thetadot", "psidot")):
        np.testing.assert_allclose(got, g(f"velocities/{p}-rad_sec"), rtol=0, atol=1e-12)


def test_jsbsim_euler_accelerations_match_derivative_of_euler_rates(run737):
    rec, integ = run737
    assert integ["rate/rotational"] == 1  # rectangular Euler, assumed by _euler_errors
    res = _euler_errors(rec, DT_S)
    # Tolerance, per axis: 2e-4 rad/s^2 and 5% of the Q term's largest value. Measured at
    # dt = 1/120 s: 6.0e-6, 3.9e-5, 1.0e-4 rad/s^2 (phi, theta, psi); Q term max 4.6e-4,
    # 2.2e-3, 7.8e-3 rad/s^2 (RMS 2.1e-4, 1.0e-3, 3.3e-3). See docs/refmodels.md.
    for axis, (err, err0, qmax, qrms, scale) in zip(("phi", "theta", "psi"), res):
        assert err < 2e-4, axis
        assert err < 0.05 * qmax, axis
        # Without the Q term (the report's Eq. (F.8)) the error is the Q term itself.
        assert err0 > 0.5 * qmax, axis
    # The phi axis: the Q term is about 1/1000 of phi'' as the report says.
    err, err0, qmax, qrms, scale = res[0]
    assert qmax < 3e-3 * scale


def test_jsbsim_residual_is_integration_error_first_order_in_dt(run737):
    rec, _ = run737
    fine, _ = _run_737(DT_S / 4)
    coarse = _euler_errors(rec, DT_S)
    finer = _euler_errors(fine, DT_S / 4)
    for (e1, *_), (e4, *_) in zip(coarse, finer):
        assert 3.0 < e1 / e4 < 6.0  # O(dt): a quarter of the step, a quarter of the error


def test_jsbsim_neu_and_latlon_accelerations(run737):
    rec, integ = run737
    g = rec.__getitem__
    phi, th, psi = g("attitude/phi-rad"), g("attitude/theta-rad"), g("attitude/psi-rad")
    pqr = [g(f"velocities/{x}-rad_sec") for x in "pqr"]
    uvw = [g(f"velocities/{x}-fps") for x in "uvw"]
    uvwd = [g(f"accelerations/{x}dot-ft_sec2") for x in "uvw"]
    vn, ve, vu = g("velocities/v-north-fps"), g("velocities/v-east-fps"), -g("velocities/v-down-fps")
    lat, lon, h = g("position/lat-geod-rad"), g("position/long-gc-rad"), g("position/geod-alt-ft")
    for got, ref in zip(T.neu_velocities(phi, th, psi, *uvw), (vn, ve, vu)):
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-6)
    acc = T.neu_accelerations(phi, th, psi, *uvw, *uvwd, *T.euler_rates(phi, th, *pqr))
    corr = T.transport_rate_term(lat, h, vn, ve, vu)
    assert integ["rate/translational"] == 3  # Adams-Bashforth 2
    skip = 10
    for a, c, v in zip(acc, corr, (vn, ve, vu)):
        fwd = np.diff(v) / DT_S
        # AB2: v[k+1] - v[k] = dt (3/2 a[k] - 1/2 a[k-1])
        ab2 = 1.5 * a[1:-1] - 0.5 * a[:-2]
        err = np.max(np.abs(fwd[1:] - ab2)[skip:])
        ab2c = 1.5 * (a - c)[1:-1] - 0.5 * (a - c)[:-2]
        err_c = np.max(np.abs(fwd[1:] - ab2c)[skip:])
        # Eq. (F.12) alone is off by the transport-rate term, about V^2/R = 0.027 ft/s^2
        # (measured 0.016, 0.014, 0.027 ft/s^2 for N, E, U; accelerations up to 10 ft/s^2).
        assert err < 0.05, err
        assert err > 0.5 * np.max(np.abs(c))
        # With it subtracted, and the AB2 step matched, the residual is at rounding level
        # of JSBSim's state (measured 3e-8 .. 6e-8 ft/s^2).
        assert err_c < 1e-6, (err, err_c)
    # Latitude and longitude: second differences against Eqs. (F.13)-(F.14) (corrected).
    rep = T.latlon_accelerations(acc[0] - corr[0], acc[1] - corr[1], lat, h)
    exact = T.latlon_accelerations(acc[0] - corr[0], acc[1] - corr[1], lat, h, vn, ve, vu)
    _, n_radius = T.earth_radii(lat)
    lon_printed = (acc[1] - corr[1]) * np.cos(lat) / (n_radius + h)
    for x, a_rep, a_ex, name in ((lat, rep[0], exact[0], "lat"), (lon, rep[1], exact[1], "lon")):
        sd = (x[2:] - 2 * x[1:-1] + x[:-2]) / DT_S**2
        scale = np.max(np.abs(a_ex))
        e_rep = np.max(np.abs(sd - a_rep[1:-1])[skip:])
        e_ex = np.max(np.abs(sd - a_ex[1:-1])[skip:])
        # Measured: lat 1.3e-10 (exact) and 1.4e-10 (report's form), lon 2.0e-10 and 1.2e-9,
        # against accelerations of 2.8e-7 and 3.5e-7 rad/s^2.
        assert e_ex < 2e-3 * scale, name
        assert e_rep < 1e-2 * scale, name
        if name == "lon":
            assert e_ex < 0.5 * e_rep
            # Eq. (F.14) as printed (times cos(lat) instead of divided by it) is far off.
            e_pr = np.max(np.abs(sd - lon_printed[1:-1])[skip:])
            assert e_pr > 0.3 * scale
