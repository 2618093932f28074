"""Which compensator, tuned how, for *these* recordings: a cross-validated search
over every causal predictor and its hyperparameters, with a verdict.

The question a simulation engineer brings is not "what is McFarland's E" but
"what do I deploy at my delay, and how much better than nothing is it?".
:func:`tune` answers it per axis:

1. **Candidates** (:func:`candidate_space`): no compensation, the extrapolator
   (Eq. (3.17)), McFarland by sinusoidal tuning over a grid of pass-band edges
   w0 (Eqs. (3.14)-(3.16)), the time-domain least-squares velocity predictor
   fitted on training data (Eqs. (4.10)-(4.12)), spike reduction over a grid
   of mu (Eqs. (4.1)-(4.2)), a phase-lead lead/lag (Eq. (3.2), Tustin), the
   adaptive family over algorithms, taps, forgetting factors and gains
   (Eqs. (4.14)-(4.28)), and the reference-model state-space predictor
   (Sec. 4.5) with the user's model, the format's plant, or a model
   identified on the training data (:mod:`delaycomp.identify`).
2. **Cross-validation that never scores a candidate on data it was fitted
   on.** With several runs the folds are groups of whole runs (leave one run
   out up to :data:`MAX_FOLDS` runs, else that many groups); with one run,
   a time split: fitted on the first half, scored on the second. Every
   predictor runs causally over the whole run (adaptive ones learn online, as
   they would when deployed); a fold's fitted coefficients and identified
   model use its training windows only.
3. **Scores.** ``gain_error_normalized`` = validation E (Eq. (5.1)) pooled
   over the validation windows / the same for no compensation (so 1 = no
   better than none, 0.1 = a tenth of the error). The bound is the
   fixed-coefficient oracle (:func:`delaycomp.predictors.oracle_velocity_coefficients`
   with the most taps of any candidate, fitted non-causally on each validation
   window): no fixed velocity-history predictor of that many taps can beat it there. The recommendation is the candidate
   with the lowest cross-validated score; because picking the minimum of many
   scores flatters it, the *procedure* is also scored by nested
   cross-validation (``nested_gain_error_normalized``: in each fold the
   candidate best on that fold's training windows -- fitted on their first
   halves and scored on their second halves, so that an in-sample fit cannot
   win -- scored on the fold's validation windows).

All scoring reuses the offline protocol of :mod:`delaycomp.evaluate`
(:func:`~delaycomp.evaluate.predict`, :func:`~delaycomp.evaluate.compensate`,
the warm-up of :func:`~delaycomp.evaluate.warmup_frames`).
"""

import json
import math
import os
import warnings
from dataclasses import dataclass, field
from functools import partial

import numpy as np

from . import filters as F
from . import metrics as M
from . import predictors as P
from .adaptive import causal_regressors
from .errors import DataError, DesignError
from .leadlag import leadlag_filter
from .mcfarland import sinusoidal_filter
from .evaluate import compensate, delay_frames_from_ms, predict, run_signals, warmup_frames
from .runs import Run

__all__ = [
    "Candidate",
    "CandidateScore",
    "AxisTune",
    "TuneResult",
    "candidate_space",
    "tune_axis",
    "tune",
    "tune_delays",
    "validation_predictions",
    "MAX_FOLDS",
    "CLOSE_FRACTION",
    "COST_NS",
]

#: Most cross-validation folds; more runs are grouped into this many folds.
MAX_FOLDS = 10

#: Candidates (besides the defaults) whose effective prediction and spikes are computed.
DETAILED = 12

#: A cheaper candidate within this fraction of the recommendation's score is named.
CLOSE_FRACTION = 0.05

#: Approximate cost per sample (ns, one channel, batch) on the reference 2-core
#: machine, from bench/filters.py and bench/adaptive.py; used only to rank
#: candidates of nearly equal error and to name a cheaper alternative.
COST_NS = {
    "none": 4.0,
    "extrapolator": 5.4,
    "mcfarland": 6.5,
    "td-ls": 6.5,
    "leadlag": 5.8,
    "spike_reduction": 6.0,  # added to the inner predictor's cost
    "state-space": 9.3,
    "lms": 22.0,
    "sa": 22.0,
    "sa-forgetting": 22.0,
    "kaczmarz": 22.0,
    "robbins-monro": 22.0,
    "rls": 38.0,
    "rls-forgetting": 39.0,
    "rls-cusum": 45.0,
}


# ---------------------------------------------------------------------------
# candidates
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class Candidate:
    """One predictor with fixed hyperparameters.

    Attributes
    ----------
    predictor : str
        Family name as in the registry (``'mcfarland'``, ``'rls-forgetting'``,
        ``'td-ls'``, ``'state-space'``...).
    params : dict
        The hyperparameters, JSON-able.
    family : str
        ``'none'``, ``'velocity'``, ``'leadlag'`` or ``'state'``.
    cost_ns : float
        Approximate runtime cost per sample (:data:`COST_NS`).
    fitted : bool
        True if the candidate is fitted on training data (its build needs the
        fold's training windows).
    default : bool
        True for the predictors at their documented defaults (what
        ``delaycomp evaluate`` runs by name).
    build : callable
        ``build(frame_s, delay_frames, train) -> filter``; ``train`` is a list
        of training windows ``(run, start, stop)`` (ignored unless fitted).
    """

    predictor: str
    params: dict
    family: str
    cost_ns: float
    fitted: bool = False
    default: bool = False
    build: object = field(default=None, repr=False, compare=False)

    @property
    def label(self):
        """``'rls-forgetting (lambda 0.995, 3 taps)'``: name and parameters for people."""
        if not self.params:
            return self.predictor
        parts = []
        for k, v in self.params.items():
            if k == "taps":
                parts.append(f"{v} taps")
            elif k == "model" and isinstance(v, str):
                parts.append(f"model {v}")
            elif k == "inner":
                parts.append(str(v))
            elif isinstance(v, float):
                parts.append(f"{k} {v:.4g}")
            else:
                parts.append(f"{k} {v}")
        return f"{self.predictor} ({', '.join(parts)})"


