"""Handling qualities of a delayed (and compensated) simulator: LOES equivalent delay,
bandwidth and phase delay, Levels, PIO tendency (MIL-F-8785C, MIL-STD-1797A).

The response judged is the one the pilot flies: stick u to the displayed attitude,

    H(jw) = e^{-j w t_d} C(jw),

with ``C = G`` the aircraft alone (``t_d = 0``) or with the visual delay, and ``C`` the
compensator's output ``y_p`` per unit stick when a predictor sits in front of the
delay (its regressors y, y', y'', u built on the aircraft's response, the discrete taps
evaluated at z = e^{jwT}). A simulator that matches the aircraft's Level restores what
the pilot would rate.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from . import catalog as _catalog
from ._validate import nonnegative, positive
from .errors import DesignError


# scipy.optimize (about a second to import on a loaded machine) is imported on first
# use: the command line reads this module's tables when it builds its parser.
def _brentq(*args, **kwargs):
    from scipy.optimize import brentq

    return brentq(*args, **kwargs)


def _least_squares(*args, **kwargs):
    from scipy.optimize import least_squares

    return least_squares(*args, **kwargs)


__all__ = [
    "EQUIVALENT_DELAY_LIMITS_S",
    "BandwidthBoundaries",
    "BANDWIDTH_BOUNDARIES",
    "LOES_BAND_RAD_S",
    "MISMATCH_GOOD",
    "HANDLING_COMPENSATORS",
    "level_equivalent_delay",
    "level_bandwidth",
    "Response",
    "vehicle_response",
    "LoesFit",
    "loes_fit",
    "mismatch",
    "BandwidthResult",
    "bandwidth_phase_delay",
    "PioFigures",
    "pio_figures",
    "HandlingResult",
    "analyze",
    "HandlingTable",
    "handling_table",
]

#: Allowable equivalent time delay of the LOES fit, MIL-F-8785C 3.5.3 (MIL-STD-1797A
#: 4.1.11.5): Level 1 <= 0.10 s, Level 2 <= 0.20 s, Level 3 <= 0.25 s.
EQUIVALENT_DELAY_LIMITS_S = (0.10, 0.20, 0.25)

#: The frequency range of the LOES fit, MIL-STD-1797A (0.1 to 10 rad/s).
LOES_BAND_RAD_S = (0.1, 10.0)

#: A LOES mismatch above this is marked: the equivalent system no longer stands for the
#: response (a rule of thumb for "pilots may notice the difference"; the table marks it *).
MISMATCH_GOOD = 10.0

#: Compensators the handling analysis can put in front of the delay.
HANDLING_COMPENSATORS = _catalog.HANDLING_COMPENSATORS


@dataclass(frozen=True)
class BandwidthBoundaries:
    """Level boundaries of the bandwidth criterion in the (w_BW, tau_p) plane, as
    rectangles: Level 1 needs ``w_BW >= level1_bandwidth_rad_s`` and ``tau_p <=
    level1_phase_delay_s``, Level 2 the ``level2_`` pair; otherwise Level 3.

    The criterion's published boundaries are drawn as regions; the rectangles keep
    their corners. Give your own when your task category or standard differs.
    """

    category: str
    level1_bandwidth_rad_s: float
    level1_phase_delay_s: float
    level2_bandwidth_rad_s: float
    level2_phase_delay_s: float
    source: str = ""


#: Category C (terminal flight phases: approach, landing; the demo's offset approach)
#: and Category A (precision tracking) of the pitch-attitude bandwidth criterion of
#: MIL-STD-1797A, Appendix A, 4.2.1.2 (Hoh, Mitchell and Hodgkinson), corners of the
#: regions as commonly quoted; applied to the roll axis too (see docs/handling.md).
BANDWIDTH_BOUNDARIES = {
    "C": BandwidthBoundaries("C", 2.5, 0.12, 1.5, 0.17,
                             "MIL-STD-1797A App. A 4.2.1.2, Category C (corners; see docs/handling.md)"),
    "A": BandwidthBoundaries("A", 6.5, 0.12, 4.0, 0.20,
                             "MIL-STD-1797A App. A 4.2.1.2, Category A (corners; see docs/handling.md)"),
}


def level_equivalent_delay(tau_s, limits_s=EQUIVALENT_DELAY_LIMITS_S):
    """Level (1, 2, 3; 4 = worse than Level 3) from the LOES equivalent delay.

    A delay at a limit belongs to the better Level (``<=``); a negative equivalent
    delay (a compensator that over-leads) is Level 1 by this criterion.

    Parameters
    ----------
    tau_s : float
        LOES equivalent delay, s.
    limits_s : sequence of float
        Upper limits of Levels 1, 2, 3 (default :data:`EQUIVALENT_DELAY_LIMITS_S`).

    Returns
    -------
    int
    """
    tau = float(tau_s)
    if not math.isfinite(tau):
        raise DesignError(f"tau_s must be finite, got {tau_s!r}")
    for level, lim in enumerate(limits_s, start=1):
        if tau <= lim + 1e-12:
            return level
    return len(limits_s) + 1


def level_bandwidth(bandwidth_rad_s, phase_delay_s, boundaries="C"):
    """Level (1, 2 or 3) by the bandwidth criterion (rectangular boundaries).

    Parameters
    ----------
    bandwidth_rad_s, phase_delay_s : float
        w_BW and tau_p (tau_p NaN -- no -180 deg crossing -- counts as 0).
    boundaries : str or BandwidthBoundaries
        A key of :data:`BANDWIDTH_BOUNDARIES` or your own boundaries.
    """
    b = _boundaries(boundaries)
    w = float(bandwidth_rad_s)
    tp = float(phase_delay_s)
    if math.isnan(tp):
        tp = 0.0
    if not math.isfinite(w):
        w = math.inf if w > 0 else 0.0
    if w >= b.level1_bandwidth_rad_s - 1e-12 and tp <= b.level1_phase_delay_s + 1e-12:
        return 1
    if w >= b.level2_bandwidth_rad_s - 1e-12 and tp <= b.level2_phase_delay_s + 1e-12:
        return 2
    return 3


def _boundaries(b):
    if isinstance(b, BandwidthBoundaries):
        return b
    try:
        return BANDWIDTH_BOUNDARIES[str(b).upper()]
    except KeyError:
        raise DesignError(f"category must be one of {', '.join(BANDWIDTH_BOUNDARIES)}, got {b!r}") from None


# --------------------------------------------------------------------------- the response


def _tf_eval(num, den):
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    return lambda w: np.polyval(num, 1j * np.asarray(w, float)) / np.polyval(den, 1j * np.asarray(w, float))


@dataclass(frozen=True)
class Response:
    """A stick-to-display response ``H(jw) = rational(jw) e^{-j w delay_s}``.

    ``rational`` is a function of w (rad/s) returning the delay-free part (the aircraft
    or the compensated aircraft, possibly with discrete taps at e^{jwT}); the pure
    delay is kept exact and separate so that the phase unwraps without ambiguity.
    """

    rational: object
    delay_s: float = 0.0
    label: str = ""
    sign: float = 1.0

    def __call__(self, w_rad_s):
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        return self.sign * self.rational(w) * np.exp(-1j * w * self.delay_s)

    def phase_deg(self, w_rad_s, w_start_rad_s=1e-3, points_per_decade=400):
        """Phase (deg) unwrapped continuously from ``w_start_rad_s`` up to each w."""
        w = np.atleast_1d(np.asarray(w_rad_s, dtype=float))
        top = max(float(np.max(w)), w_start_rad_s * 1.01)
        n = int(points_per_decade * math.log10(top / w_start_rad_s)) + 2
        grid = np.unique(np.concatenate([np.logspace(math.log10(w_start_rad_s), math.log10(top), n), w]))
        ph = np.unwrap(np.angle(self.sign * self.rational(grid)))
        ph = np.degrees(ph) - np.degrees(grid * self.delay_s)
        return np.interp(w, grid, ph)

    def gain_db(self, w_rad_s):
        """Gain in dB."""
        return 20 * np.log10(np.abs(self.rational(np.atleast_1d(np.asarray(w_rad_s, float)))))


def _oriented(resp):
    """The response with its sign chosen so that the low-frequency phase is that of a
    positive gain (0 deg for type 0, -90 deg for type 1): a pilot closes the loop with
    the sign that stabilizes it (737 pitch has a negative gain per elevator unit)."""
    a = float(np.angle(resp.rational(np.array([1e-3]))[0]))
    flip = a > math.pi / 6 or a < -2 * math.pi / 3
    return Response(resp.rational, resp.delay_s, resp.label, -1.0 if flip else 1.0)


def _design_mcfarland(delay_s, frame_s):
    from .mcfarland import sinusoidal_tuning
    from .predictors import MCFARLAND_W0_RAD_S

    return sinusoidal_tuning(delay_s, frame_s, MCFARLAND_W0_RAD_S).b


def vehicle_response(aircraft, delay_s=0.0, compensator="none", frame_s=1.0 / 60.0,
                     leadlag_wc_rad_s=2.0, leadlag_eta=0.5):
    """The stick-to-display response with a visual delay and a compensator before it.

    Parameters
    ----------
    aircraft : control.TransferFunction, RefModel or (num, den)
        The aircraft's attitude per stick unit, continuous.
    delay_s : float
        The visual (transport) delay t_d, s.
    compensator : str
        One of :data:`HANDLING_COMPENSATORS`, each designed for ``t_d`` as the
        closed-loop experiments do (:func:`delaycomp.sim.experiment.make_compensator`):

        - ``none``: ``C = G``;
        - ``mcfarland``: Eq. (3.10), ``C = G + (b0 + b1 z^-1 + b2 z^-2) jw G``, b by
          sinusoidal tuning (Eqs. (3.14)-(3.16), w0 = 6 pi rad/s);
        - ``extrapolator``: ``C = G (1 + t_d jw)``;
        - ``leadlag``: modified Crane (Eq. (3.7), w_c = ``leadlag_wc_rad_s``,
          eta = ``leadlag_eta``, unity gain), continuous;
        - ``state-space``: the reference-model predictor of Sec. 4.5 with the aircraft
          as its model, coefficient form ``y_p = c . [y, y', y'', u, I]``,
          ``I = int(w_u u + w_y y)`` by the trapezoidal rule at the frame
          (``T/2 (1 + z^-1)/(1 - z^-1)``), u the control the aircraft holds.

        With ``t_d = 0`` every compensator is the identity (as in the experiments).
    frame_s : float
        Frame T of the discrete compensators.
    leadlag_wc_rad_s, leadlag_eta : float
        The lead/lag design's crossover and coefficient (the report's 2 rad/s, 0.5).

    Returns
    -------
    Response
    """
    num, den = _num_den(aircraft)
    td = nonnegative("delay_s", delay_s)
    T = positive("frame_s", frame_s)
    if compensator not in HANDLING_COMPENSATORS:
        raise DesignError(f"compensator must be one of {', '.join(HANDLING_COMPENSATORS)}; got {compensator!r}")
    G = _tf_eval(num, den)
    label = "aircraft" if td == 0 else f"{compensator} {td * 1e3:.0f} ms"
    if compensator == "none" or td == 0:
        return _oriented(Response(G, td, label))
    if compensator == "mcfarland":
        b = _design_mcfarland(td, T)

        def C(w):
            z1 = np.exp(-1j * w * T)
            return G(w) * (1 + (b[0] + b[1] * z1 + b[2] * z1 * z1) * 1j * w)
    elif compensator == "extrapolator":
        def C(w):
            return G(w) * (1 + td * 1j * w)
    elif compensator == "leadlag":
        from .leadlag import crane_modified

        d = crane_modified(td, leadlag_wc_rad_s, eta=leadlag_eta)

        def C(w):
            s = 1j * w
            return G(w) * d.k * (d.tau_n * s + 1) / (d.tau_d * s + 1)
    else:
        import control

        from .statespace import reference_model_predictor

        p = reference_model_predictor(control.tf(list(num), list(den)), td, frame_s=T)
        c = np.asarray(p.c, dtype=float)
        wu, wy = p.integral_u_weight, p.integral_y_weight

        def C(w):
            s = 1j * w
            g = G(w)
            z1 = np.exp(-1j * w * T)
            integ = T / 2 * (1 + z1) / (1 - z1)
            return c[0] * g + c[1] * s * g + c[2] * s * s * g + c[3] + c[4] * integ * (wu + wy * g)
    return _oriented(Response(C, td, label))


def _num_den(model):
    import control  # here, not with the module: the command line reads this module's tables

    from .refmodels import RefModel

    if isinstance(model, RefModel):
        return np.asarray(model.num, float), np.asarray(model.den, float)
    if isinstance(model, (control.TransferFunction, control.StateSpace)):
        tf = control.tf(model)
        if tf.ninputs != 1 or tf.noutputs != 1 or not tf.isctime():
            raise DesignError("aircraft must be a continuous SISO model")
        return (np.atleast_1d(np.squeeze(tf.num[0][0])).astype(float),
                np.atleast_1d(np.squeeze(tf.den[0][0])).astype(float))
    try:
        num, den = model
    except (TypeError, ValueError):
        raise DesignError(f"aircraft must be a transfer function, RefModel or (num, den); got {type(model).__name__}") \
            from None
    num = np.atleast_1d(np.asarray(num, float))
    den = np.atleast_1d(np.asarray(den, float))
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))) or not np.any(den):
        raise DesignError("aircraft num/den must be finite with a nonzero denominator")
    return num, den


# --------------------------------------------------------------------------- LOES


def mismatch(h_high, h_low):
    """MIL-STD-1797A's LOES mismatch ``M = (20/n) sum (dG^2 + 0.01745 dphi^2)``.

    ``dG`` in dB and ``dphi`` in degrees at the n fit frequencies (Hodgkinson's
    weighting; Wood and Hodgkinson, MDC A6792, 1980 -- the report's reference 17 --
    for the acceptable levels of mismatch).

    Parameters
    ----------
    h_high, h_low : array of complex
        The high-order response and the LOES at the same frequencies.

    Returns
    -------
    float
    """
    h_high = np.asarray(h_high, complex)
    h_low = np.asarray(h_low, complex)
    dg = 20 * np.log10(np.abs(h_high)) - 20 * np.log10(np.abs(h_low))
    dp = np.degrees(np.angle(h_high / h_low))
    return float(20.0 / dg.size * np.sum(dg**2 + 0.01745 * dp**2))


@dataclass(frozen=True)
class LoesFit:
    """A lower-order equivalent system fitted over :data:`LOES_BAND_RAD_S`.

    Forms (MIL-STD-1797A):

    - ``pitch``: ``K (s + 1/T_theta2) e^{-tau s} / (s (s^2 + 2 zeta w s + w^2))``
      (short period; ``frequency_rad_s`` = w_sp, ``damping`` = zeta_sp,
      ``zero_rad_s`` = 1/T_theta2);
    - ``roll``: ``K e^{-tau s} / ((s + 1/T_S)(T_R s + 1))`` (roll mode and spiral;
      ``frequency_rad_s`` = 1/T_R, the roll-mode break frequency, ``damping`` None,
      ``zero_rad_s`` = 1/T_S, the spiral root).

    ``mismatch`` is :func:`mismatch` at the fit points.
    """

    form: str
    equivalent_delay_s: float
    gain: float
    frequency_rad_s: float
    damping: float | None
    zero_rad_s: float
    mismatch: float
    w_rad_s: np.ndarray = field(repr=False, default=None)

    def response(self, w_rad_s):
        """The LOES's frequency response (complex)."""
        return _loes_eval(self.form, self._params(), np.asarray(w_rad_s, float))

    def _params(self):
        if self.form == "pitch":
            return (math.log(self.gain), self.zero_rad_s, math.log(self.frequency_rad_s), self.damping,
                    self.equivalent_delay_s)
        return (math.log(self.gain), self.zero_rad_s, math.log(self.frequency_rad_s), self.equivalent_delay_s)

    def to_dict(self):
        d = asdict(self)
        d.pop("w_rad_s")
        return d


