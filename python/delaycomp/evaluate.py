"""The offline test protocol of Chapter 5: predict causally, delay by t_d,
compare with the undelayed signal; sweeps over predictors, delays and runs."""

import math
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field

import numpy as np

from . import metrics as M
from . import filterpool
from . import metrics_batch as MB
from . import predictors as P
from .errors import DataError, DesignError, naming_run
from .threads import limit_blas_threads, single_thread_blas

__all__ = [
    "warmup_frames",
    "delay_frames_from_ms",
    "predict",
    "run_signals",
    "compensate",
    "RunContext",
    "evaluate_run",
    "Evaluation",
    "evaluate",
    "DEFAULT_DELAYS_MS",
    "DEFAULT_SPIKE_MU",
    "RECORD_KEYS",
]

#: The report's delays (Tables 5.1-5.5), in ms.
DEFAULT_DELAYS_MS = (48, 96, 192, 288)

#: Spike threshold mu of Eq. (4.1) for the spike metrics.
DEFAULT_SPIKE_MU = 2.5

#: Keys of every record, in column order.
RECORD_KEYS = (
    "file", "run", "predictor", "family", "causal", "delay_frames", "delay_ms", "frame_ms",
    "warmup_frames", "n_samples",
    "gain_error_index", "gain_error_normalized", "gain_error_rms",
    "gain_error_fit", "fit_floor", "fit_r2", "gain_error_aligned",
    "effective_prediction_ms", "effective_prediction_align_ms",
    "spike_count", "spike_events", "max_spike_ratio",
    "error", "delay_ms_requested",
)


def warmup_frames(delay_frames, frame_s, warmup_s=None):
    """Frames excluded from the metrics at the start of a run.

    Default ``2 n + round(1 s / T)``: two delays (the predictor's history and
    the delay line fill up; the adaptive predictors start learning n frames
    in) plus one second, i.e. ``2n + 60`` at 60 Hz. With ``warmup_s`` given:
    ``round(warmup_s / T)``.
    """
    if warmup_s is None:
        return int(2 * math.ceil(delay_frames) + round(1.0 / frame_s))
    if not (warmup_s >= 0 and math.isfinite(warmup_s)):
        raise DesignError(f"warmup_s must be >= 0, got {warmup_s!r}")
    return int(round(warmup_s / frame_s))


def delay_frames_from_ms(delay_ms, frame_s):
    """The whole number of frames nearest to ``delay_ms`` (at least 1)."""
    n = int(round(float(delay_ms) * 1e-3 / frame_s))
    if n < 1:
        raise DesignError(f"delay {delay_ms} ms is less than half a frame ({frame_s * 1e3:.4g} ms)")
    return n


def run_signals(run):
    """The signals a filter may take from ``run``, by input name: ``x`` and
    ``y`` (the signal), ``dy``, ``ddy``, ``u`` and ``iu`` (the trapezoidal
    integral of u that the state-family oracle is fitted on)."""
    out = {"x": run.y, "y": run.y, "dy": run.dy, "ddy": run.ddy, "u": run.u}
    if run.u is not None:
        # the same integral of u as the state-family oracle is fitted on
        out["iu"] = P._integral_u(run)
    return out


def predict(run, predictor, delay_frames, options=None, warmup=None, signals=None):
    """The causal prediction ``y_p`` of ``run.y`` by ``predictor`` for a delay
    of ``delay_frames``: the filter is run sample by sample in batch
    (``Filter.process``), so ``y_p[k]`` uses samples up to k only (except the
    non-causal oracles, which are fitted on the whole run). A registry predictor whose
    design does not depend on the run is built once per thread and reset before each
    record (:mod:`delaycomp.filterpool`).

    Parameters
    ----------
    run : Run
    predictor : str or filter
        A registry name (:mod:`delaycomp.predictors`) or a built filter.
    delay_frames : int
    options : dict, optional
        Passed to the factory.
    warmup : int, optional
        Warm-up frames (the oracle's fitting window starts there).
    signals : dict, optional
        The run's input signals by name, as :func:`run_signals` returns them
        (pass them when predicting the same run many times).

    Returns
    -------
    ndarray
    """
    n = int(delay_frames)
    if n != delay_frames or n < 1:
        raise DesignError(f"delay_frames must be a whole number >= 1, got {delay_frames!r}")
    opts = dict(options or {})
    if isinstance(predictor, str):
        if warmup is None:
            warmup = warmup_frames(n, run.frame_s)
        opts.setdefault("start", int(warmup))
        # a filter whose design does not depend on the run is built once per thread (reset below)
        f = filterpool.make(predictor, run.frame_s, n, run, opts)
    else:
        f = predictor
    sig = run_signals(run) if signals is None else signals
    args = []
    for name in f.inputs:
        v = sig.get(name)
        if v is None:
            raise P.PredictorUnavailable(f"predictor needs signal {name!r}, which run {run.name!r} does not have")
        args.append(v)
    if hasattr(f, "reset"):
        f.reset()
    return np.asarray(f.process(*args), dtype=float)


