"""Added delay in the loop of Fig. 2.3 (issue 14 item 20): the gain margin beside the
phase margin (python-control's stability_margins) against independent computations,
and the generators of Figs. 2.4-2.6.

Independent references: (1) the exact open loop written out here from the
polynomials of Eqs. (2.10)-(2.11) and e^{-jw tau}, its -180 deg crossing found
by brentq on the unwrapped phase; (2) the closed loop with the loop gain scaled
by the gain margin +-2 %, whose stability (poles of a high-order Pade model)
must flip there. Planted fault (checked once): halving gain_margin_db in
delay_margins fails both."""

import argparse
import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from delaycomp.delayeffect import delay_comparison, delay_margins, step_metrics
from delaycomp.loop import Loop, aircraft_model, pilot_model

WN = {"I": 1.8788, "II": 1.95}


def _exact_open_loop(system, delay_s):
    """L(jw) from the polynomials of Eqs. (2.10)-(2.11) as printed (s^2/3.46 + 0.48 s/1.86 + 1), exact delays."""
    zeta = 0.8929 / (2 * 1.8788)
    wn = WN[system]
    num = np.polymul([18.0, 18.0], 5.57 * np.array([1 / 3.46, 0.48 / 1.86, 1.0]))
    den = np.polymul(np.polymul([1.0, 3.0], [1.0, 9.0]), np.polymul([0.16, 1.0, 0.0], [1.0, 2 * zeta * wn, wn**2]))
    tau = 0.3 + delay_s

    def L(w):
        s = 1j * np.asarray(w, dtype=float)
        return np.polyval(num, s) / np.polyval(den, s) * np.exp(-s * tau)

    return L


@pytest.mark.parametrize("system,delay_s", [("I", 0.0), ("I", 0.2), ("I", 0.4), ("II", 0.15), ("II", 0.3)])
def test_margins_match_an_independent_computation(system, delay_s):
    m = delay_margins(delay_s, system)
    L = _exact_open_loop(system, delay_s)
    # the model written here is the package's
    w = np.logspace(-1, 1, 7)
    ref = Loop(pilot_model() * aircraft_model(WN[system]), delay_s=delay_s).open_loop(w)
    np.testing.assert_allclose(L(w), ref, rtol=1e-12)
    grid = np.logspace(-1, 1.3, 20000)
    ph = np.unwrap(np.angle(L(grid)))
    # phase -180 deg (unwrapped from low frequency, where the integrator gives -90)
    i = int(np.flatnonzero(ph < -np.pi)[0])
    wp = brentq(lambda x: np.interp(x, grid, ph) + np.pi, grid[i - 1], grid[i])
    wp = brentq(lambda x: np.angle(L(x) * np.exp(1j * np.pi)), wp * 0.999, wp * 1.001)
    gm_db = -20 * math.log10(abs(L(wp)))
    wc = brentq(lambda x: abs(L(x)) - 1.0, 0.5, wp)
    pm = 180 + math.degrees(np.interp(wc, grid, ph))
    assert m.phase_crossover_rad_s == pytest.approx(wp, rel=1e-6)
    assert m.gain_margin_db == pytest.approx(gm_db, abs=1e-5)
    assert m.crossover_rad_s == pytest.approx(wc, rel=1e-6)
    assert m.phase_margin_deg == pytest.approx(pm, abs=1e-3)
    # the gain margin is where the closed loop goes unstable
    k = 10 ** (m.gain_margin_db / 20)
    P = pilot_model() * aircraft_model(WN[system])
    assert Loop(0.98 * k * P, delay_s=delay_s).stable()
    assert not Loop(1.02 * k * P, delay_s=delay_s).stable()


def test_the_printed_loop_at_400_ms_is_one_db_from_instability():
    m = delay_margins(0.4)
    # PM 26 deg looks comfortable; GM 1.03 dB is not (the report calls this loop unstable)
    assert m.phase_margin_deg == pytest.approx(26.02, abs=0.01)
    assert m.gain_margin_db == pytest.approx(1.025, abs=0.001)
    assert m.stable


def test_step_metrics_of_a_second_order_response():
    zeta, wn = 0.3, 2.0
    t = np.linspace(0, 30, 30001)
    wd = wn * math.sqrt(1 - zeta**2)
    y = 1 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * t))
    s = step_metrics(t, y)
    assert s.overshoot_pct == pytest.approx(100 * math.exp(-zeta * math.pi / math.sqrt(1 - zeta**2)), abs=1e-3)
    assert s.peak_time_s == pytest.approx(math.pi / wd, abs=2e-3)
    assert 0 < s.rise_time_s < s.peak_time_s
    # the 5 % envelope exp(-zeta wn t)/sqrt(1 - zeta^2) bounds the settling time
    assert 3.0 < s.settling_time_s < math.log(1 / (0.05 * math.sqrt(1 - zeta**2))) / (zeta * wn)
    assert step_metrics(t[:500], y[:500]).settling_time_s == math.inf


def test_fig_2_4_2_5_and_2_6_generators():
    c = delay_comparison()
    assert [x.label for x in c.curves] == ["0 ms", "200 ms", "400 ms"]
    assert c.figure == "Figs. 2.4-2.5" and all(x.stable for x in c.curves)
    assert any("GM 1.03 dB" in n for n in c.notes)
    # more delay: the same gain crossover, less phase margin, more overshoot
    pms = [x.analysis.phase_margin_deg for x in c.curves]
    assert pms[0] > pms[1] > pms[2] > 0
    over = [step_metrics(x.t_s, x.y).overshoot_pct for x in c.curves]
    assert over[0] < over[1] < over[2]
    fig = c.plot()
    assert len(fig.axes) == 3


def _cli(argv, capsys):
    from delaycomp.cli import loop as cli_loop
    from delaycomp.cli._common import run_handler

    parser = argparse.ArgumentParser(prog="delaycomp")
    sub = parser.add_subparsers(dest="command")
    cli_loop.register(sub)
    rc = run_handler(parser, parser.parse_args(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


def test_cli_reports_gain_margins_and_writes_the_figures(tmp_path, capsys):
    rc, out, _ = _cli(["loop", "--json"], capsys)
    assert rc == 0
    doc = json.loads(out)
    gm = {m["delay_s"]: m["gain_margin_db"] for m in doc["margins_by_delay"]}
    assert gm[0.4] == pytest.approx(1.025, abs=0.001) and gm[0.0] == pytest.approx(doc["gain_margin_db"], abs=1e-4)
    from delaycomp.cli.loop import _margin_lines

    text = "\n".join(_margin_lines([delay_margins(0.4)]))
    assert "GM (dB)" in text and "1.03" in text and "26.02" in text
    rc, out, _ = _cli(["loop", "compare", "--compensator", "systems", "--delay", "0,0.3", "-o", str(tmp_path), "--json"],
                      capsys)
    assert rc == 0
    doc = json.loads(out)
    assert (tmp_path / "systems-0-300ms.png").exists() and (tmp_path / "systems-0-300ms.svg").exists()
    assert doc["comparisons"][0]["figure"] == "Fig. 2.6"
    assert [c["label"] for c in doc["comparisons"][0]["curves"]][-1] == "System II, 300 ms"
    assert any(n.startswith("System II, 300 ms: w_c") and "GM 1.49 dB" in n for n in doc["comparisons"][0]["notes"])
    rc, _, err = _cli(["loop", "compare", "--compensator", "delay", "--delay", "-0.1", "-o", str(tmp_path)], capsys)
    assert rc == 2 and ">= 0" in err
