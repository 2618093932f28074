"""The batched metrics of a delay (delaycomp.metrics_batch) against the per-prediction
functions of delaycomp.metrics, the predictor pool (delaycomp.filterpool) and the
state-space design memo (delaycomp.designmemo).

Every field is compared bit for bit (the batched forms make the same floating-point
operations in the same order as the reference, with this build's numpy and OpenBLAS)
except the smooth-fit shift's: its window least squares takes all predictions as the
right-hand sides of one matrix-matrix product, where the reference makes one
matrix-vector product per prediction. Measured on 7 runs x 6 delays x 15 predictors: the
gain error index within 4.9e-10 relative (a near-perfect fit's residual is a small
difference of large sums), the shift within 3.1e-8 s (the parabola through three nearly
equal fine-grid costs divides by their second difference). The tests allow 1e-8 relative
and 2e-7 s (1.2e-5 frames), far inside the 1e-4 to which the smooth-fit fields are
reproducible between two processes (tests/test_backends.py: MINPACK's rounding)."""

import math
from pathlib import Path

import numpy as np
import pytest

from delaycomp import designmemo, filterpool
from delaycomp import metrics as M
from delaycomp import metrics_batch as MB
from delaycomp import predictors as P
from delaycomp.evaluate import RECORD_KEYS, RunContext, evaluate_run, predict, warmup_frames
from delaycomp.readers import read_run
from plant_runs import plant_run

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TRACKING = sorted((DATA / "tracking-cphs2017" / "dp").glob("*.csv"))
needs_tracking = pytest.mark.skipif(not TRACKING, reason=f"tracking data not found in {DATA}")

T = 1 / 60
EXACT = ("E", "nfin", "align_shift_frames", "align_residual", "spike_count", "spike_events", "max_spike_ratio")
#: The smooth-fit shift's tolerances (the module's docstring says why it is not bit for bit).
FIT_RTOL, SHIFT_ATOL_S = 1e-8, 2e-7


def _synthetic(seed, seconds=12.0):
    return plant_run(seed, seconds)


def _bits(a, b):
    return np.asarray(a, dtype=float).tobytes() == np.asarray(b, dtype=float).tobytes()


def _assert_same(ref, bat, what):
    assert set(ref) == set(bat), what
    for k in EXACT:
        assert type(ref[k]) is type(bat[k]) and _bits(ref[k], bat[k]), (what, k, ref[k], bat[k])
    assert bat["gain_error_fit"] == pytest.approx(ref["gain_error_fit"], rel=FIT_RTOL), what
    assert abs(bat["shift_fit_s"] - ref["shift_fit_s"]) <= SHIFT_ATOL_S, what
    assert abs(bat["p_fit_s"] - ref["p_fit_s"]) <= SHIFT_ATOL_S, what
    if "freq" in ref:
        for f in ("f_hz", "gain", "phase_deg", "coherence"):
            assert _bits(getattr(ref["freq"], f), getattr(bat["freq"], f)), (what, f)


def _compare_delays(run, delays, spectra=True):
    ctx = RunContext(run)
    preds = [p for p in P.names() if P.available(p, run.frame_s, 6, run)[0]]
    for n in delays:
        w0 = warmup_frames(n, run.frame_s)
        ys = [predict(run, p, n, {"start": w0}, warmup=w0, signals=ctx.signals) for p in preds]
        dm = MB.DelayMetrics(ctx, n, w0, 2.5)
        bat = MB.delay_metrics(ctx, n, w0, ys, spike_mu=2.5, spectra=spectra)
        assert len(bat) == len(ys)
        for p, y_p, b in zip(preds, ys, bat):
            _assert_same(dm.reference(y_p, spectra), b, (run.name, n, p))


@needs_tracking
def test_batch_equals_reference_on_tracking_runs():
    runs = [read_run(f) for f in TRACKING[:2]]  # whole 45-s runs: 9 Welch segments per row
    for r in runs:
        _compare_delays(r, (3, 12))


