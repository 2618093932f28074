"""The predictors of the offline evaluation by name: a registry of factories
``(frame_s, delay_frames, run, options) -> filter`` and the non-causal
least-squares "oracle" that bounds each family."""

import importlib
import math
import os
from dataclasses import dataclass, field

import numpy as np

from . import filters as _filters
from .errors import DesignError

__all__ = [
    "PredictorSpec",
    "PredictorUnavailable",
    "REGISTRY",
    "names",
    "get",
    "make",
    "own_options",
    "design_spec",
    "available",
    "default_reference_model",
    "oracle_velocity_coefficients",
    "oracle_state_coefficients",
    "LinearCombination",
    "FORMAT_REFERENCE_MODELS",
    "MCFARLAND_W0_RAD_S",
]

#: McFarland's pass-band edge: 3 Hz, the value that reproduces the report's
#: coefficients (Sec. 3.2, Table 4.1; ``../shared/report/NOTES.md``).
MCFARLAND_W0_RAD_S = 6 * math.pi

#: Spike-reduction threshold of Eq. (4.1), the report's value up to 200 ms.
SPIKE_MU = 2.5

#: The plant of a recording format, used as the state-space predictor's
#: reference model when the user gives none.
FORMAT_REFERENCE_MODELS = {"cphs2017": "cphs2017-plant"}


class PredictorUnavailable(DesignError):
    """A predictor's implementation is missing (not built yet) or cannot be
    built for this run (e.g. no reference model, no ``u`` signal)."""


class LinearCombination:
    """Offline predictor ``y_p(k) = sum_j c_j s_j(k)`` over named signals, for
    the state-family oracle. Same ``inputs``/``process`` protocol as the core
    filters; non-finite samples are held at the last finite value."""

    def __init__(self, inputs, coef, target_offset=None):
        self.inputs = tuple(inputs)
        self.coef = np.asarray(coef, dtype=float)
        self._offset = target_offset

    def process(self, *signals):
        X = np.column_stack([_hold(np.asarray(s, dtype=float)) for s in signals])
        return X @ self.coef

    def reset(self):
        pass

    def __repr__(self):
        return f"LinearCombination(inputs={self.inputs}, coef={np.round(self.coef, 6).tolist()})"


def _hold(x):
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    x = x.copy()
    idx = np.where(~bad, np.arange(x.size), 0)
    np.maximum.accumulate(idx, out=idx)
    x = x[idx]
    x[~np.isfinite(x)] = 0.0
    return x


@dataclass(frozen=True)
class PredictorSpec:
    """One entry of the registry.

    Attributes
    ----------
    name : str
    family : str
        ``'none'``, ``'velocity'`` (y plus a weighted velocity history: the
        extrapolator, McFarland and the adaptive predictors), ``'state'``
        (state-space). Each family's oracle is the limit shown beside it.
    description : str
    factory : callable
        ``factory(frame_s, delay_frames, run, options) -> filter``.
    causal : bool
        False for the oracles (fitted on the run itself).
    option_keys : tuple of str or None
        The per-predictor options it takes (``options['predictors'][name]``,
        e.g. ``w0_rad_s``); ``None`` for any (the adaptive predictors pass
        theirs to the core, which names a key that does not apply).
    """

    name: str
    family: str
    description: str
    factory: object = field(repr=False)
    causal: bool = True
    option_keys: object = ()


def _td(frame_s, delay_frames):
    return float(delay_frames) * float(frame_s)


def _none(frame_s, n, run, options):
    return _filters.DelayLine(0)


def _extrapolator(frame_s, n, run, options):
    return _filters.Extrapolator(_td(frame_s, n))


def _mcfarland(frame_s, n, run, options):
    w0 = float(options.get("w0_rad_s", MCFARLAND_W0_RAD_S))
    from .mcfarland import sinusoidal_filter

    return sinusoidal_filter(_td(frame_s, n), frame_s, w0_rad_s=w0)