# Candidate builders: module functions bound with functools.partial, so that
# candidates (and results) pickle for worker processes.
def _build_none(T, n, train):
    return F.DelayLine(0)


def _build_extrapolator(T, n, train):
    return F.Extrapolator(n * T)


def _build_mcfarland(w0, T, n, train):
    return sinusoidal_filter(n * T, T, w0_rad_s=w0)


def _build_spike(inner_build, mu, T, n, train):
    return F.SpikeReduction(inner_build(T, n, train), mu=mu)


def _build_adaptive(algorithm, taps, opts, T, n, train):
    return F.AdaptivePredictor(algorithm, n, taps=taps, **opts)


def _build_change_detecting(T, n, train):
    from .change import registry_predictor

    return registry_predictor(T, n)


def _build_leadlag(ratio, T, n, train):
    # A phase-lead approximation of e^{s t_d}: (1 + (t_d + a) s) / (1 + a s), a = ratio t_d:
    # unit DC gain, phase lead ~ t_d w at low frequency, high-frequency gain 1 + 1/ratio.
    td = n * T
    a = ratio * td
    return leadlag_filter(td + a, a, T)


def _window_rows(run, n, taps, a, b):
    """Normal equations of the causal td-LS regression (Eqs. (4.10)-(4.12))
    over the rows whose target y(k) lies in [a, b)."""
    A, rhs, k = causal_regressors(_hold(run.y), _hold(run.dy), n, taps)
    sel = (k >= a) & (k < b)
    A, rhs = A[sel], rhs[sel]
    return A.T @ A, A.T @ rhs, int(sel.sum())


def _hold(x):
    return P._hold(np.asarray(x, dtype=float))


class _Cache(dict):
    """A per-process memo keyed by object ids: it pickles empty, so that a worker
    process never reads another process's ids."""

    def __reduce__(self):
        return (type(self), ())


def _normal_equations(cache, run, n, taps, a, b):
    key = (id(run), n, taps, a, b)
    if key not in cache:
        cache[key] = _window_rows(run, n, taps, a, b)
    return cache[key]


def _build_td_ls(taps, cache, T, n, train):
    AtA = np.zeros((taps, taps))
    Atb = np.zeros(taps)
    rows = 0
    for run, a, b in train:
        G, g, r = _normal_equations(cache, run, n, taps, a, b)
        AtA += G
        Atb += g
        rows += r
    if rows < 4 * taps:
        raise P.PredictorUnavailable(f"td-ls: only {rows} training rows for {taps} coefficients")
    theta = np.linalg.lstsq(AtA, Atb, rcond=None)[0]
    return F.McFarland(theta, delay_s=n * T, frame_s=T, design="td-ls (Eqs. (4.10)-(4.12)) on training data")


def _slice(run, a, b):
    sl = slice(int(a), int(b))
    return Run(run.t[sl], run.y[sl], run.dy[sl], None if run.ddy is None else run.ddy[sl],
               None if run.u is None else run.u[sl], frame_s=run.frame_s, name=f"{run.name}[{a}:{b}]",
               meta={k: v for k, v in run.meta.items() if k in ("source", "format")})


def _build_identified(order, cache, T, n, train):
    try:
        from .identify import identify
    except ImportError:
        raise P.PredictorUnavailable("state-space (identified): delaycomp.identify is not available") from None
    key = (tuple((id(r), a, b) for r, a, b in train), order)
    if key not in cache:
        pieces = [_slice(r, a, b) for r, a, b in train]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                cache[key] = identify(pieces, order=order)
            except (DataError, DesignError) as e:
                cache[key] = e
    ident = cache[key]
    if isinstance(ident, Exception):
        raise P.PredictorUnavailable(f"state-space (identified): {ident}")
    from .statespace import reference_model_predictor

    try:
        return reference_model_predictor((list(ident.num), list(ident.den)), n * T, frame_s=T).to_filter()
    except DesignError as e:
        raise P.PredictorUnavailable(f"state-space (identified): {e}") from None


def _build_refmodel(model, T, n, train):
    from .statespace import reference_model_predictor

    try:
        return reference_model_predictor(model, n * T, frame_s=T).to_filter()
    except DesignError as e:
        raise P.PredictorUnavailable(f"state-space ({model}): {e}") from None


