"""Tasks of delaycomp.sim.tasks: the sum-of-sines forcing function and the manoeuvres."""

import math

import numpy as np
import pytest

from delaycomp.errors import DesignError
from delaycomp.sim.tasks import FORCING_K, FORCING_PERIOD_S, TASKS, make_task, standard_forcing


def test_forcing_is_periodic_non_harmonic_with_whole_cycles():
    f = standard_forcing(3.0)
    t = np.linspace(0, 40, 2401)
    np.testing.assert_allclose(f(t + FORCING_PERIOD_S), f(t), atol=1e-12)
    # No component is a harmonic of another (primes).
    for a in FORCING_K:
        for b in FORCING_K:
            if a < b:
                assert b % a != 0
    # Each component in its own DFT bin of one period at 60 Hz (no leakage).
    x = f(np.arange(2400) / 60)
    X = np.abs(np.fft.rfft(x)) / 1200
    np.testing.assert_allclose(X[list(FORCING_K)], f.amplitude, rtol=1e-9)
    other = np.delete(X, list(FORCING_K))
    assert other.max() < 1e-12


def test_forcing_rms_and_amplitude_shape():
    f = standard_forcing(3.0)
    x = f(np.arange(2400) / 60)
    assert np.sqrt(np.mean(x**2)) == pytest.approx(math.radians(3.0), rel=1e-9)
    assert f.rms == pytest.approx(math.radians(3.0), rel=1e-12)
    w = f.w_rad_s
    ratio = np.asarray(f.amplitude) / f.amplitude[0]
    np.testing.assert_allclose(ratio, (1 + (w[0] / 1.5) ** 2) / (1 + (w / 1.5) ** 2), rtol=1e-12)


def test_tracking_task_fades_in_and_measures_one_period():
    task = make_task("roll-tracking")
    assert task.duration_s == pytest.approx(45.0) and task.lead_in_s == pytest.approx(5.0)
    c = task.commands(np.array([0.0, 2.5, 5.0, 45.0]))
    assert c[0] == 0.0
    f = task.forcing
    assert c[2] == pytest.approx(f(np.array([0.0]))[0])
    assert c[3] == pytest.approx(f(np.array([40.0]))[0])


def test_bank_to_bank_and_offset_approach():
    b = make_task("bank-to-bank")
    c = b.commands(np.array([1.0, 3.0, 11.0, 14.0, 22.0]))
    np.testing.assert_allclose(np.degrees(c), [0, 10, 5, -15, 15])  # rolled in at 10 deg/s
    o1 = make_task("offset-approach", seed=1)
    o1b = make_task("offset-approach", seed=1)
    o2 = make_task("offset-approach", seed=2)
    assert o1.offset == o1b.offset and o1.offset != o2.offset
    assert 500 <= abs(o1.offset.offset_ft) <= 1000
    assert o1.turbulence is not None and o1.turbulence.windspeed_at_20ft_fps == 15.0
    assert make_task("disturbance").turbulence.windspeed_at_20ft_fps == 30.0
    assert make_task("pitch-tracking").axis == "pitch"


def test_unknown_task():
    with pytest.raises(DesignError, match="task must be one of"):
        make_task("loop-the-loop")
    assert set(TASKS) >= {"roll-tracking", "pitch-tracking", "bank-to-bank", "offset-approach", "disturbance"}