def _loes_eval(form, p, w):
    s = 1j * w
    if form == "pitch":
        lk, z, lw, zeta, tau = p
        wn = math.exp(lw)
        return math.exp(lk) * (s + z) * np.exp(-s * tau) / (s * (s * s + 2 * zeta * wn * s + wn * wn))
    lk, ss, lr, tau = p
    return math.exp(lk) * np.exp(-s * tau) / ((s + ss) * (s / math.exp(lr) + 1))


def loes_fit(response, form="roll", band_rad_s=LOES_BAND_RAD_S, n_points=30):
    """Fit a lower-order equivalent system to ``response`` over ``band_rad_s``.

    Least squares on the residuals of :func:`mismatch` (gain in dB, phase in degrees
    weighted by 0.01745) at ``n_points`` log-spaced frequencies, from several starting
    points (scipy.optimize.least_squares, trust region reflective); the equivalent
    delay is bounded to [-0.5, 1.5] s, damping to [0.05, 3].

    Parameters
    ----------
    response : Response or callable
        ``H(w)``; a :class:`Response` is evaluated with its delay.
    form : {'roll', 'pitch'}
    band_rad_s : (float, float)
    n_points : int

    Returns
    -------
    LoesFit
    """
    if form not in ("roll", "pitch"):
        raise DesignError(f"form must be 'roll' or 'pitch', got {form!r}")
    lo, hi = (positive("band_rad_s", b) for b in band_rad_s)
    if not lo < hi:
        raise DesignError(f"band_rad_s must be increasing, got {band_rad_s!r}")
    w = np.logspace(math.log10(lo), math.log10(hi), int(n_points))
    h = np.asarray(response(w), complex)
    if isinstance(response, Response):
        ph_h = np.radians(response.phase_deg(w))
    else:
        ph_h = np.unwrap(np.angle(h))
    g_h = 20 * np.log10(np.abs(h))
    wt = math.sqrt(0.01745)

    def resid(p):
        hl = _loes_eval(form, p, w)
        ph_l = np.unwrap(np.angle(hl))
        # Put the LOES phase on the branch of the response at the first point.
        ph_l = ph_l + 2 * np.pi * np.round((ph_h[0] - ph_l[0]) / (2 * np.pi))
        return np.concatenate([20 * np.log10(np.abs(hl)) - g_h, wt * np.degrees(ph_l - ph_h)])

    # Starting points: the gain from the response at the band's low end, delays 0-0.4 s.
    k0 = float(np.abs(h[0]) * w[0])
    starts, lb, ub = [], None, None
    if form == "pitch":
        for tau0, wn0 in ((0.0, 1.0), (0.0, 3.0), (0.25, 1.0), (0.25, 3.0)):
            if True:
                starts.append([math.log(max(k0, 1e-9) * wn0), 0.7, math.log(wn0), 0.6, tau0])
        lb = [-50, 0.0, math.log(0.05), 0.05, -0.5]
        ub = [50, 20.0, math.log(50.0), 3.0, 1.5]
    else:
        for tau0, r0 in ((0.0, 4.0), (0.25, 4.0), (0.25, 1.0)):
            if True:
                starts.append([math.log(max(k0, 1e-9)), 0.01, math.log(r0), tau0])
        lb = [-50, 0.0, math.log(0.05), -0.5]
        ub = [50, 5.0, math.log(200.0), 1.5]
    best = None
    for x0 in starts:
        x0 = np.clip(x0, np.asarray(lb) + 1e-9, np.asarray(ub) - 1e-9)
        r = _least_squares(resid, x0, bounds=(lb, ub), method="trf", x_scale="jac", xtol=1e-12, ftol=1e-12,
                          gtol=1e-12, max_nfev=4000)
        if best is None or r.cost < best.cost:
            best = r
    p = best.x
    m = 20.0 / w.size * float(np.sum(best.fun**2))
    if form == "pitch":
        return LoesFit("pitch", float(p[4]), math.exp(p[0]), math.exp(p[2]), float(p[3]), float(p[1]), m, w)
    return LoesFit("roll", float(p[3]), math.exp(p[0]), math.exp(p[2]), None, float(p[1]), m, w)


