"""Tests of delaycomp.refmodels: the library, bandwidths, JSON files, the JSBSim models."""

import dataclasses
import doctest
import importlib.util
import json
import math
from importlib import resources
from pathlib import Path

import control
import numpy as np
import pytest

from delaycomp import refmodels as R
from delaycomp.errors import DataError, DesignError

ROOT = Path(__file__).resolve().parents[1]
JSBSIM_NAMES = ["737-roll", "737-pitch", "737-roll-full", "737-pitch-full"]


def test_names_and_package_data_present():
    names = R.names()
    assert names[:2] == ["model-ii", "cphs2017-plant"]
    for n in JSBSIM_NAMES:
        assert n in names
    # The data file is package data (under python/delaycomp/, so maturin ships it).
    assert resources.files("delaycomp").joinpath("data", R.DATA_FILE).is_file()


def test_model_ii_is_eq_2_11():
    m = R.get("model-ii")
    assert m.order == 4
    poles = np.sort_complex(np.roots(m.den))
    ref = np.sort_complex(np.concatenate([[0.0, -1 / 0.16], np.roots([1, 0.8929, 1.8788**2])]))
    np.testing.assert_allclose(poles, ref, atol=1e-12)
    zeros = np.roots(m.num)
    # numerator s^2/3.46 + 0.48 s/1.86 + 1: w = 1.86 rad/s (3.46 = 1.86^2), zeta = 0.24
    np.testing.assert_allclose(np.abs(zeros), math.sqrt(3.46), rtol=1e-12)
    # monic: s^2 + (0.48 * 3.46 / 1.86) s + 3.46, so zeta = 0.24 sqrt(3.46) / 1.86 = 0.24001
    np.testing.assert_allclose(-zeros.real / np.abs(zeros), 0.24 * math.sqrt(3.46) / 1.86,
                               rtol=1e-12)
    # Velocity constant: lim s G(s) = 5.57 / 1.8788^2 (the quadratic is not normalised)
    assert m.num[-1] / m.den[-2] == pytest.approx(5.57 / 1.8788**2, rel=1e-12)
    assert m.den[0] == 1.0 and m.den[-1] == 0.0
    g = m.tf()
    assert isinstance(g, control.TransferFunction)
    np.testing.assert_allclose(control.evalfr(g, 2j), 5.57 * (1 - 4 / 3.46 + 0.96j / 1.86)
                               / (2j * (0.32j + 1) * (-4 + 2j * 0.8929 + 1.8788**2)), rtol=1e-12)


def test_cphs2017_plant_and_its_closed_loop_bandwidth():
    m = R.get("cphs2017-plant")
    assert (m.num, m.den, m.order) == ((1.0,), (1.0, 1.0, 0.0), 2)
    assert m.bandwidth_kind == "closed-loop"
    # |1/(1 - w^2 + jw)|^2 = g^2, g = 10^(-3/20):  w^4 - w^2 + 1 - 1/g^2 = 0
    g2 = 10 ** (-0.3)
    w = math.sqrt((1 + math.sqrt(1 - 4 * (1 - 1 / g2))) / 2)
    assert m.bandwidth_rad_s == pytest.approx(w, rel=1e-10)
    # with the exact half-power point the closed form is sqrt(golden ratio)
    bw = R.bandwidth(m, kind="closed-loop", dbdrop=-20 * math.log10(math.sqrt(2)))
    assert bw == pytest.approx(math.sqrt((1 + math.sqrt(5)) / 2), rel=1e-10)


