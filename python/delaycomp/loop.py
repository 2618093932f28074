"""The pilot-aircraft loop of Figs. 2.3, 3.3 and 3.11: margins, bandwidth, tolerable delay, step responses."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from functools import cached_property

import control
import numpy as np
import scipy.linalg
from scipy.optimize import brentq

from ._validate import nonnegative, positive
from .errors import DesignError

__all__ = [
    "PILOT_DELAY_S",
    "pilot_model",
    "aircraft_model",
    "pade_tf",
    "zoh_with_input_delay",
    "rate_output",
    "mcfarland_compensator",
    "LoopAnalysis",
    "StepData",
    "Loop",
    "DiscreteLoop",
    "margins_from_response",
    "closed_loop_bandwidth",
    "REPORT_TABLE_2_1",
    "table21",
]

#: Neuromuscular and cognitive delay of the pilot model, Eq. (2.10).
PILOT_DELAY_S = 0.3

_S = control.tf("s")


# --------------------------------------------------------------------------- models


def pilot_model(gain=18.0, delay="none", pade_order=2):
    """Pilot model of Eq. (2.10), H_p(s) = 18 (s+1) e^{-0.3 s} / ((s+3)(s+9)).

    Parameters
    ----------
    gain : float
        Static gain factor (18 in the report).
    delay : {'none', 'pade'}
        ``'none'`` returns the rational part only: keep the 0.3 s delay exact
        by giving ``pilot_delay_s=PILOT_DELAY_S`` to :class:`Loop` (the
        default there). ``'pade'`` multiplies by a Pade approximation of
        order ``pade_order``.
    pade_order : int
        Order of the Pade approximation when ``delay='pade'``.

    Returns
    -------
    control.TransferFunction
    """
    gain = positive("gain", gain)
    h = gain * (_S + 1) / ((_S + 3) * (_S + 9))
    if delay == "none":
        return h
    if delay == "pade":
        return h * pade_tf(PILOT_DELAY_S, pade_order)
    raise DesignError(f"delay must be 'none' or 'pade', got {delay!r}")


def aircraft_model(wn_rad_s=1.8788, zeta=0.8929 / (2 * 1.8788), gain=5.57):
    """Roll-angle response to stick, Eq. (2.11).

    phi(s)/delta(s) = 5.57 (s^2/1.86^2 + 2*0.24 s/1.86 + 1)
                      / (s (0.16 s + 1) (s^2 + 2 zeta wn s + wn^2)).

    The printed numerator ``s^2/3.46 + 0.48 s/1.86 + 1`` is read as a
    second-order factor with w = 1.86 rad/s (3.46 = 1.86^2) and zeta = 0.24
    (NOTES.md); the denominator's printed ``s^2 + 0.8929 s + 1.8788^2`` has
    zeta = 0.8929/(2*1.8788) = 0.2376 (Table 2.1). System II of Table 2.1
    is ``aircraft_model(wn_rad_s=1.95)``: same damping ratio, natural
    frequency 1.95 rad/s.

    Returns
    -------
    control.TransferFunction
    """
    wn = positive("wn_rad_s", wn_rad_s)
    zeta = positive("zeta", zeta)
    num = _S**2 / 3.46 + 0.48 / 1.86 * _S + 1
    den = _S * (0.16 * _S + 1) * (_S**2 + 2 * zeta * wn * _S + wn**2)
    return positive("gain", gain) * num / den


def pade_tf(delay_s, order=2):
    """Pade approximation of e^{-delay_s s} as a transfer function (control.pade).

    Order 2 is Eq. (2.4). A zero delay gives the unit transfer function.
    """
    delay_s = nonnegative("delay_s", delay_s)
    if int(order) != order or order < 1:
        raise DesignError(f"pade_order must be an integer >= 1, got {order!r}")
    if delay_s == 0:
        return control.tf([1.0], [1.0])
    num, den = control.pade(delay_s, int(order))
    return control.tf(num, den)


def _as_ss(sys, name="model"):
    if isinstance(sys, (control.TransferFunction, control.StateSpace)):
        return control.ss(sys)
    raise DesignError(f"{name} must be a python-control TransferFunction or StateSpace, got {type(sys).__name__}")


def rate_output(sys):
    """Append the rate output dy/dt to a strictly proper SISO model.

    For x' = Ax + Bu, y = Cx the rate is dy/dt = CAx + CBu, so the result has
    outputs (y, dy/dt) with C = [C; CA], D = [0; CB]. This is the continuous
    model whose ZOH discretization gives the velocity V(z) that McFarland's
    Eq. (3.10) uses in the discrete loop.
    """
    ss = _as_ss(sys)
    if ss.ninputs != 1 or ss.noutputs != 1:
        raise DesignError("rate_output needs a SISO model")
    if not np.allclose(ss.D, 0):
        raise DesignError("rate_output needs a strictly proper model (D = 0): its rate has an impulse")
    A, B, C = np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C)
    return control.ss(A, B, np.vstack([C, C @ A]), np.vstack([[0.0], C @ B]))


def _phi_gamma(A, B, h):
    """(e^{A h}, int_0^h e^{A s} ds B) from one matrix exponential (Van Loan's block form)."""
    n = A.shape[0]
    m = np.zeros((n + 1, n + 1))
    m[:n, :n] = A * h
    m[:n, n:] = B * h
    e = scipy.linalg.expm(m)
    return e[:n, :n], e[:n, n:]


def _zoh_delay_parts(A, B, tau, T):
    """Phi, Gamma_b, Gamma_a, d, f of the ZOH model with input delay tau = d T + f.

    See :func:`zoh_with_input_delay`; Gamma_a is zero when f = 0.
    """
    d = int(math.floor(tau / T + 1e-9))
    f = tau - d * T
    if f < 1e-12 * T:
        f = 0.0
    Phi, gam_b = _phi_gamma(A, B, T)
    if f == 0.0:
        return Phi, gam_b, np.zeros_like(gam_b), d, f
    phi_tf, gam_b = _phi_gamma(A, B, T - f)
    _, gam_f = _phi_gamma(A, B, f)
    return Phi, gam_b, phi_tf @ gam_f, d, f


def zoh_with_input_delay(sys, delay_s, frame_s):
    """Exact ZOH discretization of a continuous model with an input delay.

    For x' = A x + B u(t - tau), tau = d T + f (d integer, 0 <= f < T), and a
    piecewise-constant input u(t) = u_k on [kT, (k+1)T):

        x_{k+1} = e^{AT} x_k + Gamma_a u_{k-d-1} + Gamma_b u_{k-d},
        Gamma_b = int_0^{T-f} e^{A s} ds B,
        Gamma_a = e^{A (T-f)} int_0^{f} e^{A s} ds B

    (the modified z-transform, Franklin, Powell and Workman, Sec. 4.3.4).
    The delayed inputs are extra states. With tau = 0 this is
    ``control.sample_system(sys, T, 'zoh')``; with tau = nT it is that times
    z^-n.

    Parameters
    ----------
    sys : control.StateSpace or TransferFunction
        Continuous model (any number of outputs, one input).
    delay_s : float
        Input delay tau (s), >= 0.
    frame_s : float
        Sample period T (s).

    Returns
    -------
    control.StateSpace
        Discrete, ``dt=frame_s``.
    """
    ss = _as_ss(sys)
    tau = nonnegative("delay_s", delay_s)
    T = positive("frame_s", frame_s)
    if ss.ninputs != 1:
        raise DesignError("zoh_with_input_delay needs a single-input model")
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    n = A.shape[0]
    Phi, gam_b, gam_a, d, f = _zoh_delay_parts(A, B, tau, T)
    # History states u_{k-1}..u_{k-d} (f = 0) or u_{k-1}..u_{k-d-1} (f > 0).
    m_hist = d if f == 0.0 else d + 1
    N = n + m_hist
    Ad = np.zeros((N, N))
    Bd = np.zeros((N, 1))
    Ad[:n, :n] = Phi
    # Delayed-input taps: column of u_{k-j} is n + j - 1 (j >= 1); j = 0 is the input itself.
    def add_tap(j, g):
        if j == 0:
            Bd[:n] += g
        else:
            Ad[:n, n + j - 1 : n + j] += g

    add_tap(d, gam_b)
    if f != 0.0:
        add_tap(d + 1, gam_a)
    if m_hist:
        Bd[n, 0] = 1.0
        for j in range(1, m_hist):
            Ad[n + j, n + j - 1] = 1.0
    Cd = np.zeros((C.shape[0], N))
    Cd[:, :n] = C
    Dd = np.zeros((C.shape[0], 1))
    # y(kT) = C x_k + D u(kT - tau): u_{k-d} if f = 0, else u_{k-d-1}.
    j_out = d if f == 0.0 else d + 1
    if j_out == 0:
        Dd += D
    else:
        Cd[:, n + j_out - 1 : n + j_out] += D
    return control.ss(Ad, Bd, Cd, Dd, T)


def _zoh_delay_eval(sys, delay_s, frame_s):
    """Fast z -> (outputs, points) response of ``zoh_with_input_delay(sys, delay_s, frame_s)``.

    Uses the structure H(z) = C (zI - Phi)^-1 (Gamma_b z^-d + Gamma_a z^-(d+1))
    + D z^-j instead of the augmented delay states (a Jordan block at z = 0).
    """
    ss = _as_ss(sys)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C, ss.D))
    Phi, gam_b, gam_a, d, f = _zoh_delay_parts(A, B, float(delay_s), float(frame_s))
    j_out = d if f == 0.0 else d + 1
    lam, V = np.linalg.eig(Phi)
    CV = C @ V
    Vi = np.linalg.solve(V, np.hstack([gam_b, gam_a]))

    def ev(z):
        z = np.atleast_1d(np.asarray(z, dtype=complex))
        r = 1.0 / (z[None, :] - lam[:, None])  # (n, N)
        yb = CV @ (Vi[:, :1] * r)
        ya = CV @ (Vi[:, 1:] * r)
        return yb * z ** (-d) + ya * z ** (-d - 1) + D * z ** (-j_out)

    return ev


