"""Tests of delaycomp.runs: validation, resampling, gap/NaN reports, delaycomp-csv round trip."""

import math
import warnings

import numpy as np
import pytest

from delaycomp.errors import DataError
from delaycomp.readers import read_run
from delaycomp.runs import Run, write_run


def _run(n=200, frame=0.02, **kw):
    t = np.arange(n) * frame
    y = np.sin(2 * np.pi * 0.5 * t)
    dy = np.pi * np.cos(2 * np.pi * 0.5 * t)
    return Run(t, y, dy, **kw)


def test_frame_inferred_and_views():
    r = _run(meta={"source": "/x/some_file.csv", "aircraft": "737"})
    assert r.frame_s == pytest.approx(0.02)
    assert r.name == "some_file"
    assert r.n == len(r) == 200
    assert r.duration_s == pytest.approx(199 * 0.02)
    assert r.ddy is None and r.u is None
    assert set(r.signals()) == {"y", "dy"}
    assert not r.t.flags.writeable
    df = r.to_pandas()
    assert list(df.columns) == ["time", "y", "dy"]
    s = r.slice(1.0, 2.0)
    assert s.t[0] == pytest.approx(1.0) and s.t[-1] < 2.0 and s.n == 50


def test_non_monotonic_time_names_row_and_source():
    t = np.arange(10) * 0.1
    t[6] = t[5]
    with pytest.raises(DataError, match=r"run\.csv: row 6: time is not increasing"):
        Run(t, np.zeros(10), np.zeros(10), meta={"source": "run.csv"})


def test_nonfinite_time_and_lengths():
    t = np.arange(10) * 0.1
    t[3] = np.nan
    with pytest.raises(DataError, match="row 3: time is not finite"):
        Run(t, np.zeros(10), np.zeros(10))
    with pytest.raises(DataError, match="'dy' has 9 samples"):
        Run(np.arange(10.0), np.zeros(10), np.zeros(9))
    with pytest.raises(DataError, match="at least 2 samples"):
        Run([0.0], [1.0], [0.0])


def test_jitter_within_tolerance_keeps_samples():
    rng = np.random.default_rng(0)
    t = np.arange(100) * 0.01 + rng.uniform(-1e-4, 1e-4, 100)  # 1 % jitter
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = Run(t, np.zeros(100), np.zeros(100))
    assert r.n == 100 and r.check().max_jitter < 0.05


def test_nonuniform_resampled_with_warning_that_says_how_much():
    t = np.concatenate([np.arange(50) * 0.01, 0.49 + 0.05 + np.arange(50) * 0.01])  # a 50 ms gap
    y = 2.0 * t + 1.0  # linear: interpolation is exact
    with pytest.warns(UserWarning, match=r"deviate from the 10 ms frame by up to 400 %.*gap.*50 ms at t = 0\.49 s.*resampled 100 samples to 104"):
        r = Run(t, y, np.full(100, 2.0), meta={"source": "g.csv"})
    assert np.allclose(np.diff(r.t), 0.01)
    np.testing.assert_allclose(r.y, 2.0 * r.t + 1.0, atol=1e-12)
    c = r.check()
    assert c.gaps == ((pytest.approx(0.49), pytest.approx(0.05)),)
    assert c.resampled["from_samples"] == 100 and c.resampled["to_samples"] == 104
    assert not c.ok
    assert "gap of 50 ms at t = 0.49 s" in str(c)


def test_nan_reported_with_time():
    y = np.zeros(50)
    y[[7, 9]] = np.nan
    with pytest.warns(UserWarning, match=r"2 non-finite y sample\(s\), the first at t = 0\.07 s"):
        r = Run(np.arange(50) * 0.01, y, np.zeros(50))
    assert r.check().nan_times["y"] == (pytest.approx(0.07), pytest.approx(0.09))
    assert r.check().nan_times["dy"] == ()


def test_write_read_round_trip_bit_exact(tmp_path):
    rng = np.random.default_rng(1)
    n = 300
    t = np.arange(n) / 60.0
    r = Run(t, rng.normal(size=n), rng.normal(size=n), rng.normal(size=n), rng.normal(size=n),
            frame_s=1 / 60, name="sim-1",
            meta={"aircraft": "737", "task": "roll-tracking", "seed": 1, "delay": {"frames": 6},
                  "pilot": {"gain": 1.5, "tau_s": 0.3}})
    p = tmp_path / "run.csv"
    write_run(r, p)
    text = p.read_text().splitlines()
    assert text[0] == "# delaycomp-csv: 1"
    assert "time,y,dy,ddy,u" in text
    assert '# aircraft: "737"' in text
    r2 = read_run(p, format="delaycomp-csv")
    for k in ("t", "y", "dy", "ddy", "u"):
        assert np.array_equal(getattr(r, k), getattr(r2, k)), k
    assert r2.frame_s == r.frame_s
    assert r2.name == "sim-1"
    assert r2.meta["pilot"] == {"gain": 1.5, "tau_s": 0.3}
    assert r2.meta["seed"] == 1 and r2.meta["format"] == "delaycomp-csv"
    # auto-detection
    assert read_run(p, format="auto").n == n


def test_write_without_optional_signals(tmp_path):
    r = _run(50)
    p = tmp_path / "a.csv"
    write_run(r, p)
    assert "time,y,dy" in p.read_text().splitlines()
    r2 = read_run(p, format="delaycomp-csv")
    assert r2.ddy is None and r2.u is None and np.array_equal(r2.y, r.y)


def test_bad_metadata_rejected(tmp_path):
    p = tmp_path / "b.csv"
    p.write_text("# delaycomp-csv: 1\n# seed: {not json\ntime,y,dy\n0,0,0\n1,1,1\n")
    with pytest.raises(DataError, match=r"b\.csv: line 2: metadata 'seed' is not JSON"):
        read_run(p, format="delaycomp-csv")
    q = tmp_path / "c.csv"
    q.write_text("time,y,dy\n0,0,0\n1,1,1\n")
    with pytest.raises(DataError, match=r"c\.csv: line 1: not a delaycomp-csv file"):
        read_run(q, format="delaycomp-csv")
    assert math.isfinite(read_run(q, format="csv").frame_s)