def test_bandwidth_against_python_control():
    cases = [control.tf([1], [1, 1]), control.tf([4], [1, 0.4, 4]),
             control.tf([0.1], [1, 0.1]) * control.tf([1], [1, 0.002, 1]),
             R.get("737-roll").tf(), R.get("737-pitch").tf()]
    for g in cases:
        # python-control 0.10.2 compares |G| with the signed DC gain and returns inf for a
        # negative one (737-pitch: elevator down, nose down): compare on -G there.
        ref = float(control.bandwidth(g if control.dcgain(g) > 0 else -g))
        assert R.bandwidth(g) == pytest.approx(ref, rel=1e-8)
        assert R.bandwidth(-g) == pytest.approx(ref, rel=1e-8)
        assert R.bandwidth(control.tf2ss(g), kind="open-loop") == pytest.approx(ref, rel=1e-6)
    g = R.get("model-ii").tf()
    assert R.bandwidth(g) == pytest.approx(float(control.bandwidth(control.feedback(g, 1))),
                                           rel=1e-8)
    assert R.get("model-ii").bandwidth_rad_s == pytest.approx(R.bandwidth(g))


def test_bandwidth_errors():
    with pytest.raises(DesignError, match="integrator"):
        R.bandwidth(R.get("model-ii"), kind="open-loop")
    with pytest.raises(DesignError, match="kind"):
        R.bandwidth(R.get("model-ii"), kind="3db")
    with pytest.raises(DesignError, match="dbdrop"):
        R.bandwidth(R.get("model-ii"), dbdrop=3)
    with pytest.raises(DesignError, match="unity-feedback"):
        R.bandwidth(control.tf([10], [1, 1, 1, 0]))  # 10/(s(s^2+s+1)): unstable closed loop
    with pytest.raises(DesignError, match="SISO"):
        R.bandwidth(control.ss(-np.eye(2), np.eye(2), np.eye(2), 0))
    with pytest.raises(DesignError, match="continuous"):
        R.bandwidth(control.tf([1], [1, -0.5], 0.01))
    assert R.bandwidth(control.tf([1, 0.5], [1, 0.5])) == math.inf
    with pytest.raises(DesignError, match="zero DC gain"):
        R.bandwidth(control.tf([1, 0], [1, 2, 1]))
    # a common factor s cancels: s/(s(s+1)) is 1/(s+1)
    assert R.bandwidth(control.tf([1, 0], [1, 1, 0])) == pytest.approx(
        R.bandwidth(control.tf([1], [1, 1])), rel=1e-12)


def test_get_unknown_lists_known_names():
    with pytest.raises(DesignError) as e:
        R.get("model-v")
    assert "model-v" in str(e.value) and "model-ii" in str(e.value) and "737-roll" in str(e.value)


def test_json_round_trip(tmp_path):
    for name in R.names():
        m = R.get(name)
        f = tmp_path / f"{name}.json"
        f.write_text(json.dumps(m.to_dict()))
        back = R.load(f)
        assert back.num == m.num and back.den == m.den and back.name == m.name
        assert back.bandwidth_rad_s == pytest.approx(m.bandwidth_rad_s, nan_ok=True)
    # minimal file; den normalised to monic, the name from the file stem
    f = tmp_path / "my_model.json"
    f.write_text('{"num": [2, 4], "den": [2, 6, 8]}')
    m = R.load(str(f))
    assert (m.name, m.num, m.den, m.order) == ("my_model", (1.0, 2.0), (1.0, 3.0, 4.0), 2)
    assert R.load("model-ii") is R.get("model-ii")


@pytest.mark.parametrize("text, match", [
    ('{"den": [1, 1]}', "missing key 'num'"),
    ('{"num": [1]}', "missing key 'den'"),
    ('{"num": [1], "den": "s+1"}', "key 'den'"),
    ('{"num": [1], "den": []}', "key 'den'"),
    ('{"num": [1, 2, 3], "den": [1, 1]}', "proper"),
    ('{"num": [1], "den": [1, 1], "name": 3}', "key 'name'"),
    ('[1, 2]', "JSON object"),
    ('{"num": [1],\n "den": [1, 1],,}', "line 2"),
])
def test_load_errors_name_file_and_key(tmp_path, text, match):
    f = tmp_path / "bad.json"
    f.write_text(text)
    with pytest.raises(DataError, match=match) as e:
        R.load(f)
    assert "bad.json" in str(e.value)