def mcfarland_compensator(b, frame_s):
    """McFarland's Eq. (3.10) as a two-input discrete system (y, v) -> y_p.

    Y_p(z) = Y(z) + (b0 + b1 z^-1 + b2 z^-2) V(z).
    """
    b = np.asarray(b, dtype=float)
    if b.shape != (3,) or not np.all(np.isfinite(b)):
        raise DesignError(f"b must be 3 finite coefficients, got {b!r}")
    T = positive("frame_s", frame_s)
    # States v(k-1), v(k-2); inputs (y, v).
    A = np.array([[0.0, 0.0], [1.0, 0.0]])
    B = np.array([[0.0, 1.0], [0.0, 0.0]])
    C = np.array([[b[1], b[2]]])
    D = np.array([[1.0, b[0]]])
    return control.ss(A, B, C, D, T)


# --------------------------------------------------------------------------- frequency-domain analyses


def _evaluator(sys):
    """A fast function x -> H(x) for a SISO LTI at complex points x (s or z).

    State-space models are diagonalized once (pole-residue form) when the
    eigenvectors are well conditioned, else solved point by point.
    """
    if isinstance(sys, control.TransferFunction):
        num = np.asarray(sys.num[0][0], dtype=float)
        den = np.asarray(sys.den[0][0], dtype=float)
        return lambda x: np.polyval(num, x) / np.polyval(den, x)
    A, B, C, D = (np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    d0 = complex(D[0, 0]) if D.size else 0.0
    if n == 0:
        return lambda x: np.full(np.shape(x), d0, dtype=complex)
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) < 1e8:
        cb = (C @ V).ravel() * np.linalg.solve(V, B).ravel()
        return lambda x: (cb[None, :] / (np.asarray(x)[:, None] - lam[None, :])).sum(axis=1) + d0
    eye = np.eye(n)

    def batched(x):
        # One stacked solve: (x_i I - A) g_i = B for all points at once.
        x = np.asarray(x)
        g = np.linalg.solve(x[:, None, None] * eye[None] - A[None], np.broadcast_to(B, (x.size, n, 1)))
        return (C[None] @ g)[:, 0, 0] + d0

    return batched