def _mcfarland_sr(frame_s, n, run, options):
    mu = float(options.get("mu", SPIKE_MU))
    return _filters.SpikeReduction(_mcfarland(frame_s, n, run, options), mu=mu)


def _adaptive(algorithm):
    def factory(frame_s, n, run, options):
        cls = getattr(_filters, "AdaptivePredictor", None)
        if cls is None:
            raise PredictorUnavailable(
                f"adaptive predictor {algorithm!r} is not available: delaycomp.filters.AdaptivePredictor does not exist yet"
            )
        if float(n) != int(n):
            raise PredictorUnavailable(f"adaptive predictors need a whole number of delay frames, got {n}")
        # options["adaptive"]: {algorithm: {option: value}} (names with '_' or '-'), and the
        # predictor's own options (options["own"], from options["predictors"][name])
        per = options.get("adaptive") or {}
        opts = dict(per.get(algorithm) or per.get(algorithm.replace("_", "-")) or {})
        opts.update(options.get("own") or {})
        taps = opts.pop("taps", options.get("taps", 3))
        if isinstance(taps, bool) or not float(taps).is_integer():
            raise DesignError(f"option 'taps' must be a whole number, got {taps!r}")
        return cls(algorithm, int(n), taps=int(taps), **opts)

    return factory


def _rls_cusum(frame_s, n, run, options):
    from .change import registry_predictor

    if float(n) != int(n):
        raise PredictorUnavailable(f"adaptive predictors need a whole number of delay frames, got {n}")
    return registry_predictor(frame_s, int(n), options.get("change") or {})


def default_reference_model(run, options=None):
    """The state-space reference model for a run: ``options['reference_model']``
    (a name, a file, a RefModel or an :class:`delaycomp.identify.Identification`;
    ``'identified'`` is resolved per run by :func:`delaycomp.evaluate.evaluate`), else the run's ``meta['reference_model']``, else the
    plant of its format (:data:`FORMAT_REFERENCE_MODELS`), else None."""
    options = options or {}
    ref = options.get("reference_model")
    if isinstance(ref, str) and ref == "identified":
        # resolved per run by evaluate() (delaycomp.identify.heldout_reference_models):
        # identifying here, on the run being scored, would score the model on its own data
        if options.get("identify_error"):
            raise PredictorUnavailable(f"reference model 'identified': {options['identify_error']}")
        raise PredictorUnavailable(
            "reference_model 'identified' is identified on the training runs by evaluate(); to build the "
            "predictor for one run, pass delaycomp.identify.identify(training_runs) as reference_model"
        )
    if hasattr(ref, "refmodel"):  # a delaycomp.identify.Identification
        return ref.refmodel
    if ref:
        return ref
    meta = getattr(run, "meta", {}) or {}
    ref = meta.get("reference_model")
    if ref:
        # A relative file path in a recording's metadata is relative to the recording.
        if isinstance(ref, str) and ref.endswith(".json") and not os.path.isabs(ref) and meta.get("source"):
            ref = os.path.join(os.path.dirname(str(meta["source"])), ref)
        return ref
    return FORMAT_REFERENCE_MODELS.get(meta.get("format"))


def _statespace(frame_s, n, run, options):
    ref = default_reference_model(run, options)
    if ref is None:
        raise PredictorUnavailable(
            "state-space predictor needs a reference model: give --reference-model NAME|FILE "
            "(or reference_model in the run's metadata)"
        )
    try:
        ss = importlib.import_module("delaycomp.statespace")
    except ImportError:
        raise PredictorUnavailable("state-space predictor is not available: delaycomp.statespace does not exist yet") from None
    td = _td(frame_s, n)
    opts = dict(options["statespace"]) if isinstance(options.get("statespace"), dict) else {}
    for k in ("approx", "x4"):
        if k in options:
            opts[k] = options[k]
    fn = getattr(ss, "reference_model_predictor", None)
    if fn is not None:
        # accepts a RefModel, a library name or a JSON file (delaycomp.refmodels.load);
        # a name or file is designed once per (model, frame, delay) and process
        if fn is ss.reference_model_predictor:
            from .designmemo import reference_model_predictor as fn
        return fn(ref, td, frame_s=frame_s, **opts).to_filter()
    raise PredictorUnavailable("state-space predictor: delaycomp.statespace has no reference-model design function")