# --------------------------------------------------------------------------- bandwidth


@dataclass(frozen=True)
class BandwidthResult:
    """The bandwidth criterion's quantities (MIL-STD-1797A 4.2.1.2, attitude response).

    ``bandwidth_phase_rad_s``: where the phase is -135 deg (45 deg phase margin);
    ``bandwidth_gain_rad_s``: where the gain is 6 dB above its value at ``w180_rad_s``
    (6 dB gain margin), NaN without a -180 deg crossing; ``bandwidth_rad_s`` the
    lesser (the attitude response's definition); ``phase_delay_s``
    ``tau_p = -(phi(2 w180) + 180 deg) / (2 w180)`` with phi in radians, NaN without
    a -180 deg crossing.
    """

    bandwidth_rad_s: float
    bandwidth_phase_rad_s: float
    bandwidth_gain_rad_s: float
    w180_rad_s: float
    phase_delay_s: float
    gain_limited: bool


def _first_crossing(f, w):
    v = f(w)
    idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) <= 0)[0]
    idx = [i for i in idx if v[i] != 0 or True]
    if not idx:
        return math.nan
    i = idx[0]
    if v[i] == 0:
        return float(w[i])
    return float(_brentq(lambda x: float(f(np.array([x]))[0]), w[i], w[i + 1], xtol=1e-13, rtol=1e-12))