def _eval(sys, x):
    """Frequency response of a SISO LTI at complex points x (s or z)."""
    x = np.atleast_1d(np.asarray(x, dtype=complex))
    return _evaluator(sys)(x)


def _crossings(fun, w, keep=None):
    """Refined roots of a real function sampled on the grid w (where ``keep`` holds)."""
    v = fun(w)
    out = []
    idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
    if keep is not None:
        idx = idx[keep[idx] | keep[idx + 1]]
    for i in idx:
        out.append(brentq(lambda x: float(fun(np.array([x]))[0]), w[i], w[i + 1], xtol=1e-12))
    return out


def margins_from_response(L, w_rad_s, delay_s=0.0):
    """Gain crossover, phase and gain margins of an open loop given as a function.

    Parameters
    ----------
    L : callable
        ``L(w)`` returns the complex open-loop response at the frequencies
        ``w`` (rad/s); exact delays are factors e^{-j w t_d}.
    w_rad_s : array
        Search grid (rad/s), increasing; crossings are refined with brentq.
    delay_s : float
        The pure delay contained in L, used only to unwrap the phase
        exactly (the phase of L e^{jw t_d} is unwrapped on the grid, then
        w t_d is subtracted), so that a fast-turning exact delay cannot
        fool the unwrapping.

    Returns
    -------
    dict
        ``crossovers_rad_s`` (all |L| = 1 crossings), ``crossover_rad_s`` and
        ``phase_margin_deg`` at the crossing with the smallest phase margin,
        PM = 180 deg + phase of L with the phase unwrapped from the lowest
        grid frequency (so a loop whose delay has turned the phase past
        -540 deg at crossover shows PM < -180, not a wrapped positive
        value), ``delay_margins_s`` (for each crossing the extra delay
        (PM mod 360)/w that puts L on -1 there),
        ``phase_crossover_rad_s`` and ``gain_margin_db`` at the phase
        crossing with the largest |L| (inf if none).
    """
    w = np.asarray(w_rad_s, dtype=float)
    td = float(delay_s)
    ph_grid = np.unwrap(np.angle(L(w) * np.exp(1j * w * td))) - w * td

    def unwrapped_deg(x):
        # Branch of angle L(x) nearest the unwrapped grid phase at x.
        ref = np.interp(x, w, ph_grid)
        a = np.angle(L(np.array([x]))[0])
        return math.degrees(a + 2 * math.pi * round((ref - a) / (2 * math.pi)))

    wcs = _crossings(lambda x: np.log(np.abs(L(x))), w)
    if wcs:
        pms = [unwrapped_deg(x) + 180.0 for x in wcs]
        i = int(np.argmin(pms))
        wc, pm = wcs[i], pms[i]
        dms = [math.radians(p % 360.0) / x for p, x in zip(pms, wcs)]
    else:
        wc, pm, pms, dms = math.nan, math.inf, [], []
    # Phase crossings: Im L = 0 with Re L < 0; those with |L| < 1e-4 (gain
    # margin > 80 dB) are skipped, an exact delay makes infinitely many.
    Lw = L(w)
    wps = [x for x in _crossings(lambda x: np.imag(L(x)), w, keep=(np.abs(Lw) > 1e-4) & (np.real(Lw) < 0))
           if np.real(L(np.array([x]))[0]) < 0]
    if wps:
        mags = [abs(L(np.array([x]))[0]) for x in wps]
        j = int(np.argmax(mags))
        wp, gm_db = wps[j], -20 * math.log10(mags[j])
    else:
        wp, gm_db = math.nan, math.inf
    return dict(crossovers_rad_s=tuple(wcs), crossover_rad_s=wc, phase_margin_deg=pm,
                phase_margins_deg=tuple(pms), delay_margins_s=tuple(dms),
                phase_crossover_rad_s=wp, gain_margin_db=gm_db)


