"""State-space predictors: Sobiski/Cardullo (Sec. 3.3) and the reference-model predictor (Sec. 4.5).

Sobiski/Cardullo, Eqs. (3.19)-(3.23): for a known LTI plant ``x' = A x + B u``, with the
future input held at its current value, ``x_p = Phi x + Psi B u`` and
``y_p = C Phi x + (C Psi B + D) u``; discrete form Eqs. (3.24)-(3.27). See
:func:`sobiski_cardullo`.

Reference-model predictor, Sec. 4.5: a low-order reference model ``b(s)/a(s)`` in the
observable canonical form of Eqs. (4.32)/(4.39) turns the measured ``y, y', y''``, the
stick ``u`` and an integral into a filter state ``x`` (Eqs. (4.33), (4.40)); then
``y_p = C (Phi x + Psi B u)``, which reduces to five constant weights (Eqs. (4.41)-(4.43),
(4.57)). See :func:`reference_model_predictor` (continuous, with the runtime kinds
``state_space_coeff`` and ``state_space``), :func:`discrete_reference_predictor`
(Eqs. (4.44)-(4.47)) and the time-variant forms :class:`TimeVariantPredictor` (Eq. (D.6))
and :class:`DiscreteTimeVariantPredictor` (Eq. (D.9)).

The runtime regressors are ``r = [y, dy, ddy, u, I]`` with ``I`` the trapezoidal integral
of ``w_u u + w_y y`` from the first sample; ``y_p = c . r``. Mapping of the report's terms:

=========  =============================  ==================================================
order      report (Eq.)                   runtime c, (w_u, w_y)
=========  =============================  ==================================================
4          c0 y + c1 y' + c2 y'' + c3 u   ``[c0, c1, c2, c3, c4]``; x4='report': (1, 0);
           + c4 int(u)   (4.42)           x4='exact': (1, -a0/b0)  [x4 = int(b0 u - a0 y)]
3          c0 y + c1 y' + c2 int(y)       ``[c0, c1, 0, c3, c4]``, (1, c2/c4 = -a0/b0)
           + c3 u + c4 int(u)   (4.43)
2          alpha0 y + alpha1 y' + c3 u    ``[c0, c1, 0, c3, 0]`` (no integral)
           (4.57)
1          c0 y + c3 u                    ``[c0, 0, 0, c3, 0]``
=========  =============================  ==================================================

(If ``b0 = 0`` the integral weight goes into ``w_u, w_y`` instead: ``c4 = phi_1n``,
``(w_u, w_y) = (b0, -a0)``.)

Corrections of the report (see docs/statespace.md)
---------------------------------------------------
* Eq. (4.33): ``x4 = b0 int(u)`` drops ``-a0 int(y)``; the observable form gives
  ``x4 = int(b0 u - a0 y)`` (option ``x4``; they agree when a0 = 0, e.g. Model II).
* Tables 4.6, 4.8: several third/fourth-order terms are wrong; the corrected series
  (derived with sympy, ``tests/test_statespace.py`` re-derives them) are in
  :func:`taylor_coefficients`.
* Table 4.3's "psi_1" is the first element of ``Psi B``, not of ``Psi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from . import stm
from ._validate import nonnegative, positive
from .errors import DesignError

__all__ = [
    "plant_matrices",
    "SobiskiCardullo",
    "sobiski_cardullo",
    "observable_form",
    "state_map",
    "ReferenceModelPredictor",
    "reference_model_predictor",
    "taylor_coefficients",
    "run_coefficients",
    "run_full",
    "DiscreteReferencePredictor",
    "discrete_reference_predictor",
    "TimeVariantPredictor",
    "DiscreteTimeVariantPredictor",
    "prediction_error",
    "bandwidth_sweep",
    "plot_bandwidth_sweep",
    "MODEL_A_3RD",
    "MODEL_B_3RD",
]

#: 3rd-order "model A" of Sec. 4.5.4 (not given in the report), reconstructed: the
#: (num, den) with a1 = 0.3050 (text after Table 4.6) that reproduces Table 4.4's c0..c4 at
#: t_d = 0.186 s and has Table 4.7's bandwidth 0.6069 rad/s (b0 = a0 follows from
#: c2 = -c4). It then gives Table 4.5's row at 0.192 s to the printed digits (c3: 0.00383
#: vs 0.0039). See docs/statespace.md.
MODEL_A_3RD = ((-0.01268132, 0.21389595, 0.04450316), (1.0, 0.6428546, 0.3050, 0.04450316))

#: 3rd-order "model B" of Sec. 4.5.4, reconstructed the same way from a1 = 62.1314,
#: Table 4.5's c0..c4 at t_d = 0.192 s and Table 4.7's bandwidth 8.0561 rad/s.
MODEL_B_3RD = ((-0.66049701, 65.40193318, 66.20858338), (1.0, 12.72567732, 62.1314, 66.20858338))


# ---------------------------------------------------------------- plants


def plant_matrices(plant):
    """(A, B, C, D, dt) of a plant given as control.StateSpace, control.TransferFunction
    or an (A, B, C, D) tuple (dt = 0 for continuous time, None for a tuple)."""
    if isinstance(plant, control.TransferFunction):
        plant = control.ss(plant)
    if isinstance(plant, control.StateSpace):
        dt = plant.dt
        return (np.asarray(plant.A, float), np.asarray(plant.B, float), np.asarray(plant.C, float),
                np.asarray(plant.D, float), 0 if dt is None else dt)
    if isinstance(plant, (tuple, list)) and len(plant) == 4:
        A, B, C, D = (np.atleast_2d(np.asarray(m, dtype=float)) for m in plant)
        n = A.shape[0]
        if A.shape != (n, n):
            raise DesignError(f"plant: A must be square, got {A.shape}")
        if B.shape[0] != n:
            B = B.T
        if C.shape[1] != n:
            C = C.T
        if B.shape[0] != n or C.shape[1] != n or D.shape != (C.shape[0], B.shape[1]):
            raise DesignError(f"plant: inconsistent shapes A {A.shape}, B {B.shape}, C {C.shape}, D {D.shape}")
        return A, B, C, D, 0
    raise DesignError(f"plant must be a control.StateSpace, control.TransferFunction or (A, B, C, D), "
                      f"got {type(plant).__name__}")


# ---------------------------------------------------------------- Sobiski/Cardullo


@dataclass(frozen=True)
class SobiskiCardullo:
    """A Sobiski/Cardullo predictor, Eqs. (3.19)-(3.23) (continuous) or (3.24)-(3.27).

    Attributes
    ----------
    A, B, C, D : ndarray
        The plant (for a discrete design, A and B are G and H).
    delay_s : float
    phi, psi, psi_b : ndarray
        ``Phi = e^(A t_d)``, ``Psi``, ``Psi B`` (discrete: ``Phi_d(l)``, ``sum G^j``,
        ``Psi_d(l)``, with Eq. (3.27) folded in for a fractional delay).
    frame_s : float or None
        None for the continuous predictor.
    frames, tau_s : int, float
        Discrete only: ``t_d = frames * T + tau``.
    method : str
        The Phi/Psi method (:func:`delaycomp.stm.transition`).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    delay_s: float
    phi: np.ndarray
    psi: np.ndarray
    psi_b: np.ndarray
    frame_s: float | None = None
    frames: int | None = None
    tau_s: float | None = None
    method: str = "expm"

    @property
    def dt(self):
        return 0 if self.frame_s is None else self.frame_s

    def predict(self, x, u):
        """``(x_p, y_p)`` from the state x and input u: Eqs. (3.22), (3.23)."""
        x = np.asarray(x, float)
        u = np.atleast_1d(np.asarray(u, float))
        xp = self.phi @ x + self.psi_b @ u
        return xp, self.C @ xp + self.D @ u

    def predictor(self):
        """The predictor as a static LTI system from ``[x (n), u (m)]`` to ``y_p``:
        ``D = [C Phi, C Psi B + D]`` (Eq. (3.23)), with the design's dt."""
        Dp = np.hstack([self.C @ self.phi, self.C @ self.psi_b + self.D])
        return control.ss([], [], [], Dp, dt=self.dt)

    def compensated(self):
        """The plant with output ``y_p``: ``(A, B, C Phi, C Psi B + D)`` (Eq. (3.23)).

        The transfer function from u to y_p; in a loop with a transport delay ``t_d``
        after it (Fig. 3.12) the delay is compensated. Realisation-independent, because
        Phi and Psi commute with A.
        """
        return control.ss(self.A, self.B, self.C @ self.phi, self.C @ self.psi_b + self.D, dt=self.dt)

    def to_dict(self):
        return {"phi": self.phi.tolist(), "psi_b": self.psi_b.tolist(), "C": self.C.tolist(),
                "D": self.D.tolist(), "delay_s": self.delay_s, "frame_s": self.frame_s}


