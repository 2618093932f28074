"""Pose predictors by name: each a runtime kind of the Rust core (``pose_*``,
see ``core/src/pose.rs``), with its design JSON built from the frame, the
horizon and the tuned parameters, and a small wrapper that runs it.

| name | core kind | what |
|---|---|---|
| ``none`` | ``pose_dis`` static | the current pose (no prediction) |
| ``constant-velocity`` | ``pose_constant_velocity`` | Monado: ``q exp(omega h)``, ``p + v h`` |
| ``desp`` | ``pose_desp`` | LaViola (2003) double exponential smoothing, tangent space |
| ``kalman-cv``, ``kalman-ca`` | ``pose_kalman`` | per-axis constant-velocity / -acceleration Kalman |
| ``dis-static`` ... ``dis-fvb`` | ``pose_dis`` | IEEE 1278.1 dead reckoning from estimated rates |
| ``mcfarland`` | ``pose_tangent`` + ``mcfarland`` | Eq. (3.11), sinusoidal tuning (3.14)-(3.16), on SO(3) |
| ``rls``, ``rls-forgetting``, ``kaczmarz``, ``sa`` | ``pose_tangent`` + ``adaptive`` | Eqs. (4.14)-(4.23) on SO(3) |

The report's state-space predictors (Sec. 4.5) need a reference model of the
plant driven by a known control input; a head (or a remote entity seen over a
network) has neither, so they are not lifted here.
"""

import json
from dataclasses import dataclass

import numpy as np

from .. import catalog as _catalog
from ..errors import DataError, DesignError

__all__ = ["PosePredictorSpec", "REGISTRY", "names", "design", "PosePredictor", "make", "DEFAULT_PARAMS",
           "DIS_MODELS", "DEFAULT_NAMES"]

#: The nine IEEE 1278.1 dead-reckoning models.
DIS_MODELS = _catalog.DIS_MODELS

#: Hyperparameters. The orientation ones were tuned on the first 40 % of the
#: MMSys'18 head trace (``scripts/pose_tune.py``, mean angular MAE over 20,
#: 50 and 100 ms) and are reported on the other 60 % (docs/pose.md). The trace
#: has no position: the position noise is a guess for a head (1 mm
#: measurement noise, 1 m/s^2 white acceleration), tuned on nothing.
DEFAULT_PARAMS = {
    "desp_alpha": 0.95,
    "desp_alpha_position": 0.5,
    "kalman_cv_q_orientation": 10.0 ** 2.5,
    "kalman_ca_q_orientation": 10.0 ** 0.5,
    "r_orientation": (np.radians(0.1)) ** 2,
    "kalman_cv_q_position": 1.0,
    "kalman_ca_q_position": 100.0,
    "r_position": 1e-6,
    "kalman_p0": 1.0,
}


@dataclass(frozen=True)
class PosePredictorSpec:
    """A pose predictor of the registry.

    Attributes
    ----------
    name : str
    family : str
        ``baseline``, ``vr``, ``kalman``, ``dis`` or ``report``.
    description : str
    """

    name: str
    family: str
    description: str


def _spec(name, family, description):
    return name, PosePredictorSpec(name, family, description)


#: Every pose predictor by name.
REGISTRY = dict([
    _spec("none", "baseline", "the current pose (no prediction)"),
    _spec("constant-velocity", "vr", "constant angular velocity on the quaternion + constant linear velocity (Monado)"),
    _spec("desp", "vr", "double exponential smoothing prediction (LaViola 2003) in the tangent space"),
    _spec("kalman-cv", "kalman", "constant-velocity Kalman filter per tangent axis and position axis"),
    _spec("kalman-ca", "kalman", "constant-acceleration Kalman filter per tangent axis and position axis"),
    *[_spec(f"dis-{m}", "dis", f"IEEE 1278.1 dead reckoning, model {m.upper()}") for m in DIS_MODELS],
    _spec("mcfarland", "report", "McFarland, Eq. (3.11) with sinusoidal tuning, lifted to SO(3)"),
    _spec("rls", "report", "recursive least squares, Eqs. (4.14)-(4.16), lifted to SO(3)"),
    _spec("rls-forgetting", "report", "RLS with forgetting factor 0.99, Eqs. (4.20)-(4.21), lifted to SO(3)"),
    _spec("kaczmarz", "report", "normalized projection (Kaczmarz), Eq. (4.22), lifted to SO(3)"),
    _spec("sa", "report", "stochastic approximation, Eq. (4.23), lifted to SO(3)"),
])

