"""Runtime filters: thin Python classes over the Rust core.

Every filter has a per-sample :meth:`Filter.step`, a batch :meth:`Filter.process`
over 1-D arrays (one channel) or 2-D ``(n_samples, channels)`` arrays, and
:meth:`Filter.reset`. Its design serializes to JSON (:meth:`Filter.to_json`),
and the same JSON loads in C with ``dc_filter_new``.

Non-finite samples: a NaN or infinite input sample is replaced by the last finite
value of that input on that channel (0 before the first), so the state stays
finite and finite input never yields NaN afterwards; :attr:`Filter.nonfinite_count`
counts the replacements. A finite sample beyond the design's ``max_abs`` (default
1e9) is replaced alike (:attr:`Filter.rejected_count`). Kinds with long memories
protect them from replaced samples (adaptive predictors do not learn from them,
state-space predictors restart their integral, spike reduction restarts its
tracking), so after any input every filter recovers; see ``docs/robustness.md``.

Start-up: every filter primes its history with the first sample, as if the
input had been constant before it (no start-up transient from a non-zero state).
"""

import json
import numbers
import os

import numpy as np

from . import _core
from .errors import DesignError

__all__ = [
    "Filter",
    "DelayLine",
    "FractionalDelay",
    "PadeDelay",
    "LeadLag",
    "Extrapolator",
    "McFarland",
    "SpikeReduction",
    "Bank",
    "load_filter",
    "register_kind",
    "AdaptivePredictor",
    "StateSpaceCoefficients",
    "StateSpaceFull",
    "ChangeDetectingPredictor",
    "ScheduledStateSpace",
]

_KINDS = {}


def register_kind(kind):
    """Class decorator: make :func:`load_filter` build ``cls`` for ``kind``."""

    def deco(cls):
        cls.kind = kind
        _KINDS[kind] = cls
        return cls

    return deco


def _check_finite(obj, path=""):
    # JSON has no NaN/inf: name the offending key instead of a parse error.
    if isinstance(obj, dict):
        for k, v in obj.items():
            _check_finite(v, f"{path}.{k}" if path else str(k))
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            _check_finite(v, f"{path}[{i}]")
    elif isinstance(obj, float) and not np.isfinite(obj):
        raise DesignError(f"parameter '{path}': must be finite, got {obj}")


def _check_channels(channels):
    # An int, not a float, string or bool: int(1.5) or int("3") would pass silently.
    if isinstance(channels, bool) or not isinstance(channels, numbers.Integral):
        raise DesignError(f"parameter 'channels': must be an integer >= 1, got {channels!r}")
    if not 1 <= channels <= 1 << 20:
        raise DesignError(f"parameter 'channels': must be in 1..={1 << 20}, got {channels}")
    return int(channels)


def _no_duplicate_keys(pairs):
    # json.loads keeps the last of two equal keys; the core refuses them, say so here too.
    seen = {}
    for k, v in pairs:
        if k in seen:
            raise DesignError(f"duplicate key {k!r} in the design")
        seen[k] = v
    return seen