def candidate_space(frame_s, delay_frames, *, has_u=False, reference_models=(), identify=True, quick=False):
    """Every candidate :func:`tune` scores, for one frame and delay.

    Parameters
    ----------
    frame_s : float
        Frame T, s.
    delay_frames : int
        Delay n in frames (t_d = n T).
    has_u : bool, optional
        The runs carry y'' and the control input u (needed by the state-space
        predictor).
    reference_models : sequence, optional
        State-space reference models to try (library names, files, (num, den)).
    identify : bool, optional
        Also try the state-space predictor with a model identified on each
        fold's training data (needs ``has_u``).
    quick : bool, optional
        A reduced grid (for tests and smoke runs).

    Returns
    -------
    list of Candidate
    """
    T = float(frame_s)
    n = int(delay_frames)
    td = n * T
    out = [
        Candidate("none", {}, "none", COST_NS["none"], default=True, build=_build_none),
        Candidate("extrapolator", {}, "velocity", COST_NS["extrapolator"], default=True,
                  build=_build_extrapolator),
    ]
    # McFarland's w0: its default 6 pi (3 Hz) and a grid below and above. Eq. (3.16)
    # needs w0 T < pi; other values are skipped.
    w0s = (P.MCFARLAND_W0_RAD_S, 1.0, 3.0, 8.0) if quick else (P.MCFARLAND_W0_RAD_S, 0.5, 1.0, 2.0, 3.0, 5.0, 8.0, 12.0, 30.0)
    mcf = []
    for w0 in w0s:
        try:
            sinusoidal_filter(td, T, w0_rad_s=w0)
        except DesignError:
            continue
        c = Candidate("mcfarland", {"w0_rad_s": round(w0, 4)}, "velocity", COST_NS["mcfarland"],
                      default=w0 == P.MCFARLAND_W0_RAD_S, build=partial(_build_mcfarland, w0))
        mcf.append(c)
    out += mcf
    cache = _Cache()
    tdls = [Candidate("td-ls", {"taps": m}, "velocity", COST_NS["td-ls"], fitted=True, build=partial(_build_td_ls, m, cache))
            for m in ((3,) if quick else (2, 3, 4, 6))]
    out += tdls
    mus = (2.5,) if quick else (1.5, 2.5, 4.0)
    for inner in mcf + tdls:
        for mu in mus:
            out.append(Candidate(
                "mcfarland-sr" if inner.predictor == "mcfarland" else "td-ls-sr",
                {**inner.params, "mu": mu}, "velocity", inner.cost_ns + COST_NS["spike_reduction"],
                fitted=inner.fitted, default=inner.default and mu == P.SPIKE_MU, build=partial(_build_spike, inner.build, mu)))
    for ratio in ((0.5,) if quick else (0.25, 0.5, 1.0, 2.0)):
        out.append(Candidate("leadlag", {"tau_d_over_td": ratio}, "leadlag", COST_NS["leadlag"], build=partial(_build_leadlag, ratio)))
    # adaptive family: defaults (3 taps, documented options) first, then the grid
    adaptive = [("rls", {}), ("rls-forgetting", {}), ("kaczmarz", {}), ("sa", {}), ("sa-forgetting", {}),
                ("lms", {}), ("robbins-monro", {})]
    grid = [] if quick else (
        [("rls-forgetting", {"lambda": lam}) for lam in (0.95, 0.98, 0.995, 0.999)]
        + [("sa-forgetting", {"lambda": lam}) for lam in (0.98, 0.995)]
        + [("kaczmarz", {"relaxation": r}) for r in (0.3,)]
        + [("lms", {"mu": mu}) for mu in (0.01, 0.2, 1.0)]
        + [("robbins-monro", {"gain_a": a, "gain_c": c}) for a, c in ((10.0, 1.0), (1.0, 0.6))]
    )
    for name, opts in adaptive + grid:
        for m in ((3,) if (quick or name not in ("rls", "rls-forgetting")) else (2, 3, 4, 6)):
            if quick and opts:
                continue
            alg = name.replace("-", "_")
            cost = COST_NS[name] * (1.0 if m <= 3 else (m / 3.0) ** 2 if name.startswith("rls") else m / 3.0)
            out.append(Candidate(name, {**opts, "taps": m}, "velocity", cost,
                                 default=(not opts and m == 3), build=partial(_build_adaptive, alg, m, dict(opts))))
    # the change-detecting RLS (the report's future research, delaycomp.change) at its defaults
    out.append(Candidate("rls-cusum", {}, "velocity", COST_NS["rls-cusum"], default=True, build=_build_change_detecting))
    if has_u:
        for model in reference_models:
            # a file is named by its file name, a library model by its name
            label = os.path.basename(model) if isinstance(model, str) else "given"
            out.append(Candidate("state-space", {"model": label}, "state", COST_NS["state-space"],
                                 default=True, build=partial(_build_refmodel, model)))
        if identify:
            out.append(Candidate("state-space", {"model": "identified"}, "state", COST_NS["state-space"],
                                 fitted=True, build=partial(_build_identified, "auto", _Cache())))
    return out


# ---------------------------------------------------------------------------
# results
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class CandidateScore:
    """A candidate's cross-validated scores.

    Attributes
    ----------
    candidate : Candidate
    gain_error_normalized : float
        Validation E / validation E of no compensation, pooled over folds
        (NaN if the candidate could not be built).
    fold_gain_error_normalized : tuple of float
        The same per fold.
    effective_prediction_ms : float
        Mean over the validation windows of the effective prediction by
        least-squares time alignment (:func:`delaycomp.metrics.time_alignment`;
        the report's smooth-fit method needs a fit the user's data may not allow).
        Computed for the :data:`DETAILED` best candidates and the defaults
        (NaN for the others).
    spikes_per_min : float
        Frames with r_d >= mu (Eq. (4.1)) per minute of validation data (as
        ``effective_prediction_ms``, NaN where not computed).
    error : str
        Why the candidate could not be built ('' if it could).
    """

    candidate: Candidate
    gain_error_normalized: float
    fold_gain_error_normalized: tuple
    effective_prediction_ms: float
    spikes_per_min: float
    error: str = ""

    def to_dict(self):
        """JSON-able record (NaN as None)."""
        return {
            "predictor": self.candidate.predictor,
            "label": self.candidate.label,
            "params": dict(self.candidate.params),
            "family": self.candidate.family,
            "fitted": self.candidate.fitted,
            "default": self.candidate.default,
            "cost_ns": self.candidate.cost_ns,
            "gain_error_normalized": _num(self.gain_error_normalized),
            "fold_gain_error_normalized": [_num(x) for x in self.fold_gain_error_normalized],
            "effective_prediction_ms": _num(self.effective_prediction_ms),
            "spikes_per_min": _num(self.spikes_per_min),
            "error": self.error,
        }