def closed_loop_bandwidth(T, w_rad_s):
    """First frequency (rad/s) where |T(jw)| falls 3 dB below |T| at the lowest grid point.

    ``T`` is a callable returning the closed-loop response; NaN if it never does.
    """
    w = np.asarray(w_rad_s, dtype=float)
    mag = np.abs(T(w))
    ref = mag[0] / math.sqrt(2.0)
    below = np.nonzero(mag < ref)[0]
    if below.size == 0:
        return math.nan
    i = below[0]
    if i == 0:
        return float(w[0])
    return brentq(lambda x: abs(T(np.array([x]))[0]) - ref, w[i - 1], w[i], xtol=1e-12)


@dataclass(frozen=True)
class LoopAnalysis:
    """Loop properties of Table 2.1 (one loop).

    ``max_tolerable_delay_s`` is PM/w_c (Eq. (2.12) solved for t_d, the
    table's definition); ``max_tolerable_delay_direct_s`` is the added delay
    at which the closed loop actually loses stability, found by
    ``direct_method``.
    """

    crossover_rad_s: float
    phase_margin_deg: float
    gain_margin_db: float
    phase_crossover_rad_s: float
    closed_loop_bandwidth_rad_s: float
    max_tolerable_delay_s: float
    max_tolerable_delay_direct_s: float
    direct_method: str
    stable: bool
    crossovers_rad_s: tuple = field(default_factory=tuple)
    delay_model: str = "exact"

    def to_dict(self):
        d = asdict(self)
        d["crossovers_rad_s"] = list(self.crossovers_rad_s)
        return d


def _analysis(m, bw_rad_s, direct_s, direct_method, stable, delay_model):
    """LoopAnalysis from a :func:`margins_from_response` dict ``m`` (t_d = PM / w_c, Eq. (2.12))."""
    return LoopAnalysis(
        crossover_rad_s=m["crossover_rad_s"],
        phase_margin_deg=m["phase_margin_deg"],
        gain_margin_db=m["gain_margin_db"],
        phase_crossover_rad_s=m["phase_crossover_rad_s"],
        closed_loop_bandwidth_rad_s=bw_rad_s,
        max_tolerable_delay_s=math.radians(m["phase_margin_deg"]) / m["crossover_rad_s"],
        max_tolerable_delay_direct_s=direct_s,
        direct_method=direct_method,
        stable=stable,
        crossovers_rad_s=m["crossovers_rad_s"],
        delay_model=delay_model,
    )


@dataclass(frozen=True)
class StepData:
    """Closed-loop step response: time (s), aircraft output y and fed-back y_c."""

    t: np.ndarray
    y: np.ndarray
    yc: np.ndarray

    def to_dict(self):
        return {"t": self.t.tolist(), "y": self.y.tolist(), "yc": self.yc.tolist()}


# --------------------------------------------------------------------------- continuous loop


_PLACEMENTS = ("before_delay", "sobiski")


