"""Write the shared test vectors in testdata/vectors/ from independent reference
implementations (numpy/scipy, not the Rust core).

Each case is NAME.json (the filter design) and NAME.csv (the input signals and the
expected output, one row per frame, full double precision). Python
(tests/test_vectors.py), Rust (core/tests/vectors.rs) and C (c/crosscheck.c) each
run the core on the inputs and compare with `expected` to 1e-12.

The references are independent of the Rust core (numpy/scipy, and for the
state-space kinds the numpy reference of delaycomp.statespace), except for the
adaptive kinds: their `expected` is the core's own output recorded through Python,
so the vectors pin Rust = C = Python for them to 1e-12, while their independent
check is tests/test_adaptive.py (a numpy recursion of Eqs. (4.14)-(4.28), to 1e-9:
RLS's covariance update is rounding-sensitive).

Run: .venv/bin/python tools/make_vectors.py   (the files are committed)
"""

import json
from pathlib import Path

import numpy as np
from scipy import signal

from delaycomp.delay import discrete_pade
from delaycomp.leadlag import crane_modified, discretize_leadlag
from delaycomp.mcfarland import sinusoidal_tuning

OUT = Path(__file__).resolve().parents[1] / "testdata" / "vectors"
T = 1 / 60
N = 600


def _signals():
    rng = np.random.default_rng(20071201)
    t = np.arange(N) * T
    w = np.array([0.3, 0.9, 2.1, 4.7])
    amp = np.array([0.4, 0.2, 0.1, 0.05])
    ph = rng.uniform(0, 2 * np.pi, w.size)
    y = 0.1 + (amp[:, None] * np.sin(w[:, None] * t + ph[:, None])).sum(0)
    dy = (amp[:, None] * w[:, None] * np.cos(w[:, None] * t + ph[:, None])).sum(0)
    # A velocity step, the situation in which McFarland spikes (Table 3.3).
    dy[300:] += 0.3
    return y, dy


def _lfilter_primed(b, a, x):
    zi = signal.lfilter_zi(b, a) * x[0]
    return signal.lfilter(b, a, x, zi=zi)[0]


def _delay(x, n):
    return np.concatenate([np.full(n, x[0]), x[: len(x) - n]])


def _velocity_fir(y, dy, b):
    out = y.copy()
    for i, bi in enumerate(b):
        out += bi * _delay(dy, i)
    return out


def _spike_reduce(y, yp, mu):
    # Eqs. (4.1)-(4.2), plain loop (see core/src/spike.rs for the reading of y_p(k-1)).
    out = np.empty_like(yp)
    out[0] = yp[0]
    md = 0.0
    for k in range(1, len(yp)):
        md = max(md, abs(y[k] - y[k - 1]))
        dp = yp[k] - out[k - 1]
        out[k] = out[k - 1] + np.sign(dp) * md if dp != 0 and abs(dp) >= mu * md else yp[k]
    return out


def cases():
    y, dy = _signals()
    mc = sinusoidal_tuning(0.2, T)
    pb, pa = discrete_pade(0.025, T)
    ll = crane_modified(0.2, 2.0, 0.5)
    lb, la = discretize_leadlag(ll.tau_n, ll.tau_d, T, method="tustin")
    mb, ma = discretize_leadlag(ll.tau_n, ll.tau_d, T, method="matched")
    yield "delay_line_5", {"kind": "delay_line", "frames": 5}, {"x": y}, _delay(y, 5)
    frac = 2.4
    yield (
        "fractional_delay_2p4",
        {"kind": "fractional_delay", "delay_frames": frac, "method": "linear"},
        {"x": y},
        0.6 * _delay(y, 2) + 0.4 * _delay(y, 3),
    )
    yield (
        "pade_delay_25ms",
        {"kind": "pade_delay", "b": pb.tolist(), "a": pa.tolist(), "delay_s": 0.025, "frame_s": T},
        {"x": y},
        _lfilter_primed(pb, pa, y),
    )
    yield "leadlag_tustin", {"kind": "leadlag", "b": lb.tolist(), "a": la.tolist()}, {"y": y}, _lfilter_primed(lb, la, y)
    yield "leadlag_matched", {"kind": "leadlag", "b": mb.tolist(), "a": ma.tolist()}, {"y": y}, _lfilter_primed(mb, ma, y)
    yield "extrapolator_200ms", {"kind": "extrapolator", "delay_s": 0.2}, {"y": y, "dy": dy}, y + 0.2 * dy
    yield "mcfarland_200ms", {"kind": "mcfarland", "b": list(mc.b)}, {"y": y, "dy": dy}, _velocity_fir(y, dy, mc.b)
    yp = _velocity_fir(y, dy, mc.b)
    yield (
        "mcfarland_sr_200ms",
        {"kind": "spike_reduction", "mu": 2.5, "inner": {"kind": "mcfarland", "b": list(mc.b)}},
        {"y": y, "dy": dy},
        _spike_reduce(y, yp, 2.5),
    )
    # Non-finite samples are held at the last finite value (core/src/filter.rs).
    y_bad, dy_bad = y.copy(), dy.copy()
    y_bad[100], dy_bad[200], dy_bad[201] = np.nan, np.inf, -np.inf
    y_held, dy_held = y.copy(), dy.copy()
    y_held[100] = y_held[99]
    dy_held[200] = dy_held[201] = dy_held[199]
    yield (
        "mcfarland_nonfinite",
        {"kind": "mcfarland", "b": list(mc.b)},
        {"y": y_bad, "dy": dy_bad},
        _velocity_fir(y_held, dy_held, mc.b),
    )


def adaptive_and_state_space_cases():
    import delaycomp as dc
    from delaycomp.statespace import reference_model_predictor

    y, dy = _signals()
    # The tracking plant q'' = u - q' gives ddy and u consistent with y, dy.
    ddy = np.gradient(dy, T)
    u = ddy + dy
    for alg in ("rls", "rls_forgetting", "kaczmarz", "sa", "sa_forgetting", "lms", "robbins_monro"):
        f = dc.AdaptivePredictor(alg, 12)
        design = json.loads(f.to_json())
        yield f"adaptive_{alg}_12", design, {"y": y, "dy": dy}, f.process(y, dy)
    for model, x4 in (("cphs2017-plant", "exact"), ("model-ii", "report")):
        p = reference_model_predictor(model, 0.2, frame_s=T, x4=x4)
        for form in ("coeff", "full"):
            d = p.design(form)
            yield (
                f"state_space_{form}_{model.replace('-', '_')}",
                d,
                {"y": y, "dy": dy, "ddy": ddy, "u": u},
                p.predict(y, dy, ddy, u, form=form),
            )


def write(name, design, inputs, expected):
    design = {"format_version": 1, **design}
    (OUT / f"{name}.json").write_text(json.dumps(design, indent=1) + "\n")
    names = list(inputs)
    with open(OUT / f"{name}.csv", "w") as fh:
        fh.write(f"# delaycomp test vector {name}: inputs {','.join(names)}, then the expected output\n")
        fh.write(",".join(names + ["expected"]) + "\n")
        cols = [inputs[n] for n in names] + [expected]
        for row in zip(*cols):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    names = []
    import itertools

    for name, design, inputs, expected in itertools.chain(cases(), adaptive_and_state_space_cases()):
        write(name, design, inputs, expected)
        names.append(name)
    (OUT / "INDEX").write_text("\n".join(names) + "\n")
    print(f"wrote {len(names)} cases to {OUT}")


if __name__ == "__main__":
    main()