def sobiski_cardullo(plant, delay_s, frame_s=None, method="expm"):
    """Design the Sobiski/Cardullo predictor of a plant, Eqs. (3.19)-(3.27).

    Parameters
    ----------
    plant : control.StateSpace, control.TransferFunction or (A, B, C, D)
        Continuous or discrete (``dt > 0``) LTI model.
    delay_s : float
        Prediction time t_d, s (>= 0).
    frame_s : float, optional
        For a continuous plant: design the discrete predictor of Eq. (3.24) with
        ``G = e^(A T)``, ``H = Psi(T) B`` (zero-order hold), ``Phi_d(l) = G^l``,
        ``Psi_d(l) = sum_{j<l} G^j H`` (Eqs. (3.25), (3.26)), and the interpolation of
        Eq. (3.27) over the fraction ``tau = t_d - l T``. For a discrete plant it must be
        None or equal to its dt, and t_d must be a whole number of frames.
    method : str
        Phi/Psi method for :func:`delaycomp.stm.transition`.

    Returns
    -------
    SobiskiCardullo

    Examples
    --------
    >>> import control
    >>> d = sobiski_cardullo(control.tf([1], [1, 1, 0]), 0.2)
    >>> round(float(d.compensated().D[0, 0]), 6)  # C Psi B: the compensated system's D
    0.018731
    """
    td = nonnegative("delay_s", delay_s)
    A, B, C, D, dt = plant_matrices(plant)
    if dt:  # discrete plant: G = A, H = B
        T = float(dt) if dt is not True else None
        if T is None:
            raise DesignError("plant: a discrete plant needs a numeric dt")
        if frame_s is not None and abs(frame_s - T) > 1e-12:
            raise DesignError(f"frame_s = {frame_s!r} differs from the plant's dt = {T!r}")
        l = td / T
        if abs(l - round(l)) > 1e-9:
            raise DesignError(f"delay_s = {td!r} is not a whole number of frames of {T} s; the fractional "
                              "interpolation of Eq. (3.27) needs the continuous plant")
        l = int(round(l))
        phi_d, psi_b = stm.discrete_transition(A, B, l)
        _, psi = stm.discrete_transition(A, np.eye(A.shape[0]), l)
        return SobiskiCardullo(A, B, C, D, td, phi_d, psi, psi_b, T, l, 0.0, "discrete")
    if frame_s is None:
        r = stm.transition(A, td, B, method=method)
        return SobiskiCardullo(A, B, C, D, td, r.phi, r.psi, r.psi_b, None, None, None, r.method)
    T = positive("frame_s", frame_s)
    G, H = stm.discretize(A, B, T, method=method)
    phi, psi_b, l, tau = stm.fractional_transition(A, B, T, td, method=method)
    psi = stm.transition(A, td, method=method).psi
    return SobiskiCardullo(G, H, C, D, td, phi, psi, psi_b, T, l, tau, method)