def bandwidth_phase_delay(response, w_max_rad_s=None):
    """Bandwidth (phase and gain definitions) and phase delay of an attitude response.

    Parameters
    ----------
    response : Response
    w_max_rad_s : float, optional
        Upper end of the search (default 100 rad/s, kept below the Nyquist frequency
        of a discrete compensator by the caller).

    Returns
    -------
    BandwidthResult
    """
    top = 100.0 if w_max_rad_s is None else positive("w_max_rad_s", w_max_rad_s)
    w = np.logspace(-3, math.log10(top), 3000)
    ph = response.phase_deg(w)
    # Dense unwrapped phase, interpolated for the root finder (the grid resolves it).
    phase = lambda x: np.interp(np.log(x), np.log(w), ph)  # noqa: E731

    def refined(target):
        i = np.nonzero(ph <= target)[0]
        if i.size == 0:
            return math.nan
        i = i[0]
        if i == 0:
            return float(w[0])
        # Refine on the exact response (phase on the branch of the grid).
        def f(x):
            ref = phase(x)
            a = np.degrees(np.angle(response(np.array([x]))[0]))
            a = a + 360.0 * round((ref - a) / 360.0)
            return a - target
        return float(_brentq(f, w[i - 1], w[i], xtol=1e-13, rtol=1e-12))

    w135 = refined(-135.0)
    w180 = refined(-180.0)
    if math.isfinite(w180):
        g180 = float(response.gain_db(w180)[0])
        gain = lambda x: response.gain_db(x) - (g180 + 6.0)  # noqa: E731
        sel = w < w180
        wg = w[sel]
        v = gain(wg)
        idx = np.nonzero(np.sign(v[:-1]) * np.sign(v[1:]) < 0)[0]
        if idx.size:
            i = idx[-1]
            wbg = float(_brentq(lambda x: float(gain(np.array([x]))[0]), wg[i], wg[i + 1], xtol=1e-13))
        else:
            wbg = math.nan if v.size == 0 or v[-1] < 0 else float(w180)
        ph2 = float(response.phase_deg(np.array([2 * w180]))[0])
        tau_p = -math.radians(ph2 + 180.0) / (2 * w180)
    else:
        wbg, tau_p = math.nan, math.nan
    cands = [x for x in (w135, wbg) if math.isfinite(x)]
    wbw = min(cands) if cands else math.nan
    gain_limited = math.isfinite(wbg) and (not math.isfinite(w135) or wbg < w135)
    return BandwidthResult(wbw, w135, wbg, w180, tau_p, bool(gain_limited))


