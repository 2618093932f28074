"""Piloted runs on JSBSim (delaycomp.sim.aircraft): reproducibility to the bit, y' and y''
against numerical derivatives, the effect of visual delay, trim errors. Runs are a few
simulated seconds to keep the file fast."""

import os

import numpy as np
import pytest

jsbsim = pytest.importorskip("jsbsim", reason="JSBSim (pip package 'jsbsim') is not installed")

from delaycomp.errors import DesignError  # noqa: E402
from delaycomp.readers import read_run  # noqa: E402
from delaycomp.runs import write_run  # noqa: E402
from delaycomp.sim.aircraft import JSBSimAircraft, _sanitized_root  # noqa: E402
from delaycomp.sim.experiment import SimSetup, loop_metrics, prepare, simulate  # noqa: E402
from delaycomp.sim.tasks import make_task  # noqa: E402


@pytest.fixture(scope="module")
def prep():
    return prepare(SimSetup(aircraft="737"))


def test_same_seed_same_recording_to_the_bit(prep, tmp_path):
    # Turbulence (JSBSim's generator) and remnant (numpy) both seeded.
    task = make_task("offset-approach", duration_s=4.0, seed=3)
    a = simulate(prep, task, seed=3, delay_frames=6, compensator="mcfarland")
    b = simulate(prep, task, seed=3, delay_frames=6, compensator="mcfarland")
    for k in ("y", "dy", "ddy", "u", "u_applied", "y_visual"):
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    write_run(a.to_run(), tmp_path / "a.csv")
    write_run(b.to_run(), tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    c = simulate(prep, make_task("offset-approach", duration_s=4.0, seed=4), seed=4, delay_frames=6,
                 compensator="mcfarland")
    assert not np.array_equal(a.y, c.y)
    run = read_run(tmp_path / "a.csv", format="delaycomp-csv")
    assert np.array_equal(run.y, a.y) and np.array_equal(run.ddy, a.ddy) and np.array_equal(run.u, a.u_applied)
    for key in ("aircraft", "task", "seed", "delay_frames", "pilot", "reference_model_num"):
        assert key in run.meta
    assert run.meta["aircraft"] == "737" and run.meta["seed"] == 3 and run.meta["delay_frames"] == 6


@pytest.mark.parametrize("task_name", ["roll-tracking", "pitch-tracking"])
def test_rates_match_numerical_derivatives(prep, task_name):
    # y' (Eq. (F.1), moved back half a JSBSim step) vs the central difference of y:
    # 0.2 % RMS, 0.5 % max of max|y'|. y'' (Eq. (F.4)) vs the central difference of y':
    # 3 % RMS and 4 % max (y'' steps with the control at every frame, which the central
    # difference smears; JSBSim's turbulence would add content above 30 Hz, so no turbulence).
    r = simulate(prep, make_task(task_name, duration_s=12.0), seed=2)
    T = r.frame_s
    for a, b, rms_tol, max_tol in ((r.y, r.dy, 2e-3, 5e-3), (r.dy, r.ddy, 3e-2, 4e-2)):
        num = (a[2:] - a[:-2]) / (2 * T)
        err = num - b[1:-1]
        assert np.sqrt(np.mean(err**2)) < rms_tol * np.sqrt(np.mean(b**2))
        assert np.max(np.abs(err)) < max_tol * np.max(np.abs(b))


def test_uncompensated_delay_raises_rmse_monotonically(prep):
    p0 = prepare(SimSetup(aircraft="737", remnant_ratio=0.0))
    task = make_task("roll-tracking", duration_s=20.0)
    rmse = [loop_metrics(simulate(p0, task, seed=1, delay_frames=n)).rmse_deg for n in (0, 6, 12, 18)]
    assert all(a < b for a, b in zip(rmse, rmse[1:])), rmse


@pytest.mark.parametrize("comp", ["sa", "state-space", "mcfarland-sr"])
def test_compensators_run_in_the_loop(prep, comp):
    r = simulate(prep, make_task("roll-tracking", duration_s=3.0), seed=1, delay_frames=12, compensator=comp)
    assert np.all(np.isfinite(r.y_visual)) and r.meta["compensator"] == comp


def test_trim_failure_and_unknown_model():
    with pytest.raises(DesignError, match="does not trim"):
        JSBSimAircraft("737", altitude_ft=2000.0, speed_kts=170.0, flaps=0.0).start()
    with pytest.raises(DesignError, match="no model"):
        JSBSimAircraft("no-such-plane", altitude_ft=1000.0, speed_kts=100.0).start()
    with pytest.raises(DesignError, match="altitude_ft"):
        JSBSimAircraft("no-such-plane")


def test_sanitized_model_opens_no_sockets():
    root = _sanitized_root("737")
    text = open(os.path.join(root, "aircraft", "737", "737.xml"), encoding="utf-8").read()
    assert 'port="5137"' not in text and 'port="5139"' not in text
    assert "<input>fcs/aileron-cmd-norm</input>" in text  # FCS inputs are kept


def test_linear_model_agrees_with_open_loop_identification():
    # Two independent routes to the 737's roll response: JSBSim's linearization reduced to
    # 4th order, and an open-loop multisine (0.63-4.1 rad/s) on the nonlinear model. The
    # multisine estimate scatters by up to ~10 % and ~15 deg (the unstabilized aircraft
    # drifts during the 25 s run), so this checks units, sign and shape, not digits.
    import control

    from delaycomp.sim.loop import identify_axis

    num, den = JSBSimAircraft("737").start().linear_model("roll")
    idn = identify_axis(JSBSimAircraft("737"), "roll")
    g = np.array([complex(control.evalfr(control.tf(num, den), 1j * w)) for w in idn.w_rad_s])
    ratio = idn.response / g
    assert np.all(np.abs(np.abs(ratio) - 1) < 0.15), np.abs(ratio)
    assert np.all(np.abs(np.degrees(np.angle(ratio))) < 20.0), np.degrees(np.angle(ratio))
    assert np.median(np.abs(np.abs(ratio) - 1)) < 0.08
    assert len(num) == 3 and len(den) == 5  # Eq. (4.31) form: relative degree 2


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_frame_functions_match_observe_act_and_ddy_now_to_the_bit(axis):
    # The loop's specialized per-frame closures against the general methods, on two
    # aircraft flown with the same (saturating at times) commands; y'' also against the
    # reference Eq. (F.4) step in delaycomp.topodetic.
    from delaycomp.topodetic import euler_accelerations_step

    ref = JSBSimAircraft("737", track_lateral=False).start()
    fast = {f: JSBSimAircraft("737", track_lateral=False).start() for f in ("rate", "accel", "none")}
    ff = {"rate": fast["rate"].frame_functions(axis),
          "accel": fast["accel"].frame_functions(axis, accel=True),
          "none": fast["none"].frame_functions(axis, rate=False)}
    rng = np.random.default_rng(5)
    i, j = (0, 2) if axis == "roll" else (2, 0)
    saturated = 0
    for k in range(240):
        u, u_other = rng.normal(0, 0.4), rng.normal(0, 0.05)
        o = ref.observe()
        ddy = ref.ddy_now(axis)
        assert ddy == euler_accelerations_step(*ref._log[-8:])[0 if axis == "roll" else 1]
        assert ff["rate"][0]() == (o[i], o[i + 1], o[j])
        assert ff["accel"][0]() == (o[i], o[i + 1], o[j], ddy)
        assert ff["none"][0]() == (o[i], 0.0, o[j])
        applied = ref.act(u, u_other) if axis == "roll" else ref.act(u_other, u)
        saturated += abs(applied[0 if axis == "roll" else 1] - u) > 1e-6
        for f in ff.values():
            assert f[1](u, u_other) == applied[0 if axis == "roll" else 1]
    assert saturated > 0  # the clip's branch was exercised
    for f, ac in fast.items():
        assert ac._log == ref._log, f
        for a in ("roll", "pitch"):
            for x, y in zip(ac.history()[a], ref.history()[a]):
                assert np.array_equal(x, y)