def _num(x):
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


@dataclass(frozen=True)
class AxisTune:
    """The search on one axis at one delay.

    Attributes
    ----------
    axis : str
    delay_ms_requested : float
    delay_frames : int
        The delay snapped to whole frames, ``round(delay_ms / frame)``.
    delay_ms : float
        ``delay_frames * frame_s * 1000``.
    frame_s : float
    runs : tuple of str
    scheme : str
        How the data was split (``'leave-one-run-out (k folds)'``,
        ``'grouped k-fold'``, ``'time split'``).
    scores : tuple of CandidateScore
        Every candidate, best first (unbuildable ones last).
    recommended : CandidateScore
    design : dict
        The recommended predictor's runtime JSON design, refitted on all the
        data when the candidate is fitted.
    bound_gain_error_normalized : float
        The fixed-coefficient oracle on the validation windows, with as many
        velocity taps as the most of any candidate (6 in the full grid).
    bound_state_gain_error_normalized : float or None
        The state-family oracle (y, y', y'', u, integral u) where the runs have u.
    nested_gain_error_normalized : float
        The selection procedure scored by nested cross-validation.
    best_default : CandidateScore
        The best predictor at its documented defaults.
    mcfarland_default : CandidateScore or None
        McFarland with w0 = 6 pi rad/s.
    cheaper : CandidateScore or None
        The cheapest candidate within :data:`CLOSE_FRACTION` of the recommendation.
    warnings : tuple of str
    """

    axis: str
    delay_ms_requested: float
    delay_frames: int
    delay_ms: float
    frame_s: float
    runs: tuple
    scheme: str
    scores: tuple
    recommended: CandidateScore
    design: dict
    bound_gain_error_normalized: float
    bound_state_gain_error_normalized: object
    nested_gain_error_normalized: float
    best_default: CandidateScore
    mcfarland_default: object
    cheaper: object
    warnings: tuple

    @property
    def verdict(self):
        """One sentence a person can act on."""
        r = self.recommended
        e = r.gain_error_normalized
        head = (f"{self.axis} at {self.delay_ms:.4g} ms ({self.delay_frames} frames of {self.frame_s * 1e3:.4g} ms): "
                f"use {r.candidate.label}")
        if r.candidate.predictor == "none":
            return head + ": every predictor tried is worse than no compensation on this data"
        parts = [f"{e:.2g} of the uncompensated error"]
        b = self.bound_gain_error_normalized
        if b == b and b > 0:
            parts.append(f"{e / b:.2g}x the fixed-coefficient bound")
        m = self.mcfarland_default
        if m is not None and m.gain_error_normalized == m.gain_error_normalized:
            mv = m.gain_error_normalized
            if mv > 1:
                parts.append(f"McFarland at defaults would be {mv:.2g}x worse than none")
            else:
                parts.append(f"McFarland at defaults {mv:.2g} ({mv / e:.2g}x this error)")
        return head + ": " + "; ".join(parts)

    def to_dict(self):
        """JSON-able summary (the ``--json`` object of one axis)."""
        return {
            "axis": self.axis,
            "delay_ms_requested": self.delay_ms_requested,
            "delay_frames": self.delay_frames,
            "delay_ms": self.delay_ms,
            "frame_s": self.frame_s,
            "runs": list(self.runs),
            "scheme": self.scheme,
            "recommended": self.recommended.candidate.predictor,
            "recommended_label": self.recommended.candidate.label,
            "recommended_params": dict(self.recommended.candidate.params),
            "gain_error_normalized": _num(self.recommended.gain_error_normalized),
            "nested_gain_error_normalized": _num(self.nested_gain_error_normalized),
            "bound_gain_error_normalized": _num(self.bound_gain_error_normalized),
            "bound_state_gain_error_normalized": _num(self.bound_state_gain_error_normalized),
            "best_default": self.best_default.candidate.label,
            "best_default_gain_error_normalized": _num(self.best_default.gain_error_normalized),
            "mcfarland_default_gain_error_normalized": (
                _num(self.mcfarland_default.gain_error_normalized) if self.mcfarland_default else None),
            "cheaper": self.cheaper.candidate.label if self.cheaper else None,
            "verdict": self.verdict,
            "warnings": list(self.warnings),
            "design": self.design,
            "candidates": [s.to_dict() for s in self.scores],
        }