# ---------------------------------------------------------------- reference models


def _trim_leading_zeros(x):
    # np.trim_zeros(x, "f"), without its per-call overhead (a design calls this 12 times)
    nz = np.flatnonzero(x)
    return x[nz[0]:] if nz.size else x[:0]


def _num_den(model):
    """(num, den, name, bandwidth) of a reference model: RefModel, name, path, TF, SS,
    or (num, den); den made monic, highest power first."""
    name, bw = None, None
    if isinstance(model, (str,)) or hasattr(model, "__fspath__"):
        from . import refmodels

        model = refmodels.load(model)
    if hasattr(model, "num") and hasattr(model, "den") and hasattr(model, "name") and not isinstance(
            model, control.TransferFunction):
        name, bw = model.name, getattr(model, "bandwidth_rad_s", None)
        num, den = model.num, model.den
    elif isinstance(model, (control.TransferFunction, control.StateSpace)):
        tf = control.tf(model) if isinstance(model, control.StateSpace) else model
        if tf.ninputs != 1 or tf.noutputs != 1:
            raise DesignError("model must be SISO")
        if not tf.isctime():
            raise DesignError("model must be continuous-time")
        num, den = np.squeeze(tf.num[0][0]), np.squeeze(tf.den[0][0])
    elif isinstance(model, (tuple, list)) and len(model) == 2:
        num, den = model
    else:
        raise DesignError(f"model must be a RefModel, name, file, control.TransferFunction or (num, den), "
                          f"got {type(model).__name__}")
    num = _trim_leading_zeros(np.atleast_1d(np.asarray(num, float)))
    den = _trim_leading_zeros(np.atleast_1d(np.asarray(den, float)))
    if den.size < 2 or num.size == 0 or not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise DesignError(f"model: need a finite num and a den of degree >= 1, got {num.tolist()}, {den.tolist()}")
    if num.size >= den.size:
        raise DesignError(f"model: must be strictly proper (deg num < deg den), got num {num.tolist()}, "
                          f"den {den.tolist()}")
    num, den = num / den[0], den / den[0]
    return num, den, name, bw


def observable_form(num, den):
    """Observable canonical form of ``b(s)/a(s)``, Eqs. (4.32), (4.39), any order n.

    ``A[:, 0] = -[a_(n-1), ..., a_0]``, ones on the superdiagonal, ``B = [b_(n-1), ..., b_0]``
    (for n = 4 with deg b <= 2, ``B = [0, b2, b1, b0]`` as in Eq. (4.32)), ``C = [1, 0, ...]``,
    ``D = 0``: the output is the first state.

    Returns
    -------
    A (n, n), B (n,), C (n,)
    """
    num, den, _, _ = _num_den((num, den))
    n = den.size - 1
    A = np.zeros((n, n))
    A[:, 0] = -den[1:]
    A[:-1, 1:] = np.eye(n - 1)
    B = np.zeros(n)
    B[n - num.size:] = num
    C = np.zeros(n)
    C[0] = 1.0
    return A, B, C


def state_map(num, den, x4="exact"):
    """The filter state from the regressors: ``x = M r``, ``r = [y, dy, ddy, u, I]``,
    Eqs. (4.33), (4.40); with the integral weights.

    ``I`` is the integral of ``w_u u + w_y y``. Order 4 (Eq. (4.33)): ``x1 = y``,
    ``x2 = y' + a3 y``, ``x3 = y'' + a3 y' + a2 y - b2 u``, ``x4 = I`` with
    ``(w_u, w_y) = (b0, -a0)`` for ``x4='exact'`` or ``(b0, 0)`` for the report's
    ``x4 = b0 int(u)`` (``x4='report'``). Order 3 (Eq. (4.40)): ``x1 = y``,
    ``x2 = y' + a2 y - b2 u``, ``x3 = I`` with ``(b0, -a0)`` (the report keeps the a0 term
    here). Order 2: ``x2 = y' + a1 y - b1 u``. Order 1: ``x1 = y``.

    Returns
    -------
    M : ndarray (n, 5)
    w_u, w_y : float

    Raises
    ------
    DesignError
        For n > 4 (the state would need y''' or a double integral, Sec. 4.5.4), or n = 4
        with ``b3 != 0`` (x3 would need u').
    """
    num, den, _, _ = _num_den((num, den))
    if x4 not in ("exact", "report"):
        raise DesignError(f"x4 must be 'exact' or 'report', got {x4!r}")
    n = den.size - 1
    a = den[1:][::-1]            # a0 .. a_(n-1)
    b = np.zeros(n)
    b[: num.size] = num[::-1]     # b0 .. b_(n-1)
    M = np.zeros((n, 5))
    w_u = w_y = 0.0
    if n > 4:
        raise DesignError(f"model: order {n} > 4 is not supported: its filter state would need the jerk y''' "
                          "or a double integral (Sec. 4.5.4); reduce the model (e.g. balanced truncation)")
    M[0, 0] = 1.0
    if n == 2:
        M[1] = [a[1], 1.0, 0.0, -b[1], 0.0]
    elif n == 3:
        M[1] = [a[2], 1.0, 0.0, -b[2], 0.0]
        M[2, 4] = 1.0
        w_u, w_y = b[0], -a[0]
    elif n == 4:
        if abs(b[3]) > 1e-12 * max(1.0, np.max(np.abs(b))):
            raise DesignError(f"model: a 4th-order reference model needs deg num <= 2 (Eq. (4.31)); b3 = {b[3]!r} "
                              "would put u' into x3")
        M[1] = [a[3], 1.0, 0.0, 0.0, 0.0]
        M[2] = [a[2], a[3], 1.0, -b[2], 0.0]
        M[3, 4] = 1.0
        w_u, w_y = b[0], (-a[0] if x4 == "exact" else 0.0)
    return M, float(w_u) + 0.0, float(w_y) + 0.0