class Filter:
    """A runtime filter from a JSON-able design ``dict``.

    Parameters
    ----------
    design : dict
        The design, with at least ``kind`` (see ``core/src/spec.rs``).
    channels : int, optional
        Number of independent channels (default 1), each with its own state.
    """

    kind = None

    def __init__(self, design, channels=1):
        design = dict(design)
        if self.kind is not None:
            design.setdefault("kind", self.kind)
        design.setdefault("format_version", int(_core.FORMAT_VERSION))
        channels = _check_channels(channels)
        try:
            _check_finite(design)
            text = json.dumps(design)
        except RecursionError:
            raise DesignError("design is nested too deeply") from None
        try:
            self._core = _core.Filter(text, channels)
        except ValueError as e:
            raise DesignError(str(e)) from None
        self._design = design

    @classmethod
    def _from_design(cls, design, channels=1):
        obj = cls.__new__(cls)
        Filter.__init__(obj, design, channels)
        return obj

    # -- introspection -------------------------------------------------
    @property
    def design(self):
        """The design as a ``dict`` (a copy)."""
        return dict(self._design)

    @property
    def inputs(self):
        """Names of the input signals, in the order ``step`` takes them."""
        return tuple(self._core.inputs)

    @property
    def channels(self):
        """Number of independent channels."""
        return self._core.channels

    @property
    def nonfinite_count(self):
        """Non-finite input samples replaced since construction or reset."""
        return self._core.nonfinite_count

    @property
    def rejected_count(self):
        """Finite input samples beyond ``max_abs`` replaced since construction or reset."""
        return self._core.rejected_count

    def to_json(self):
        """The design as JSON text, loadable by :func:`load_filter` and by C."""
        return self._core.to_json()

    def __repr__(self):
        params = {k: v for k, v in self._design.items() if k not in ("kind", "format_version")}
        return f"{type(self).__name__}({params}, channels={self.channels})"

    # -- running -------------------------------------------------------
    def _signals(self, args, kwargs, what):
        names = self.inputs
        if len(args) > len(names):
            raise TypeError(f"{what} takes {len(names)} signal(s) {names}, got {len(args)}")
        values = dict(zip(names, args))
        for k, v in kwargs.items():
            if k not in names:
                raise TypeError(f"{what} got an unexpected signal {k!r}; this filter takes {names}")
            if k in values:
                raise TypeError(f"{what} got signal {k!r} twice")
            values[k] = v
        missing = [n for n in names if n not in values]
        if missing:
            raise TypeError(f"{what} is missing signal(s) {missing}; this filter takes {names}")
        return [values[n] for n in names]

    def step(self, *signals, **named):
        """Advance one frame.

        Parameters
        ----------
        *signals, **named : float or array_like
            One value per input (see :attr:`inputs`), or for a multi-channel
            filter one array of ``channels`` values per input.

        Returns
        -------
        float or numpy.ndarray
            The output (one float, or ``channels`` values).
        """
        sig = self._signals(signals, named, "step")
        if self.channels == 1 and all(np.ndim(s) == 0 for s in sig):
            return self._core.step_scalar([float(s) for s in sig])
        x = np.ascontiguousarray(np.stack([np.asarray(s, dtype=float).reshape(-1) for s in sig], axis=1)).ravel()
        try:
            return self._core.step(x)
        except ValueError as e:
            raise DesignError(str(e)) from None

    def process(self, *signals, **named):
        """Run a whole record through the filter, continuing from its state.

        Parameters
        ----------
        *signals, **named : array_like
            One array per input, of shape ``(n,)`` (one channel) or
            ``(n, channels)``.

        Returns
        -------
        numpy.ndarray
            The output, in the shape of the inputs.
        """
        return self._process_with(self._core.process, signals, named)

    def _process_with(self, core_process, signals, named):
        """Check ``signals``/``named`` and run them, as float64 arrays, through ``core_process``."""
        sig = self._signals(signals, named, "process")
        arrays = [np.ascontiguousarray(s, dtype=np.float64) for s in sig]
        try:
            return core_process(arrays)
        except ValueError as e:
            raise ValueError(str(e)) from None

    def reset(self):
        """Forget all history; the next sample primes the state again."""
        self._core.reset()


@register_kind("delay_line")
class DelayLine(Filter):
    """Integer-frame delay ``y(k) = x(k - n)``, Eq. (2.5).

    Parameters
    ----------
    frames : int
        The delay n in frames (>= 0).
    channels : int, optional
    """

    def __init__(self, frames, channels=1):
        if isinstance(frames, bool) or int(frames) != frames or frames < 0:
            raise DesignError(f"frames must be a whole number >= 0, got {frames!r}")
        super().__init__({"frames": int(frames)}, channels)


@register_kind("fractional_delay")
class FractionalDelay(Filter):
    """Fractional delay by linear interpolation between the two nearest frames:
    ``y(k) = (1 - f) x(k - n) + f x(k - n - 1)`` for ``delay_frames = n + f``.

    For the discrete Pade form of Eqs. (2.7)-(2.8) use :class:`PadeDelay`.
    """

    def __init__(self, delay_frames, channels=1):
        super().__init__({"delay_frames": float(delay_frames), "method": "linear"}, channels)


@register_kind("pade_delay")
class PadeDelay(Filter):
    """Fractional delay by the discrete 2nd-order Pade form, Eqs. (2.7)-(2.8),
    from its z^-1 coefficients. Design it with
    :func:`delaycomp.delay.pade_delay_filter` (coefficients as corrected in
    :func:`delaycomp.delay.discrete_pade`). Input ``x``.

    Parameters
    ----------
    b, a : sequence of float
        Numerator and denominator in z^-1 (``a[0] = 1``); the core refuses an
        unstable denominator.
    channels : int, optional
    **info
        Design information kept in the JSON (``delay_s``, ``frame_s``).
    """

    def __init__(self, b, a, channels=1, **info):
        super().__init__({"b": [float(x) for x in b], "a": [float(x) for x in a], **info}, channels)