def _velocity_regressors(run, taps):
    dy = _hold(np.asarray(run.dy, dtype=float))
    J = np.empty((dy.size, taps))
    for i in range(taps):
        # history primed with the first sample, as the core filters do
        J[i:, i] = dy[: dy.size - i]
        J[:i, i] = dy[0]
    return J


def _fit_rows(nsamp, n, start):
    """Rows j whose target y(j + n) lies in the evaluation window [start, N)."""
    j0 = max(int(start) - int(n), 0)
    return np.arange(j0, nsamp - int(n))


def oracle_velocity_coefficients(run, delay_frames, taps=3, start=0):
    """Least-squares optimal fixed coefficients of the velocity-history
    predictor ``y_p(k) = y(k) + sum_{i<taps} theta_i v(k-i)`` (Eqs.
    (4.10)-(4.12) with the causal pairing of ``../shared/report/NOTES.md``),
    fitted NON-causally on the whole run: ``min sum_j (y_p(j) - y(j+n))^2``
    over the rows whose target ``y(j+n)`` falls at or after ``start``, which is
    exactly the error index of Eq. (5.1) over the evaluation window. No fixed
    3-velocity predictor can have a lower E on this run: it is the family's
    limit, not a usable predictor.

    Returns
    -------
    ndarray
        ``theta`` (seconds), length ``taps``.
    """
    n = int(delay_frames)
    if n != delay_frames:
        raise DesignError(f"delay_frames must be whole for the oracle, got {delay_frames!r}")
    y = _hold(np.asarray(run.y, dtype=float))
    J = _velocity_regressors(run, int(taps))
    rows = _fit_rows(y.size, n, start)
    target = y[rows + n] - y[rows]
    theta, *_ = np.linalg.lstsq(J[rows], target, rcond=None)
    return theta


def oracle_state_coefficients(run, delay_frames, start=0):
    """Least-squares optimal fixed coefficients of the state-family predictor
    ``y_p = c0 y + c1 y' + c2 y'' + c3 u + c4 integral(u)`` (the coefficient
    form of Eq. (4.42)), fitted non-causally like
    :func:`oracle_velocity_coefficients`. Needs ``ddy`` and ``u``.

    Returns
    -------
    (tuple of str, ndarray)
        The signal names and the coefficients.
    """
    n = int(delay_frames)
    if run.ddy is None or run.u is None:
        raise PredictorUnavailable("the state-family oracle needs ddy and u in the run")
    y = _hold(np.asarray(run.y, dtype=float))
    iu = _integral_u(run)
    X = np.column_stack([y, _hold(run.dy), _hold(run.ddy), _hold(run.u), iu])
    rows = _fit_rows(y.size, n, start)
    c, *_ = np.linalg.lstsq(X[rows], y[rows + n], rcond=None)
    return ("y", "dy", "ddy", "u", "iu"), c


def _integral_u(run):
    u = _hold(np.asarray(run.u, dtype=float))
    # trapezoidal running integral from 0, causal
    return np.concatenate(([0.0], np.cumsum(0.5 * (u[1:] + u[:-1]) * run.frame_s)))


def _oracle(frame_s, n, run, options):
    if run is None:
        raise PredictorUnavailable("the oracle is fitted on the run and needs it")
    theta = oracle_velocity_coefficients(run, n, taps=int(options.get("taps", 3)), start=int(options.get("start", 0)))
    return _filters.McFarland(theta, oracle=True)


def _oracle_state(frame_s, n, run, options):
    if run is None:
        raise PredictorUnavailable("the oracle is fitted on the run and needs it")
    _, c = oracle_state_coefficients(run, n, start=int(options.get("start", 0)))
    return LinearCombination(("y", "dy", "ddy", "u", "iu"), c)