@dataclass(frozen=True)
class TuneResult:
    """:func:`tune` on one or more axes.

    Attributes
    ----------
    axes : tuple of AxisTune
    """

    axes: tuple

    @property
    def design(self):
        """The deployable design: one axis's design, or a ``bank`` of one
        channel per axis (``{"kind": "bank", "names": [...], "channels": [...]}``,
        accepted by the C ABI and :func:`delaycomp.filters.load_filter`)."""
        if len(self.axes) == 1:
            return self.axes[0].design
        return {"kind": "bank", "names": [a.axis for a in self.axes], "channels": [a.design for a in self.axes]}

    def verdicts(self):
        """The verdict lines, one per axis."""
        return [a.verdict for a in self.axes]

    def to_dict(self):
        """The ``--json`` object: ``recommended`` (a name, or axis -> name), ``design``,
        ``candidates`` and ``bound_gain_error_normalized`` (of the first axis, or
        axis -> value), and ``axes`` with every detail."""
        one = len(self.axes) == 1
        a0 = self.axes[0]
        return {
            "recommended": a0.recommended.candidate.predictor if one else {
                a.axis: a.recommended.candidate.predictor for a in self.axes},
            "design": self.design,
            "verdict": self.verdicts(),
            "delay_ms": a0.delay_ms,
            "delay_frames": a0.delay_frames,
            "gain_error_normalized": (_num(a0.recommended.gain_error_normalized) if one else {
                a.axis: _num(a.recommended.gain_error_normalized) for a in self.axes}),
            "bound_gain_error_normalized": (_num(a0.bound_gain_error_normalized) if one else {
                a.axis: _num(a.bound_gain_error_normalized) for a in self.axes}),
            "candidates": ([s.to_dict() for s in a0.scores] if one else {
                a.axis: [s.to_dict() for s in a.scores] for a in self.axes}),
            "axes": [a.to_dict() for a in self.axes],
        }

    def write_design(self, path):
        """Write :attr:`design` as JSON to ``path``."""
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(self.design, fh, indent=2)
            fh.write("\n")
        return path


# ---------------------------------------------------------------------------
# the search
# ---------------------------------------------------------------------------
def _folds(runs, n):
    """Validation windows and folds: ``(scheme, windows, folds)`` where windows
    are ``(run_index, start, stop)`` and each fold is ``(train_ids, val_ids)``
    of window indices."""
    T = runs[0].frame_s
    w0 = warmup_frames(n, T)
    if len(runs) == 1:
        r = runs[0]
        split = w0 + (r.n - w0) // 2
        if split - w0 < 60 or r.n - split < 60:
            raise DataError(f"{r.source}: too short ({r.n} frames) to split into training and validation halves "
                            f"after a warm-up of {w0} frames")
        windows = [(0, w0, split), (0, split, r.n)]
        return "time split (fitted on the first half, scored on the second)", windows, [((0,), (1,))]
    for r in runs:
        if r.n - w0 < 60:
            raise DataError(f"{r.source}: too short ({r.n} frames) for a warm-up of {w0} frames at {n} frames of delay")
    windows = [(i, w0, r.n) for i, r in enumerate(runs)]
    k = min(len(runs), MAX_FOLDS)
    groups = [tuple(range(j, len(runs), k)) for j in range(k)]
    folds = [(tuple(i for i in range(len(runs)) if i not in g), g) for g in groups]
    scheme = (f"leave-one-run-out ({k} folds)" if k == len(runs)
              else f"grouped {k}-fold over {len(runs)} runs (run i in fold i mod {k})")
    return scheme, windows, folds


class _Scorer:
    """Predictions and window errors of the candidates on one axis."""

    def __init__(self, runs, n, windows, mu):
        self.runs = runs
        self.n = n
        self.windows = windows
        self.mu = mu
        self.T = runs[0].frame_s
        self.e_none = np.array([self._e(compensate(runs[i].y, n), i, a, b) for i, a, b in windows])
        self.minutes = np.array([(b - a) * self.T / 60.0 for _, a, b in windows])
        self._splines = {}
        self._signals = {}

    def _e(self, y_c, i, a, b):
        return M.error_index(y_c[a:b], self.runs[i].y[a:b])

    def spline(self, i):
        if i not in self._splines:
            self._splines[i] = M.index_spline(self.runs[i].y)
        return self._splines[i]

    def signals(self, i):
        if i not in self._signals:
            self._signals[i] = run_signals(self.runs[i])
        return self._signals[i]

    def score(self, filt, wids, detail_ids=()):
        """E per window of ``filt`` (and, for the windows in ``detail_ids``, the
        effective prediction and the spike frames)."""
        by_run = {}
        for w in wids:
            by_run.setdefault(self.windows[w][0], []).append(w)
        E = {}
        eff = {}
        spk = {}
        for i, ws in by_run.items():
            run = self.runs[i]
            y_p = predict(run, filt, self.n, signals=self.signals(i))
            y_c = compensate(y_p, self.n)
            for w in ws:
                _, a, b = self.windows[w]
                E[w] = self._e(y_c, i, a, b)
                if w in detail_ids:
                    try:
                        al = M.time_alignment(y_c, run.y, self.n, a, b, spline=self.spline(i))
                        eff[w] = (self.n - al.shift_frames) * self.T * 1e3
                    except DataError:
                        eff[w] = math.nan
                    spk[w] = M.spikes(y_p, run.y, mu=self.mu, start=max(a - self.n, 0), stop=max(b - self.n, 0)).count
        return E, eff, spk

    def train_windows(self, wids):
        return [(self.runs[self.windows[w][0]], self.windows[w][1], self.windows[w][2]) for w in wids]


def _rank(s):
    g = s.gain_error_normalized
    # unscored last; ties (to 1e-9 relative) go to the cheaper candidate
    return (0 if g == g else 1, float(f"{g:.9g}") if g == g else 0.0, s.candidate.cost_ns)


