"""Least-squares designs of the velocity-history predictor: time domain (Sec. 4.3) and frequency domain (Sec. 4.2)."""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ._validate import positive
from .errors import DataError, DesignError

__all__ = [
    "causal_regressors",
    "td_least_squares",
    "TdLeastSquares",
    "fd_least_squares",
    "fd_cost",
    "fd_responses",
    "zoh_response",
    "FdLeastSquares",
    "DEFAULT_W_RAD_S",
]

#: Default design frequencies of the frequency-domain LS: 60 points, log-spaced
#: from 0.1 to 10 rad/s (the pilot's working range in the loop of Fig. 3.3,
#: whose crossover is near 2 rad/s).
DEFAULT_W_RAD_S = np.logspace(-1, 1, 60)


def _whole(name, value, lo):
    if isinstance(value, bool) or not float(value).is_integer() or value < lo:
        raise DesignError(f"{name} must be a whole number >= {lo}, got {value!r}")
    return int(value)


def causal_regressors(y, dy, delay_frames, taps=3, warmup=0):
    """The causal regression of Eqs. (4.10)-(4.12).

    Row k pairs the target ``y(k) - y(k-n)`` with the velocities known n
    frames earlier, ``j(k-n) = [v(k-n), v(k-n-1), ..., v(k-n-m+1)]``
    (NOTES.md: the report's ``y(k) - y_d(k) - j(k)^T theta`` uses velocities
    after the delayed sample and is not causal). Rows start at
    ``k0 = n + m - 1 + warmup``; rows with a non-finite value are dropped.

    Parameters
    ----------
    y, dy : array_like
        The state and its rate, one value per frame.
    delay_frames : int
        n >= 1.
    taps : int
        m >= 1.
    warmup : int
        Extra leading frames to skip.

    Returns
    -------
    A : ndarray, shape (rows, m)
    b : ndarray, shape (rows,)
    k : ndarray of int
        The frame index of each row.
    """
    n = _whole("delay_frames", delay_frames, 1)
    m = _whole("taps", taps, 1)
    w = _whole("warmup", warmup, 0)
    y = np.asarray(y, dtype=float).reshape(-1)
    v = np.asarray(dy, dtype=float).reshape(-1)
    if y.shape != v.shape:
        raise DataError(f"y and dy must have the same length, got {y.size} and {v.size}")
    k = np.arange(n + m - 1 + w, y.size)
    if k.size == 0:
        raise DataError(f"a record of {y.size} frames is too short for delay_frames={n}, taps={m}, warmup={w}")
    A = np.stack([v[k - n - i] for i in range(m)], axis=1)
    b = y[k] - y[k - n]
    ok = np.all(np.isfinite(A), axis=1) & np.isfinite(b)
    return A[ok], b[ok], k[ok]


@dataclass(frozen=True)
class TdLeastSquares:
    """Result of :func:`td_least_squares`.

    Attributes
    ----------
    theta : ndarray
        The coefficients (seconds), ``theta[i]`` multiplies v(k-i).
    residual : float
        Sum of squared residuals, ``2 I`` of Eq. (4.10).
    rms : float
        ``sqrt(residual / rows)``, in the units of y.
    rows : int
        Number of regression rows used.
    delay_frames, taps : int
    """

    theta: np.ndarray
    residual: float
    rms: float
    rows: int
    delay_frames: int
    taps: int

    @property
    def sum(self):
        """``sum(theta)``; close to t_d for a predictor with unit low-frequency gain."""
        return float(np.sum(self.theta))


def td_least_squares(y, dy, delay_frames, taps=3, warmup=0):
    """Time-domain least squares of the velocity-history predictor, Eqs. (4.10)-(4.12).

    Minimizes ``sum_k [y(k) - y(k-n) - j(k-n)^T theta]^2`` over a record,
    with the causal regressors of :func:`causal_regressors` (the report's
    ``y_d`` is the delayed state ``y(k-n)``, Eq. (2.5)). The fixed coefficients
    then predict ``y_p(k) = y(k) + theta^T j(k)`` (Eq. (3.11)); the result is
    only known at the end of the record (the report's "offline" method).

    Parameters
    ----------
    y, dy : array_like
        State and rate, one value per frame.
    delay_frames : int
        Prediction horizon n >= 1 (t_d = n T).
    taps : int, optional
        Number m of velocity taps (default 3).
    warmup : int, optional
        Leading frames to skip (default 0).

    Returns
    -------
    TdLeastSquares

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(2000) / 60
    >>> y = np.sin(t) + 0.3 * np.sin(2.7 * t)
    >>> r = td_least_squares(y, np.cos(t) + 0.81 * np.cos(2.7 * t), delay_frames=12)
    >>> r.rows
    1986
    """
    A, b, _ = causal_regressors(y, dy, delay_frames, taps, warmup)
    m = A.shape[1]
    if A.shape[0] < m:
        raise DataError(f"only {A.shape[0]} finite regression rows for {m} coefficients")
    theta, *_ = np.linalg.lstsq(A, b, rcond=None)
    r = b - A @ theta
    res = float(r @ r)
    return TdLeastSquares(theta, res, float(np.sqrt(res / A.shape[0])), int(A.shape[0]), int(delay_frames), int(m))