def test_load_unknown_name_or_missing_file():
    with pytest.raises(DesignError, match="neither a known name"):
        R.load("no-such-model")
    with pytest.raises(DesignError, match="neither"):
        R.load(Path("/nonexistent/model.json"))


def test_refmodel_validation():
    with pytest.raises(DesignError, match="proper"):
        R.RefModel("x", (1, 2, 3), (1, 2))
    with pytest.raises(DesignError, match="finite"):
        R.RefModel("x", (1, math.nan), (1, 2))
    with pytest.raises(DesignError, match="nonzero"):
        R.RefModel("x", (1,), (0, 0))
    m = R.RefModel("x", (0, 0, 3), (2, 4, 2))
    assert m.num == (1.5,) and m.den == (1.0, 2.0, 1.0) and m.bandwidth_kind == "open-loop"
    # 1/(s+1)^2: |G| = 1/(1 + w^2) = 10^(-3/20)  ->  w = sqrt(10^(3/20) - 1)
    assert m.bandwidth_rad_s == pytest.approx(math.sqrt(10 ** 0.15 - 1), rel=1e-10)
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.name = "y"


# ------------------------------------------------------------- JSBSim-derived models


def _linear_737():
    A, B, C, D, xs, us, ys = R.jsbsim_linear_model("737")
    return A, B, C, D, xs, us, ys


def _freq(A, b, c, w):
    n = A.shape[0]
    return np.array([(c @ np.linalg.solve(1j * wi * np.eye(n) - A, b)).item() for wi in w])


def test_jsbsim_linear_model_shapes_and_names():
    A, B, C, D, xs, us, ys = _linear_737()
    assert A.shape == (12, 12) and B.shape == (12, 4) and C.shape == (12, 12) and D.shape == (12, 4)
    assert xs == ["Vt", "Alpha", "Theta", "Q", "Beta", "Phi", "P", "Psi", "R", "Latitude",
                  "Longitude", "Alt"]
    assert us == ["ThtlCmd", "DaCmd", "DeCmd", "DrCmd"] and ys == xs
    lam = np.linalg.eigvals(A)
    # roll subsidence, Dutch roll, short period, phugoid (cruise at 30,000 ft, 750 ft/s)
    for ref in (-1.1659, -0.6881 + 1.9391j, -0.6730 + 1.5850j, -0.0118 + 0.0609j):
        assert np.min(np.abs(lam - ref)) < 2e-3, ref
    with pytest.raises(DesignError, match="c172"):
        R.jsbsim_linear_model("c172")


@pytest.mark.parametrize("name, inp, out, rtol, phase_deg", [
    # Tolerances over 0.1-10 rad/s against the 12-state model. Measured: 737-roll (balanced
    # truncation) 3.4e-5 and 1.0e-3 deg; 737-pitch (modal truncation of the height mode,
    # numerator refitted) 1.2e-2 and 0.11 deg; the -full models 3.4e-5 and 1.8e-7.
    ("737-roll", "DaCmd", "Phi", 1e-4, 0.01),
    ("737-roll-full", "DaCmd", "Phi", 1e-4, 0.01),
    ("737-pitch", "DeCmd", "Theta", 2e-2, 0.2),
    ("737-pitch-full", "DeCmd", "Theta", 1e-6, 1e-4),
])
def test_reduced_models_match_the_12_state_model(name, inp, out, rtol, phase_deg):
    A, B, C, D, xs, us, ys = _linear_737()
    m = R.get(name)
    w = np.logspace(-1, 1, 300)
    h_full = _freq(A, B[:, us.index(inp)], C[ys.index(out)], w)
    h = np.polyval(m.num, 1j * w) / np.polyval(m.den, 1j * w)
    assert np.max(np.abs(h - h_full) / np.abs(h_full)) < rtol
    assert np.max(np.abs(np.angle(h / h_full, deg=True))) < phase_deg
    if not name.endswith("-full"):
        # the Eq. (4.31) form: 4th order, numerator of degree <= 2 (relative degree 2)
        assert m.order == 4 and len(m.num) <= 3
        assert "737" in m.source and "truncation" in m.source