def _check_runs(runs):
    runs = list(runs)
    if not runs:
        raise DataError("no runs to tune on")
    T = runs[0].frame_s
    for r in runs[1:]:
        if abs(r.frame_s - T) > 1e-9 * T:
            raise DataError(f"{r.source}: frame {r.frame_s * 1e3:.6g} ms differs from {runs[0].source}'s "
                            f"{T * 1e3:.6g} ms; tune runs of one frame together (resample with the reader's frame_s)")
    return runs, T


def tune_axis(runs, delay_ms, *, axis="y", reference_models=(), identify=True, candidates=None, quick=False,
              spike_mu=2.5, progress=None):
    """Search every causal predictor on one axis at one delay (see the module docstring).

    Parameters
    ----------
    runs : sequence of Run
        Recordings of the axis, all at one frame.
    delay_ms : float
        The delay to compensate, ms; snapped to the nearest whole frame.
    axis : str, optional
        Name of the axis, for the verdict and the design.
    reference_models : sequence, optional
        State-space reference models to try besides the identified one.
    identify : bool, optional
        Try the state-space predictor with a model identified on training data.
    candidates : sequence of Candidate, optional
        Override :func:`candidate_space`.
    quick : bool, optional
        The reduced grid of :func:`candidate_space`.
    spike_mu : float, optional
        Threshold of the spike count (Eq. (4.1)).
    progress : callable, optional
        Called with ``(done, total)`` after each candidate.

    Returns
    -------
    AxisTune
    """
    runs, T = _check_runs(runs)
    delay_ms = float(delay_ms)
    if not (math.isfinite(delay_ms) and delay_ms > 0):
        raise DesignError(f"delay_ms must be > 0, got {delay_ms!r}")
    n = delay_frames_from_ms(delay_ms, T)
    has_u = all(r.u is not None and r.ddy is not None for r in runs)
    if candidates is None:
        candidates = candidate_space(T, n, has_u=has_u, reference_models=reference_models,
                                     identify=identify, quick=quick)
    scheme, windows, folds = _folds(runs, n)
    # Each window's halves: in every fold the selection among candidates (for the nested
    # score) fits on the first halves of the fold's training windows and scores on the
    # second halves, so that a candidate fitted in-sample cannot win the selection by
    # over-fitting; the fold's validation windows stay unseen.
    base = len(windows)
    halves = {}
    for w, (i, a, b) in enumerate(list(windows)):
        mid = a + (b - a) // 2
        windows.append((i, a, mid))
        windows.append((i, mid, b))
        halves[w] = (base + 2 * w, base + 2 * w + 1)
    inner = [([halves[w][0] for w in tr], [halves[w][1] for w in tr]) for tr, _ in folds]
    sc = _Scorer(runs, n, windows, spike_mu)
    val_ids = sorted({w for _, v in folds for w in v})
    all_ids = sorted(range(len(windows)))
    e_none_val = np.array([sum(sc.e_none[w] for w in va) for _, va in folds])

    def run_candidate(c, details):
        tr_E = np.full(len(folds), np.nan)
        va_E = np.full(len(folds), np.nan)
        eff, spk = {}, {}
        shown = val_ids if details else ()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            if not c.fitted:
                E, eff, spk = sc.score(c.build(T, n, []), all_ids, shown)
                for j, (tr, va) in enumerate(folds):
                    tr_E[j] = sum(E[w] for w in inner[j][1])
                    va_E[j] = sum(E[w] for w in va)
            else:
                for j, (tr, va) in enumerate(folds):
                    f = c.build(T, n, sc.train_windows(tr))
                    E, e_eff, e_spk = sc.score(f, va, shown)
                    va_E[j] = sum(E[w] for w in va)
                    if not details:
                        try:
                            g = c.build(T, n, sc.train_windows(inner[j][0]))
                            Ein, _, _ = sc.score(g, inner[j][1])
                            tr_E[j] = sum(Ein[w] for w in inner[j][1])
                        except P.PredictorUnavailable:
                            pass  # too little data for the inner fit: not selectable in this fold
                    eff.update(e_eff)
                    spk.update(e_spk)
        return tr_E, va_E, eff, spk

    def make_score(c, va_E, eff=None, spk=None, err=""):
        if err:
            return CandidateScore(c, math.nan, tuple(math.nan for _ in folds), math.nan, math.nan, err)
        g = float(va_E.sum() / e_none_val.sum()) if e_none_val.sum() > 0 else math.nan
        fold_g = tuple(float(v / e) if e > 0 else math.nan for v, e in zip(va_E, e_none_val))
        eff_ms = spm = math.nan
        if eff is not None:
            effs = [eff[w] for w in val_ids if w in eff and eff[w] == eff[w]]
            eff_ms = float(np.mean(effs)) if effs else math.nan
            spm = float(sum(spk.get(w, 0) for w in val_ids) / sc.minutes[val_ids].sum())
        return CandidateScore(c, g, fold_g, eff_ms, spm, err)

    # pass 1: the error index of every candidate in every fold
    scores = []
    train_E = []  # per candidate, per fold: training E (in-sample for fitted candidates)
    val_E = []
    total = len(candidates)
    for ci, c in enumerate(candidates):
        try:
            tr_E, va_E, _, _ = run_candidate(c, False)
            scores.append(make_score(c, va_E))
        except P.PredictorUnavailable as e:
            tr_E = va_E = np.full(len(folds), np.nan)
            scores.append(make_score(c, va_E, err=str(e)))
        train_E.append(tr_E)
        val_E.append(va_E)
        if progress:
            progress(ci + 1, total + DETAILED)
    # pass 2: effective prediction and spikes (costlier) for the best candidates and the defaults
    order = sorted(range(total), key=lambda i: _rank(scores[i]))
    shown = set(order[:DETAILED]) | {i for i, c in enumerate(candidates) if c.default}
    for j, i in enumerate(sorted(shown, key=order.index)):
        s = scores[i]
        if not s.error:
            _, va_E, eff, spk = run_candidate(s.candidate, True)
            scores[i] = make_score(s.candidate, va_E, eff, spk)
        if progress and j < DETAILED:
            progress(total + j + 1, total + DETAILED)

    # nested cross-validation of the selection procedure
    train_E = np.array(train_E)
    val_E = np.array(val_E)
    nested_num = 0.0
    nested_den = 0.0
    for j, (_, va) in enumerate(folds):
        col = np.where(np.isfinite(train_E[:, j]) & np.isfinite(val_E[:, j]), train_E[:, j], np.inf)
        best = int(np.argmin(col))
        nested_num += val_E[best, j]
        nested_den += sum(sc.e_none[w] for w in va)
    nested = float(nested_num / nested_den) if nested_den > 0 else math.nan

    ordered = tuple(sorted(scores, key=_rank))
    best = ordered[0]
    if best.gain_error_normalized != best.gain_error_normalized:
        raise DataError("no candidate could be scored: " + "; ".join({s.error for s in scores if s.error}))
    warn = []
    none = next(s for s in ordered if s.candidate.predictor == "none")
    real = [s for s in ordered if s.gain_error_normalized == s.gain_error_normalized]
    if all(s.gain_error_normalized >= 1.0 for s in real if s.candidate.predictor != "none"):
        warn.append("every candidate is worse than no compensation at this delay on this data: deploy none, "
                    "or reduce the delay itself")
        best = none
    cheaper = None
    for s in real:
        if (s.candidate.cost_ns < best.candidate.cost_ns
                and s.gain_error_normalized <= best.gain_error_normalized * (1 + CLOSE_FRACTION)
                and s.candidate.predictor != "none"):
            if cheaper is None or s.candidate.cost_ns < cheaper.candidate.cost_ns:
                cheaper = s
    if cheaper is not None:
        warn.append(f"{cheaper.candidate.label} is within {100 * (cheaper.gain_error_normalized / best.gain_error_normalized - 1):.1f} % "
                    f"of the recommendation at about {cheaper.candidate.cost_ns / best.candidate.cost_ns:.2g}x its cost per sample")
    defaults = [s for s in real if s.candidate.default]
    best_default = min(defaults, key=_rank) if defaults else none
    mcf = next((s for s in ordered if s.candidate.predictor == "mcfarland" and s.candidate.default), None)
    if mcf is not None and mcf.gain_error_normalized == mcf.gain_error_normalized and mcf.gain_error_normalized > 1:
        warn.append(f"McFarland at its default w0 = 6 pi rad/s is {mcf.gain_error_normalized:.2g}x the uncompensated "
                    f"error here ({mcf.spikes_per_min:.0f} spike frames per minute)")
    if nested == nested and nested > best_default.gain_error_normalized * (1 + CLOSE_FRACTION):
        warn.append(f"nested cross-validation scores the selection at {nested:.3g}, above the best default "
                    f"({best_default.candidate.label}, {best_default.gain_error_normalized:.3g}): the data is too "
                    "little to tell the candidates apart reliably")
    if best.candidate.fitted and len(folds) > 1:
        fg = np.array(best.fold_gain_error_normalized)
        if np.nanmax(fg) > 3 * np.nanmin(fg):
            warn.append(f"the recommendation's error varies {np.nanmin(fg):.2g}-{np.nanmax(fg):.2g} across folds")
    snapped = abs(n * T * 1e3 - delay_ms) > 1e-6
    if snapped:
        warn.append(f"delay {delay_ms:g} ms snapped to {n} frames = {n * T * 1e3:.4g} ms")

    # bounds on the validation windows
    def oracle_bound(fn):
        num = den = 0.0
        for w in val_ids:
            i, a, b = windows[w]
            run = runs[i]
            try:
                coef = fn(run, a, b)
            except (P.PredictorUnavailable, DataError, np.linalg.LinAlgError):
                return None
            num += sc._e(compensate(coef, n), i, a, b)
            den += sc.e_none[w]
        return num / den if den > 0 else None

    bound_taps = max([int(c.params.get("taps", 3)) for c in candidates if c.family == "velocity"] or [3])

    def vel(run, a, b):
        return predict(run, F.McFarland(P.oracle_velocity_coefficients(run, n, taps=bound_taps, start=a)), n)

    def state(run, a, b):
        _, c = P.oracle_state_coefficients(run, n, start=a)
        return predict(run, P.LinearCombination(("y", "dy", "ddy", "u", "iu"), c), n)

    bound = oracle_bound(vel)
    bound_state = oracle_bound(state) if has_u else None
    # the deployable design, refitted on every window when the candidate is fitted
    train_all = sc.train_windows(list(range(base)))  # every run whole (one run: both halves of the split)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        final = best.candidate.build(T, n, train_all)
    design = dict(final.design)
    design.setdefault("delay_s", n * T)
    design.setdefault("frame_s", T)
    design["tuned"] = {"axis": axis, "predictor": best.candidate.predictor, "params": dict(best.candidate.params),
                       "delay_frames": n, "gain_error_normalized": best.gain_error_normalized}
    return AxisTune(
        axis=str(axis), delay_ms_requested=delay_ms, delay_frames=n, delay_ms=n * T * 1e3, frame_s=T,
        runs=tuple(r.name for r in runs), scheme=scheme, scores=ordered, recommended=best, design=design,
        bound_gain_error_normalized=math.nan if bound is None else float(bound),
        bound_state_gain_error_normalized=bound_state, nested_gain_error_normalized=nested,
        best_default=best_default, mcfarland_default=mcf, cheaper=cheaper, warnings=tuple(warn),
    )