@dataclass(frozen=True)
class Loop:
    """Continuous pilot-aircraft loop of Fig. 2.3, with a compensator as in Fig. 3.3 or 3.11.

    r -> (+) -> u -> plant -> y ;  y -> compensator -> y_p -> delay -> y_c -> (-)

    Parameters
    ----------
    plant : control LTI
        Rational part of pilot x aircraft (u -> y). Default:
        ``pilot_model() * aircraft_model()``.
    pilot_delay_s : float
        The pilot's own delay, kept exact (default 0.3 s, Eq. (2.10)); use 0
        when ``plant`` already contains it (e.g. as a Pade factor).
    delay_s : float
        The added transport delay t_d.
    compensator : control LTI or None
        ``placement='before_delay'``: a filter y -> y_p in front of the
        delay (Fig. 3.3; e.g. a lead/lag). ``placement='sobiski'``: a
        predictor from the plant input u to y_p that replaces the plant's
        output in the feedback path (Figs. 3.11-3.12, Eq. (3.23): C Phi x +
        C Psi B u as an LTI from u); it must contain the pilot delay in
        rational (Pade) form, so the loop's feedback path then carries only
        the added delay.
    placement : {'before_delay', 'sobiski'}

    Notes
    -----
    Every loop reduces to L(s) = R(s) e^{-tau s}, R rational: R = C P and
    tau = pilot + added delay before the delay, R = C (the predictor) and
    tau = t_d in Sobiski's place. The aircraft output is
    Y/R = P e^{-pilot s} / (1 + L).

    Examples
    --------
    >>> a = Loop(delay_s=0.2).analyze()
    >>> round(a.crossover_rad_s, 3), round(a.phase_margin_deg, 2), round(a.max_tolerable_delay_s, 3)
    (1.741, 45.97, 0.461)
    """

    plant: object = None
    pilot_delay_s: float = PILOT_DELAY_S
    delay_s: float = 0.0
    compensator: object = None
    placement: str = "before_delay"

    def __post_init__(self):
        if self.plant is None:
            object.__setattr__(self, "plant", pilot_model() * aircraft_model())
        elif not isinstance(self.plant, (control.TransferFunction, control.StateSpace)):
            raise DesignError(f"plant must be a python-control LTI model, got {type(self.plant).__name__}")
        if not self.plant.isctime():
            raise DesignError("plant must be continuous (dt=0); use DiscreteLoop for sampled loops")
        nonnegative("pilot_delay_s", self.pilot_delay_s)
        nonnegative("delay_s", self.delay_s)
        if self.placement not in _PLACEMENTS:
            raise DesignError(f"placement must be one of {_PLACEMENTS}, got {self.placement!r}")
        if self.compensator is not None:
            if not isinstance(self.compensator, (control.TransferFunction, control.StateSpace)):
                raise DesignError("compensator must be a python-control LTI model")
            if not self.compensator.isctime():
                raise DesignError("compensator must be continuous; use DiscreteLoop for discrete filters")
        if self.placement == "sobiski" and self.compensator is None:
            raise DesignError("placement='sobiski' needs a compensator (the predictor u -> y_p)")

    # structure ---------------------------------------------------------------
    def _rational_and_delays(self):
        """(R, [loop delays]) with L = R * prod e^{-d s}."""
        return self._rd

    @cached_property
    def _rd(self):
        if self.placement == "sobiski":
            return self.compensator, [self.delay_s]
        R = self.plant if self.compensator is None else self.compensator * self.plant
        return R, [self.pilot_delay_s, self.delay_s]

    @property
    def loop_delay_s(self):
        """Total delay in the loop (s)."""
        return float(sum(self._rational_and_delays()[1]))

    @cached_property
    def _r_eval(self):
        return _evaluator(self._rational_and_delays()[0])

    @cached_property
    def _p_eval(self):
        return _evaluator(self.plant)

    def open_loop(self, w_rad_s):
        """Exact open-loop response L(jw) (complex array)."""
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        return self._r_eval(1j * w) * np.exp(-1j * w * self.loop_delay_s)

    def closed_loop(self, w_rad_s, output="y"):
        """Exact closed-loop response from r to y (aircraft) or y_c (fed back)."""
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        L = self.open_loop(w)
        if output == "yc":
            return L / (1 + L)
        if output != "y":
            raise DesignError(f"output must be 'y' or 'yc', got {output!r}")
        P = self._p_eval(1j * w) * np.exp(-1j * w * self.pilot_delay_s)
        return P / (1 + L)

    def pade(self, order=2):
        """Rational models with every delay replaced by its own Pade approximation.

        Returns ``(L, T_y, T_yc)`` as control.StateSpace: open loop, closed
        loop to y and closed loop to y_c.
        """
        R, delays = self._rational_and_delays()
        L = control.ss(R)
        for d in delays:
            if d > 0:
                L = L * control.ss(pade_tf(d, order))
        P = control.ss(self.plant)
        if self.pilot_delay_s > 0:
            P = control.ss(pade_tf(self.pilot_delay_s, order)) * P
        if self.placement == "before_delay":
            # y = P/(1 + P H), H = C e^{-t_d s}: a minimal interconnection (P * S would
            # keep the plant's integrator as a pole cancelled only numerically).
            H = control.ss(pade_tf(self.delay_s, order)) if self.delay_s > 0 else control.ss([], [], [], [[1.0]])
            if self.compensator is not None:
                H = H * control.ss(self.compensator)
            Ty = control.feedback(P, H)
        else:
            Ty = P * control.feedback(control.ss([], [], [], [[1.0]]), L)
        return L, Ty, control.feedback(L, 1)

    def with_delay(self, delay_s):
        """The same loop with another added delay."""
        return Loop(self.plant, self.pilot_delay_s, delay_s, self.compensator, self.placement)

    # analyses ------------------------------------------------------------------
    def _w_top(self):
        """Highest frequency (rad/s) with |L| >= 1 on the default grid (1 if none)."""
        w = np.logspace(-3, 3, 1201)
        above = np.nonzero(np.abs(self._r_eval(1j * w)) >= 1)[0]
        return float(w[above[-1]]) * 1.2 if above.size else 1.0

    def _grid(self, w_rad_s):
        return np.logspace(-3, 3, 6001) if w_rad_s is None else np.asarray(w_rad_s, dtype=float)

    def stable(self, pade_order=None):
        """Closed-loop stability, from the poles of a Pade model of the loop.

        The Pade order defaults to one accurate beyond the highest gain
        crossover w_top: ``min(14, max(6, ceil(2 w_top tau)))``.
        """
        R, _ = self._rational_and_delays()
        tau = self.loop_delay_s
        order = pade_order or _auto_order(tau, self._w_top())
        L = control.ss(R) * control.ss(pade_tf(tau, order)) if tau > 0 else control.ss(R)
        S = control.feedback(control.ss([], [], [], [[1.0]]), L)
        return bool(np.max(np.real(S.poles())) < 0) if S.nstates else True

    def max_tolerable_delay_direct(self, method="pade", pade_order=None, tol_s=1e-6):
        """Added delay (beyond the current loop delay) at which the closed loop loses stability.

        ``method='nyquist'``: the exact frequency condition 1 + L(jw)
        e^{-jw D} = 0, i.e. D = min over gain crossovers of (PM_i mod 2 pi)/w_i
        (the delay margin). ``method='pade'``: bisection on D of the largest
        closed-loop pole real part of a rational model with the total loop
        delay tau + D replaced by one Pade approximation of high order, an
        independent route through the time-domain poles.
        """
        if method == "nyquist":
            m = margins_from_response(self.open_loop, self._grid(None), self.loop_delay_s)
            return min(m["delay_margins_s"]) if m["delay_margins_s"] else math.inf
        if method != "pade":
            raise DesignError(f"method must be 'pade' or 'nyquist', got {method!r}")
        R, _ = self._rational_and_delays()
        R = control.ss(R)
        tau0 = self.loop_delay_s
        one = control.ss([], [], [], [[1.0]])
        w_top = self._w_top()

        def margin(D):
            tau = tau0 + D
            order = pade_order or _auto_order(tau, w_top)
            S = control.feedback(one, R * control.ss(pade_tf(tau, order)) if tau > 0 else R)
            return float(np.max(np.real(S.poles())))

        return _first_instability(margin, hi0=max(0.05, 0.5 * tau0), tol=tol_s)

    def analyze(self, w_rad_s=None, direct_method="pade"):
        """Margins, bandwidth and tolerable delays with the delays exact.

        ``direct_method``: 'pade' (closed-loop poles, default), 'nyquist'
        (exact delay margin) or None (skip; NaN), see
        :meth:`max_tolerable_delay_direct`.

        Returns
        -------
        LoopAnalysis
        """
        w = self._grid(w_rad_s)
        m = margins_from_response(self.open_loop, w, self.loop_delay_s)
        bw = closed_loop_bandwidth(lambda x: self.closed_loop(x, "y"), w)
        direct = math.nan if direct_method is None else self.max_tolerable_delay_direct(direct_method)
        return _analysis(m, bw, direct, str(direct_method), self.stable(), "exact")

    def analyze_pade(self, order=2, w_rad_s=None):
        """Table 2.1 quantities with every delay replaced by a Pade model of ``order``.

        Margins come from ``control.margin`` of the rational open loop; the
        bandwidth from its closed loop; the direct tolerable delay by
        bisection on an added Pade(order) delay.
        """
        w = self._grid(w_rad_s)
        L, Ty, _ = self.pade(order)
        gm, pm, wpc, wgc = control.margin(L)
        bw = closed_loop_bandwidth(lambda x: _eval(Ty, 1j * x), w)
        one = control.ss([], [], [], [[1.0]])

        def margin(D):
            Ld = L * control.ss(pade_tf(D, order)) if D > 0 else L
            return float(np.max(np.real(control.feedback(one, Ld).poles())))

        direct = _first_instability(margin)
        return LoopAnalysis(
            crossover_rad_s=float(wgc),
            phase_margin_deg=float(pm),
            gain_margin_db=float(20 * math.log10(gm)) if np.isfinite(gm) and gm > 0 else math.inf,
            phase_crossover_rad_s=float(wpc),
            closed_loop_bandwidth_rad_s=bw,
            max_tolerable_delay_s=math.radians(pm) / wgc,
            max_tolerable_delay_direct_s=direct,
            direct_method=f"pade{order}-poles",
            stable=bool(np.max(np.real(control.feedback(one, L).poles())) < 0),
            crossovers_rad_s=(float(wgc),),
            delay_model=f"pade{order}",
        )

    def step(self, t_s=None, pade_order=6):
        """Closed-loop unit-step response with the delays as Pade(pade_order) models.

        Returns
        -------
        StepData
        """
        t = np.linspace(0, 10, 1001) if t_s is None else np.asarray(t_s, dtype=float)
        _, Ty, Tyc = self.pade(pade_order)
        y = control.step_response(Ty, t).outputs
        yc = control.step_response(Tyc, t).outputs
        return StepData(t, np.asarray(y).ravel(), np.asarray(yc).ravel())