def compensate(y_p, delay_frames):
    """``y_c(k) = y_p(k - n)``: the prediction delayed by t_d (the offline
    stand-in for the transport delay, Sec. 5.1). The first n samples hold
    ``y_p[0]`` (the delay line primed with the first sample)."""
    n = int(delay_frames)
    y_p = np.asarray(y_p, dtype=float)
    out = np.empty_like(y_p)
    out[n:] = y_p[: y_p.size - n]
    out[:n] = y_p[0]
    return out


class RunContext:
    """Per-run cached analysis: the smooth fit of the undelayed signal
    (Sec. 5.1), its spline for alignment, and per-delay window bases."""

    def __init__(self, run, n_sines=13, poly_order=4, refine=True):
        self.run = run
        self.fit = M.fit_smooth(run.t, run.y, n_sines=n_sines, poly_order=poly_order, refine=refine)
        self.spline = M.index_spline(run.y)
        self._wb = {}
        self._rb = None
        self._welch = {}
        self._md = None
        self._signals = None

    @property
    def signals(self):
        """The run's input signals by name (:func:`run_signals`), shared by every
        prediction of the run (the integral of u is computed once)."""
        if self._signals is None:
            self._signals = run_signals(self.run)
        return self._signals

    @property
    def spike_reference(self):
        """``md(k)`` of Eq. (4.1) for the run's y (shared by every prediction)."""
        if self._md is None:
            self._md = M._spike_reference(self.run.y, "running")
        return self._md

    def window_basis(self, start):
        """The smooth fit's basis over samples ``start:`` (one full-run basis, a view
        per window)."""
        if start not in self._wb:
            if self._rb is None:
                self._rb = M._RunBasis(self.fit, self.run.t)
            self._wb[start] = self._rb.window(start)
        return self._wb[start]

    def welch_reference(self, start, nperseg=512):
        """The undelayed signal's Welch spectra over samples ``start:``, shared by every
        predictor's :func:`metrics.frequency_error` at that window."""
        key = (start, nperseg)
        if key not in self._welch:
            self._welch[key] = M._WelchReference(self.run.y[start:], self.run.frame_s, nperseg)
        return self._welch[key]


def _nan_record():
    return {k: math.nan for k in (
        "gain_error_index", "gain_error_normalized", "gain_error_rms", "gain_error_fit", "fit_floor",
        "gain_error_aligned", "effective_prediction_ms", "effective_prediction_align_ms", "max_spike_ratio")} | {
        "spike_count": -1, "spike_events": -1}