def test_bandwidths_of_the_library():
    # Definitions: open-loop -3 dB (Table 4.7) where the DC gain is finite, else closed loop.
    expected = {
        "model-ii": ("closed-loop", 2.0323),
        "cphs2017-plant": ("closed-loop", 1.2712),
        "737-roll": ("open-loop", 0.05968),
        "737-roll-full": ("open-loop", 0.05968),
        "737-pitch": ("open-loop", 0.2290),
        "737-pitch-full": ("open-loop", 2.3085),
    }
    for name, (kind, bw) in expected.items():
        m = R.get(name)
        assert m.bandwidth_kind == kind, name
        assert m.bandwidth_rad_s == pytest.approx(bw, rel=2e-4), name


# ------------------------------------------------------------------ model reduction


def _random_stable(n, seed):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    A = q @ np.diag(-rng.uniform(0.1, 10, n)) @ q.T + 0.3 * rng.normal(size=(n, n))
    A -= (max(0, np.max(np.linalg.eigvals(A).real)) + 0.05) * np.eye(n)
    return control.ss(A, rng.normal(size=(n, 1)), rng.normal(size=(1, n)), 0)


def test_balanced_truncation_properties():
    from scipy.linalg import solve_continuous_lyapunov

    sys = _random_stable(8, 3)
    A, B, C = np.asarray(sys.A), np.asarray(sys.B), np.asarray(sys.C)
    red, hsv = R.balanced_truncation(sys, 3)
    # Hankel singular values: sqrt(eig(P Q)), independently
    P = solve_continuous_lyapunov(A, -B @ B.T)
    Q = solve_continuous_lyapunov(A.T, -C.T @ C)
    ref = np.sort(np.sqrt(np.abs(np.linalg.eigvals(P @ Q))))[::-1]
    # (the eigenvalue route loses the small ones: compare relative to the largest)
    np.testing.assert_allclose(hsv, ref, rtol=1e-7, atol=1e-8 * hsv[0])
    np.testing.assert_allclose(R.hankel_singular_values(A, B, C), hsv, rtol=1e-10)
    # the reduced realisation is balanced: both Gramians = diag(hsv[:3])
    Ar, Br, Cr = np.asarray(red.A), np.asarray(red.B), np.asarray(red.C)
    Pr = solve_continuous_lyapunov(Ar, -Br @ Br.T)
    Qr = solve_continuous_lyapunov(Ar.T, -Cr.T @ Cr)
    np.testing.assert_allclose(Pr, np.diag(hsv[:3]), atol=1e-9 * hsv[0])
    np.testing.assert_allclose(Qr, np.diag(hsv[:3]), atol=1e-9 * hsv[0])
    # error bound ||G - G_r||_inf <= 2 sum of the discarded values, and it is not trivial
    w = np.logspace(-3, 3, 2000)
    g = _freq(A, B[:, 0], C[0], w)
    gr = _freq(Ar, Br[:, 0], Cr[0], w)
    err = np.max(np.abs(g - gr))
    assert err <= 2 * np.sum(hsv[3:]) * (1 + 1e-9)
    assert err >= hsv[3] * 0.5
    # full order reproduces the model
    full, _ = R.balanced_truncation(sys, 8)
    np.testing.assert_allclose(_freq(np.asarray(full.A), np.asarray(full.B)[:, 0],
                                     np.asarray(full.C)[0], w), g, rtol=1e-8)


def test_balanced_truncation_errors():
    with pytest.raises(DesignError, match="stable"):
        R.balanced_truncation(control.tf([1], [1, 0, 1]), 1)
    with pytest.raises(DesignError, match="order"):
        R.balanced_truncation(_random_stable(3, 1), 4)
    with pytest.raises(DesignError, match="minimal"):
        # a pole-zero cancellation: numerically 1st order
        R.balanced_truncation(control.tf2ss(control.tf([1, 2], [1, 3, 2])), 2)