#: The predictors evaluated by default (the DIS models whose orientation
#: prediction differs; on an orientation-only trace the others coincide).
DEFAULT_NAMES = ("none", "constant-velocity", "desp", "kalman-cv", "kalman-ca", "dis-rpw", "dis-rvw", "dis-rvb",
                 "mcfarland", "rls", "rls-forgetting", "kaczmarz", "sa")

_ADAPTIVE = {"rls": "rls", "rls-forgetting": "rls_forgetting", "kaczmarz": "kaczmarz", "sa": "sa"}


def names():
    """Names of every pose predictor, in registry order.

    Returns
    -------
    list of str
    """
    return list(REGISTRY)


def design(name, frame_s, horizon_s, params=None, rates="estimated"):
    """The core design (a dict, serializable as JSON) of pose predictor ``name``.

    Parameters
    ----------
    name : str
        A key of :data:`REGISTRY`.
    frame_s : float
        The trace's frame, s.
    horizon_s : float
        Prediction horizon, s (>= 0).
    params : dict, optional
        Overrides of :data:`DEFAULT_PARAMS`.
    rates : {'estimated', 'gyro'}
        ``gyro``: the kind takes a measured body angular velocity as three
        more inputs (``"rates": "gyro"`` in the core).

    Returns
    -------
    dict

    Raises
    ------
    DesignError
        Unknown name, non-positive frame, negative horizon, unknown parameter.
    """
    if rates not in ("estimated", "gyro"):
        raise DesignError(f"rates must be 'estimated' or 'gyro', got {rates!r}")
    d = _design(name, frame_s, horizon_s, params)
    if rates == "gyro":
        d["rates"] = "gyro"
    return d


def _design(name, frame_s, horizon_s, params=None):
    if name not in REGISTRY:
        raise DesignError(f"unknown pose predictor {name!r}; known: {', '.join(REGISTRY)}")
    if not (frame_s > 0 and np.isfinite(frame_s)):
        raise DesignError(f"frame_s must be > 0, got {frame_s!r}")
    if not (horizon_s >= 0 and np.isfinite(horizon_s)):
        raise DesignError(f"horizon_s must be >= 0, got {horizon_s!r}")
    unknown = set(params or {}) - set(DEFAULT_PARAMS)
    if unknown:
        raise DesignError(f"unknown pose parameter(s) {sorted(unknown)}; known: {', '.join(DEFAULT_PARAMS)}")
    P = {**DEFAULT_PARAMS, **(params or {})}
    base = {"frame_s": float(frame_s), "horizon_s": float(horizon_s)}
    if name == "none":
        return {"kind": "pose_dis", "model": "static", **base}
    if name == "constant-velocity":
        return {"kind": "pose_constant_velocity", **base}
    if name == "desp":
        return {"kind": "pose_desp", "alpha": P["desp_alpha"], "alpha_position": P["desp_alpha_position"], **base}
    if name in ("kalman-cv", "kalman-ca"):
        m = name[-2:]
        return {"kind": "pose_kalman", "model": m, "q_orientation": P[f"kalman_{m}_q_orientation"],
                "r_orientation": P["r_orientation"], "q_position": P[f"kalman_{m}_q_position"],
                "r_position": P["r_position"], "p0": P["kalman_p0"], **base}
    if name.startswith("dis-"):
        return {"kind": "pose_dis", "model": name[4:], **base}
    if horizon_s == 0:
        return {"kind": "pose_dis", "model": "static", **base}
    if name == "mcfarland":
        from ..mcfarland import sinusoidal_tuning

        b = sinusoidal_tuning(delay_s=horizon_s, frame_s=frame_s).b
        return {"kind": "pose_tangent", "frame_s": float(frame_s), "inner": {"kind": "mcfarland", "b": list(b)},
                "horizon_s": float(horizon_s)}
    # The adaptive family learns a whole number n of frames ahead; a
    # fractional horizon scales the predicted displacement by h / (n T).
    n = max(1, int(round(horizon_s / frame_s)))
    inner = {"kind": "adaptive", "algorithm": _ADAPTIVE[name], "delay_frames": n}
    return {"kind": "pose_tangent", "frame_s": float(frame_s), "gain": horizon_s / (n * frame_s), "inner": inner,
            "horizon_s": float(horizon_s)}