# --------------------------------------------------------------------------- PIO


@dataclass(frozen=True)
class PioFigures:
    """PIO tendency figures of an attitude response.

    ``smith_geddes_*``: Smith and Geddes (AFFDL-TR-78-154, 1978): the criterion
    frequency ``w_c = 6 + 0.24 S`` rad/s, S the average slope of the gain (dB/octave)
    between 1 and 6 rad/s, and the phase there; a phase below -180 deg predicts PIO
    (``pio_tendency`` 'likely'), -180 to -160 deg 'possible', above 'unlikely'.
    ``phase_rate_deg_per_hz``: Gibson's phase rate, the slope ``-d phi/d f`` at the
    -180 deg frequency (NaN without one); Gibson's guideline is a phase rate below
    about 100 deg/Hz for low PIO tendency.
    """

    smith_geddes_slope_db_oct: float
    smith_geddes_frequency_rad_s: float
    smith_geddes_phase_deg: float
    pio_tendency: str
    phase_rate_deg_per_hz: float


def pio_figures(response, w180_rad_s=math.nan):
    """:class:`PioFigures` of a response.

    Parameters
    ----------
    response : Response
    w180_rad_s : float
        The -180 deg frequency (:func:`bandwidth_phase_delay`), for the phase rate; NaN
        skips it.

    Returns
    -------
    PioFigures
    """
    g1, g6 = response.gain_db(np.array([1.0, 6.0]))
    slope = float((g6 - g1) / math.log2(6.0))
    wc = 6.0 + 0.24 * slope
    if wc <= 0:
        wc = math.nan
        ph = math.nan
    else:
        ph = float(response.phase_deg(np.array([wc]))[0])
    tend = "unknown" if not math.isfinite(ph) else ("likely" if ph < -180 else ("possible" if ph < -160 else "unlikely"))
    if math.isfinite(w180_rad_s):
        h = 1e-4 * w180_rad_s
        p = response.phase_deg(np.array([w180_rad_s - h, w180_rad_s + h]))
        rate = -float(p[1] - p[0]) / (2 * h / (2 * math.pi))
    else:
        rate = math.nan
    return PioFigures(slope, wc, ph, tend, rate)