def _c_from(phi_row, psib1, M, w_u, w_y):
    """Runtime weights c (of r) and normalised integral weights from C Phi, (Psi B)_1, M."""
    c = phi_row @ M
    c[3] += psib1
    # normalise so that c4 multiplies int(u + (w_y/w_u) y), i.e. c4 = phi_1n b0 (Eq. (4.42))
    if c[4] != 0.0 and w_u != 0.0:
        c[4] *= w_u
        w_y, w_u = w_y / w_u, 1.0
    elif c[4] == 0.0:
        w_u, w_y = 1.0, 0.0
    return c + 0.0, float(w_u) + 0.0, float(w_y) + 0.0


def taylor_coefficients(num, den, delay_s):
    """The coefficients truncated after ``t_d^4``: Tables 4.6 (order 3) and 4.8 (order 4),
    corrected.

    Order 3, ``(b2 s^2 + b1 s + b0)/(s^3 + a2 s^2 + a1 s + a0)``, Eq. (4.43) order
    ``[c0 (y), c1 (y'), c2 (int y), c3 (u), c4 (int u)]``::

        c0 = 1 - a1 t^2/2 + (a1 a2 - a0) t^3/6 + (a0 a2 + a1^2 - a1 a2^2) t^4/24
        c1 = t - a2 t^2/2 + (a2^2 - a1) t^3/6 + (2 a1 a2 - a2^3 - a0) t^4/24
        c2 = -a0 t^2/2 + a0 a2 t^3/6 + (a0 a1 - a0 a2^2) t^4/24
        c3 = (t^2/2 - a2 t^3/6 + (a2^2 - a1) t^4/24) b1 + (t^3/6 - a2 t^4/24) b0
        c4 = (t^2/2 - a2 t^3/6 + (a2^2 - a1) t^4/24) b0

    Order 4, ``(b2 s^2 + b1 s + b0)/(s^4 + a3 s^3 + ... + a0)``, Eq. (4.42)::

        c0 = 1 - a1 t^3/6 + (a1 a3 - a0) t^4/24
        c1 = t - a2 t^3/6 + (a2 a3 - a1) t^4/24
        c2 = t^2/2 - a3 t^3/6 + (a3^2 - a2) t^4/24
        c3 = (t^3/6 - a3 t^4/24) b1 + b0 t^4/24
        c4 = (t^3/6 - a3 t^4/24) b0

    (Table 4.6 has wrong signs or indices in c1's t^4, c2's t^3 and t^4, c3's and c4's t^3
    terms; Table 4.8's c3 has b2 and a1 where b1 and 1 belong.) For other orders the same
    truncation is taken numerically (Phi and Psi B by their series to t^4).

    Returns
    -------
    ndarray (5,)
        In the equation's order (for order 3, c2 multiplies int(y)).
    """
    num, den, _, _ = _num_den((num, den))
    t = nonnegative("delay_s", delay_s)
    n = den.size - 1
    a = den[1:][::-1]
    b = np.zeros(max(n, 3))
    b[: num.size] = num[::-1]
    if n == 3:
        a0, a1, a2 = a
        b0, b1 = b[0], b[1]
        p = t * t / 2 - a2 * t ** 3 / 6 + (a2 * a2 - a1) * t ** 4 / 24
        return np.array([
            1 - a1 * t ** 2 / 2 + (a1 * a2 - a0) * t ** 3 / 6 + (a0 * a2 + a1 ** 2 - a1 * a2 ** 2) * t ** 4 / 24,
            t - a2 * t ** 2 / 2 + (a2 ** 2 - a1) * t ** 3 / 6 + (2 * a1 * a2 - a2 ** 3 - a0) * t ** 4 / 24,
            -a0 * t ** 2 / 2 + a0 * a2 * t ** 3 / 6 + (a0 * a1 - a0 * a2 ** 2) * t ** 4 / 24,
            p * b1 + (t ** 3 / 6 - a2 * t ** 4 / 24) * b0,
            p * b0,
        ])
    if n == 4:
        a0, a1, a2, a3 = a
        b0, b1 = b[0], b[1]
        return np.array([
            1 - a1 * t ** 3 / 6 + (a1 * a3 - a0) * t ** 4 / 24,
            t - a2 * t ** 3 / 6 + (a2 * a3 - a1) * t ** 4 / 24,
            t ** 2 / 2 - a3 * t ** 3 / 6 + (a3 ** 2 - a2) * t ** 4 / 24,
            (t ** 3 / 6 - a3 * t ** 4 / 24) * b1 + b0 * t ** 4 / 24,
            (t ** 3 / 6 - a3 * t ** 4 / 24) * b0,
        ])
    A, B, _ = observable_form(num, den)
    r = stm.transition_taylor(A, t, B, terms=4, on_inaccurate="ignore")
    # Psi's series to t^4 is t (I + At/2 + (At)^2/6 + (At)^3/24): drop the t^5 term
    psib = sum(t ** (k + 1) * np.linalg.matrix_power(A, k) @ B / math.factorial(k + 1) for k in range(4))
    M, w_u, w_y = state_map(num, den)
    c, _, _ = _c_from(r.phi[0], psib[0], M, w_u, w_y)
    return _eq_order(c, n, a, b)


