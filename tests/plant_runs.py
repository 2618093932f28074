"""Synthetic runs shared by the tests: the plant y'' = u - y' (Euler, T = 1/60 s), the
CPHS-2017 plant's form, driven by a random sum of sines."""

import numpy as np

from delaycomp.runs import Run

T = 1 / 60


def plant_run(seed, seconds, n_sines=5, name="syn", reference_model="cphs2017-plant"):
    """A run of ``seconds`` at 60 Hz; ``seed`` draws the sines' amplitudes, frequencies
    (0.05-1.2 Hz) and phases. The run is called ``f"{name}{seed}"``, its source
    ``f"{name}{seed}.csv"``; ``reference_model=None`` leaves the model out of its meta."""
    rng = np.random.default_rng(seed)
    n = int(round(seconds / T))
    t = np.arange(n) * T
    u = sum(a * np.sin(2 * np.pi * f * t + rng.uniform(0, 6))
            for a, f in [(rng.uniform(0.1, 1), rng.uniform(0.05, 1.2)) for _ in range(n_sines)])
    y = np.zeros(n)
    dy = np.zeros(n)
    for k in range(1, n):
        dy[k] = dy[k - 1] + T * (u[k - 1] - dy[k - 1])
        y[k] = y[k - 1] + T * dy[k - 1]
    meta = {"source": f"{name}{seed}.csv"}
    if reference_model is not None:
        meta["reference_model"] = reference_model
    return Run(t, y, dy, u - dy, u, frame_s=T, name=f"{name}{seed}", meta=meta)