@register_kind("leadlag")
class LeadLag(Filter):
    """Discrete lead/lag ``Y_p/Y = g (z + c_n)/(z + c_d)``, Eqs. (3.8)-(3.9), from
    its z^-1 coefficients. Design it with :func:`delaycomp.leadlag.leadlag_filter`
    (the continuous ``k (tau_n s + 1)/(tau_d s + 1)`` of Eq. (3.2), Tustin or
    matched pole-zero) or a design's ``to_filter``. Input ``y``.

    Parameters
    ----------
    b, a : sequence of float
        Numerator and denominator in z^-1 (``a[0] = 1``).
    channels : int, optional
    **info
        Design information kept in the JSON (``tau_n``, ``tau_d``, ``k``,
        ``frame_s``, ``method``).
    """

    def __init__(self, b, a, channels=1, **info):
        super().__init__({"b": [float(x) for x in b], "a": [float(x) for x in a], **info}, channels)


@register_kind("extrapolator")
class Extrapolator(Filter):
    """Extrapolator ``y_p(k) = y(k) + t_d v(k)``, Eq. (3.17). Inputs ``y, dy``."""

    def __init__(self, delay_s, channels=1):
        super().__init__({"delay_s": float(delay_s)}, channels)


@register_kind("mcfarland")
class McFarland(Filter):
    """McFarland predictor ``y_p(k) = y(k) + b0 v(k) + b1 v(k-1) + b2 v(k-2)``,
    Eq. (3.11) (any number of taps up to 16). Inputs ``y, dy``.

    For McFarland's own tuning, Eqs. (3.14)-(3.16), use
    :func:`delaycomp.mcfarland.sinusoidal_filter`.
    """

    def __init__(self, b, channels=1, **info):
        super().__init__({"b": [float(x) for x in b], **info}, channels)

    @property
    def b(self):
        """The velocity coefficients in seconds."""
        return np.array(self._design["b"])


@register_kind("spike_reduction")
class SpikeReduction(Filter):
    """Spike reduction of Sec. 4.1, Eqs. (4.1)-(4.2), after any predictor.

    Parameters
    ----------
    inner : Filter or dict
        The predictor whose output is limited (its first input must be ``y``).
    mu : float, optional
        Threshold of Eq. (4.1), default 2.5 (the report's value up to 200 ms).
    """

    def __init__(self, inner, mu=2.5, channels=1):
        inner_design = inner.design if isinstance(inner, Filter) else dict(inner)
        super().__init__({"inner": inner_design, "mu": float(mu)}, channels)

    @property
    def spike_count(self):
        """Frames at which Eq. (4.2) acted, over all channels."""
        return self._core.spike_count


@register_kind("bank")
class Bank(Filter):
    """One design per channel, e.g. one tuned predictor per axis
    (``delaycomp tune --axis roll,pitch -o design.json`` writes one).

    The bank has as many channels as designs; its inputs are the longest of
    its designs' inputs (each a prefix of ``y, dy, ddy, u``), and each channel
    reads only its own. Designs of delays (input ``x``) cannot mix with
    predictors.

    Parameters
    ----------
    designs : sequence of dict or Filter
        The designs, one per channel.
    names : sequence of str, optional
        A name per channel (e.g. the axes).
    """

    def __init__(self, designs, names=None, channels=1):
        ds = [d.design if isinstance(d, Filter) else dict(d) for d in designs]
        design = {"channels": ds}
        if names is not None:
            design["names"] = [str(n) for n in names]
        super().__init__(design, channels)

    @property
    def names(self):
        """The channel names (``None`` if the design has none)."""
        n = self._design.get("names")
        return None if n is None else tuple(n)


def _covariance(core, channel):
    """The adaptive covariance P of ``channel`` as a square matrix (None without P)."""
    p = np.array(core.covariance(int(channel)))
    if p.size == 0:
        return None
    m = int(round(np.sqrt(p.size)))
    return p.reshape(m, m)