def _eq_order(c, n, a, b):
    """Runtime weights -> the coefficients in the report's equation order."""
    if n == 3:
        # c4 * int(u + w_y y): c2 (int y) = phi_13 * (-a0) = -c4 a0 / b0
        c4 = c[4]
        c2 = -a[0] * (c4 / b[0]) if b[0] != 0 else 0.0
        return np.array([c[0], c[1], c2, c[3], c4])
    return np.array(c, dtype=float)


@dataclass(frozen=True)
class ReferenceModelPredictor:
    """A reference-model state-space predictor (Sec. 4.5), continuous.

    Attributes
    ----------
    num, den : ndarray
        The reference model, highest power first, den monic.
    delay_s, frame_s : float
    A, B, C : ndarray
        Observable canonical form (Eq. (4.32)/(4.39)).
    phi, psi_b : ndarray
        ``e^(A t_d)`` and ``Psi(t_d) B``.
    state_map : ndarray (n, 5)
        ``x = M r`` (Eqs. (4.33), (4.40)); full form's integral weights
        ``state_integral_u_weight``, ``state_integral_y_weight``.
    c : ndarray (5,)
        Runtime weights of ``r = [y, dy, ddy, u, I]`` (exact, or Taylor if ``approx``).
    integral_u_weight, integral_y_weight : float
        ``I = int(w_u u + w_y y)`` for the coefficient form.
    c_eq : ndarray (5,)
        c0..c4 in the order of the report's equation (Eq. (4.42), (4.43); for order 2,
        Eq. (4.57) as ``[alpha0, alpha1, 0, c3, 0]``).
    c_exact, c_taylor : ndarray (5,)
        Both, in the equation's order.
    x4, approx, method, name : str
    bandwidth_rad_s : float or None
    """

    num: np.ndarray
    den: np.ndarray
    delay_s: float
    frame_s: float
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    phi: np.ndarray
    psi_b: np.ndarray
    state_map: np.ndarray
    state_integral_u_weight: float
    state_integral_y_weight: float
    c: np.ndarray
    integral_u_weight: float
    integral_y_weight: float
    c_eq: np.ndarray
    c_exact: np.ndarray
    c_taylor: np.ndarray
    x4: str = "exact"
    approx: str | None = None
    method: str = "expm"
    name: str | None = None
    bandwidth_rad_s: float | None = None
    error_estimate: float = field(default=0.0)

    @property
    def order(self):
        return self.A.shape[0]

    def tf(self):
        """The reference model as a control.TransferFunction."""
        return control.tf(self.num.tolist(), self.den.tolist())

    def design(self, form="coeff"):
        """The JSON-able runtime design: kind ``state_space_coeff`` (``form='coeff'``) or
        ``state_space`` (``form='full'``)."""
        if form == "coeff":
            d = {"kind": "state_space_coeff", "c": [float(x) for x in self.c], "frame_s": self.frame_s,
                 "integral_u_weight": self.integral_u_weight, "integral_y_weight": self.integral_y_weight,
                 "integral_init": 0.0}
            if not np.allclose(self.c, self.c_eq, rtol=1e-12, atol=1e-15):
                # The report's coefficients (Eq. (4.43) for a 3rd-order model) are `c`;
                # the runtime's regressor weights go under `weights`.
                d["weights"], d["c"] = d["c"], [float(x) for x in self.c_eq]
            return d
        if form == "full":
            if self.approx:
                raise DesignError("form='full' uses the exact Phi and Psi B; design with approx=None")
            return {"kind": "state_space", "phi": self.phi.tolist(), "psi_b": self.psi_b.tolist(),
                    "c_out": self.C.tolist(), "state_map": self.state_map.tolist(), "frame_s": self.frame_s,
                    "integral_u_weight": self.state_integral_u_weight,
                    "integral_y_weight": self.state_integral_y_weight, "integral_init": 0.0}
        raise DesignError(f"form must be 'coeff' or 'full', got {form!r}")

    def to_filter(self, channels=1, form="coeff"):
        """The runtime filter (``delaycomp.filters.StateSpaceCoefficients`` or
        ``StateSpaceFull``); needs the Rust core's state-space kinds."""
        from . import filters

        cls = getattr(filters, "StateSpaceCoefficients" if form == "coeff" else "StateSpaceFull", None)
        if cls is None:
            raise DesignError("this build of delaycomp has no state-space runtime filters yet")
        return cls._from_design(self.design(form), channels)

    def predict(self, y, dy, ddy, u, form="coeff"):
        """Batch prediction by the numpy reference of the runtime (:func:`run_coefficients`,
        :func:`run_full`)."""
        d = self.design(form)
        if form == "coeff":
            return run_coefficients(d, y, dy, ddy, u)
        return run_full(d, y, dy, ddy, u)