def _auto_order(tau, w_top=10.0):
    # Pade-n of e^{-tau s} is accurate to a fraction of a degree up to w tau ~ n/2;
    # beyond the highest gain crossover w_top, |L| < 1 and the phase cannot
    # destabilize. Above order ~14 control.pade's coefficients lose precision.
    return int(min(14, max(6, math.ceil(2 * w_top * tau))))


def _first_instability(fun, hi0=0.1, limit=100.0, tol=1e-6):
    """Smallest D >= 0 with fun(D) >= 0 (fun(0) < 0 assumed), by doubling then brentq."""
    if fun(0.0) >= 0:
        return 0.0
    lo, hi = 0.0, hi0
    while fun(hi) < 0:
        lo, hi = hi, hi * 2
        if hi > limit:
            return math.inf
    return brentq(fun, lo, hi, xtol=tol)


# --------------------------------------------------------------------------- discrete loop


@dataclass(frozen=True)
class DiscreteLoop:
    """The loop of Fig. 3.3 sampled with a ZOH at T, as the report does for McFarland (Sec. 3.2).

    The continuous plant (with the exact pilot delay, by the modified
    z-transform, :func:`zoh_with_input_delay`) is discretized with a ZOH on
    its input u, with two outputs: y and its rate v = dy/dt (the velocity of
    Eq. (3.10); the ZOH discretization of the aircraft's rate output, i.e.
    of s*H(s), as in Eq. (4.4)). The compensator is a discrete system with
    one input (y) or two (y, v). The added delay is z^-n with n = t_d/T;
    if t_d is not a multiple of T, the remainder (less than one frame) is
    applied exactly at the plant input of the feedback path.

    Parameters
    ----------
    plant, pilot_delay_s, delay_s : as in :class:`Loop`
    frame_s : float
        Sample period T (s).
    compensator : discrete control LTI or None
        Inputs (y) or (y, v), output y_p, ``dt=frame_s``.
    """

    plant: object = None
    pilot_delay_s: float = PILOT_DELAY_S
    delay_s: float = 0.0
    frame_s: float = 0.016
    compensator: object = None

    def __post_init__(self):
        if self.plant is None:
            object.__setattr__(self, "plant", pilot_model() * aircraft_model())
        if not _as_ss(self.plant, "plant").isctime():
            raise DesignError("plant must be the continuous model (dt=0); DiscreteLoop samples it with a ZOH")
        nonnegative("pilot_delay_s", self.pilot_delay_s)
        nonnegative("delay_s", self.delay_s)
        positive("frame_s", self.frame_s)
        c = self.compensator
        if c is not None:
            if not isinstance(c, (control.TransferFunction, control.StateSpace)):
                raise DesignError("compensator must be a python-control LTI model")
            if c.isctime() or not np.isclose(c.dt, self.frame_s):
                raise DesignError(f"compensator must be discrete with dt = frame_s = {self.frame_s}")
            if c.ninputs not in (1, 2) or c.noutputs != 1:
                raise DesignError("compensator must have inputs (y) or (y, v) and one output")

    @property
    def frames(self):
        """(n, remainder_s): integer frames of the added delay and the sub-frame rest."""
        n = int(math.floor(self.delay_s / self.frame_s + 1e-9))
        return n, max(0.0, self.delay_s - n * self.frame_s)

    def _parts(self):
        """(F, H): y-path F(z) and loop path H(z) (u -> y_c), L = H."""
        return self._parts_cached

    @cached_property
    def _parts_cached(self):
        T = self.frame_s
        n, rest = self.frames
        F = zoh_with_input_delay(self.plant, self.pilot_delay_s, T)
        c = self.compensator
        if c is None:
            H = zoh_with_input_delay(self.plant, self.pilot_delay_s + rest, T)
        elif c.ninputs == 1:
            H = control.ss(c) * zoh_with_input_delay(self.plant, self.pilot_delay_s + rest, T)
        else:
            H = control.ss(c) * zoh_with_input_delay(rate_output(self.plant), self.pilot_delay_s + rest, T)
        if n:
            H = control.ss(control.tf([1.0], [1.0] + [0.0] * n, T)) * H
        return F, H

    def models(self):
        """``(L, T_y, T_yc)`` as discrete control.StateSpace (all delays exact)."""
        F, H = self._parts()
        one = control.ss([], [], [], [[1.0]], self.frame_s)
        S = control.feedback(one, H)
        return H, F * S, control.feedback(H, one)

    def open_loop(self, w_rad_s):
        """Open-loop response L(e^{jwT})."""
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        return self._h_eval(np.exp(1j * w * self.frame_s))

    @cached_property
    def _h_eval(self):
        n, rest = self.frames
        c = self.compensator
        two = c is not None and c.ninputs == 2
        pe = _zoh_delay_eval(rate_output(self.plant) if two else self.plant, self.pilot_delay_s + rest, self.frame_s)
        if c is None:
            return lambda z: pe(z)[0] * np.asarray(z) ** (-n)
        cs = control.ss(c)
        ce = [_evaluator(cs[0, i]) for i in range(cs.ninputs)]
        return lambda z: sum(ce[i](z) * pe(z)[i] for i in range(len(ce))) * np.asarray(z) ** (-n)

    @cached_property
    def _f_eval(self):
        pe = _zoh_delay_eval(self.plant, self.pilot_delay_s, self.frame_s)
        return lambda z: pe(z)[0]

    def closed_loop(self, w_rad_s, output="y"):
        """Closed-loop response to y or y_c at z = e^{jwT}."""
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        z = np.exp(1j * w * self.frame_s)
        L = self._h_eval(z)
        if output == "yc":
            return L / (1 + L)
        if output != "y":
            raise DesignError(f"output must be 'y' or 'yc', got {output!r}")
        return self._f_eval(z) / (1 + L)

    def stable(self):
        """All closed-loop poles inside the unit circle."""
        H = self._parts()[1]
        S = control.feedback(control.ss([], [], [], [[1.0]], self.frame_s), H)
        return bool(np.max(np.abs(S.poles())) < 1)

    def with_delay(self, delay_s):
        """The same sampled loop with another added delay."""
        return DiscreteLoop(self.plant, self.pilot_delay_s, delay_s, self.frame_s, self.compensator)

    def max_tolerable_delay_direct(self, tol_s=1e-5):
        """Extra delay (s) at which the sampled closed loop loses stability.

        Bisection on an extra continuous delay at the plant input of the
        feedback path (exact, modified z-transform), testing |z| < 1 of the
        closed-loop poles.
        """
        T = self.frame_s
        n, rest = self.frames

        def rho(D):
            c = self.compensator
            P = rate_output(self.plant) if (c is not None and c.ninputs == 2) else self.plant
            H = zoh_with_input_delay(P, self.pilot_delay_s + rest + D, T)
            if c is not None:
                H = control.ss(c) * H
            if n:
                H = control.ss(control.tf([1.0], [1.0] + [0.0] * n, T)) * H
            one = control.ss([], [], [], [[1.0]], T)
            return float(np.max(np.abs(control.feedback(one, H).poles()))) - 1.0

        return _first_instability(rho, limit=20.0, tol=tol_s)

    def analyze(self, w_rad_s=None, direct=True):
        """Margins, bandwidth and tolerable delays of the sampled loop (delays exact).

        ``direct=False`` skips the (slower) bisection for the direct tolerable
        delay and reports NaN for it.
        """
        nyq = math.pi / self.frame_s
        w = np.logspace(-3, math.log10(nyq * 0.999), 4001) if w_rad_s is None else np.asarray(w_rad_s, float)
        m = margins_from_response(self.open_loop, w, self.delay_s + self.pilot_delay_s)
        bw = closed_loop_bandwidth(lambda x: self.closed_loop(x, "y"), w)
        direct_s = self.max_tolerable_delay_direct() if direct else math.nan
        return _analysis(m, bw, direct_s, "zoh-modified-z-poles", self.stable(), f"zoh T={self.frame_s}")

    def step(self, duration_s=10.0):
        """Closed-loop unit-step response at the frames (y and y_c)."""
        positive("duration_s", duration_s)
        _, Ty, Tyc = self.models()
        t = np.arange(0, int(round(duration_s / self.frame_s)) + 1) * self.frame_s
        y = control.step_response(Ty, t).outputs
        yc = control.step_response(Tyc, t).outputs
        return StepData(t, np.asarray(y).ravel(), np.asarray(yc).ravel())