def load_filter(source, channels=1):
    """Build a filter from a design: a ``dict``, JSON text or a path to a JSON file.

    Returns an instance of the class registered for the design's ``kind``
    (e.g. :class:`McFarland`), or a plain :class:`Filter`.
    """
    if isinstance(source, dict):
        design = source
    else:
        text = os.fspath(source) if isinstance(source, os.PathLike) else str(source)
        where = "JSON text"
        if not text.lstrip().startswith(("{", "[")):
            # Not JSON text: a path, which must name a readable file.
            where = text
            if not os.path.isfile(text):
                what = "is a directory, not a design file" if os.path.isdir(text) else "no such design file"
                raise DesignError(f"{text}: {what}")
            try:
                with open(text, encoding="utf-8") as fh:
                    text = fh.read()
            except (OSError, UnicodeDecodeError) as e:
                raise DesignError(f"{where}: cannot read the design: {e}") from None
        try:
            design = json.loads(text, object_pairs_hook=_no_duplicate_keys)
        except json.JSONDecodeError as e:
            raise DesignError(f"{where}: line {e.lineno}, column {e.colno}: {e.msg}") from None
        except RecursionError:
            raise DesignError(f"{where}: the JSON is nested too deeply") from None
        except DesignError as e:
            raise DesignError(f"{where}: {e}") from None
    if not isinstance(design, dict):
        raise DesignError("design must be a JSON object")
    cls = _KINDS.get(design.get("kind"), Filter)
    return cls._from_design(design, channels)


# ---------------------------------------------------------------------------
# Adaptive and state-space predictors (Sec. 4.4 and 4.5).

_ADAPTIVE_ALGORITHMS = ("rls", "rls_forgetting", "kaczmarz", "sa", "sa_forgetting", "lms", "robbins_monro")


@register_kind("adaptive")
class AdaptivePredictor(Filter):
    """Adaptive velocity-history predictor of Sec. 4.4, Eqs. (4.14)-(4.28).

    ``y_p(k) = y(k) + sum_{i<m} theta_i(k) v(k-i)``, with theta updated every
    frame. Learning is causal (correction of Eqs. (4.10) and (4.16), see
    NOTES.md): the error ``y(k) - y(k-n) - j(k-n)^T theta`` pairs the
    displacement over the last n frames with the velocities known n frames
    ago, ``j(k-n) = [v(k-n), ..., v(k-n-m+1)]``; the prediction applies the
    updated theta to the current ``j(k)``. Inputs ``y, dy``.

    Parameters
    ----------
    algorithm : str
        ``'rls'`` (Eqs. (4.14)-(4.16), (4.15) corrected to ``[1 + j^T P j]^-1``),
        ``'rls_forgetting'`` (4.20)-(4.21), ``'kaczmarz'`` (4.22),
        ``'sa'`` (4.23, scalar ``1/P(k) = 1/P(k-1) + j^T j``),
        ``'sa_forgetting'`` (4.27), ``'lms'`` (4.24) or ``'robbins_monro'``
        (4.28, ``eps_k = gain_a / (k + gain_b)^gain_c``). Hyphens are accepted.
    delay_frames : int
        The prediction horizon n in frames (>= 1), t_d = n T.
    taps : int, optional
        Number m of velocity taps (1..16, default 3 as in the report).
    channels : int, optional
    **options
        ``lambda`` (0.99), ``delta`` (1e-3: P(0) = I/delta), ``p_max``
        (covariance cap: m/delta on trace P for RLS, 1/delta on P for SA),
        ``mu`` (LMS gain, 0.05), ``relaxation`` (1) and ``regularizer``
        (1e-9) for Kaczmarz, ``gain_a``/``gain_b``/``gain_c`` (1, 1, 1) for
        Robbins-Monro, and for all: ``theta_max`` (100 s),
        ``min_excitation`` (0), ``init`` (``'p0'``: theta = 0, P = I/delta;
        or ``'batch'``: least squares at the first well-conditioned k0),
        ``batch_rcond`` (1e-6). An option that does not apply to the
        algorithm raises :class:`~delaycomp.errors.DesignError` naming it.
        The safeguards (excitation gate, covariance cap, exact symmetry,
        positive-definiteness reset, gain cap ``min(gain, 1/j^T j)``, theta
        bound) are documented in ``core/src/adaptive.rs`` and
        ``docs/adaptive.md``.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(3000) / 60
    >>> f = AdaptivePredictor("sa", delay_frames=12)
    >>> yp, hist = f.process(np.sin(t), np.cos(t), history=True)
    >>> hist.shape
    (3000, 3)
    """

    def __init__(self, algorithm, delay_frames, taps=3, channels=1, **options):
        alg = str(algorithm).replace("-", "_")
        if alg not in _ADAPTIVE_ALGORITHMS:
            raise DesignError(f"algorithm must be one of {list(_ADAPTIVE_ALGORITHMS)}, got {algorithm!r}")
        if isinstance(delay_frames, bool) or not float(delay_frames).is_integer() or delay_frames < 1:
            raise DesignError(f"delay_frames must be a whole number >= 1, got {delay_frames!r}")
        if isinstance(taps, bool) or not float(taps).is_integer():
            raise DesignError(f"taps must be a whole number in 1..16, got {taps!r}")
        opts = {}
        for k, v in options.items():
            opts[k] = v if k == "init" else (float(v) if isinstance(v, (int, float, np.floating, np.integer)) else v)
        super().__init__(
            {"algorithm": alg, "delay_frames": int(delay_frames), "taps": int(taps), "options": opts}, channels
        )

    @property
    def algorithm(self):
        """The update rule's name."""
        return self._design["algorithm"].replace("-", "_")

    @property
    def taps(self):
        """Number of velocity taps m."""
        return int(self._design.get("taps", 3))

    def coefficients(self, channel=0):
        """Current theta of ``channel`` (``theta[i]`` multiplies v(k-i), seconds)."""
        return np.array(self._core.coefficients(int(channel)))

    @property
    def theta(self):
        """Current coefficients: shape ``(taps,)`` for one channel, else ``(channels, taps)``."""
        if self.channels == 1:
            return self.coefficients(0)
        return np.array([self._core.coefficients(c) for c in range(self.channels)])

    def covariance(self, channel=0):
        """Covariance P of ``channel``: ``(m, m)`` for RLS, ``(1, 1)`` for SA
        (the scalar P), ``None`` for the algorithms without P."""
        return _covariance(self._core, channel)

    def process(self, *signals, history=False, **named):
        """Run a record; with ``history=True`` also return theta after every frame.

        Returns
        -------
        numpy.ndarray or (numpy.ndarray, numpy.ndarray)
            ``y_p`` in the shape of the inputs; with ``history=True`` also the
            coefficient history of shape ``(n, taps)`` (one channel) or
            ``(n, channels, taps)``: row k is the theta that produced ``y_p[k]``.
        """
        if not history:
            return super().process(*signals, **named)
        return self._process_with(self._core.process_history, signals, named)