# --------------------------------------------------------------------------- one analysis


@dataclass(frozen=True)
class HandlingResult:
    """Handling-quality figures of one (delay, compensator) condition."""

    delay_ms: float
    compensator: str
    loes: LoesFit
    bandwidth: BandwidthResult
    pio: PioFigures
    level_equivalent_delay: int
    level_bandwidth: int
    category: str

    @property
    def equivalent_delay_s(self):
        return self.loes.equivalent_delay_s

    def to_record(self):
        """Flat JSON-able dict (NaN as None)."""
        d = {"delay_ms": self.delay_ms, "compensator": self.compensator,
             "equivalent_delay_s": self.loes.equivalent_delay_s,
             "bandwidth_rad_s": self.bandwidth.bandwidth_rad_s,
             "phase_delay_s": self.bandwidth.phase_delay_s,
             "level_equivalent_delay": self.level_equivalent_delay,
             "level_bandwidth": self.level_bandwidth,
             "category": self.category,
             "loes_form": self.loes.form, "loes_gain": self.loes.gain,
             "loes_frequency_rad_s": self.loes.frequency_rad_s, "loes_damping": self.loes.damping,
             "loes_zero_rad_s": self.loes.zero_rad_s, "loes_mismatch": self.loes.mismatch,
             "bandwidth_phase_rad_s": self.bandwidth.bandwidth_phase_rad_s,
             "bandwidth_gain_rad_s": self.bandwidth.bandwidth_gain_rad_s,
             "w180_rad_s": self.bandwidth.w180_rad_s, "gain_limited": self.bandwidth.gain_limited,
             **{k: v for k, v in asdict(self.pio).items()}}
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}