def test_split_slow_modes_is_additive():
    A, B, C, D, xs, us, ys = _linear_737()
    b, c = B[:, [us.index("DaCmd")]], C[[ys.index("Phi")]]
    (af, bf, cf), (as_, bs, cs) = R.split_slow_modes(A, b, c, 1e-4)
    assert af.shape[0] + as_.shape[0] == 12 and as_.shape[0] >= 3
    assert np.all(np.abs(np.linalg.eigvals(as_)) < 1e-4)
    assert np.max(np.linalg.eigvals(af).real) < 0
    w = np.logspace(-2, 2, 50)
    total = _freq(A, b[:, 0], c[0], w)
    parts = _freq(af, bf[:, 0], cf[0], w) + _freq(as_, bs[:, 0], cs[0], w)
    np.testing.assert_allclose(parts, total, rtol=1e-8)


def test_data_file_matches_a_fresh_jsbsim_linearisation():
    jsbsim = pytest.importorskip("jsbsim", reason="jsbsim (pip package) is not installed")
    spec = importlib.util.spec_from_file_location(
        "linearize_jsbsim", ROOT / "scripts" / "linearize_jsbsim.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    data = json.loads(resources.files("delaycomp").joinpath("data", R.DATA_FILE).read_text())
    if data["jsbsim_version"] != jsbsim.__version__:
        pytest.skip(f"data file made with JSBSim {data['jsbsim_version']}, "
                    f"installed {jsbsim.__version__}")
    fdm = mod.trim_737()
    lin = jsbsim.FGLinearization(fdm)
    A, B, *_ = _linear_737()
    np.testing.assert_allclose(np.asarray(lin.system_matrix), A, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.asarray(lin.input_matrix), B, rtol=1e-9, atol=1e-12)
    trim = data["linear_models"]["737"]["trim"]
    assert trim["initial_condition"] == "cruise_init" and trim["dt_s"] == pytest.approx(1 / 120)
    assert fdm["fcs/throttle-cmd-norm"] == pytest.approx(trim["properties"]["fcs/throttle-cmd-norm"])


def test_model_ii_reproduces_the_reference_coefficients_of_notes():
    # ../shared/report/NOTES.md: with the observable form of Eq. (4.32) and t_d = 0.186 s,
    # c = (0.98276, 0.17803, 0.011331, 0.0083670, 0.027203). Computed here from Phi and Psi B
    # (Van Loan block exponential) to check the entry's coefficients, not the predictor.
    from scipy.linalg import expm

    m = R.get("model-ii")
    a3, a2, a1, a0 = m.den[1:]
    b2, b1, b0 = m.num
    A = np.array([[-a3, 1, 0, 0], [-a2, 0, 1, 0], [-a1, 0, 0, 1], [-a0, 0, 0, 0]])
    M = np.zeros((5, 5))
    M[:4, :4], M[:4, 4] = A, [0, b2, b1, b0]
    E = expm(M * 0.186)
    p, psib = E[0, :4], E[0, 4]
    c = (p[0] + a3 * p[1] + a2 * p[2], p[1] + a3 * p[2], p[2], psib - p[2] * b2, p[3] * b0)
    np.testing.assert_allclose(c, (0.98276, 0.17803, 0.011331, 0.0083670, 0.027203), rtol=5e-5)


def test_closed_loop_bandwidth_sign_convention():
    g = R.get("737-pitch").tf()  # negative gain: -G is closed with negative feedback
    assert R.bandwidth(g, kind="closed-loop") == pytest.approx(
        R.bandwidth(-g, kind="closed-loop"), rel=1e-12)
    ref = float(control.bandwidth(control.feedback(-g, 1)))
    assert R.bandwidth(g, kind="closed-loop") == pytest.approx(ref, rel=1e-8)


def test_doctests():
    result = doctest.testmod(R, raise_on_error=False)
    assert result.attempted > 0 and result.failed == 0