class _StateSpaceBase(Filter):
    @staticmethod
    def _integral_keys(frame_s, integral_u_weight, integral_y_weight, integral_init):
        from . import _validate

        return {
            "frame_s": _validate.positive("frame_s", frame_s),
            "integral_u_weight": _validate.finite("integral_u_weight", integral_u_weight),
            "integral_y_weight": _validate.finite("integral_y_weight", integral_y_weight),
            "integral_init": _validate.finite("integral_init", integral_init),
        }


@register_kind("state_space_coeff")
class StateSpaceCoefficients(_StateSpaceBase):
    """Five-coefficient reference-model predictor, Eqs. (4.42), (4.43), (4.57):
    ``y_p = c0 y + c1 y' + c2 y'' + c3 u + c4 I``. Inputs ``y, dy, ddy, u``.

    ``I`` is the trapezoidal integral over frames of
    ``integral_u_weight * u + integral_y_weight * y``, starting at
    ``integral_init`` at the first sample. For the report's
    ``x4 = b0 integral(u)`` (Eq. (4.33)) use weights (1, 0) with
    ``c4 = phi_14 b0``; for the exact observable form ``x4 = integral(b0 u -
    a0 y)`` (NOTES.md) use ``c4 = phi_14`` and weights (b0, -a0).

    Parameters
    ----------
    c : sequence of 5 floats
        c0..c4 (design: :mod:`delaycomp.statespace`).
    frame_s : float
        Frame time T in seconds (> 0).
    integral_u_weight, integral_y_weight, integral_init : float, optional
        Defaults 1, 0, 0.
    """

    def __init__(self, c, frame_s, integral_u_weight=1.0, integral_y_weight=0.0, integral_init=0.0, channels=1, **info):
        from . import _validate

        c = _validate.array1d("c", c, length=5)
        design = {"c": c.tolist(), **self._integral_keys(frame_s, integral_u_weight, integral_y_weight, integral_init)}
        super().__init__({**info, **design}, channels)

    @property
    def c(self):
        """The coefficients c0..c4."""
        return np.array(self._design["c"])