def test_batch_equals_reference_on_synthetic_runs():
    for seed in (1, 2):
        _compare_delays(_synthetic(seed), (4, 17))


class _NaNPredictor:
    """y itself with NaN at a few frames (a predictor that emits NaN)."""

    inputs = ("y",)

    def process(self, y):
        out = np.array(y, dtype=float)
        out[[150, 151, 400]] = np.nan
        return out

    def reset(self):
        pass


def _nan_factory(frame_s, n, run, options):
    return _NaNPredictor()


def _missing_factory(frame_s, n, run, options):
    raise P.PredictorUnavailable("no such implementation here")


def _reference_evaluate_run(run, preds, delays, specs, ctx):
    """evaluate_run with every row scored by the per-prediction functions."""
    orig = MB.DelayMetrics.batch

    def unbatched(self, YP, spectra):
        return [self.reference(y, spectra) for y in YP]

    MB.DelayMetrics.batch = unbatched
    try:
        return evaluate_run(run, preds, delays, specs=specs, spectra=True, context=ctx)
    finally:
        MB.DelayMetrics.batch = orig


def test_records_with_nan_and_unavailable_predictors_are_the_references():
    run = _synthetic(3)
    specs = {"nan": P.PredictorSpec("nan", "none", "emits NaN", _nan_factory),
             "missing": P.PredictorSpec("missing", "none", "unavailable", _missing_factory)}
    preds = ["mcfarland", "nan", "extrapolator", "missing", "oracle", "state-space"]
    # one context for both: the smooth fit (MINPACK) is not reproducible bit for bit between two fits
    ctx = RunContext(run)
    got = evaluate_run(run, preds, (3, 9), specs=specs, spectra=True, context=ctx)
    ref = _reference_evaluate_run(run, preds, (3, 9), specs, ctx)
    assert [(r["predictor"], r["delay_frames"]) for r in got] == [(r["predictor"], r["delay_frames"]) for r in ref]
    fit_fields = ("gain_error_fit", "effective_prediction_ms")
    for a, b in zip(ref, got):
        assert list(a) == list(b)  # every key, in the same order
        assert set(RECORD_KEYS) - {"delay_ms_requested"} <= set(b)
        for k in a:
            if k == "freq":
                for f in ("f_hz", "gain", "phase_deg", "coherence"):
                    assert _bits(getattr(a[k], f), getattr(b[k], f)), (b["predictor"], f)
            elif k in fit_fields and b["predictor"] != "nan" and not b["error"]:
                tol = FIT_RTOL * abs(a[k]) if k == "gain_error_fit" else SHIFT_ATOL_S * 1e3
                assert abs(b[k] - a[k]) <= tol, (b["predictor"], k, a[k], b[k])
            else:
                assert type(a[k]) is type(b[k]), (b["predictor"], k)
                if isinstance(a[k], float):
                    assert _bits(a[k], b[k]), (b["predictor"], k, a[k], b[k])
                else:
                    assert a[k] == b[k], (b["predictor"], k)
    nan = [r for r in got if r["predictor"] == "nan"]
    assert nan and all(r["spike_count"] >= 0 and math.isfinite(r["gain_error_index"]) for r in nan)
    missing = [r for r in got if r["predictor"] == "missing"]
    assert missing and all(r["error"] == "no such implementation here" and math.isnan(r["gain_error_index"])
                           and r["spike_count"] == -1 for r in missing)


def test_spline_minima_equal_the_reference_including_a_lower_degree_derivative():
    rng = np.random.default_rng(5)
    L = 200
    c = rng.normal(size=(4, L + 40))
    c[0, 10:10 + L] = 0.0  # no cubic term on the first interval's samples: a degree-4 derivative
    target = rng.normal(size=L)
    i0, i1 = 30, 30 + L
    ms = (19, 7, 3)
    ref = M._spline_cost_mins(c, target, i0, i1, ms)
    Gs = []
    for m in ms:
        j0 = i0 - m - 1
        B = np.vstack([target - c[3, j0:j0 + L], -c[2, j0:j0 + L], -c[1, j0:j0 + L], -c[0, j0:j0 + L]])
        Gs.append(B @ B.T)
    u, v = MB._spline_minima(np.stack(Gs))
    for (ur, vr), ub, vb in zip(ref, u, v):
        assert _bits(ur, ub) and _bits(vr, vb)