def validation_predictions(runs, axis_tune, scores, run_index=0):
    """The predictions of some candidates on one validation window, exactly as
    they were scored (fitted candidates fitted on that window's training fold).

    Parameters
    ----------
    runs : sequence of Run
        The runs ``axis_tune`` was computed on.
    axis_tune : AxisTune
    scores : sequence of CandidateScore
        Candidates to predict with (unbuildable ones are skipped).
    run_index : int, optional
        Which run's validation window (with one run: its second half).

    Returns
    -------
    (Run, int, dict)
        The run, the first scored frame of its validation window, and
        ``{label: y_p}`` over the whole run.
    """
    runs, T = _check_runs(runs)
    n = axis_tune.delay_frames
    _, windows, folds = _folds(runs, n)
    w = next(w for _, va in folds for w in va if windows[w][0] == run_index)
    tr = next(tr for tr, va in folds if w in va)
    i, a, _ = windows[w]
    run = runs[i]
    train = [(runs[windows[k][0]], windows[k][1], windows[k][2]) for k in tr]
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for s in scores:
            if s.error:
                continue
            try:
                f = s.candidate.build(T, n, train if s.candidate.fitted else [])
            except P.PredictorUnavailable:
                continue
            out["none" if s.candidate.predictor == "none" else s.candidate.label] = predict(run, f, n)
    return run, a, out