def reference_model_predictor(model, delay_s, frame_s=0.016, x4="exact", approx=None, method="expm"):
    """Design the reference-model state-space predictor of Sec. 4.5.

    Parameters
    ----------
    model : RefModel, str (name or JSON file for :func:`delaycomp.refmodels.load`),
            control.TransferFunction, control.StateSpace or (num, den)
        Strictly proper SISO reference model of order 1-4 (Eqs. (4.31), (4.38)).
    delay_s : float
        Prediction time t_d, s.
    frame_s : float
        Frame period of the runtime (for the trapezoidal integral), s.
    x4 : {"exact", "report"}
        4th order: ``x4 = int(b0 u - a0 y)`` (observable form) or the report's
        ``b0 int(u)`` (Eq. (4.33)). Identical when a0 = 0.
    approx : {None, "taylor"}
        Use the t_d^4-truncated coefficients (Tables 4.6, 4.8, corrected) in ``c``.
    method : str
        Phi/Psi method (:func:`delaycomp.stm.transition`).

    Returns
    -------
    ReferenceModelPredictor

    Examples
    --------
    >>> p = reference_model_predictor("model-ii", 0.186)
    >>> [round(float(x), 5) for x in p.c_eq]
    [0.98276, 0.17803, 0.01133, 0.00837, 0.0272]
    """
    num, den, name, bw = _num_den(model)
    td = nonnegative("delay_s", delay_s)
    T = positive("frame_s", frame_s)
    if approx not in (None, "taylor", "none"):
        raise DesignError(f"approx must be None or 'taylor', got {approx!r}")
    approx = None if approx == "none" else approx
    n = den.size - 1
    M, swu, swy = state_map(num, den, x4)
    A, B, C = observable_form(num, den)
    r = stm.transition(A, td, B, method=method)
    psi_b = r.psi_b.ravel()
    c_run, w_u, w_y = _c_from(r.phi[0], psi_b[0], M, swu, swy)
    a = den[1:][::-1]
    b = np.zeros(max(n, 3))
    b[: num.size] = num[::-1]
    c_exact = _eq_order(c_run, n, a, b)
    c_tay = taylor_coefficients(num, den, td)
    if approx == "taylor":
        # the same mapping onto the regressors as the exact weights
        if n == 3:
            c_run = np.array([c_tay[0], c_tay[1], 0.0, c_tay[3], c_tay[4]])
        else:
            c_run = c_tay.copy()
    c_eq = c_tay if approx == "taylor" else c_exact
    if bw is None:
        try:
            from . import refmodels

            bw = refmodels.bandwidth(control.tf(num.tolist(), den.tolist()))
        except Exception:  # a model without a defined bandwidth (unstable loop)
            bw = None
    if bw is not None and not math.isfinite(bw):
        bw = None
    return ReferenceModelPredictor(num, den, td, T, A, B, C, r.phi, psi_b, M, swu, swy, c_run, float(w_u),
                                   float(w_y), c_eq, c_exact, c_tay, x4, approx, r.method, name, bw,
                                   r.error_estimate)


# ---------------------------------------------------------------- numpy reference of the runtime


def _regressors(design, y, dy, ddy, u):
    """The runtime's regressors ``(y, dy, ddy, u, I)`` as float arrays; ``I`` is the
    trapezoidal integral of ``v = w_u u + w_y y`` from ``integral_init`` (the design's keys)."""
    T = float(design["frame_s"])
    w_u = float(design.get("integral_u_weight", 1.0))
    w_y = float(design.get("integral_y_weight", 0.0))
    init = float(design.get("integral_init", 0.0))
    y, dy, ddy, u = (np.asarray(s, float) for s in (y, dy, ddy, u))
    v = w_u * u + w_y * y
    I = np.empty_like(v)
    I[0] = init
    if v.size > 1:
        I[1:] = init + np.cumsum(T / 2 * (v[1:] + v[:-1]))
    return y, dy, ddy, u, I


def run_coefficients(design, y, dy, ddy, u):
    """Numpy reference of the runtime kind ``state_space_coeff``: ``y_p(k) = c . r(k)``,
    ``r = [y, dy, ddy, u, I]``, ``I(0) = integral_init``,
    ``I(k) = I(k-1) + T/2 (v(k) + v(k-1))``, ``v = w_u u + w_y y``. Causal."""
    c = np.asarray(design.get("weights", design["c"]), float)
    y, dy, ddy, u, I = _regressors(design, y, dy, ddy, u)
    return c[0] * y + c[1] * dy + c[2] * ddy + c[3] * u + c[4] * I


def run_full(design, y, dy, ddy, u):
    """Numpy reference of the runtime kind ``state_space``: ``x = M r``,
    ``x_p = phi x + psi_b u``, ``y_p = c_out . x_p``."""
    phi = np.asarray(design["phi"], float)
    psi_b = np.asarray(design["psi_b"], float)
    c_out = np.asarray(design["c_out"], float)
    M = np.asarray(design["state_map"], float)
    y, dy, ddy, u, I = _regressors(design, y, dy, ddy, u)
    X = np.stack([y, dy, ddy, u, I], axis=1) @ M.T
    Xp = X @ phi.T + np.outer(u, psi_b)
    return Xp @ c_out


# ---------------------------------------------------------------- discrete reference model