def test_compensate_rows_is_compensate_per_row():
    from delaycomp.evaluate import compensate

    Y = np.random.default_rng(0).normal(size=(3, 50))
    out = MB.compensate_rows(Y, 4)
    for row, o in zip(Y, out):
        assert _bits(compensate(row, 4), o)


def test_pooled_predictors_equal_fresh_ones():
    runs = [_synthetic(4, 8.0), _synthetic(5, 8.0)]
    filterpool.clear()
    names = sorted(filterpool.RUN_FREE | {"state-space"})
    for n in (3, 7):
        w0 = warmup_frames(n, T)
        for r in runs + runs[:1]:  # the second pass over run 0 reuses filters that ran on run 1
            for name in names:
                pooled = predict(r, name, n, {"start": w0}, warmup=w0)
                fresh = predict(r, P.make(name, T, n, r, {"start": w0}), n)
                assert _bits(pooled, fresh), (name, n, r.name)
    f1 = filterpool.make("mcfarland", T, 3, runs[0], {"start": 66})
    assert filterpool.make("mcfarland", T, 3, runs[1], {"start": 66}) is f1
    assert filterpool.make("mcfarland", T, 4, runs[1], {"start": 66}) is not f1
    assert filterpool.make("oracle", T, 3, runs[0], {"start": 66}) is not filterpool.make("oracle", T, 3, runs[0], {"start": 66})
    # options are keyed by value and type, nested ones by their JSON text
    assert filterpool.make("mcfarland", T, 3, runs[0], {"start": 67}) is not f1
    assert filterpool.make("mcfarland", T, 3, runs[0], {"start": 66.0}) is not f1
    g = filterpool.make("lms", T, 3, runs[0], {"start": 66, "mu": 0.01})
    assert filterpool.make("lms", T, 3, runs[1], {"mu": 0.01, "start": 66}) is g
    assert filterpool._options_key({"x": [1, 2]}) == '{"x": [1, 2]}'
    assert filterpool._options_key({"x": object()}) is None
    filterpool.clear()


def test_state_space_design_memo():
    designmemo.cache_clear()
    a = designmemo.reference_model_predictor("cphs2017-plant", 0.1, T)
    b = designmemo.reference_model_predictor("cphs2017-plant", 0.1, T)
    c = designmemo.reference_model_predictor("cphs2017-plant", 0.2, T)
    assert a is b and c is not a
    assert designmemo.cache_info().hits == 1
    from delaycomp.statespace import reference_model_predictor

    d = reference_model_predictor("cphs2017-plant", 0.1, frame_s=T)
    assert _bits(a.c, d.c) and _bits(a.c_eq, d.c_eq) and a.design() == d.design()
    # a model given as an object is designed afresh each time
    e = designmemo.reference_model_predictor(([1.0], [1.0, 1.0, 0.0]), 0.1, T)
    assert designmemo.reference_model_predictor(([1.0], [1.0, 1.0, 0.0]), 0.1, T) is not e


def test_batch_equals_reference_on_noisy_predictions():
    """Rows of white noise around y (many Welch segments, no smoothness to hide rounding)."""
    run = _synthetic(8, 40.0)
    ctx = RunContext(run)
    rng = np.random.default_rng(8)
    ys = [run.y + s * rng.normal(size=run.n) for s in (1e-3, 1e-2, 0.1, 1.0, 3.0)]
    for n in (5, 10):
        w0 = warmup_frames(n, T)
        dm = MB.DelayMetrics(ctx, n, w0, 2.5)
        for i, (y_p, b) in enumerate(zip(ys, MB.delay_metrics(ctx, n, w0, ys, spectra=True))):
            _assert_same(dm.reference(y_p, True), b, (n, i))
