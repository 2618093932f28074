"""The change-detecting adaptive predictor (core kind ``change_detecting``,
``delaycomp.change``) and the mid-run events of ``delaycomp.sim.events``."""

import json
import math

import numpy as np
import pytest

from delaycomp import change as C
from delaycomp import predictors as P
from delaycomp.errors import DesignError
from delaycomp.filters import ChangeDetectingPredictor, load_filter

FRAME_S = 1 / 60


def rate_process(n_frames, seed, k_change=None, gain_after=3.0, pole=0.95):
    """A first-order rate ``v(k+1) = pole v(k) + g(k) w(k)`` (w white, unit variance) and
    its integral ``y``; the plant gain g steps from 1 to ``gain_after`` at ``k_change``."""
    rng = np.random.default_rng(seed)
    w = rng.normal(size=n_frames)
    g = np.ones(n_frames)
    if k_change is not None:
        g[k_change:] = gain_after
    v = np.empty(n_frames)
    acc = 0.0
    for k in range(n_frames):
        acc = pole * acc + g[k] * w[k]
        v[k] = acc
    y = np.cumsum(v) * FRAME_S
    return y, v


def numpy_reference(y, v, n, m=3, lam=0.999, delta=1e-3, theta_max=100.0, rho=4.0, h=None,
                    false_alarm_frames=216000.0, block=None, z_max=None, memory=600.0, warmup=120,
                    holdoff=60, reset_delta=None, restart="inflate", inflate=100.0):
    """An independent implementation of the recursion of ``core/src/change.rs`` around
    the RLS with forgetting of ``core/src/adaptive.rs`` (Eqs. (4.20)-(4.21), causal
    pairing, trace cap m/delta, theta bound), in plain numpy."""
    block = n if block is None else block
    if h is None:
        h = C.wald_threshold(false_alarm_frames / block, rho)
    if z_max is None:
        z_max = (h + math.log(rho)) / (1 - 1 / rho)
    reset_delta = delta if reset_delta is None else reset_delta
    p_max = m / delta
    a, b = 0.5 * (1 - 1 / rho), 0.5 * math.log(rho)
    theta = np.zeros(m)
    Pm = np.eye(m) / delta
    S = s2 = wsum = bsum = 0.0
    warm = hold = bn = 0
    N = y.size
    out, stat, alarms = np.empty(N), np.empty(N), []
    for k in range(N):
        if k >= n + m - 1:
            g = np.array([v[k - n - i] for i in range(m)])
            if g @ g > 0:
                e = (y[k] - y[k - n]) - g @ theta
                Pg = Pm @ g
                s = lam + g @ Pg
                theta = np.clip(theta + Pg * e / s, -theta_max, theta_max)
                Pm = (Pm - np.outer(Pg, Pg) / s) / lam
                if np.trace(Pm) > p_max:
                    Pm *= p_max / np.trace(Pm)
                e2 = e * e
                if hold > 0:
                    hold -= 1
                elif warm < warmup:
                    warm += 1
                    wsum += e2
                    s2 = wsum / warm
                else:
                    z = min(e2 / s2, z_max) if s2 > 0 else (z_max if e2 > 0 else 0.0)
                    bsum += z
                    bn += 1
                    alarm = False
                    if bn >= block:
                        S = max(0.0, S + a * (bsum / bn) - b)
                        bsum, bn = 0.0, 0
                        alarm = S > h
                    if alarm:
                        alarms.append(k)
                        S, hold, warm, wsum = 0.0, holdoff, 0, 0.0
                        if restart == "inflate":
                            tr = np.trace(Pm)
                            Pm = Pm * (p_max / tr if tr * inflate > p_max else inflate)
                        else:
                            Pm = np.eye(m) / reset_delta
                    else:
                        s2 += ((z * s2 if s2 > 0 else e2) - s2) / memory
        j = np.array([v[max(k - i, 0)] for i in range(m)])
        out[k] = y[k] + theta @ j
        stat[k] = S
    return out, stat, np.array(alarms, dtype=int)


