"""The CLI forms of issue 2, run as a user would (a subprocess), and their JSON
loaded as filters."""

import json
import subprocess
import sys

import numpy as np
import pytest

import delaycomp as dc


def run(*args):
    p = subprocess.run([sys.executable, "-m", "delaycomp.cli", *args], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


def test_mcfarland_json_reproduces_report_and_loads():
    rc, out, err = run("design", "mcfarland", "--delay", "0.2", "--frame", "0.016", "--w0", "18.8496", "--json")
    assert rc == 0, err
    d = json.loads(out)
    # 18.8496 is 6*pi rounded: b2 = 2.721849, 5.1e-5 from the printed 2.7219.
    np.testing.assert_allclose(d["b"], [2.9979, -5.5197, 2.7219], atol=1e-4)
    rc, out6, _ = run("design", "mcfarland", "--delay", "0.2", "--frame", "0.016", "--w0", "6*pi", "--json")
    assert [round(b, 4) for b in json.loads(out6)["b"]] == [2.9979, -5.5197, 2.7219]
    f = dc.load_filter(out)
    assert isinstance(f, dc.McFarland)
    rc, out, _ = run("design", "mcfarland", "--delay", "0.192", "--frame", "0.016", "--json")
    assert [round(b, 4) for b in json.loads(out)["b"]] == [2.8613, -5.2342, 2.5650]


def test_leadlag_json_keys_and_load():
    rc, out, err = run("design", "leadlag", "--method", "crane-modified", "--delay", "0.4", "--wc", "2", "--eta", "0.5", "--json")
    assert rc == 0, err
    d = json.loads(out)
    for key in ("tau_n", "tau_d", "w_m", "phi_m_deg"):
        assert key in d
    assert d["tau_d"] == pytest.approx(0.1410, abs=1e-4)
    assert isinstance(dc.load_filter(out), dc.Filter)
    rc, out, _ = run("design", "leadlag", "--method", "ricard", "--delay", "0.2", "--tau-d", "0.1859", "--json")
    assert rc == 0 and json.loads(out)["phi_m_deg"] == pytest.approx(2.09, abs=0.01)
    rc, out, _ = run("design", "leadlag", "--method", "crossover", "--delay", "0.2", "--wc", "2", "--json")
    assert rc == 0 and json.loads(out)["w_m"] == pytest.approx(2.0)


def test_async_json():
    rc, out, err = run("delay", "async", "--host-period", "0.040", "--visual-period", "0.030", "--json")
    assert rc == 0, err
    d = json.loads(out)
    np.testing.assert_allclose(d["delays"], [0.03, 0.02, 0.01, 0.0], atol=1e-15)
    assert d["mean"] == pytest.approx(0.015)


def test_budget_json():
    rc, out, err = run("delay", "budget", "--host-frame", "0.016", "--json")
    assert rc == 0, err
    assert json.loads(out)["mean_s"] == pytest.approx(5.5 * 0.016)


@pytest.mark.parametrize(
    "args, needle",
    [
        (["design", "mcfarland", "--delay-s", "-0.2", "--frame-s", "0.016"], "--delay-s"),
        (["design", "mcfarland", "--delay-s", "0.2", "--frame-s", "0.016", "--w0-rad-s", "300"], "w0"),
        (["design", "leadlag", "--method", "crane", "--delay-s", "0.4", "--wc-rad-s", "2"], "no phase-lead solution"),
        (["design", "leadlag", "--method", "crane-modified", "--delay-s", "0.4", "--wc-rad-s", "2", "--eta", "1.5"], "eta"),
        (["design", "leadlag", "--method", "ricard", "--delay-s", "0.4"], "--tau-d-s"),
        (["delay", "async", "--host-period-s", "0", "--visual-period-s", "0.03"], "--host-period-s"),
        (["design", "nonsense"], "invalid choice"),
    ],
)
def test_user_errors_exit_2_with_one_line_and_no_traceback(args, needle):
    rc, out, err = run(*args)
    assert rc == 2
    assert needle in err
    assert len(err.strip().splitlines()) == 1
    assert "Traceback" not in err


def test_state_space_3rd_order_json_has_eq_4_43_c_and_loads(tmp_path):
    # A 3rd-order model with a0 != 0: Eq. (4.43)'s c2 multiplies the integral of y,
    # so the runtime weights go under `weights` and `c` stays the report's c0..c4.
    model = tmp_path / "b3.json"
    model.write_text(json.dumps({"num": [-0.66049701, 65.40193318, 66.20858338], "den": [1.0, 12.72567732, 62.1314, 66.20858338]}))
    rc, out, err = run("design", "state-space", "--reference-model", str(model), "--delay", "0.192", "--json")
    assert rc == 0, err
    d = json.loads(out)
    assert d["order"] == 3 and len(d["c"]) == 5 and d["c"][2] != 0
    assert d["weights"][2] == 0 and d["weights"][4] == pytest.approx(d["c"][4])
    from delaycomp.statespace import run_coefficients

    t = np.arange(300) * 0.016
    sig = (np.sin(t), np.cos(t), -np.sin(t), np.sin(2 * t))
    np.testing.assert_allclose(dc.load_filter(out).process(*sig), run_coefficients(d, *sig), atol=1e-12)
    rc, out, _ = run("design", "state-space", "--reference-model", "model-ii", "--delay", "0.186", "--json")
    np.testing.assert_allclose(json.loads(out)["c"], [0.98276, 0.17803, 0.011331, 0.0083670, 0.027203], rtol=5e-5)