@naming_run
def evaluate_run(run, predictors=None, delays_frames=(3, 6, 12, 17), warmup_s=None, options=None,
                 spike_mu=DEFAULT_SPIKE_MU, context=None, spectra=False, on_result=None, specs=None):
    """Evaluate predictors on one run at several delays (Sec. 5.2 protocol).

    For each delay n (whole frames) and predictor: ``y_p`` causally
    (:func:`predict`), ``y_c = y_p(k - n)`` (:func:`compensate`), and over the
    window after the warm-up (:func:`warmup_frames`):

    - ``gain_error_index``: E of Eq. (5.1), ``sum (y_c - y)^2``;
    - ``gain_error_normalized``: E / E of the uncompensated ``y(k - n)``;
    - ``gain_error_rms``: ``sqrt(E / N)``;
    - ``gain_error_fit``: the report's separated gain error (Sec. 5.1), E
      between ``y_c`` and its own smooth fit; ``fit_floor`` is the same for
      the undelayed ``y`` (what the fit cannot represent, a floor shared by
      every predictor); ``fit_r2`` is the fraction of y's variance the smooth fit
      explains (method (a) below is unreliable when it is low);
    - ``gain_error_aligned``: E between ``y_c`` and ``y`` shifted by the
      least-squares alignment (gain distortion with the phase error removed);
    - ``effective_prediction_ms``: the report's method, shift of the smooth
      fit of ``y_c`` against the fit of ``y`` (:func:`metrics.fit_shift`);
    - ``effective_prediction_align_ms``: least-squares time alignment;
    - ``spike_count``, ``spike_events``, ``max_spike_ratio``: Eq. (4.1) on
      ``y_p`` with ``mu = spike_mu``.

    A delay's predictions are scored together (:func:`delaycomp.metrics_batch.delay_metrics`:
    the same numbers as the per-prediction functions of :mod:`delaycomp.metrics`, bit for
    bit, at a fraction of their fixed cost).

    Predictors that cannot be built for this run (missing implementation or
    signal) give a record with NaN metrics and the reason in ``error``.
    ``specs`` maps further predictor names (e.g. saved designs,
    :func:`delaycomp.predictors.design_spec`) to their
    :class:`~delaycomp.predictors.PredictorSpec`.

    Returns
    -------
    list of dict
        One record per (delay, predictor), keys :data:`RECORD_KEYS` (and
        ``freq`` with a :class:`metrics.FrequencyError` if ``spectra``).
    """
    predictors = list(predictors or P.names())
    opts = dict(options or {})
    ctx = context or RunContext(run)
    y = run.y
    T = run.frame_s
    out = []
    for n in delays_frames:
        n = int(n)
        w0 = warmup_frames(n, T, warmup_s)
        if w0 >= run.n - 20:
            raise DataError(f"{run.source}: run too short ({run.n} frames) for a warm-up of {w0} frames at {n} frames of delay")
        y_w = y[w0:]
        e_unc = M.error_index(compensate(y, n)[w0:], y_w)
        wb = ctx.window_basis(w0)
        fit_floor = M.error_index(y_w, wb.B @ ctx.fit.coef)
        # predict every predictor of the delay, then score them together (metrics_batch)
        pending = []
        for name in predictors:
            spec = specs[name] if specs and name in specs else P.get(name)
            rec = {
                "file": str(run.meta.get("source", run.name)),
                "run": run.name,
                "predictor": name,
                "family": spec.family,
                "causal": spec.causal,
                "delay_frames": n,
                "delay_ms": n * T * 1e3,
                "frame_ms": T * 1e3,
                "warmup_frames": w0,
                "n_samples": int(run.n - w0),
                "fit_r2": ctx.fit.r2,
                "error": "",
            }
            try:
                if specs and name in specs:
                    y_p = predict(run, spec.factory(T, n, run, {**opts, "start": w0}), n, signals=ctx.signals)
                else:
                    y_p = predict(run, name, n, {**opts, "start": w0}, warmup=w0, signals=ctx.signals)
            except P.PredictorUnavailable as e:
                rec.update(_nan_record())
                rec["error"] = str(e)
                pending.append((rec, None))
                continue
            pending.append((rec, y_p))
        scores = iter(MB.delay_metrics(ctx, n, w0, [y_p for _, y_p in pending if y_p is not None],
                                       spike_mu=spike_mu, spectra=spectra))
        for rec, y_p in pending:
            if y_p is not None:
                m = next(scores)
                E, nfin = m["E"], m["nfin"]
                rec.update(
                    gain_error_index=E,
                    gain_error_normalized=E / e_unc if e_unc > 0 else math.nan,
                    gain_error_rms=math.sqrt(E / nfin) if nfin else math.nan,
                    gain_error_fit=m["gain_error_fit"],
                    fit_floor=fit_floor,
                    gain_error_aligned=m["align_residual"],
                    effective_prediction_ms=m["p_fit_s"] * 1e3,
                    effective_prediction_align_ms=(n - m["align_shift_frames"]) * T * 1e3,
                    spike_count=m["spike_count"],
                    spike_events=m["spike_events"],
                    max_spike_ratio=m["max_spike_ratio"],
                )
                if spectra:
                    rec["freq"] = m["freq"]
            out.append(rec)
            if on_result:
                on_result(rec)
    return out