class DiscreteReferencePredictor:
    """The discrete reference-model predictor, Eqs. (4.44)-(4.47); per sample.

    The filter state is rebuilt each frame from the measured ``y(k)`` and the previous
    state by Eq. (4.46) (``x1(k) = y(k)``,
    ``x_i(k) = -a_(n-i) y(k-1) + x_(i+1)(k-1) + b_(n-i) u(k-1)``), then
    ``x(k+l) = Phi_d(l) x(k) + Psi_d(l) u(k)`` and ``y_p = x1(k+l)``. Start-up: the state
    is primed with the steady state of the first ``(y, u)``.

    Attributes
    ----------
    G, H : ndarray
        Observable form of the pulse transfer function (Eq. (4.45)).
    num_z, den_z : ndarray
        Eq. (4.44), highest power first, den monic.
    phi_d, psi_d : ndarray
    frames : int
    """

    def __init__(self, num_z, den_z, frames):
        den_z = np.asarray(den_z, float)
        num_z = np.trim_zeros(np.asarray(num_z, float), "f")
        self.num_z, self.den_z = num_z / den_z[0], den_z / den_z[0]
        n = den_z.size - 1
        if self.num_z.size > n:
            raise DesignError("discrete model must be strictly proper")
        self.n = n
        G = np.zeros((n, n))
        G[:, 0] = -self.den_z[1:]
        G[:-1, 1:] = np.eye(n - 1)
        H = np.zeros(n)
        H[n - self.num_z.size:] = self.num_z
        self.G, self.H = G, H
        self.frames = int(frames)
        self.phi_d, psi = stm.discrete_transition(G, H, self.frames)
        self.psi_d = psi.ravel()
        self.reset()

    def reset(self):
        self._x = None
        self._prev = None

    def _prime(self, y, u):
        # steady state of x(k+1) = G x + H u with x1 = y
        a = self.den_z[1:][::-1]
        b = self.H[::-1]
        x = np.zeros(self.n)
        x[0] = y
        for i in range(self.n - 1, 0, -1):
            nxt = x[i + 1] if i + 1 < self.n else 0.0
            x[i] = -a[self.n - 1 - i] * y + nxt + b[self.n - 1 - i] * u
        return x

    def step(self, y, u):
        """Predicted ``y(k+l)`` from ``y(k), u(k)`` (Eqs. (4.46), (3.24))."""
        y, u = float(y), float(u)
        if self._x is None:
            x = self._prime(y, u)
        else:
            # x(k) = G x(k-1) + H u(k-1), with x1 replaced by the measurement (Eq. (4.46))
            x = self.G @ self._x + self.H * self._prev
            x[0] = y
        self._x, self._prev = x, u
        return float(self.phi_d[0] @ x + self.psi_d[0] * u)

    def step_simplified(self, y, u):
        """Eq. (4.47) for a 4th-order model (same result as :meth:`step`), corrected to use
        the rows of ``Phi_d(l)``, ``Psi_d(l)``:
        ``y(k+l) = g11 y(k) - (a2 g12 + a1 g13 + a0 g14) y(k-1) + g12 x3(k-1) + g13 x4(k-1)
        + (b2 g12 + b1 g13 + b0 g14) u(k-1) + h1 u(k)`` (plus ``b3`` via x1's row is not needed)."""
        if self.n != 4:
            raise DesignError("Eq. (4.47) is for a 4th-order model")
        y, u = float(y), float(u)
        if self._x is None:
            x = self._prime(y, u)
            self._x, self._prev, self._yprev = x, u, y
        g = self.phi_d[0]
        a0, a1, a2 = self.den_z[4], self.den_z[3], self.den_z[2]
        b0, b1, b2 = self.H[3], self.H[2], self.H[1]
        xm, um, ym = self._x, self._prev, self._x[0]
        yp = (g[0] * y - (a2 * g[1] + a1 * g[2] + a0 * g[3]) * ym + g[1] * xm[2] + g[2] * xm[3]
              + (b2 * g[1] + b1 * g[2] + b0 * g[3]) * um + self.psi_d[0] * u)
        x = self.G @ xm + self.H * um
        x[0] = y
        self._x, self._prev = x, u
        return float(yp)

    def process(self, y, u):
        """Batch over 1-D arrays."""
        self.reset()
        return np.array([self.step(a, b) for a, b in zip(np.asarray(y, float), np.asarray(u, float))])


def discrete_reference_predictor(model, delay_s, frame_s):
    """The discrete reference-model predictor of Sec. 4.5.3 from a continuous reference
    model (zero-order-hold pulse transfer function, Eq. (4.44)).

    Raises
    ------
    DesignError
        If ``delay_s`` is not a whole number of frames (the report's limitation).
    """
    num, den, _, _ = _num_den(model)
    td = nonnegative("delay_s", delay_s)
    T = positive("frame_s", frame_s)
    l = td / T
    if abs(l - round(l)) > 1e-6:
        raise DesignError(f"delay_s = {td!r} is not a whole number of frames of {T} s (Sec. 4.5.3)")
    dz = control.c2d(control.tf(num.tolist(), den.tolist()), T, "zoh")
    return DiscreteReferencePredictor(np.squeeze(dz.num[0][0]), np.squeeze(dz.den[0][0]), int(round(l)))


# ---------------------------------------------------------------- time-variant


class TimeVariantPredictor:
    """Continuous time-variant state-space predictor, Eq. (D.6), per frame.

    ``x(t + t_d) = e^(A(t) t_d) x(t) + (integral_0^t_d e^(A(t) tau) d tau) B(t) u(t)``,
    with A(t), B(t) supplied each frame (Phi, Psi recomputed every call).
    """

    def __init__(self, delay_s, method="expm"):
        self.delay_s = nonnegative("delay_s", delay_s)
        self.method = method

    def step(self, x, u, A, B):
        """Predicted state from the current ``x``, ``u``, ``A(t)``, ``B(t)``."""
        r = stm.transition(A, self.delay_s, B, method=self.method)
        return r.phi @ np.asarray(x, float) + r.psi_b @ np.atleast_1d(np.asarray(u, float))

    def reset(self):
        pass


class DiscreteTimeVariantPredictor:
    """Discrete time-variant state-space predictor, Eq. (D.9), per frame.

    ``x(k+l) = G(k)^l x(k) + (sum_{j<l} G(k)^j H(k)) u(k)`` with G(k), H(k) each frame.
    """

    def __init__(self, frames):
        if int(frames) != frames or frames < 0:
            raise DesignError(f"frames must be an integer >= 0, got {frames!r}")
        self.frames = int(frames)

    def step(self, x, u, G, H):
        phi_d, psi_d = stm.discrete_transition(G, H, self.frames)
        return phi_d @ np.asarray(x, float) + psi_d @ np.atleast_1d(np.asarray(u, float))

    def reset(self):
        pass