class PosePredictor:
    """A pose predictor of the core on one channel: ``step`` one pose, ``process`` many.

    Parameters
    ----------
    design_dict : dict
        A core design of a ``pose_*`` kind (see :func:`design`).

    Examples
    --------
    >>> import numpy as np
    >>> from delaycomp.pose.predictors import make
    >>> f = make("constant-velocity", frame_s=0.01, horizon_s=0.05)
    >>> q_p, p_p = f.process(np.tile([1.0, 0, 0, 0], (3, 1)), np.zeros((3, 3)))
    >>> q_p.shape, p_p.shape
    ((3, 4), (3, 3))
    """

    def __init__(self, design_dict):
        from .. import _core

        self.design = dict(design_dict)
        self._f = _core.Filter(json.dumps(self.design), 1)
        if self._f.n_outputs != 7:
            raise DesignError(f"kind {self.design.get('kind')!r} is not a pose kind")

    @property
    def inputs(self):
        """The core's input names (qw, qx, qy, qz, px, py, pz)."""
        return tuple(self._f.inputs)

    def step(self, q, p=(0.0, 0.0, 0.0), omega=None):
        """One frame.

        Parameters
        ----------
        q : array_like, shape (4,)
            Current orientation ``[w, x, y, z]``.
        p : array_like, shape (3,), optional
            Current position.
        omega : array_like, shape (3,), optional
            Measured body angular velocity (``rates="gyro"`` designs).

        Returns
        -------
        q_pred : ndarray, shape (4,)
        p_pred : ndarray, shape (3,)
        """
        q, p = np.asarray(q, dtype=float), np.asarray(p, dtype=float)
        if q.shape != (4,) or p.shape != (3,):
            raise DataError(f"step needs q of shape (4,) and p of shape (3,), got {q.shape} and {p.shape}")
        x = np.concatenate([q, p] + ([] if omega is None else [np.asarray(omega, dtype=float).ravel()]))
        o = self._f.step(x)[0]
        return o[:4], o[4:]

    def process(self, q, p=None, omega=None):
        """Many frames, causally (output k uses inputs up to k only).

        Parameters
        ----------
        q : array_like, shape (n, 4)
        p : array_like, shape (n, 3), optional
            Zeros when None.
        omega : array_like, shape (n, 3), optional
            Body angular velocity, rad/s: required by a ``rates="gyro"``
            design, refused by others.

        Returns
        -------
        q_pred : ndarray, shape (n, 4)
        p_pred : ndarray, shape (n, 3)

        Raises
        ------
        DataError
            Arrays of the wrong shape.
        """
        q = np.asarray(q, dtype=float)
        p = np.zeros((q.shape[0], 3)) if p is None and q.ndim == 2 else np.asarray(p, dtype=float)
        if q.ndim != 2 or q.shape[1] != 4 or p.shape != (q.shape[0], 3):
            raise DataError(f"process needs q of shape (n, 4) and p of shape (n, 3), got {q.shape} and {p.shape}")
        sig = [np.ascontiguousarray(q[:, i]) for i in range(4)] + [np.ascontiguousarray(p[:, i]) for i in range(3)]
        gyro = self.design.get("rates") == "gyro"
        if gyro != (omega is not None):
            raise DataError("a rates='gyro' design needs omega, any other refuses it" if gyro else
                            "omega given to a design without rates='gyro'")
        if gyro:
            omega = np.asarray(omega, dtype=float)
            if omega.shape != (q.shape[0], 3):
                raise DataError(f"omega must have shape (n, 3) = {(q.shape[0], 3)}, got {omega.shape}")
            sig += [np.ascontiguousarray(omega[:, i]) for i in range(3)]
        o = self._f.process(sig)
        return o[:, :4], o[:, 4:]

    def reset(self):
        """Forget all history."""
        self._f.reset()

    def to_json(self):
        """The design as JSON text."""
        return self._f.to_json()

    @property
    def nonfinite_count(self):
        """Non-finite input samples the core replaced by the last finite value."""
        return self._f.nonfinite_count


def make(name, frame_s, horizon_s, params=None, rates="estimated"):
    """The runtime predictor ``name`` (see :func:`design`).

    Parameters
    ----------
    name : str
    frame_s : float
    horizon_s : float
    params : dict, optional
    rates : {'estimated', 'gyro'}

    Returns
    -------
    PosePredictor
    """
    return PosePredictor(design(name, frame_s, horizon_s, params, rates))