def analyze(aircraft, delay_s=0.0, compensator="none", axis="roll", category="C", frame_s=1.0 / 60.0):
    """LOES, bandwidth, phase delay, Levels and PIO figures of one condition.

    Parameters
    ----------
    aircraft : control.TransferFunction, RefModel or (num, den)
    delay_s : float
        Visual delay, s.
    compensator : str
        See :func:`vehicle_response`.
    axis : {'roll', 'pitch'}
        Chooses the LOES form (:func:`loes_fit`).
    category : str or BandwidthBoundaries
        The bandwidth criterion's boundaries (:data:`BANDWIDTH_BOUNDARIES`).
    frame_s : float

    Returns
    -------
    HandlingResult
    """
    resp = vehicle_response(aircraft, delay_s, compensator, frame_s)
    fit = loes_fit(resp, axis)
    nyq = math.pi / frame_s
    bw = bandwidth_phase_delay(resp, w_max_rad_s=min(100.0, 0.9 * nyq))
    pio = pio_figures(resp, bw.w180_rad_s)
    b = _boundaries(category)
    return HandlingResult(float(delay_s) * 1e3, compensator, fit, bw, pio, level_equivalent_delay(fit.equivalent_delay_s),
                          level_bandwidth(bw.bandwidth_rad_s, bw.phase_delay_s, b), b.category)