@register_kind("state_space")
class StateSpaceFull(_StateSpaceBase):
    """Full n-state reference-model predictor, Eq. (4.41) with the state formed
    by Eqs. (4.33)/(4.40): ``x = M r``, ``x_p = Phi x + (Psi B) u``,
    ``y_p = c_out . x_p``, with ``r = [y, y', y'', u, I]`` (``I`` as in
    :class:`StateSpaceCoefficients`). Inputs ``y, dy, ddy, u``; n <= 8.

    Parameters
    ----------
    phi : (n, n) array_like
        State transition matrix e^(A t_d).
    psi_b : (n,) array_like
        Psi B, the input column.
    c_out : (n,) array_like
        Output row (``[1, 0, ...]`` in the observable form).
    state_map : (n, 5) array_like
        M: weights of y, y', y'', u, I in each state.
    frame_s : float
    integral_u_weight, integral_y_weight, integral_init : float, optional
    """

    def __init__(
        self, phi, psi_b, c_out, state_map, frame_s, integral_u_weight=1.0, integral_y_weight=0.0,
        integral_init=0.0, channels=1, **info,
    ):
        phi = np.asarray(phi, dtype=float)
        if phi.ndim != 2 or phi.shape[0] != phi.shape[1]:
            raise DesignError(f"phi must be a square matrix, got shape {phi.shape}")
        n = phi.shape[0]
        m = np.asarray(state_map, dtype=float)
        if m.shape != (n, 5):
            raise DesignError(f"state_map must have shape ({n}, 5), got {m.shape}")
        psi_b = np.asarray(psi_b, dtype=float).reshape(-1)
        c_out = np.asarray(c_out, dtype=float).reshape(-1)
        design = {
            "phi": phi.tolist(),
            "psi_b": psi_b.tolist(),
            "c_out": c_out.tolist(),
            "state_map": m.tolist(),
            **self._integral_keys(frame_s, integral_u_weight, integral_y_weight, integral_init),
        }
        super().__init__({**info, **design}, channels)


# ---------------------------------------------------------------------------
# Change-detecting adaptive predictor (the report's future research, Sec. 6.2).