REGISTRY = {
    s.name: s
    for s in [
        PredictorSpec("none", "none", "no compensation (the delayed signal itself)", _none),
        PredictorSpec("extrapolator", "velocity", "y + t_d y', Eq. (3.17)", _extrapolator),
        PredictorSpec("mcfarland", "velocity", "McFarland, sinusoidal tuning w0 = 6 pi rad/s, Eqs. (3.11), (3.14)-(3.16)", _mcfarland,
                      option_keys=("w0_rad_s",)),
        PredictorSpec("mcfarland-sr", "velocity", "McFarland with spike reduction mu = 2.5, Eqs. (4.1)-(4.2)", _mcfarland_sr,
                      option_keys=("w0_rad_s", "mu")),
        PredictorSpec("rls", "velocity", "adaptive, recursive least squares, Eqs. (4.14)-(4.16)", _adaptive("rls"), option_keys=None),
        PredictorSpec("rls-forgetting", "velocity", "adaptive, RLS with forgetting, Eqs. (4.20)-(4.21)", _adaptive("rls_forgetting"),
                      option_keys=None),
        PredictorSpec("kaczmarz", "velocity", "adaptive, Kaczmarz projection, Eq. (4.22)", _adaptive("kaczmarz"), option_keys=None),
        PredictorSpec("sa", "velocity", "adaptive, stochastic approximation, Eq. (4.23)", _adaptive("sa"), option_keys=None),
        PredictorSpec("sa-forgetting", "velocity", "adaptive, stochastic approximation with forgetting, Eq. (4.27)", _adaptive("sa_forgetting"),
                      option_keys=None),
        PredictorSpec("lms", "velocity", "adaptive, least mean squares, Eq. (4.24)", _adaptive("lms"), option_keys=None),
        PredictorSpec("robbins-monro", "velocity", "adaptive, Robbins-Monro gain a/(k+b)^c, Eq. (4.28)", _adaptive("robbins_monro"),
                      option_keys=None),
        PredictorSpec("rls-cusum", "velocity", "adaptive RLS (lambda 0.995) with a CUSUM change detector on its error and covariance inflation at an alarm (delaycomp.change)", _rls_cusum,
                      option_keys=()),
        PredictorSpec("state-space", "state", "reference-model state-space predictor, Sec. 4.5, Eq. (4.42)", _statespace,
                      option_keys=("reference_model", "approx", "x4")),
        PredictorSpec("oracle", "velocity", "LIMIT: least-squares optimal fixed 3-velocity coefficients fitted non-causally on the run", _oracle,
                      causal=False, option_keys=("taps",)),
        PredictorSpec("oracle-state", "state", "LIMIT: least-squares optimal fixed c0..c4 on y, y', y'', u, integral u, fitted non-causally", _oracle_state, causal=False),
    ]
}


def names():
    """All registered predictor names, in table order."""
    return list(REGISTRY)


def get(name):
    """The :class:`PredictorSpec` called ``name``."""
    try:
        return REGISTRY[name]
    except KeyError:
        raise DesignError(f"unknown predictor {name!r}; known: {', '.join(REGISTRY)}") from None


def own_options(name, options):
    """``options`` with predictor ``name``'s own options merged in.

    ``options['predictors']`` maps predictor names to their own options
    (``{'mcfarland': {'w0_rad_s': 2.0}, 'rls-forgetting': {'lambda': 0.995,
    'taps': 4}}``); they override the shared keys for that predictor only and
    are also kept under ``'own'``. A key the predictor does not take raises
    :class:`DesignError` naming it.
    """
    opts = dict(options or {})
    per = opts.pop("predictors", None) or {}
    if not isinstance(per, dict):
        raise DesignError(f"options['predictors'] must map predictor names to options, got {per!r}")
    own = per.get(name) or {}
    if not isinstance(own, dict):
        raise DesignError(f"options for predictor {name!r} must be a mapping of option to value, got {own!r}")
    spec = REGISTRY.get(name)
    keys = spec.option_keys if spec is not None else ()
    if keys is not None:
        bad = [k for k in own if k not in keys]
        if bad:
            takes = ", ".join(keys) if keys else "no options"
            raise DesignError(f"predictor {name!r} has no option {bad[0]!r} (it takes {takes})")
    opts.update(own)
    if spec is not None and spec.option_keys is None:
        # the adaptive predictors' own keys go to the core (which checks them), not the shared ones
        opts["own"] = dict(own)
    return opts