def test_core_equals_an_independent_numpy_recursion():
    """Output, CUSUM statistic and alarm frames of the Rust kind equal the numpy
    recursion to 1e-9 through a change, an alarm and the covariance restart."""
    y, v = rate_process(3000, seed=11, k_change=1500)
    f = ChangeDetectingPredictor("rls_forgetting", 4, **{"lambda": 0.999})
    yp, hist = f.process(y, v, history=True)
    ref, stat, alarms = numpy_reference(y, v, 4)
    g = ChangeDetectingPredictor("rls_forgetting", 4, restart="covariance", **{"lambda": 0.999})
    ypc = g.process(y, v)
    refc, _, alarmsc = numpy_reference(y, v, 4, restart="covariance")
    assert alarmsc.size >= 1
    np.testing.assert_allclose(ypc, refc, rtol=0, atol=1e-9 * (1 + np.abs(refc).max()))
    assert alarms.size >= 1 and 1500 <= alarms[0] < 1560
    np.testing.assert_array_equal(np.flatnonzero(hist["alarm"]), alarms)
    np.testing.assert_allclose(yp, ref, rtol=0, atol=1e-9 * (1 + np.abs(ref).max()))
    np.testing.assert_allclose(hist["statistic"], stat, rtol=1e-9, atol=1e-9)
    # the batch process (the evaluation path) gives the same output as history=True
    f.reset()
    np.testing.assert_array_equal(f.process(y, v), yp)
    assert f.detection_count == alarms.size


def test_default_threshold_is_wald_for_one_false_alarm_per_hour():
    """h solves Wald's ARL0 = 216000 frames / block_frames samples (one per hour at
    60 Hz), a bound: the Brook-Evans ARL0 of i.i.d. errors is several times longer."""
    assert ChangeDetectingPredictor(delay_frames=3, block_frames=1).threshold == pytest.approx(
        C.wald_threshold(216000.0), rel=1e-9)
    h6 = ChangeDetectingPredictor(delay_frames=6).threshold
    assert h6 == pytest.approx(C.wald_threshold(36000.0), rel=1e-9)
    k0 = 0.5 * (math.log(4) - 0.75)
    assert (math.exp(h6) - h6 - 1) / k0 == pytest.approx(36000.0, rel=1e-9)
    assert C.arl_markov(h6, 4.0, cells=300) > 4 * 36000.0
    # design() in seconds: at 30 Hz, one per hour is 108000 frames
    assert C.design(1 / 30, 6).threshold == pytest.approx(C.wald_threshold(18000.0), rel=1e-9)
    # mean delay (samples) to a change by rho, by Brook-Evans and by Wald
    d4 = C.arl_markov(h6, 4.0, true_ratio=4.0, cells=300)
    assert d4 == pytest.approx(15.3, abs=0.3) and C.wald_arl1(h6, 4.0) < d4
    assert C.arl_markov(h6, 4.0, true_ratio=9.0, cells=300) == pytest.approx(7.0, abs=0.3)


def test_arl_markov_against_monte_carlo_on_iid_errors():
    """The Brook-Evans ARL0 equals a Monte Carlo run of the clipped CUSUM on i.i.d.
    chi2(1) errors to 10 % (here at a threshold with an ARL0 of about 5000 frames);
    Wald's closed form under-estimates it."""
    rho = 4.0
    h = 5.1
    zmax = (h + math.log(rho)) / (1 - 1 / rho)
    a, b = 0.5 * (1 - 1 / rho), 0.5 * math.log(rho)
    rng = np.random.default_rng(3)
    chains, steps = 400, 6000
    S = np.zeros(chains)
    alarms = 0
    for _ in range(steps):
        z = np.minimum(rng.normal(size=chains) ** 2, zmax)
        S = np.maximum(0.0, S + a * z - b)
        hit = S > h
        alarms += int(hit.sum())
        S[hit] = 0.0
    arl = chains * steps / alarms
    assert arl == pytest.approx(C.arl_markov(h, rho), rel=0.1)
    assert C.wald_arl0(h, rho) < arl / 3


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_detects_a_step_of_plant_gain_within_one_and_a_half_seconds(seed):
    """The plant gain triples (error variance x9) at 60 s: detected within 1.5 s at the
    default threshold (Brook-Evans mean: 7 blocks of 6 frames, 0.7 s, once the 6-frame
    error window lies after the change), and no alarm before the change."""
    k0 = 3600
    y, v = rate_process(6000, seed, k_change=k0)
    f = C.design(FRAME_S, 6)
    t = f.alarm_times(y, v, frame_s=FRAME_S)
    r = C.detection_metrics(t, 6000 * FRAME_S, change_s=k0 * FRAME_S, start_s=0.0)
    assert r.false_alarms == 0, t
    assert r.detected and r.detection_delay_s < 1.5, t


