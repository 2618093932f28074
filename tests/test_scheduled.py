"""Gain-scheduled state-space predictor (issue 14 item 21): the runtime kind
`state_space_scheduled` against a numpy reference of its interpolation and
integral, equality with `state_space_coeff` at a breakpoint, causality,
non-finite input, and the design function.

Planted faults (checked once): interpolating with row i twice (c_i instead of
c_{i+1}) in core/src/scheduled.rs fails the numpy comparison; not restarting
the integral after a disturbed frame fails the non-finite test."""

import numpy as np
import pytest

from delaycomp import filters
from delaycomp.errors import DesignError
from delaycomp.scheduled import scheduled_predictor
from delaycomp.statespace import reference_model_predictor

T = 1 / 60
MODELS = [([4.0, 2.0], [1.0, 3.0, 2.0, 0.5]), ([9.0, 3.0], [1.0, 4.0, 5.0, 0.8]), ([16.0, 5.0], [1.0, 6.0, 9.0, 1.5])]
QBAR = [30.0, 12.0, 60.0]  # unsorted on purpose


def _signals(n, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    y = np.sin(0.9 * t) + 0.3 * np.sin(2.3 * t + rng.uniform(0, 6))
    dy = 0.9 * np.cos(0.9 * t) + 0.69 * np.cos(2.3 * t)
    ddy = -0.81 * np.sin(0.9 * t) - 1.587 * np.sin(2.3 * t)
    u = 0.4 * np.sin(1.7 * t + 1.0)
    s = 35.0 + 40.0 * np.sin(0.21 * t)  # from -5 to 75: past both ends of the table
    return y, dy, ddy, u, s


def _numpy_reference(table, y, dy, ddy, u, s):
    """y_p(k) = c(s_k) . [y, dy, ddy, u, I](k), c and the integral weights
    interpolated with np.interp (which clamps), I trapezoidal from 0."""
    sched = np.asarray(table["schedule"])
    c = np.asarray(table["c"])
    ck = np.stack([np.interp(s, sched, c[:, q]) for q in range(5)], axis=1)
    g = np.interp(s, sched, table["integral_u_weight"]) * u + np.interp(s, sched, table["integral_y_weight"]) * y
    I = np.concatenate([[0.0], np.cumsum(T / 2 * (g[1:] + g[:-1]))])
    return (ck * np.stack([y, dy, ddy, u, I], axis=1)).sum(axis=1)


def test_runtime_matches_numpy_interpolation():
    p = scheduled_predictor(MODELS, QBAR, 0.2, T, "aero/qbar-psf")
    np.testing.assert_array_equal(p.schedule, [12.0, 30.0, 60.0])
    f = p.to_filter()
    assert f.inputs == ("y", "dy", "ddy", "u", "s")
    sig = _signals(4000)
    got = f.process(*sig)
    want = _numpy_reference(p.design(), *sig)
    np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-12)
    # the design's own interpolation (numpy) gives the same coefficients
    c, wu, wy = p.coefficients(sig[4])
    assert c.shape == (4000, 5) and np.all(wu > 0)
    # and the rows interpolate between genuinely different predictors
    assert np.ptp(p.c[:, 0]) > 1e-3


def test_at_a_breakpoint_it_equals_the_fixed_kind():
    p = scheduled_predictor(MODELS, QBAR, 0.2, T)
    y, dy, ddy, u, _ = _signals(3000, seed=3)
    for i, s in enumerate(p.schedule):
        fixed = filters.StateSpaceCoefficients._from_design(p.designs[i].design("coeff"))
        sched = p.to_filter()
        np.testing.assert_array_equal(sched.process(y, dy, ddy, u, np.full(y.size, s)), fixed.process(y, dy, ddy, u))
    # the design at the middle condition is reference_model_predictor's
    mid = reference_model_predictor(MODELS[0], 0.2, T)
    np.testing.assert_array_equal(p.c[1], mid.c)