def make(name, frame_s, delay_frames, run=None, options=None):
    """Build predictor ``name`` for a frame and a delay of ``delay_frames``.

    ``options`` holds shared keys and, under ``'predictors'``, each
    predictor's own (:func:`own_options`).

    Raises
    ------
    PredictorUnavailable
        If its implementation or an input it needs is missing.
    DesignError
        For an option the predictor does not take.
    """
    return get(name).factory(float(frame_s), delay_frames, run, own_options(name, options))


class _DesignFactory:
    """The factory of a saved design (a class, so that worker processes can unpickle it)."""

    def __init__(self, design, stem, frame_s, delay, in_frames):
        self.design = design
        self.stem = stem
        self.frame_s = frame_s
        self.delay = delay
        self.in_frames = in_frames

    def __call__(self, frame_s, n, run, options):
        if self.frame_s is not None and abs(float(self.frame_s) - frame_s) > 1e-6 * frame_s:
            raise PredictorUnavailable(f"design {self.stem} is for a frame of {float(self.frame_s) * 1e3:.6g} ms, "
                                       f"the run's is {frame_s * 1e3:.6g} ms")
        if self.delay is not None:
            want = float(self.delay) if self.in_frames else float(self.delay) / frame_s
            if abs(want - float(n)) > 1e-6:
                raise PredictorUnavailable(f"design {self.stem} is for t_d = {want * frame_s * 1e3:.6g} ms "
                                           f"({want:.6g} frames), not {n} frames")
        return _filters.load_filter(self.design)


def design_spec(path):
    """A saved design (``delaycomp tune -o``, ``delaycomp design ... --json``) as a
    predictor called ``design:<file stem>``.

    The design is loaded with :func:`delaycomp.filters.load_filter`. Where it
    records its frame (``frame_s``) and delay (``delay_s`` or ``delay_frames``),
    it is scored only on runs of that frame and at that delay (elsewhere the
    record says why); a ``bank`` design is not a single-axis predictor and is
    refused.

    Returns
    -------
    PredictorSpec
    """
    from pathlib import Path

    f = _filters.load_filter(str(path))
    design = f.design
    if design.get("kind") == "bank":
        names_ = design.get("names") or []
        raise DesignError(f"{path}: a bank design ({', '.join(map(str, names_)) or 'several channels'}) holds one "
                          "predictor per axis; evaluate each axis's design (its 'channels' entries) on that axis")
    inner = design.get("inner") if design.get("kind") == "spike_reduction" else None
    frame = design.get("frame_s", (inner or {}).get("frame_s"))
    delay_s = design.get("delay_s", (inner or {}).get("delay_s"))
    delay_n = design.get("delay_frames")
    stem = Path(str(path)).stem
    factory = _DesignFactory(design, stem, frame, delay_n if delay_n is not None else delay_s, delay_n is not None)
    family = {"state_space_coeff": "state", "state_space": "state", "delay_line": "none"}.get(design.get("kind"), "velocity")
    return PredictorSpec(f"design:{stem}", family, f"saved design {path} (kind {design.get('kind')})", factory)


def available(name, frame_s=1 / 60, delay_frames=3, run=None, options=None):
    """``(True, '')`` if predictor ``name`` can be built, else ``(False, reason)``."""
    spec = get(name)
    if not spec.causal and run is None:
        return True, ""
    try:
        spec.factory(float(frame_s), delay_frames, run, own_options(name, options))
    except PredictorUnavailable as e:
        return False, str(e)
    return True, ""
