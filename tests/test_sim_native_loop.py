"""The piloted loop's native per-frame path (``sim/native_loop.py``, ``core/src/piloted_loop.rs``):
the same run as the Python loop of ``fly()``, frame for frame and bit for bit, for every
compensator, both axes, asynchronous transfer, a remnant longer than one chunk, and the
pilots' other forms (fractional delay, second order, degrees, no regulator); taken by
default where it applies, refused with a reason where not."""

import numpy as np
import pytest

pytest.importorskip("jsbsim")

from delaycomp import _core  # noqa: E402
from delaycomp.errors import DesignError  # noqa: E402
from delaycomp.sim import native_loop  # noqa: E402
from delaycomp.sim.experiment import COMPENSATORS, SimSetup, make_compensator, prepare, simulate  # noqa: E402
from delaycomp.sim.loop import VisualPath, fly  # noqa: E402
from delaycomp.sim.pilot import crossover_pilot, report_pilot  # noqa: E402
from delaycomp.sim.tasks import make_task  # noqa: E402

FIELDS = ("t", "command", "y", "dy", "ddy", "y_visual", "u", "u_applied")


@pytest.fixture(scope="module")
def prep():
    return prepare(SimSetup())


def assert_same_run(a, b):
    """Every logged signal equal to the bit, frame for frame (the first differing frame named)."""
    for f in FIELDS:
        x, y = getattr(a, f), getattr(b, f)
        assert x.shape == y.shape, f
        bad = np.flatnonzero(x.view(np.int64) != y.view(np.int64))
        assert bad.size == 0, f"{f} differs from frame {bad[0]} on: {x[bad[0]]!r} != {y[bad[0]]!r}"
    for k in a.other:
        assert a.other[k].view(np.int64).tolist() == b.other[k].view(np.int64).tolist(), f"other {k}"
    assert a.meta == b.meta


def both(prep, task, compensator, delay_frames=6, async_delays_s=(), seed=2):
    old = simulate(prep, task, seed=seed, delay_frames=delay_frames, compensator=compensator,
                   async_delays_s=async_delays_s, native=False)
    new = simulate(prep, task, seed=seed, delay_frames=delay_frames, compensator=compensator,
                   async_delays_s=async_delays_s, native=True)
    return old, new


@pytest.mark.parametrize("compensator", COMPENSATORS)
def test_native_roll_tracking_equals_the_python_loop_for_every_compensator(prep, compensator):
    task = make_task("roll-tracking", duration_s=8.0, seed=2)
    old, new = both(prep, task, compensator)
    assert_same_run(old, new)
    # The run is a real one: the pilot flew, the display was compensated and delayed.
    assert np.std(new.u) > 1e-3 and np.std(new.y) > 1e-3
    if compensator != "none":
        assert not np.array_equal(new.y_visual[6:], new.y[:-6])


@pytest.mark.parametrize("compensator", ["none", "mcfarland", "sa", "state-space"])
def test_native_pitch_tracking_equals_the_python_loop(prep, compensator):
    old, new = both(prep, make_task("pitch-tracking", duration_s=6.0, seed=1), compensator, delay_frames=9)
    assert_same_run(old, new)


@pytest.mark.parametrize("compensator", ["none", "mcfarland-sr", "state-space"])
def test_native_asynchronous_transfer_equals_the_python_loop(prep, compensator):
    T = prep.setup.frame_s
    pat = (0.0, 0.25 * T, 0.5 * T, 0.0, 0.9 * T)
    old, new = both(prep, make_task("roll-tracking", duration_s=5.0, seed=3), compensator, delay_frames=3,
                    async_delays_s=pat)
    assert_same_run(old, new)


def test_native_remnant_beyond_one_chunk_equals_the_python_loop(prep):
    from delaycomp.sim.pilot import _REMNANT_CHUNK

    task = make_task("roll-tracking", duration_s=70.0, seed=5)
    assert task.duration_s / prep.setup.frame_s > _REMNANT_CHUNK
    old, new = both(prep, task, "mcfarland", delay_frames=4, seed=5)
    assert_same_run(old, new)