def test_no_alarm_on_a_stationary_run_of_ten_minutes():
    """10 minutes of the stationary rate process (at 60 Hz, 3 seeds x 200 s) at the
    default threshold: no alarm."""
    total = 0
    for seed in (4, 5, 6):
        y, v = rate_process(12000, seed)
        f = C.design(FRAME_S, 6)
        f.process(y, v)
        total += f.detection_count
    assert total == 0


def ar2_rate(n_frames, f_hz, seed, zeta=0.1, x0=(0.0, 0.0)):
    """A narrow-band rate: AR(2) with a resonance at ``f_hz`` driven by white noise."""
    rng = np.random.default_rng(seed)
    w = 2 * np.pi * f_hz
    r, th = np.exp(-zeta * w * FRAME_S), w * FRAME_S * np.sqrt(1 - zeta**2)
    a1, a2 = 2 * r * np.cos(th), -r * r
    v = np.empty(n_frames)
    p1, p2 = x0
    for k in range(n_frames):
        x = a1 * p1 + a2 * p2 + rng.normal()
        v[k] = x
        p2, p1 = p1, x
    return v


def test_inflation_after_an_alarm_reconverges_faster():
    """The rate's resonance moves from 0.3 to 1 Hz at 60 s (the optimal coefficients
    change): with the alarm's covariance inflation the error index over the 10 s after
    the change is lower than with the same RLS (lambda 0.999) and detector without it."""
    n, k0 = 6, 3600
    v1 = ar2_rate(k0, 0.3, 0)
    v2 = ar2_rate(3600, 1.0, 100, x0=(v1[-1], v1[-2]))
    v = np.concatenate([v1, v2 * np.std(v1) / np.std(v2)])
    y = np.cumsum(v) * FRAME_S
    det = C.design(FRAME_S, n, **{"lambda": 0.999})
    plain = C.design(FRAME_S, n, restart="none", **{"lambda": 0.999})
    e_det = C.error_after(y, det.process(y, v), n, k0, k0 + 600)
    e_plain = C.error_after(y, plain.process(y, v), n, k0, k0 + 600)
    assert det.detection_count >= 1 and plain.detection_count >= 1
    assert e_det < 0.92 * e_plain, (e_det, e_plain)


def test_causal():
    """y_p[:k+1] and the detector's history up to k do not depend on samples after k."""
    y, v = rate_process(2400, 9, k_change=1200)
    k = 1700
    y2, v2 = y.copy(), v.copy()
    y2[k + 1:] += 5.0
    v2[k + 1:] *= -4.0
    a, ha = ChangeDetectingPredictor(delay_frames=5).process(y, v, history=True)
    b, hb = ChangeDetectingPredictor(delay_frames=5).process(y2, v2, history=True)
    np.testing.assert_array_equal(a[: k + 1], b[: k + 1])
    np.testing.assert_array_equal(ha["statistic"][: k + 1], hb["statistic"][: k + 1])
    assert not np.array_equal(a, b)


def test_nonfinite_input_gives_finite_output_and_json_round_trip():
    y, v = rate_process(2000, 10, k_change=1000)
    y[500] = np.nan
    v[700] = np.inf
    f = ChangeDetectingPredictor(delay_frames=4, restart="batch")
    out = f.process(y, v)
    assert np.all(np.isfinite(out))
    assert f.nonfinite_count == 2
    g = load_filter(f.to_json())
    assert isinstance(g, ChangeDetectingPredictor)
    np.testing.assert_array_equal(g.process(y, v), ChangeDetectingPredictor(delay_frames=4, restart="batch").process(y, v))
    d = json.loads(f.to_json())
    assert d["kind"] == "change_detecting" and d["inner"]["kind"] == "adaptive"


@pytest.mark.parametrize("kw,key", [
    ({"variance_ratio": 1.0}, "variance_ratio"),
    ({"threshold": -1.0}, "threshold"),
    ({"restart": "sometimes"}, "restart"),
    ({"warmup_frames": 0}, "warmup_frames"),
    ({"memory_frames": 0.5}, "memory_frames"),
    ({"block_frames": 0}, "block_frames"),
    ({"false_alarm_frames": 1.0}, "false_alarm_frames"),
    ({"lambda": 1.5}, "options.lambda"),
])
def test_bad_parameters_name_the_key(kw, key):
    with pytest.raises(DesignError, match=f"'{key}'"):
        ChangeDetectingPredictor(delay_frames=3, **kw)