def test_causal():
    f = scheduled_predictor(MODELS, QBAR, 0.2, T).to_filter()
    g = scheduled_predictor(MODELS, QBAR, 0.2, T).to_filter()
    sig = _signals(800, seed=5)
    other = [x.copy() for x in sig]
    for x in other:
        x[500:] += np.linspace(3.0, -7.0, 300)
    a, b = f.process(*sig), g.process(*other)
    np.testing.assert_array_equal(a[:500], b[:500])
    assert np.all(a[501:] != b[501:])


@pytest.mark.parametrize("which", range(5))
def test_nonfinite_input_held_then_equal_to_a_fresh_filter(which):
    p = scheduled_predictor(MODELS, QBAR, 0.2, T)
    f, fresh = p.to_filter(), p.to_filter()
    sig = [x.copy() for x in _signals(1500, seed=7)]
    sig[which][600:620] = np.nan
    sig[which][620] = np.inf
    sig[which][621] = 1e300
    out = f.process(*sig)
    assert np.all(np.isfinite(out))
    assert f.nonfinite_count == 21 and f.rejected_count == 1
    # from the first clean frame on it equals a fresh filter fed the same tail
    tail = [x[622:] for x in sig]
    np.testing.assert_array_equal(out[622:], fresh.process(*tail))


def test_design_and_wrapper_validate():
    with pytest.raises(DesignError, match="schedule"):
        scheduled_predictor(MODELS, [1.0, 2.0], 0.2, T)
    with pytest.raises(DesignError, match="distinct"):
        scheduled_predictor(MODELS, [1.0, 2.0, 2.0], 0.2, T)
    with pytest.raises(DesignError, match="models\\[1\\]"):
        scheduled_predictor([MODELS[0], ([1.0, 2.0, 3.0, 4.0, 5.0], [1.0, 2.0]), MODELS[2]], QBAR, 0.2, T)
    with pytest.raises(DesignError, match="c must have shape"):
        filters.ScheduledStateSpace([1.0, 2.0], [[1, 0, 0, 0, 0]], T)
    with pytest.raises(DesignError, match="schedule"):
        filters.ScheduledStateSpace([2.0, 1.0], [[1, 0, 0, 0, 0]] * 2, T)
    with pytest.raises(DesignError, match="integral_u_weight"):
        filters.ScheduledStateSpace([1.0, 2.0], [[1, 0, 0, 0, 0]] * 2, T, integral_u_weight=[1.0, np.nan])
    f = filters.ScheduledStateSpace([1.0, 2.0], [[1, 0, 0, 0, 0], [2, 0, 0, 0, 0]], T, schedule_variable="vc-kts")
    assert f.step(1.0, 0.0, 0.0, 0.0, 1.5) == pytest.approx(1.5, rel=1e-15)
    g = filters.load_filter(f.to_json())
    assert type(g) is filters.ScheduledStateSpace and g.design["schedule_variable"] == "vc-kts"
    np.testing.assert_array_equal(g.schedule, [1.0, 2.0])


def test_doctests():
    import doctest

    import delaycomp.scheduled as S

    assert doctest.testmod(S).failed == 0


def test_jsbsim_conditions_give_a_schedule_over_qbar():
    pytest.importorskip("jsbsim")
    from delaycomp.sim.scheduling import linearized_conditions, scheduled_design

    conds = linearized_conditions("737", [(220.0, 0.0), (150.0, 0.5)], 4000.0)
    q = [c.schedule_value for c in conds]
    # qbar = 1/2 rho V^2: slower means lower, by roughly (150/220)^2 (calibrated airspeeds)
    assert q[1] / q[0] == pytest.approx((150 / 220) ** 2, rel=0.05)
    assert all(len(c.den) == 5 and c.den[0] == pytest.approx(1.0) for c in conds)
    p = scheduled_design(conds, 0.2)
    np.testing.assert_array_equal(p.schedule, sorted(q))
    assert p.design()["schedule_variable"] == "aero/qbar-psf"
    # the rows differ: the roll mode is slower at 150 kt
    assert not np.allclose(p.c[0], p.c[1], rtol=1e-3)
    with pytest.raises(DesignError, match="conditions"):
        linearized_conditions("737", [(220.0, 0.0)], 4000.0)