# ---------------------------------------------------------------------------
# sweeps
# ---------------------------------------------------------------------------
def _single_thread_blas():
    """Every BLAS pool (numpy's and scipy's OpenBLAS) single-threaded inside, restored
    after: the small dense solves here are several times faster without OpenBLAS
    threads, and the sweep parallelizes over processes instead
    (:func:`delaycomp.threads.single_thread_blas`)."""
    return single_thread_blas()


def _worker_init():
    """Initializer of a sweep's worker process: BLAS single-threaded for good, warnings
    silenced (the records carry the failures)."""
    limit_blas_threads(1)
    warnings.simplefilter("ignore")


def _run_delays(run, delays_frames, delays_ms):
    """The delays (frames) evaluated on ``run`` and ``{frames: ms asked}`` (empty when asked in frames)."""
    if delays_frames is not None:
        return tuple(int(d) for d in delays_frames), {}
    requested = {}
    for d in delays_ms:
        requested.setdefault(delay_frames_from_ms(d, run.frame_s), float(d))
    return tuple(sorted(requested)), requested


def _unit(item, predictors, delays_frames, delays_ms, warmup_s, options, spike_mu, spectra, specs=None):
    """One task of :func:`evaluate`: load the run (a source is loaded here, in the worker:
    the client never holds its arrays), evaluate it; returns ``(records, delays)``."""
    from .runsource import load_run

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run = load_run(item)
        delays, requested = _run_delays(run, delays_frames, delays_ms)
        records = evaluate_run(run, predictors, delays, warmup_s, options, spike_mu, spectra=spectra, specs=specs)
    for rec in records:
        # what was asked before the snapping to whole frames (None when asked in frames)
        rec["delay_ms_requested"] = requested.get(rec["delay_frames"])
    return records, delays


@dataclass(frozen=True, eq=False)
class Evaluation:
    """Results of a sweep: one record per (run, delay, predictor).

    Attributes
    ----------
    records : tuple of dict
        Keys :data:`RECORD_KEYS`.
    predictors : tuple of str
    config : dict
        Warm-up, mu, options, requested delays, and under ``delays_frames``
        the delays evaluated per run (the same for runs of equal frame).
    """

    records: tuple
    predictors: tuple
    config: dict = field(default_factory=dict)

    def to_pandas(self):
        """The tidy table (one row per run, delay and predictor)."""
        import pandas as pd

        rows = [{k: r.get(k) for k in RECORD_KEYS} for r in self.records]
        return pd.DataFrame(rows, columns=list(RECORD_KEYS))

    def to_records(self):
        """Records as JSON-able dicts (NaN as None)."""
        out = []
        for r in self.records:
            d = {}
            for k in RECORD_KEYS:
                v = r.get(k)
                if isinstance(v, (float, np.floating)):
                    v = None if not math.isfinite(v) else float(v)
                elif isinstance(v, np.integer):
                    v = int(v)
                d[k] = v
            out.append(d)
        return out

    def to_json(self, indent=None):
        import json

        return json.dumps(self.to_records(), indent=indent)

    def summary(self, metrics=("effective_prediction_ms", "gain_error_index", "gain_error_normalized",
                               "effective_prediction_align_ms", "gain_error_fit", "gain_error_aligned",
                               "spike_count", "max_spike_ratio")):
        """Mean and standard deviation across runs per (delay, predictor): the
        layout of Tables 5.1-5.6 (columns ``<metric>_mean``, ``<metric>_std``,
        ``runs``)."""
        df = self.to_pandas()
        df = df[df["error"] == ""]
        g = df.groupby(["delay_frames", "predictor"], sort=False)
        agg = g[list(metrics)].agg(["mean", "std"])
        agg.columns = [f"{a}_{b}" for a, b in agg.columns]
        agg["runs"] = g.size()
        agg["delay_ms"] = g["delay_ms"].mean()
        agg = agg.reset_index()
        order = {p: i for i, p in enumerate(self.predictors)}
        agg["_o"] = agg["predictor"].map(order)
        return agg.sort_values(["delay_frames", "_o"]).drop(columns="_o").reset_index(drop=True)

    def table(self, metric="gain_error_index", stat="mean"):
        """A wide table: rows delays (ms), columns predictors, cells ``stat`` of
        ``metric`` across runs (Table 5.2 layout for the default)."""
        s = self.summary((metric,))
        t = s.pivot(index="delay_ms", columns="predictor", values=f"{metric}_{stat}")
        return t[[p for p in self.predictors if p in t.columns]]

    def poor_fits(self, r2_min=0.95):
        """``{run: R^2}`` for runs whose smooth fit (Sec. 5.1) explains less than
        ``r2_min`` of y's variance: there the report's effective-prediction
        method is unreliable and the alignment method should be read."""
        out = {}
        for r in self.records:
            v = r.get("fit_r2")
            if v is not None and v == v and v < r2_min:
                out[r["run"]] = float(v)
        return out

    def unavailable(self):
        """``{predictor: reason}`` for predictors that could not be built."""
        out = {}
        for r in self.records:
            if r.get("error"):
                out.setdefault(r["predictor"], r["error"])
        return out