# ---------------------------------------------------------------- bandwidth study (Fig. 4.16)


def _simulate_plant(num, den, u, frame_s):
    """y, y', y'' of a strictly proper plant driven by u (zero-order hold), exact at samples."""
    A, B, _ = observable_form(num, den)
    n = A.shape[0]
    G, H = stm.discretize(A, B, frame_s)
    x = np.zeros(n)
    X = np.empty((u.size, n))
    for k in range(u.size):
        X[k] = x
        x = G @ x + H.ravel() * u[k]
    y = X[:, 0]
    # y' = C x' = C (A x + B u); y'' = C A (A x + B u) + C B u' (C B = 0 unless deg num = n-1)
    dx = X @ A.T + np.outer(u, B)
    dy = dx[:, 0]
    ddy = (dx @ A.T)[:, 0] + 0.0  # u' ignored: held input between frames
    return y, dy, ddy


def prediction_error(predictor, plant_num, plant_den, delay_s=None, frame_s=0.016, seconds=60.0, seed=0,
                     stick_bandwidth_rad_s=3.0):
    """Relative RMS error of a reference-model predictor on a simulated plant.

    The plant (num, den) is driven by low-pass filtered noise (a pilot-like stick, first
    order at ``stick_bandwidth_rad_s``); its exact y, y', y'' feed the predictor and the
    prediction is compared with ``y(t + t_d)``. Returns ``rms(y_p - y(t+t_d)) / rms(y(t+t_d) - y(t))``,
    i.e. 0 for a perfect predictor and 1 for no better than not predicting.
    """
    td = predictor.delay_s if delay_s is None else delay_s
    T = predictor.frame_s if frame_s is None else frame_s
    n_s = int(round(seconds / T))
    l = int(round(td / T))
    rng = np.random.default_rng(seed)
    w = rng.normal(size=n_s)
    a = math.exp(-stick_bandwidth_rad_s * T)
    u = np.empty(n_s)
    acc = 0.0
    for k in range(n_s):
        acc = a * acc + (1 - a) * w[k]
        u[k] = acc
    u = u / np.std(u)
    pn, pd, _, _ = _num_den((plant_num, plant_den))
    y, dy, ddy = _simulate_plant(pn, pd, u, T)
    yp = predictor.predict(y, dy, ddy, u)
    k0 = n_s // 10  # skip the start
    err = yp[k0:-l] - y[k0 + l:]
    base = y[k0:-l] - y[k0 + l:]
    return float(np.sqrt(np.mean(err ** 2)) / np.sqrt(np.mean(base ** 2)))


def bandwidth_sweep(base_num, base_den, scales, delay_s=0.192, plant=None, frame_s=0.016, **kwargs):
    """Scale a reference model's bandwidth (s -> s/scale) and measure the prediction.

    For each scale the reference model ``b(s/k)/a(s/k)`` (same DC gain and damping,
    bandwidth times k) is used to predict the plant (default: the unscaled base model),
    as in Fig. 4.16.

    Returns
    -------
    list of dict
        ``scale, bandwidth_rad_s, c (equation order), error`` per scale.
    """
    from . import refmodels

    bn, bd, _, _ = _num_den((base_num, base_den))
    pnum, pden = (bn, bd) if plant is None else _num_den(plant)[:2]
    out = []
    for k in scales:
        n, m = bd.size - 1, bn.size - 1
        den = bd * np.array([k ** (-(n - i)) for i in range(n + 1)])
        num = bn * np.array([k ** (-(m - i)) for i in range(m + 1)])
        den_m = den / den[0]
        num_m = num / den[0]
        p = reference_model_predictor((num_m, den_m), delay_s, frame_s=frame_s)
        try:
            bw = refmodels.bandwidth(control.tf(num_m.tolist(), den_m.tolist()))
        except Exception:
            bw = float("nan")
        err = prediction_error(p, pnum, pden, frame_s=frame_s, **kwargs)
        out.append({"scale": float(k), "bandwidth_rad_s": float(bw), "c": p.c_eq.tolist(), "error": err})
    return out


def plot_bandwidth_sweep(sweep=None, ax=None, **kwargs):
    """Figure of a :func:`bandwidth_sweep` (Fig. 4.16's story): prediction error and c0, c1
    against the reference model's bandwidth. Returns the matplotlib Figure."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    if sweep is None:
        sweep = bandwidth_sweep(**kwargs)
    bw = np.array([s["bandwidth_rad_s"] for s in sweep])
    err = np.array([s["error"] for s in sweep])
    c = np.array([s["c"] for s in sweep])
    if ax is None:
        fig, axes = plt.subplots(2, 1, sharex=True, figsize=(6, 6))
    else:
        fig, axes = ax.figure, [ax, ax.twinx()]
    axes[0].loglog(bw, err, "o-")
    axes[0].set_ylabel("relative RMS prediction error")
    axes[0].axhline(1.0, color="gray", lw=0.8, ls="--")
    axes[0].grid(True, which="both", alpha=0.3)
    axes[1].semilogx(bw, c[:, 0], "o-", label="c0 (y)")
    axes[1].semilogx(bw, c[:, 1], "s-", label="c1 (y')")
    axes[1].set_xlabel("reference model bandwidth, rad/s")
    axes[1].legend()
    axes[1].grid(True, which="both", alpha=0.3)
    fig.suptitle("State-space prediction vs reference-model bandwidth (cf. Fig. 4.16)")
    return fig