# --------------------------------------------------------------------------- Table 2.1

#: Table 2.1 of the report (System I: w_n = 1.8788 rad/s; System II: 1.95 rad/s).
REPORT_TABLE_2_1 = {
    "I": dict(damping_ratio=0.2376, natural_frequency_rad_s=1.8788, crossover_rad_s=2.19,
              closed_loop_bandwidth_rad_s=4.3238, closed_loop_bandwidth_150ms_rad_s=3.9131,
              closed_loop_bandwidth_300ms_rad_s=3.4760, phase_margin_deg=44.1922, max_tolerable_delay_s=0.352),
    "II": dict(damping_ratio=0.2376, natural_frequency_rad_s=1.95, crossover_rad_s=2.54,
               closed_loop_bandwidth_rad_s=4.4864, closed_loop_bandwidth_150ms_rad_s=4.0338,
               closed_loop_bandwidth_300ms_rad_s=3.5801, phase_margin_deg=34.4364, max_tolerable_delay_s=0.237),
}

_TABLE_WN = {"I": 1.8788, "II": 1.95}


def table21(system="I", delay_model="exact", pade_order=2):
    """The Table 2.1 quantities of System I or II, with exact delays or Pade models.

    System I is Eqs. (2.10)-(2.11); System II changes the aircraft's natural
    frequency to 1.95 rad/s at the same damping ratio 0.2376. The maximum
    tolerable delay is PM/w_c (Eq. (2.12)), reported beside the direct
    value: the added delay at which the closed loop loses stability
    (``'pade'`` pole bisection with a high-order Pade of the total loop
    delay for exact delays; Pade-``pade_order`` poles for the Pade variant).

    Parameters
    ----------
    system : {'I', 'II'}
    delay_model : {'exact', 'pade'}
        ``'pade'``: the pilot's 0.3 s and the added delays each replaced by a
        Pade approximation of ``pade_order`` (the report's Eq. (2.4)), margins
        by ``control.margin``.
    pade_order : int, optional
        Order of the Pade approximations with ``delay_model='pade'``.

    Returns
    -------
    dict
        Keys ``crossover_rad_s``, ``phase_margin_deg``,
        ``closed_loop_bandwidth_rad_s``, ``closed_loop_bandwidth_150ms_rad_s``,
        ``closed_loop_bandwidth_300ms_rad_s``, ``max_tolerable_delay_s``,
        ``max_tolerable_delay_direct_s``, ``max_tolerable_delay_method``,
        ``gain_margin_db``.
    """
    if system not in _TABLE_WN:
        raise DesignError(f"system must be 'I' or 'II', got {system!r}")
    loop = Loop(pilot_model() * aircraft_model(_TABLE_WN[system]))
    if delay_model == "exact":
        run = lambda lp: lp.analyze()  # noqa: E731
        method = "PM/w_c (Eq. 2.12); direct: closed-loop poles with a high-order Pade of the total delay"
    elif delay_model == "pade":
        run = lambda lp: lp.analyze_pade(pade_order)  # noqa: E731
        method = f"PM/w_c from control.margin on Pade-{pade_order} models; direct: Pade-{pade_order} closed-loop poles"
    else:
        raise DesignError(f"delay_model must be 'exact' or 'pade', got {delay_model!r}")
    a = run(loop)
    return {
        "crossover_rad_s": a.crossover_rad_s,
        "phase_margin_deg": a.phase_margin_deg,
        "closed_loop_bandwidth_rad_s": a.closed_loop_bandwidth_rad_s,
        "closed_loop_bandwidth_150ms_rad_s": run(loop.with_delay(0.15)).closed_loop_bandwidth_rad_s,
        "closed_loop_bandwidth_300ms_rad_s": run(loop.with_delay(0.30)).closed_loop_bandwidth_rad_s,
        "max_tolerable_delay_s": float(a.max_tolerable_delay_s),
        "max_tolerable_delay_direct_s": float(a.max_tolerable_delay_direct_s),
        "max_tolerable_delay_method": method,
        "gain_margin_db": a.gain_margin_db,
    }