@register_kind("change_detecting")
class ChangeDetectingPredictor(Filter):
    """Adaptive predictor with Page's CUSUM change detector on its prediction error.

    The inner :class:`AdaptivePredictor` runs unchanged; its a-priori learning error
    ``e(k) = y(k) - y(k-n) - j(k-n)^T theta(k-1)`` (the error of the prediction for
    frame k from the data of frame k-n, known when y(k) arrives) is normalized by a
    running reference variance, ``z = e^2 / s0^2``, and tested for a variance increase
    by the CUSUM of the log-likelihood ratio (Page 1954; Basseville and Nikiforov 1993,
    Sec. 2.2)::

        s(k) = 1/2 [(1 - 1/rho) min(z, z_max) - ln rho],  S(k) = max(0, S(k-1) + s(k))

    alarm when ``S > h``; then the inner RLS re-converges fast (``P`` inflated x100, theta
    kept, or ``P = I / reset_delta``) and the reference variance is re-estimated after a hold-off. An n-step error
    is correlated over n frames, so the test takes one sample per block of
    ``block_frames`` (default n) frames, the block mean of z. The default h solves
    Wald's ``ARL0 = (e^h - h - 1) / K0`` with ``K0 = (ln rho - 1 + 1/rho) / 2`` for
    ``false_alarm_frames / block_frames`` samples (at most one false alarm per hour at
    60 Hz for Gaussian errors; Wald's approximation is conservative,
    :func:`delaycomp.change.arl_markov`). Details and measured rates:
    ``core/src/change.rs`` and ``docs/change.md``. Inputs ``y, dy``; non-finite input
    samples are held by the core (see the module docstring), non-finite errors are
    skipped by the test.

    Parameters
    ----------
    algorithm : str, optional
        The inner adaptive algorithm (default ``'rls_forgetting'``; see
        :class:`AdaptivePredictor`). The restart acts on the covariance of the RLS and
        SA rules; for the others only ``restart='batch'`` does anything.
    delay_frames : int
        Prediction horizon n in frames (>= 1).
    taps : int, optional
        Velocity taps m (default 3).
    variance_ratio : float, optional
        Design ratio rho > 1 of the post-change to the pre-change error variance
        (default 4: the test is tuned to a doubling of the RMS error).
    threshold : float, optional
        CUSUM threshold h (LLR units); give it or ``false_alarm_frames``.
    false_alarm_frames : float, optional
        Mean frames between false alarms the default threshold is derived from
        (default 216000).
    block_frames : int, optional
        Learning frames per test sample (default ``delay_frames``).
    z_max : float, optional
        Clip of z (default ``(h + ln rho) / (1 - 1/rho)``: one sample adds at most h/2).
    memory_frames : float, optional
        Memory of the reference-variance estimate (default 600 frames).
    warmup_frames : int, optional
        Errors averaged into the reference variance before testing (default 120).
    holdoff_frames : int, optional
        Frames after an alarm before re-estimation starts (default 60).
    restart : {'inflate', 'covariance', 'batch', 'none'}, optional
        What an alarm does to the inner predictor (default ``'inflate'``: P times
        ``inflate``; ``'covariance'``: P = I / reset_delta; ``'batch'``: that and a
        batch least-squares re-start).
    reset_delta : float, optional
        ``P = I / reset_delta`` on a ``'covariance'`` restart (default: the inner
        ``delta``).
    inflate : float, optional
        P is multiplied by this on an ``'inflate'`` restart (default 100).
    channels : int, optional
    **options
        Options of the inner algorithm (``lambda``, ``delta``, ...), as for
        :class:`AdaptivePredictor`.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> v = np.cumsum(rng.normal(size=6000)) * 0.01
    >>> v[3000:] *= 3
    >>> f = ChangeDetectingPredictor(delay_frames=6, **{"lambda": 0.999})
    >>> yp, h = f.process(np.cumsum(v) / 60, v, history=True)
    >>> sorted(h) == ["alarm", "armed", "reference_variance", "statistic", "theta", "threshold"]
    True
    """

    def __init__(self, algorithm="rls_forgetting", delay_frames=None, taps=3, channels=1, variance_ratio=None,
                 threshold=None, false_alarm_frames=None, block_frames=None, z_max=None, memory_frames=None, warmup_frames=None,
                 holdoff_frames=None, restart=None, reset_delta=None, inflate=None, **options):
        if delay_frames is None:
            raise DesignError("delay_frames is required (the prediction horizon n in frames)")
        inner = AdaptivePredictor(algorithm, delay_frames, taps=taps, **options).design
        inner.pop("format_version", None)
        design = {"inner": inner}
        given = dict(variance_ratio=variance_ratio, threshold=threshold, false_alarm_frames=false_alarm_frames,
                     block_frames=block_frames, z_max=z_max, memory_frames=memory_frames, warmup_frames=warmup_frames,
                     holdoff_frames=holdoff_frames, restart=restart, reset_delta=reset_delta, inflate=inflate)
        for k, v in given.items():
            if v is None:
                continue
            if k in ("warmup_frames", "holdoff_frames", "block_frames"):
                if isinstance(v, bool) or not float(v).is_integer() or v < 0:
                    raise DesignError(f"{k} must be a whole number >= 0, got {v!r}")
                v = int(v)
            elif k != "restart":
                v = float(v)
            design[k] = v
        super().__init__(design, channels)

    @property
    def inner_design(self):
        """The inner adaptive predictor's design (a ``dict``)."""
        return dict(self._design["inner"])

    def _state(self, channel=0):
        return self._core.detector_state(int(channel))

    @property
    def threshold(self):
        """The CUSUM threshold h in use."""
        return float(self._state(0)[1])

    @property
    def statistic(self):
        """The CUSUM statistic S of channel 0 after the last frame."""
        return float(self._state(0)[0])

    @property
    def reference_variance(self):
        """The reference error variance s0^2 of channel 0."""
        return float(self._state(0)[2])

    @property
    def detection_count(self):
        """Alarms since construction or reset, summed over channels."""
        return int(sum(self._state(c)[3] for c in range(self.channels)))

    def coefficients(self, channel=0):
        """Current theta of the inner predictor on ``channel``."""
        return np.array(self._core.coefficients(int(channel)))

    def covariance(self, channel=0):
        """Covariance P of the inner predictor (as :meth:`AdaptivePredictor.covariance`)."""
        return _covariance(self._core, channel)

    def process(self, *signals, history=False, **named):
        """Run a record; with ``history=True`` also return the detector's history.

        Parameters
        ----------
        *signals, **named : array_like
            ``y`` and ``dy``, shape ``(n,)`` (``history=True`` needs one channel).
        history : bool, optional
            Also return a dict of per-frame arrays after each frame: ``statistic``
            (S), ``threshold`` (h), ``reference_variance`` (s0^2), ``alarm`` (bool:
            an alarm at this frame), ``armed`` (bool: the test was running) and
            ``theta`` (``(n, taps)``).

        Returns
        -------
        numpy.ndarray or (numpy.ndarray, dict)
        """
        if not history:
            return super().process(*signals, **named)
        if self.channels != 1:
            raise DesignError("process(..., history=True) needs a one-channel filter")
        y, dy = (np.asarray(s, dtype=np.float64).reshape(-1) for s in self._signals(signals, named, "process"))
        if y.shape != dy.shape:
            raise ValueError(f"signal 'dy' has shape {dy.shape}, signal 'y' {y.shape}")
        n = y.size
        out = np.empty(n)
        st = np.empty((n, 5))
        taps = int(self._design["inner"].get("taps", 3))
        theta = np.empty((n, taps))
        step, state, coef = self._core.step_scalar, self._core.detector_state, self._core.coefficients
        prev = state(0)[3]
        for k in range(n):
            out[k] = step([float(y[k]), float(dy[k])])
            st[k] = state(0)
            theta[k] = coef(0)
        alarms = np.diff(np.concatenate(([prev], st[:, 3]))) > 0
        return out, {"statistic": st[:, 0], "threshold": st[:, 1], "reference_variance": st[:, 2],
                     "alarm": alarms, "armed": st[:, 4] > 0, "theta": theta}

    def alarm_times(self, *signals, frame_s=1.0, **named):
        """Run a record and return the alarm times (``frame_s`` times the frame indices).

        Parameters
        ----------
        *signals, **named : array_like
            ``y`` and ``dy`` of one channel.
        frame_s : float, optional
            Frame length in s (default 1: frame indices).

        Returns
        -------
        numpy.ndarray
        """
        _, h = self.process(*signals, history=True, **named)
        return np.flatnonzero(h["alarm"]) * float(frame_s)