def test_registered_as_rls_cusum_and_evaluated():
    from delaycomp.evaluate import predict
    from delaycomp.runs import Run

    y, v = rate_process(2400, 12)
    run = Run(np.arange(y.size) * FRAME_S, y, v, frame_s=FRAME_S, name="synthetic")
    f = P.make("rls-cusum", FRAME_S, 6, run)
    assert isinstance(f, ChangeDetectingPredictor)
    assert f.inner_design["options"]["lambda"] == C.DEFAULT_LAMBDA
    yp = predict(run, "rls-cusum", 6)
    e0 = C.error_after(y, y, 6, 300)
    assert C.error_after(y, yp, 6, 300) < 0.5 * e0
    assert P.make("rls-cusum", FRAME_S, 6, run, {"change": {"variance_ratio": 9.0}}).threshold != f.threshold


def test_detection_metrics_counts():
    r = C.detection_metrics([3.0, 30.2, 31.0, 50.0], 60.0, change_s=30.0, start_s=2.0)
    assert r.false_alarms == 1 and r.detection_delay_s == pytest.approx(0.2)
    assert r.observed_min == pytest.approx(28 / 60) and r.false_alarms_per_min == pytest.approx(60 / 28)
    r = C.detection_metrics([3.0], 62.0, start_s=2.0)
    assert not r.detected and math.isnan(r.detection_delay_s) and r.false_alarms_per_min == pytest.approx(1.0)
    r = C.detection_metrics([45.0], 60.0, change_s=30.0, max_delay_s=10.0)
    assert not r.detected


# -- mid-run events of the simulation -------------------------------------------


def test_parse_event_and_errors():
    from delaycomp.sim.events import Event, parse_event

    assert parse_event("control-gain@25=2") == Event("control-gain", 25.0, 2.0)
    assert parse_event("turbulence@20=30").kind == "turbulence"
    for bad in ("gain@2=1", "control-gain@x=1", "control-gain=2", "control-gain@2=0", "flaps@3=2"):
        with pytest.raises(DesignError):
            parse_event(bad)


def test_control_gain_event_on_the_linear_aircraft():
    """The run is identical to the unchanged one up to the change frame and differs
    after it; the metadata carries the change time."""
    from delaycomp.sim.experiment import SimSetup, prepare, simulate
    from delaycomp.sim.tasks import make_task

    prepared = prepare(SimSetup(aircraft="eq-2.11"))
    base = simulate(prepared, make_task("roll-tracking", duration_s=12.0, seed=1), seed=1)
    ch = simulate(prepared, make_task("roll-tracking", duration_s=12.0, seed=1, events=["control-gain@6=2.5"]), seed=1)
    k0 = int(round(6.0 / FRAME_S))
    np.testing.assert_array_equal(ch.y[: k0 + 1], base.y[: k0 + 1])
    assert not np.allclose(ch.y[k0 + 30:], base.y[k0 + 30:])
    assert ch.meta["change_time_s"] == 6.0 and ch.meta["events"][0]["kind"] == "control-gain"
    # u stays the pilot's stick: the aircraft receives 2.5 u after the change
    np.testing.assert_allclose(ch.u_applied, ch.u, atol=1e-12)
    with pytest.raises(DesignError, match="JSBSim"):
        simulate(prepared, make_task("roll-tracking", duration_s=2.0, events=["flaps@1=1"]), seed=1)


@pytest.mark.parametrize("argv,msg", [
    (["--change", "warp@3=1"], "--change"),
    (["--change", "control-gain@30=2"], "after the end"),
    (["--aircraft", "eq-2.11", "--change", "flaps@3=1"], "only control-gain"),
])
def test_simulate_change_bad_input_exits_2(argv, msg, tmp_path, capsys):
    from delaycomp.cli import main

    rc = main(["simulate", "--task", "roll-tracking", "--duration-s", "10", "-o", str(tmp_path), *argv])
    err = capsys.readouterr().err
    assert rc == 2 and msg in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_simulate_change_records_the_change_time(tmp_path, capsys):
    from delaycomp.cli import main
    from delaycomp.readers import read_run

    rc = main(["simulate", "--aircraft", "eq-2.11", "--pilot", "report", "--task", "roll-tracking", "--duration",
               "8", "--change", "control-gain@4=2", "--jobs", "1", "-o", str(tmp_path), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    run = read_run(out["runs"][0]["file"], format="delaycomp-csv")
    assert run.meta["change_time_s"] == 4.0 and run.meta["events"] == [{"kind": "control-gain", "time_s": 4.0, "value": 2.0}]
