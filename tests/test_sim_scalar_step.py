"""The core's scalar per-frame entries (``Filter.step2(y, dy)``, ``step4(y, dy, ddy, u)``)
that the simulation loop's visual path calls: the same filter step as ``step_scalar`` on
a list, bit for bit, and the same delay line."""

import numpy as np
import pytest

from delaycomp.sim.experiment import make_compensator
from delaycomp.sim.loop import VisualPath

T = 1 / 60
N_DELAY = 12


def _signals(n=900, seed=4):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    y = np.sin(1.3 * t) + 0.3 * np.sin(4.1 * t + 1.0) + 1e-3 * rng.normal(size=n)
    dy = np.gradient(y, T)
    return y, dy, np.gradient(dy, T), 0.1 * np.cos(0.7 * t)


def _comp(name):
    ref = None
    if name == "state-space":
        from delaycomp.sim.experiment import SimSetup, prepare

        ref = prepare(SimSetup()).reference_model("roll")
    return make_compensator(name, T, N_DELAY, reference_model=ref)


@pytest.mark.parametrize("name", ["mcfarland", "mcfarland-sr", "sa", "state-space"])
def test_visual_path_scalar_entries_equal_step_scalar_and_delay_line(name):
    y, dy, ddy, u = _signals()
    # the reference: step_scalar on a list, then a delay line primed with the first output
    ref_comp = _comp(name)
    core = ref_comp._core
    args = [(a, b) if ref_comp.inputs == ("y", "dy") else (a, b, c, d) for a, b, c, d in zip(y, dy, ddy, u)]
    yp = [core.step_scalar([float(v) for v in a]) for a in args]
    expect = [yp[k - N_DELAY] if k >= N_DELAY else yp[0] for k in range(len(yp))]
    path = VisualPath(N_DELAY, _comp(name), frame_s=T)
    assert hasattr(path.compensator._core, "step2" if ref_comp.inputs == ("y", "dy") else "step4")
    got = [path.step(float(a), float(b), float(c), float(d)) for a, b, c, d in zip(y, dy, ddy, u)]
    assert np.array_equal(np.asarray(got), np.asarray(expect))
    assert np.std(got[N_DELAY:]) > 0.1  # the compensator produced a signal


def test_scalar_entries_check_the_input_count_and_match_step_scalar():
    f = _comp("mcfarland")._core
    g = _comp("mcfarland")._core
    for a, b in [(0.1, 0.2), (0.3, -1.0), (0.2, 0.5)]:
        assert f.step2(a, b) == g.step_scalar([a, b])
    with pytest.raises(Exception):
        f.step4(0.1, 0.2, 0.3, 0.4)  # a (y, y') filter given four inputs