# ---------------------------------------------------------------------------
# Gain-scheduled state-space predictor (Appendix D's time-variant form as a table).


@register_kind("state_space_scheduled")
class ScheduledStateSpace(_StateSpaceBase):
    """Five-coefficient predictor with c0..c4 and the integral weights tabulated
    over a scheduling variable ``s`` and interpolated linearly per frame
    (clamped outside the table); Eq. (D.6) with A(t), B(t) replaced by the
    flight condition. Inputs ``y, dy, ddy, u, s``. At a breakpoint it equals
    :class:`StateSpaceCoefficients` with that row exactly. Design:
    :func:`delaycomp.scheduled.scheduled_predictor`; core: ``core/src/scheduled.rs``.

    Parameters
    ----------
    schedule : sequence of float
        2..32 strictly increasing breakpoints of ``s``.
    c : (N, 5) array_like
        Regressor weights of ``[y, dy, ddy, u, I]`` at each breakpoint.
    frame_s : float
        Frame time T in seconds (> 0).
    integral_u_weight, integral_y_weight : float or sequence of N floats, optional
        ``I`` integrates ``w_u(s) u + w_y(s) y`` (defaults 1 and 0).
    integral_init : float, optional
        I at the first sample (default 0).
    channels : int, optional
    **info
        Extra keys kept in the design (e.g. ``schedule_variable``).
    """

    def __init__(self, schedule, c, frame_s, integral_u_weight=1.0, integral_y_weight=0.0, integral_init=0.0,
                 channels=1, **info):
        from . import _validate

        sched = _validate.array1d("schedule", schedule)
        n = sched.size
        c = np.asarray(c, dtype=float)
        if c.shape != (n, 5):
            raise DesignError(f"c must have shape ({n}, 5) (one row c0..c4 per breakpoint), got {c.shape}")

        def per_point(name, value):
            v = _validate.array1d(name, np.full(n, float(value)) if np.ndim(value) == 0 else value, length=n)
            return [float(x) for x in v]

        design = {
            "schedule": sched.tolist(),
            "c": c.tolist(),
            **self._integral_keys(frame_s, 0.0, 0.0, integral_init),
            "integral_u_weight": per_point("integral_u_weight", integral_u_weight),
            "integral_y_weight": per_point("integral_y_weight", integral_y_weight),
        }
        super().__init__({**info, **design}, channels)

    @property
    def schedule(self):
        """The breakpoints of the scheduling variable."""
        return np.array(self._design["schedule"])

    @property
    def c(self):
        """The table of coefficients, one row c0..c4 per breakpoint."""
        return np.array(self._design["c"])