@pytest.mark.parametrize("form", ["fractional-delay", "second-order-degrees", "no-regulator"])
def test_native_pilot_forms_equal_the_python_loop(prep, form):
    T = prep.setup.frame_s
    task = make_task("roll-tracking", duration_s=5.0, seed=4)
    runs = []
    for native in (False, True):
        ac = prep.setup.aircraft_model(seed=4)
        reg = prep.pilot("pitch-regulator", remnant=False)
        if form == "fractional-delay":  # 0.21 s = 12.6 frames, a lag and a lead: order 2
            pilot = crossover_pilot(T, gain=0.3, lead_s=0.4, lag_s=0.5, delay_s=0.21, remnant_ratio=0.2, rng=7)
        elif form == "second-order-degrees":  # Eq. (2.10): error in degrees
            pilot = report_pilot(T, gain=0.02, remnant_ratio=0.1, rng=7)
        else:
            pilot, reg = prep.pilot("roll", rng=7), None
        assert native_loop.unsupported(ac, task, pilot, reg, VisualPath(5, None, frame_s=T)) in (
            None, "the aircraft is not started")
        vis = VisualPath(5, make_compensator("mcfarland", T, 5), frame_s=T)
        runs.append(fly(ac, task, pilot, reg, vis, native=native))
    if form == "fractional-delay":
        assert pilot._frac > 0.5 and len(pilot._a) == 2
    assert_same_run(*runs)


def test_simulate_takes_the_native_path_by_default(prep, monkeypatch):
    calls = []
    run = native_loop.run
    monkeypatch.setattr(native_loop, "run", lambda *a, **k: calls.append(1) or run(*a, **k))
    r = simulate(prep, make_task("roll-tracking", duration_s=2.0), compensator="mcfarland", delay_frames=3)
    assert calls == [1] and r.t.size == 120
    simulate(prep, make_task("roll-tracking", duration_s=2.0), compensator="none", native=False)
    assert len(calls) == 1


def test_native_refuses_what_it_cannot_fly(prep):
    T = prep.setup.frame_s
    offset = make_task("offset-approach", duration_s=3.0)
    with pytest.raises(DesignError, match="native=True.*offset"):
        simulate(prep, offset, native=True)
    # The default falls back to the Python loop, without a word.
    assert simulate(prep, offset).t.size == 180

    class Stepper:  # a compensator that is not a core filter
        inputs = ("y", "dy")

        def step(self, y, dy):
            return y + 0.1 * dy

    ac = prep.setup.aircraft_model().start()
    ac.track_lateral = False  # as fly() sets it for a tracking task
    task = make_task("roll-tracking", duration_s=1.0)
    pilot = prep.pilot("roll", rng=1)
    why = native_loop.unsupported(ac, task, pilot, None, VisualPath(2, Stepper(), frame_s=T))
    assert why and "not a core filter" in why
    with pytest.raises(DesignError, match="not a core filter"):
        fly(ac, task, pilot, None, VisualPath(2, Stepper(), frame_s=T), native=True)
    # ... which the Python loop flies.
    assert fly(ac, task, pilot, None, VisualPath(2, Stepper(), frame_s=T)).t.size == 60


def _pilot_args(n, remnant=0.0, noise=()):
    return ([0.0, 0.02, 0.019], [-1.8, 0.81], 1.0, 3, 0.0, remnant, 0.003, list(noise))


def _loop(n=10, **kw):
    args = dict(commands=[0.0] * n, pilot=_pilot_args(n), regulator=None, roll=True, rate=True, accel=False,
                half_dt_s=1 / 240, delay_frames=2, async_fracs=[], compensator=None, inputs=None, y0_other=0.0,
                trim_aileron=0.01, trim_elevator=-0.2)
    args.update(kw)
    return _core.PilotedLoop(**args)


def test_core_loop_checks_its_arguments_with_errors_not_crashes():
    f = make_compensator("mcfarland", 1 / 60, 3)._core
    with pytest.raises(ValueError, match="inputs"):
        _loop(compensator=f, inputs=[0])
    with pytest.raises(ValueError, match="inputs"):
        _loop(inputs=[0, 1])
    with pytest.raises(ValueError, match="remnant"):
        _loop(pilot=_pilot_args(10, remnant=0.1, noise=[0.0] * 9))
    with pytest.raises(ValueError, match="frac"):
        _loop(pilot=([1.0], [], 1.0, 0, 1.5, 0.0, 0.0, []))
    with pytest.raises(ValueError, match="async_fracs"):
        _loop(async_fracs=[2.0])
    with pytest.raises(ValueError, match="reads"):
        _loop().run([float] * 7, float, float, float, 2)
    lp = _loop(n=2)
    assert lp.step([0.0] * 8) == lp.step([0.0] * 8)
    with pytest.raises(ValueError, match="all done"):
        lp.step([0.0] * 8)
    # An exception of a callable stops the run and is raised.
    lp = _loop(n=5)

    def boom():
        raise RuntimeError("fdm")

    with pytest.raises(RuntimeError, match="fdm"):
        lp.run([float] * 8, float, float, boom, 2)
    assert lp.frames_done == 1