# --------------------------------------------------------------------------- frequency domain


@dataclass(frozen=True)
class FdLeastSquares:
    """Result of :func:`fd_least_squares`.

    Attributes
    ----------
    b : ndarray
        McFarland coefficients b0..b_{m-1} (seconds).
    cost : float
        Cost (4.3) at ``b``.
    w_rad_s : ndarray
        Design frequencies.
    delay_s, frame_s : float
    """

    b: np.ndarray
    cost: float
    w_rad_s: np.ndarray
    delay_s: float
    frame_s: float


def _model(sys, name):
    """The model as a continuous SISO python-control StateSpace (None stays None)."""
    if sys is None:
        return None
    if not isinstance(sys, (control.StateSpace, control.TransferFunction)):
        raise DesignError(f"{name} must be a python-control TransferFunction or StateSpace, got {type(sys).__name__}")
    if sys.ninputs != 1 or sys.noutputs != 1 or sys.isdtime(strict=True):
        raise DesignError(f"{name} must be a continuous-time SISO model")
    return control.ss(sys)


def _rate(sys):
    """s * H(s) in state space: for y = Cx (D = 0), dy/dt = C A x + C B u.

    A model with feed-through has an impulse in its rate and is refused.
    """
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    if not np.allclose(D, 0):
        raise DesignError("plant must be strictly proper (D = 0): the velocity of Eq. (4.4) has an impulse otherwise")
    return control.ss(A, B, C @ A, C @ B)


def zoh_response(sys, frame_s, z):
    """Frequency response of the ZOH discretization of a continuous SISO model at points z.

    ``Phi = e^{A T}``, ``Gamma = int_0^T e^{A s} ds B`` (one matrix exponential
    of the augmented matrix, ``scipy.signal.cont2discrete(..., 'zoh')``), then
    ``H(z) = C (z I - Phi)^{-1} Gamma + D`` by a linear solve at each z. Unlike
    the polynomial ``num(z)/den(z)`` of ``control.sample_system`` on a transfer
    function, this keeps its digits near z = 1 (issue 14, item 17: the
    polynomial form was off by 6e-3 at 0.1 rad/s with T = 16 ms).

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Continuous SISO model.
    frame_s : float
        Sample time T.
    z : array_like of complex
        Evaluation points.

    Returns
    -------
    ndarray of complex, the shape of ``z``.
    """
    import scipy.signal

    ss = _model(sys, "sys")
    frame_s = positive("frame_s", frame_s)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    z = np.asarray(z, dtype=complex)
    if A.shape[0] == 0:
        return np.full(z.shape, complex(D[0, 0]))
    Phi, Gam, _, _, _ = scipy.signal.cont2discrete((A, B, C, D), frame_s, method="zoh")
    n = Phi.shape[0]
    zf = z.reshape(-1)
    lhs = zf[:, None, None] * np.eye(n)[None] - Phi[None]
    g = np.linalg.solve(lhs, np.broadcast_to(Gam.astype(complex), (zf.size, n, 1)))
    return ((C[None] @ g)[:, 0, 0] + D[0, 0]).reshape(z.shape)