def _tune_unit(runs, delay_ms, axis, kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return tune_axis(runs, delay_ms, axis=axis, **kwargs)


def _tune_here(runs, delay_ms, axis, kwargs):
    return tune_axis(runs, delay_ms, axis=axis, **kwargs)


def tune_delays(runs_by_axis, delays_ms, jobs=2, progress=None, cluster=None, **kwargs):
    """:func:`tune` at several delays, the (axis, delay) searches spread over
    ``jobs`` worker processes (results identical to running them in turn).

    Parameters
    ----------
    runs_by_axis : dict or sequence of Run
        As for :func:`tune`.
    delays_ms : sequence of float
        The delays, ms.
    jobs : int, optional
        Worker processes (1: in this process).
    progress : callable, optional
        Called with ``(done, total)`` as searches finish.
    cluster : str or distributed.Client, optional
        Run the searches on Dask instead (``'local:N'``, ``'tcp://HOST:PORT'``,
        a Client or cluster object: :func:`delaycomp.backends.parse_cluster`);
        results identical to the process pool's.
    **kwargs
        Passed to :func:`tune_axis`.

    Returns
    -------
    list of TuneResult
        One per delay, in the order given.
    """
    if not isinstance(runs_by_axis, dict):
        runs_by_axis = {"y": list(runs_by_axis)}
    units = [(d, axis) for d in delays_ms for axis in runs_by_axis]
    done = {}
    from .backends import run_tasks, runs_here
    from .evaluate import _worker_init

    # in this process the warnings are shown, as a direct call of tune_axis would
    fn = _tune_here if runs_here(cluster, jobs, len(units)) else _tune_unit
    args = [(runs_by_axis[axis], d, axis, kwargs) for d, axis in units]
    names = [f"{axis} at {d:g} ms" for d, axis in units]
    with run_tasks(fn, args, names, cluster=cluster, jobs=jobs, initializer=_worker_init) as tasks:
        for k, (i, res) in enumerate(tasks):
            done[units[i]] = res
            if progress:
                progress(k + 1, len(units))
    return [TuneResult(axes=tuple(done[(d, axis)] for axis in runs_by_axis)) for d in delays_ms]


def tune(runs_by_axis, delay_ms, **kwargs):
    """:func:`tune_axis` on every axis.

    Parameters
    ----------
    runs_by_axis : dict or sequence of Run
        ``{axis: [Run, ...]}``; a plain sequence is one axis called ``'y'``.
    delay_ms : float
        The delay to compensate, ms.
    **kwargs
        Passed to :func:`tune_axis`.

    Returns
    -------
    TuneResult

    Examples
    --------
    >>> import numpy as np
    >>> from delaycomp.runs import Run
    >>> t = np.arange(3000) / 60
    >>> run = Run(t, np.sin(t) + 0.3 * np.sin(2.3 * t), np.cos(t) + 0.69 * np.cos(2.3 * t))
    >>> res = tune([run], delay_ms=100, quick=True)
    >>> res.axes[0].recommended.gain_error_normalized < 0.1
    True
    """
    if not isinstance(runs_by_axis, dict):
        runs_by_axis = {"y": list(runs_by_axis)}
    axes = tuple(tune_axis(runs, delay_ms, axis=axis, **kwargs) for axis, runs in runs_by_axis.items())
    return TuneResult(axes=axes)