@dataclass(frozen=True)
class HandlingTable:
    """Handling figures for every (delay, compensator) condition of one aircraft axis."""

    aircraft: str
    axis: str
    category: str
    results: tuple

    def to_records(self):
        """One flat dict per condition (see :meth:`HandlingResult.to_record`)."""
        return [r.to_record() for r in self.results]

    def to_pandas(self):
        """The records as a DataFrame."""
        import pandas as pd

        return pd.DataFrame(self.to_records())

    def leaves_level1(self, criterion="equivalent_delay"):
        """The smallest delay (ms) at which the uncompensated simulator is worse than
        Level 1 by ``criterion`` ('equivalent_delay' or 'bandwidth'); None if never."""
        key = f"level_{criterion}"
        for r in sorted((r for r in self.results if r.compensator == "none"), key=lambda r: r.delay_ms):
            if getattr(r, key) > 1:
                return r.delay_ms
        return None

    def level1_delay_limit_ms(self):
        """The largest visual delay (ms) that keeps the uncompensated simulator in Level 1
        by the equivalent-delay criterion: 0.10 s minus the aircraft's own LOES delay (a
        pure delay adds to the equivalent delay exactly); None without a 0 ms row."""
        for r in self.results:
            if r.delay_ms == 0:
                return max(0.0, (EQUIVALENT_DELAY_LIMITS_S[0] - r.loes.equivalent_delay_s) * 1e3)
        return None

    def format(self):
        """A text table: per delay and compensator, tau_e, tau_p, w_BW and both Levels."""
        lines = [f"{'delay':>6} {'compensator':<13} {'tau_e (s)':>9} {'M':>6} {'w_BW':>6} {'tau_p (s)':>9} "
                 f"{'L(tau_e)':>8} {'L(BW)':>5} {'SG phase':>8}  PIO"]
        lines.append("-" * len(lines[0]))
        for r in self.results:
            tp = r.bandwidth.phase_delay_s
            lines.append(
                f"{r.delay_ms:6.0f} {r.compensator:<13} {r.loes.equivalent_delay_s:9.3f} "
                f"{r.loes.mismatch:5.1f}{'*' if r.loes.mismatch > MISMATCH_GOOD else ' '} "
                f"{r.bandwidth.bandwidth_rad_s:6.2f} {'-' if not math.isfinite(tp) else f'{tp:.3f}':>9} "
                f"{r.level_equivalent_delay:8d} {r.level_bandwidth:5d} {r.pio.smith_geddes_phase_deg:8.0f}  "
                f"{r.pio.pio_tendency}")
        return "\n".join(lines)


def handling_table(aircraft, delays_ms=(0, 100, 200, 300), compensators=("none", "mcfarland", "state-space"),
                   axis="roll", category="C", frame_s=1.0 / 60.0, name=""):
    """:func:`analyze` over delays and compensators (the 0 ms row once, as 'none':
    every compensator is the identity there).

    Parameters
    ----------
    aircraft : control.TransferFunction, RefModel or (num, den)
    delays_ms : sequence of float
        Visual delays, ms.
    compensators : sequence of str
        Of :data:`HANDLING_COMPENSATORS`.
    axis : {'roll', 'pitch'}
    category : str or BandwidthBoundaries
    frame_s : float
    name : str
        Label of the aircraft for the table.

    Returns
    -------
    HandlingTable
    """
    if axis not in ("roll", "pitch"):
        raise DesignError(f"axis must be 'roll' or 'pitch', got {axis!r}")
    for c in compensators:
        if c not in HANDLING_COMPENSATORS:
            raise DesignError(f"compensator must be one of {', '.join(HANDLING_COMPENSATORS)}; got {c!r}")
    out = []
    for d in delays_ms:
        d = nonnegative("delay_ms", d)
        for c in (["none"] if d == 0 else compensators):
            out.append(analyze(aircraft, d / 1e3, c, axis, category, frame_s))
    return HandlingTable(name, axis, _boundaries(category).category, tuple(out))