def evaluate(runs, predictors=None, delays_frames=None, delays_ms=None, warmup_s=None, options=None,
             spike_mu=DEFAULT_SPIKE_MU, jobs=2, progress=True, spectra=False, designs=(), cluster=None,
             records_parquet=None, keep_records=True):
    """Sweep predictors x delays x runs, in parallel over processes.

    Parameters
    ----------
    runs : sequence of Run or run source
        The runs, or sources (:mod:`delaycomp.runsource`: e.g. a
        :class:`~delaycomp.runsource.RunFile`, anything with ``name`` and
        ``load()``) loaded by each task in its worker, so that the client holds
        no run's arrays (with ``keep_records=False`` its memory stays flat
        whatever the number of runs; docs/distributed.md).
    predictors : sequence of str, optional
        Registry names (default: all).
    delays_frames : sequence of int, optional
        Delays in whole frames; or give ``delays_ms`` (each rounded to the
        nearest whole frame of each run). Default: ``DEFAULT_DELAYS_MS``.
    delays_ms : sequence of float, optional
        Delays in milliseconds, used when ``delays_frames`` is not given.
    warmup_s : float, optional
        Warm-up excluded from the metrics; default ``2 t_d + 1 s``.
    options : dict, optional
        Factory options: shared keys (``reference_model``, ``w0_rad_s``,
        ``mu``, ``adaptive``: {algorithm: {...}}, ``statespace``: {...}) and
        under ``predictors`` each predictor's own (``{'mcfarland':
        {'w0_rad_s': 2.0}}``, :func:`delaycomp.predictors.own_options`).
        ``reference_model='identified'`` identifies the state-space predictor's model
        on held-out data (:func:`delaycomp.identify.heldout_reference_models`: with
        several runs leave-one-run-out, with one run a time split that scores every
        predictor on the later part only; ``identify``: {order, method, split});
        ``config['identified']`` says what was done.
    designs : sequence of path, optional
        Saved designs scored beside the named predictors, as
        ``design:<file stem>`` (:func:`delaycomp.predictors.design_spec`).
    jobs : int, optional
        Worker processes (default 2; 1 runs in this process).
    cluster : str or distributed.Client, optional
        Run the runs on Dask instead of the process pool: ``'local:N'``, a
        scheduler address ``'tcp://HOST:PORT'``, or a Client/cluster object
        (:func:`delaycomp.backends.parse_cluster`, docs/distributed.md). The
        records are the same bit for bit on every backend; a run whose task
        fails twice stops the sweep with :class:`delaycomp.backends.TaskFailed`.
    records_parquet : path, optional
        A new directory to which each run's records are written as soon as the
        run is done (``part-<i>.parquet``, :mod:`delaycomp.recordstore`).
    keep_records : bool, optional
        Keep the records in the returned Evaluation (default). False, with
        ``records_parquet``, keeps the client's memory flat on big sweeps: the
        Evaluation then has no records (``config['records_parquet']`` names the
        dataset; :func:`delaycomp.recordstore.summary` makes its tables).
    progress : bool, optional
        A rich progress bar on stderr.
    spectra : bool, optional
        Also compute the frequency-domain gain and phase errors (kept in the
        records under ``freq``, not in the table).
    spike_mu : float, optional
        Threshold mu of the spike count |dy_p| / max|dy| >= mu (Sec. 4.1).

    Returns
    -------
    Evaluation
    """
    runs = list(runs)
    if not runs:
        raise DataError("no runs to evaluate")
    predictors = tuple(predictors or P.names())
    for p in predictors:
        P.get(p)
        P.own_options(p, options)  # an option a predictor does not take fails here, once
    run_options = [options] * len(runs)
    identified = None
    if (options or {}).get("reference_model") == "identified" and "state-space" in predictors:
        # held-out identification: each run is scored with a model that never saw it
        from .identify import heldout_reference_models
        from .runsource import load_run

        # the identification needs every run's data here: sources are loaded in this process
        runs = [load_run(r) for r in runs]
        runs, run_options, identified = heldout_reference_models(runs, options, jobs=max(1, int(jobs)))
    specs = {}
    for path in designs:
        s = P.design_spec(path)
        if s.name in specs or s.name in predictors:
            raise DesignError(f"two predictors named {s.name!r}: rename one design file")
        specs[s.name] = s
    predictors = predictors + tuple(specs)
    # the snapping of ms to each run's whole frames is done by the task, where the run is
    if delays_frames is None:
        dms = DEFAULT_DELAYS_MS if delays_ms is None else tuple(delays_ms)
    else:
        dms = None
        for d in delays_frames:
            if int(d) != d or d < 1:
                raise DesignError(f"delays_frames must be whole numbers >= 1, got {d!r}")
        delays_frames = tuple(int(d) for d in delays_frames)
    jobs = max(1, int(jobs))
    if not keep_records and records_parquet is None:
        raise DesignError("keep_records=False needs records_parquet (the records would be lost)")
    # import the design modules (python-control, ~2 s) once here, before forking workers
    from . import mcfarland, statespace  # noqa: F401
    from .backends import run_tasks

    sink = None
    if records_parquet is not None:
        from . import recordstore

        sink = recordstore.prepare_directory(records_parquet)
    results = [()] * len(runs)
    per_run = [()] * len(runs)
    shared = {}  # one tuple of delays per distinct set: the client keeps a pointer per run
    names = [r.name for r in runs]
    prog = _Progress(len(runs), progress)
    args = [(r, predictors, delays_frames, dms, warmup_s, o, spike_mu, spectra, specs)
            for r, o in zip(runs, run_options)]
    # the workers start (the pool forks) on entering run_tasks, before the progress bar starts its thread
    with _single_thread_blas(), run_tasks(_unit, args, names, cluster=cluster, jobs=jobs,
                                          initializer=_worker_init) as tasks, prog:
        for i, (res, delays) in tasks:
            if sink is not None:
                recordstore.write_part(sink, i, res)
            if keep_records:
                results[i] = res
            per_run[i] = shared.setdefault(delays, delays)
            del res
            prog.advance(names[i])
    records = tuple(rec for res in results for rec in res)
    config = {
        "warmup_s": warmup_s,
        "warmup_default": "2 t_d + 1 s" if warmup_s is None else None,
        "spike_mu": spike_mu,
        "delays_ms_requested": list(delays_ms) if delays_ms is not None else None,
        "delays_frames": [list(d) for d in per_run],
        "options": {k: v for k, v in (options or {}).items() if isinstance(v, (str, int, float, bool))},
        "predictor_options": {k: dict(v) for k, v in ((options or {}).get("predictors") or {}).items()},
        "designs": [str(p) for p in designs],
        "runs": names,
    }
    if identified is not None:
        config["identified"] = identified
    if sink is not None:
        config["records_parquet"] = str(sink)
    return Evaluation(records=records, predictors=predictors, config=config)


class _Progress:
    def __init__(self, total, enabled):
        self.total = total
        self.enabled = enabled
        self._p = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._p = Progress(
                TextColumn("evaluating"), BarColumn(), MofNCompleteColumn(), TextColumn("runs"),
                TimeElapsedColumn(), TextColumn("{task.description}"),
                console=Console(stderr=True), transient=True,
            )
            self._p.__enter__()
            self._task = self._p.add_task("", total=self.total)
        return self

    def advance(self, name):
        if self._p is not None:
            self._p.update(self._task, advance=1, description=str(name)[-40:])

    def __exit__(self, *exc):
        if self._p is not None:
            self._p.__exit__(*exc)
        return False