def test_core_loop_passes_a_nonfinite_read_on_as_the_python_loop_does_and_the_filter_holds():
    f = make_compensator("mcfarland", 1 / 60, 3)._core
    f.reset()
    lp = _loop(n=6, compensator=f, inputs=[0, 1], delay_frames=0)
    out = [lp.step([0.01 * k if k != 2 else float("nan"), 0.02, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0]) for k in range(6)]
    raw, yv, u, ua, ur = lp.logs()
    assert np.isnan(raw[16]) and f.nonfinite_count >= 1
    assert np.all(np.isfinite(yv)) and all(np.isfinite(a) and np.isfinite(e) for a, e in out)


def _bare_aircraft(values):
    """A JSBSimAircraft whose 8 property reads return ``values`` (rows of 8) in turn, for
    its Python observe() without JSBSim."""
    from types import SimpleNamespace

    from delaycomp.sim.aircraft import JSBSimAircraft

    ac = JSBSimAircraft("737")
    it = iter(np.asarray(values).ravel().tolist())
    ac._get = tuple((lambda: next(it)) for _ in range(8))
    ac._log, ac._half_dt, ac._xy = [], 0.5 / 120, [0.0, 0.0]
    ac.trim = {"aileron": 0.0, "elevator": 0.0}
    ac._set_ail = ac._set_elev = float
    ac._fdm = SimpleNamespace(run=lambda: None)
    ac.track_lateral = False
    return ac


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_core_observation_equals_the_python_observe_bit_for_bit_at_large_angles(axis):
    # Angles up to 1.3 rad (where tan(theta) and sin/cos differ in their last bits and the
    # Q term of Eq. (F.4) is large), rates and accelerations of either sign.
    rng = np.random.default_rng(11)
    n = 400
    raw = np.column_stack([rng.uniform(-1.3, 1.3, n), rng.uniform(-1.3, 1.3, n), rng.uniform(-1, 1, (n, 3)),
                           rng.uniform(-2, 2, (n, 3))])
    observe, _ = _bare_aircraft(raw).frame_functions(axis, rate=True, accel=True)
    expect = np.array([observe() for _ in range(n)])  # (y, y', y_other, y'')
    # A zero-frame delay line on y' (then y'') as the compensator: the display shows it unchanged.
    for col, idx in ((1, 1), (3, 2)):
        f = _core.Filter('{"kind": "delay_line", "frames": 0}')
        lp = _loop(n=n, roll=axis == "roll", rate=True, accel=True, half_dt_s=0.5 / 120, delay_frames=0,
                   compensator=f, inputs=[idx])
        for row in raw.tolist():
            lp.step(row)
        got = lp.logs()[1]
        assert got.view(np.int64).tolist() == expect[:, col].view(np.int64).tolist(), f"column {col}"
    assert np.ptp(expect[:, 3]) > 1.0


@pytest.mark.parametrize("kind", ["crossover-remnant", "report-fractional"])
def test_core_pilot_equals_linear_pilot_step_bit_for_bit(kind):
    T = 1 / 60
    n = 5000  # more than one remnant chunk

    def make():
        if kind == "crossover-remnant":
            return crossover_pilot(T, gain=0.4, lead_s=0.3, lag_s=0.2, delay_s=0.2, remnant_ratio=0.3, rng=3)
        return report_pilot(T, gain=0.5, remnant_ratio=0.1, rng=3, remnant_bandwidth_rad_s=8.0)

    e = np.sin(np.arange(n) * 0.031) * 0.05 + np.random.default_rng(2).normal(0, 0.01, n)
    py = make()
    expect = [py.step(x) for x in e.tolist()]
    p = make()
    if kind == "report-fractional":
        p._nd, p._frac = p._nd - 1, 0.4  # a fractional delay on the same filter (both sides)
        py = make()
        py._nd, py._frac = py._nd - 1, 0.4
        py.reset()
        expect = [py.step(x) for x in e.tolist()]
    # No compensator, no delay, y = phi = 0: the pilot sees the command; the log holds u.
    lp = _loop(n=n, commands=e.tolist(), pilot=native_loop._pilot_args(p, n), rate=False, delay_frames=0)
    for _ in range(n):
        lp.step([0.0] * 8)
    got = lp.logs()[2]
    assert got.view(np.int64).tolist() == np.asarray(expect).view(np.int64).tolist()
    assert np.std(got) > 1e-3