def fd_responses(delay_s, frame_s, w_rad_s=None, plant=None, pilot=None):
    """Frequency responses of the Sec. 4.2 loop at ``z_i = e^{j w_i T}``.

    ``H_d(z) = Z{(1 - e^{-Ts})/s [s H_ac(s)] H_op(s) H_td(s)}`` (Eq. (4.4), the
    delayed velocity) and ``H_0(z) = Z{(1 - e^{-Ts})/s H_ac(s) H_op(s)}``
    (Eq. (4.6), the undelayed displacement), both ZOH-discretized in state
    space and evaluated by :func:`zoh_response` (series connections of the
    models' state-space realizations; no transfer-function polynomials).

    Parameters
    ----------
    delay_s, frame_s : float
        Transport delay t_d (Pade of Eq. (2.4) for H_td) and frame time T.
    w_rad_s : array_like, optional
        Frequencies (default :data:`DEFAULT_W_RAD_S`), below Nyquist.
    plant : control.TransferFunction or StateSpace, optional
        H_ac, strictly proper (its rate s H_ac must have no impulse); default
        Eq. (2.11) (:func:`delaycomp.loop.aircraft_model`).
    pilot : control.TransferFunction or StateSpace, optional
        H_op; default Eq. (2.10) with its 0.3 s delay as a 2nd-order Pade
        (:func:`delaycomp.loop.pilot_model` with ``delay='pade'``).

    Returns
    -------
    w, z, Hd, H0 : ndarray
    """
    from .loop import aircraft_model, pade_tf, pilot_model

    delay_s = positive("delay_s", delay_s)
    frame_s = positive("frame_s", frame_s)
    w = np.asarray(DEFAULT_W_RAD_S if w_rad_s is None else w_rad_s, dtype=float).reshape(-1)
    if w.size == 0 or not np.all(np.isfinite(w)) or np.any(w <= 0) or np.any(w >= np.pi / frame_s):
        raise DesignError(f"w_rad_s must be finite frequencies in (0, pi/frame_s = {np.pi / frame_s:.4g}) rad/s")
    hac = _model(plant, "plant") or control.ss(aircraft_model())
    hop = _model(pilot, "pilot") or control.ss(pilot_model(delay="pade"))
    htd = control.ss(pade_tf(delay_s, 2))
    # s * H_ac as the rate output C A x + C B u of H_ac's own realization: no
    # pole-zero cancellation needed (H_ac's integrator becomes unobservable).
    hd = control.series(htd, hop, _rate(hac))
    h0 = control.series(hop, hac)
    z = np.exp(1j * w * frame_s)
    return w, z, zoh_response(hd, frame_s, z), zoh_response(h0, frame_s, z)


def _integrator(z, frame_s):
    # Trapezoidal integration Y/V = T/2 (1 + z^-1)/(1 - z^-1) (NOTES.md: the
    # report's Eq. (4.5) has the fraction upside down).
    return frame_s / 2 * (1 + 1 / z) / (1 - 1 / z)


def fd_cost(b, delay_s, frame_s, w_rad_s=None, plant=None, pilot=None):
    """Cost (4.3), ``I = 1/2 sum_i |H_d(z_i) H_McF(z_i) - H_0(z_i)|^2``.

    ``H_McF(z) = T/2 (1 + z^-1)/(1 - z^-1) + sum_k b_k z^-k`` (Eq. (4.5) with
    the integration corrected). Arguments as in :func:`fd_responses`.
    """
    _, z, hd, h0 = fd_responses(delay_s, frame_s, w_rad_s, plant, pilot)
    return _fd_cost(b, z, hd, h0, frame_s)


def _fd_cost(b, z, hd, h0, frame_s):
    """Cost (4.3) from the responses of :func:`fd_responses`."""
    b = np.asarray(b, dtype=float).reshape(-1)
    hm = _integrator(z, frame_s) + sum(bk * z ** (-k) for k, bk in enumerate(b))
    return float(0.5 * np.sum(np.abs(hd * hm - h0) ** 2))


def fd_least_squares(delay_s, frame_s, w_rad_s=None, plant=None, pilot=None, taps=3):
    """Frequency-domain least-squares McFarland design, Eqs. (4.3)-(4.9) as corrected.

    Minimizes cost (4.3) over b: with ``H_T = H_0 - H_d T/2 (1+z^-1)/(1-z^-1)``
    the residual is ``H_d(z_i) sum_k b_k z_i^-k - H_T(z_i)``, linear in b. The
    regressors are ``H_d(z_i) [1, z_i^-1, z_i^-2]`` and the real and imaginary
    parts are stacked as separate rows (NOTES.md: Eqs. (4.8)-(4.9) add them and
    omit H_d), so ``b = lstsq(A, b)`` of Eq. (4.7) minimizes (4.3) exactly.

    Parameters
    ----------
    delay_s, frame_s, w_rad_s, plant, pilot
        As in :func:`fd_responses`.
    taps : int, optional
        Number of coefficients (default 3).

    Returns
    -------
    FdLeastSquares
    """
    m = _whole("taps", taps, 1)
    w, z, hd, h0 = fd_responses(delay_s, frame_s, w_rad_s, plant, pilot)
    ht = h0 - hd * _integrator(z, frame_s)
    cols = np.stack([hd * z ** (-k) for k in range(m)], axis=1)
    A = np.vstack([cols.real, cols.imag])
    rhs = np.concatenate([ht.real, ht.imag])
    b, *_ = np.linalg.lstsq(A, rhs, rcond=None)
    return FdLeastSquares(b, _fd_cost(b, z, hd, h0, frame_s), w, float(delay_s), float(frame_s))
