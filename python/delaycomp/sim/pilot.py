"""Pilot models for the piloted loop: the report's Eq. (2.10) and McRuer's crossover
pilot, discretized at the frame, with a seedable remnant."""

from __future__ import annotations

import collections
import functools
import math
from dataclasses import dataclass, field

import control
import numpy as np
from scipy.signal import cont2discrete, lfilter

from .._validate import nonnegative, positive
from ..errors import DesignError

__all__ = ["LinearPilot", "report_pilot", "crossover_pilot", "tune_crossover", "CrossoverTuning"]

_DEG = 180.0 / math.pi

#: Remnant samples drawn (and filtered) at a time.
_REMNANT_CHUNK = 4096


# The discretizations are memoized: a pilot is built for every run, and scipy's expm
# (inside cont2discrete) wakes its OpenBLAS worker thread, which then spins for ~0.1 s of
# CPU on the shared cores, overlapping the run's first frames (measured: 4 expm per run,
# 5-10 ms each plus ~70 ms of spinning, more than the loop itself).
@functools.lru_cache(maxsize=256)
def _zoh(num, den, frame_s):
    """ZOH discretization of ``num/den`` (tuples, highest power first): ``(b, a[1:])`` of
    the monic difference equation, as tuples."""
    bd, ad, _ = cont2discrete((np.asarray(num, dtype=float), np.asarray(den, dtype=float)), frame_s, method="zoh")
    bd = np.asarray(bd, dtype=float).ravel()
    ad = np.asarray(ad, dtype=float).ravel()
    bd = np.concatenate([np.zeros(len(ad) - len(bd)), bd]) / ad[0]
    ad = ad / ad[0]
    return tuple(bd.tolist()), tuple(ad[1:].tolist())


@functools.lru_cache(maxsize=64)
def _remnant_filter(wn, frame_s):
    """The remnant's shaping filter ``1/(s/w_n + 1)^2`` (ZOH) and its unit-variance gain:
    ``(b, a, gain)``."""
    bn, an, _ = cont2discrete(([1.0], [1 / wn**2, 2 / wn, 1.0]), frame_s, method="zoh")
    nb = np.asarray(bn, dtype=float).ravel()
    na = np.asarray(an, dtype=float).ravel()
    # Unit-variance normalization of the filtered noise (from a long impulse response).
    imp = lfilter(nb, na, np.r_[1.0, np.zeros(int(50 * wn ** -1 / frame_s) + 2000)])
    return tuple(nb.tolist()), tuple(na.tolist()), 1.0 / math.sqrt(float(np.sum(imp**2)))


class LinearPilot:
    """A pilot ``u = H(s) e^{-tau s} e + n``: a rational part, a pure delay and a remnant n.

    Parameters
    ----------
    num, den : sequence of float
        The rational part H(s) (highest power first), from the perceived error (rad, times
        ``error_scale``) to the control.
    delay_s : float
        The pilot's own delay tau (cognitive + neuromuscular transport), s.
    frame_s : float
        The frame T; H is discretized with a zero-order hold (the pilot sees a display
        that holds each frame), the delay is ``floor(tau/T)`` frames plus linear
        interpolation for the fraction.
    error_scale : float
        Factor applied to the error (rad) before H: ``180/pi`` for models in degrees.
    remnant_ratio : float
        Remnant power as a fraction of the control power: the remnant's variance is
        ``remnant_ratio`` times the running mean square of the pilot's noise-free output
        (exponential window ``remnant_window_s``). 0 switches it off.
    remnant_bandwidth_rad_s : float
        The remnant is white Gaussian noise through ``1/(s/w_n + 1)^2`` (w_n this value),
        normalized to unit variance, then scaled as above.
    remnant_window_s : float
        Time constant of the running control power (default 5 s).
    rng : numpy.random.Generator or int or None
        Source of the remnant (a seed gives a reproducible remnant).
    name : str
        For :meth:`describe`.
    params : dict
        Extra parameters recorded by :meth:`describe`.
    """

    def __init__(self, num, den, delay_s, frame_s, error_scale=1.0, remnant_ratio=0.0,
                 remnant_bandwidth_rad_s=10.0, remnant_window_s=5.0, rng=None, name="linear",
                 params=None):
        self.frame_s = positive("frame_s", frame_s)
        self.delay_s = nonnegative("delay_s", delay_s)
        self.remnant_ratio = nonnegative("remnant_ratio", remnant_ratio)
        self.remnant_bandwidth_rad_s = positive("remnant_bandwidth_rad_s", remnant_bandwidth_rad_s)
        self.remnant_window_s = positive("remnant_window_s", remnant_window_s)
        self.error_scale = float(error_scale)
        self.name = name
        self.params = dict(params or {})
        num = np.atleast_1d(np.asarray(num, dtype=float))
        den = np.atleast_1d(np.asarray(den, dtype=float))
        if len(num) > len(den):
            raise DesignError("pilot: H(s) must be proper (deg num <= deg den)")
        self.num, self.den = num, den
        b, a = _zoh(tuple(num.tolist()), tuple(den.tolist()), self.frame_s)
        self._b = list(b)
        self._a = list(a)
        nd = self.delay_s / self.frame_s
        self._nd = int(math.floor(nd + 1e-9))
        self._frac = nd - self._nd if nd - self._nd > 1e-9 else 0.0
        if rng is None or isinstance(rng, (int, np.integer)):
            rng = np.random.default_rng(rng)
        self._rng = rng
        nb, na, self._ngain = _remnant_filter(self.remnant_bandwidth_rad_s, self.frame_s)
        self._nb = np.array(nb)
        self._na = np.array(na)
        self._alpha = 1.0 - math.exp(-self.frame_s / self.remnant_window_s)
        self.reset()

    def reset(self):
        """Zero the state (the remnant generator continues its stream)."""
        self._nzi = np.zeros(max(len(self._na), len(self._nb)) - 1)
        # The per-frame step is a closure over local state: attribute look-ups per frame
        # would cost more than the arithmetic (this runs once per frame in the loop).
        self.step = self._make_step()

    def _refill(self):
        w = self._rng.standard_normal(_REMNANT_CHUNK)
        n, self._nzi = lfilter(self._nb, self._na, w, zi=self._nzi)
        return (n * self._ngain).tolist()

    def tf(self):
        """``H(s) e^{-tau s}`` with the delay as a 2nd-order Pade approximant (a
        ``control.TransferFunction``; use :attr:`delay_s` for the exact delay)."""
        from ..delay import pade

        h = control.tf(self.num.tolist(), self.den.tolist()) * self.error_scale
        return h * pade(self.delay_s) if self.delay_s > 0 else h

    def frequency_response(self, w_rad_s):
        """Exact ``H(jw) e^{-j w tau}`` times ``error_scale`` (complex array)."""
        w = np.asarray(w_rad_s, dtype=float)
        s = 1j * w
        return self.error_scale * np.polyval(self.num, s) / np.polyval(self.den, s) * np.exp(-s * self.delay_s)

    def describe(self):
        """JSON-able parameters for run metadata."""
        return {
            "model": self.name,
            **self.params,
            "num": self.num.tolist(),
            "den": self.den.tolist(),
            "delay_s": self.delay_s,
            "error_scale": self.error_scale,
            "remnant_ratio": self.remnant_ratio,
            "remnant_bandwidth_rad_s": self.remnant_bandwidth_rad_s,
            "remnant_window_s": self.remnant_window_s,
            "discretization": "zoh",
        }

    def step(self, e):  # replaced per instance by reset(); kept for the documentation
        """One frame: perceived error e (rad) in, control out.

        Direct form II transposed of the ZOH-discretized H(z), then the pilot's delay
        (ring buffer, linear interpolation of a fractional frame), then the remnant.
        """
        return self.step(e)

    def _make_step(self):
        b = list(self._b)
        a = list(self._a)
        n = len(a)
        es = self.error_scale
        nd, frac = self._nd, self._frac
        # The pilot's delay: a deque of the last nd + 2 outputs of H, primed with zeros;
        # after appending y(k), dl[-1 - nd] is y(k - nd) and dl[-2 - nd] is y(k - nd - 1).
        dl = collections.deque([0.0] * (nd + 2), maxlen=nd + 2)
        push = dl.append
        i0, i1 = -1 - nd, -2 - nd
        rr, alpha = self.remnant_ratio, self._alpha
        refill = self._refill
        sqrt = math.sqrt
        chunk = _REMNANT_CHUNK
        b0 = b[0]
        b1 = b[1] if n >= 1 else 0.0
        b2 = b[2] if n >= 2 else 0.0
        a0 = a[0] if n >= 1 else 0.0
        a1 = a[1] if n >= 2 else 0.0
        z = [0.0] * max(n, 1)
        z0 = z1 = 0.0
        ms = 0.0
        noise = []
        ni = chunk

        # One closure per filter order (1 and 2: the crossover pilot, Eq. (2.10)) keeps
        # the per-frame path free of branches on the order; the arithmetic is the same.
        if n == 1:

            def rational(x):
                nonlocal z0
                y = b0 * x + z0
                z0 = b1 * x - a0 * y
                return y
        elif n == 2:

            def rational(x):
                nonlocal z0, z1
                y = b0 * x + z0
                z0 = z1 + b1 * x - a0 * y
                z1 = b2 * x - a1 * y
                return y
        else:

            def rational(x):
                if n == 0:
                    return b0 * x
                y = b0 * x + z[0]
                for i in range(n - 1):
                    z[i] = z[i + 1] + b[i + 1] * x - a[i] * y
                z[n - 1] = b[n] * x - a[n - 1] * y
                return y

        if n == 1 and not frac:

            def step(e):
                nonlocal z0, ms, noise, ni
                x = e * es
                y = b0 * x + z0
                z0 = b1 * x - a0 * y
                push(y)
                u = dl[i0]
                if rr:
                    ms += alpha * (u * u - ms)
                    if ni == chunk:
                        noise = refill()
                        ni = 0
                    u += sqrt(rr * ms) * noise[ni]
                    ni += 1
                return u
        else:

            def step(e):
                nonlocal ms, noise, ni
                push(rational(e * es))
                u = dl[i0]
                if frac:
                    u = (1.0 - frac) * u + frac * dl[i1]
                if rr:
                    ms += alpha * (u * u - ms)
                    if ni == chunk:
                        noise = refill()
                        ni = 0
                    u += sqrt(rr * ms) * noise[ni]
                    ni += 1
                return u

        return step


def report_pilot(frame_s, gain=1.0, **remnant):
    """The report's pilot, Eq. (2.10): ``H_p(s) = 18 (s + 1) e^{-0.3 s} / ((s + 3)(s + 9))``.

    The error enters in degrees (as with Eq. (2.11), roll angle in degrees per unit stick);
    ``gain`` multiplies H_p (1 = the report's) to fit another aircraft's control units.

    Parameters
    ----------
    frame_s : float
    gain : float
    **remnant
        ``remnant_ratio``, ``remnant_bandwidth_rad_s``, ``rng`` of :class:`LinearPilot`.
    """
    g = 18.0 * float(gain)
    return LinearPilot([g, g], [1.0, 12.0, 27.0], 0.3, frame_s, error_scale=_DEG, name="eq-2.10",
                       params={"gain": float(gain)}, **remnant)


def crossover_pilot(frame_s, gain, lead_s=0.0, lag_s=0.0, delay_s=0.2, neuromuscular_s=0.1, **remnant):
    """McRuer's crossover pilot: ``K (T_L s + 1) / ((T_I s + 1)(T_N s + 1)) e^{-tau_e s}``.

    Parameters
    ----------
    frame_s : float
    gain : float
        K, control per rad of error.
    lead_s, lag_s : float
        T_L and T_I (s): the equalization the pilot adopts so that ``Y_p Y_c ~ w_c e^{-j w
        tau}/(j w)`` near crossover (McRuer and Krendel's crossover model).
    delay_s : float
        Effective delay tau_e (s), about 0.2-0.3 s.
    neuromuscular_s : float
        T_N (s), the neuromuscular lag (about 0.1 s).
    **remnant
        See :class:`LinearPilot`.
    """
    nonnegative("lead_s", lead_s)
    nonnegative("lag_s", lag_s)
    nonnegative("neuromuscular_s", neuromuscular_s)
    num = float(gain) * np.array([lead_s, 1.0]) if lead_s else np.array([float(gain)])
    den = np.polymul([lag_s, 1.0] if lag_s else [1.0], [neuromuscular_s, 1.0] if neuromuscular_s else [1.0])
    return LinearPilot(num, den, delay_s, frame_s, name="crossover",
                       params={"gain": float(gain), "lead_s": float(lead_s), "lag_s": float(lag_s),
                               "delay_s": float(delay_s), "neuromuscular_s": float(neuromuscular_s)},
                       **remnant)


@dataclass(frozen=True)
class CrossoverTuning:
    """Crossover-model pilot parameters adapted to a plant at one frequency.

    Attributes
    ----------
    gain, lead_s, lag_s : float
        K, T_L, T_I of :func:`crossover_pilot`.
    wc_rad_s : float
        The crossover frequency aimed at.
    plant_response : complex
        The plant's frequency response Y_c(j w_c) used.
    predicted_phase_margin_deg : float
        ``180 + angle(Y_p Y_c (j w_c))`` with the pilot's delay and lag included.
    """

    gain: float
    lead_s: float
    lag_s: float
    wc_rad_s: float
    plant_response: complex
    predicted_phase_margin_deg: float
    extra: dict = field(default_factory=dict)


def tune_crossover(plant_response, wc_rad_s=2.2, delay_s=0.2, neuromuscular_s=0.1):
    """Adapt the crossover pilot to a plant (McRuer's crossover model).

    The pilot equalizes so that ``Y_p Y_c`` behaves like an integrator at crossover: with
    ``phi = angle(Y_c(j w_c))``, lead ``T_L = tan(-pi/2 - phi)/w_c`` if the plant lags more
    than 90 deg there (``phi < -90 deg``), lag ``T_I = tan(phi + pi/2)/w_c`` if it lags less;
    then K makes ``|Y_p Y_c(j w_c)| = 1``.

    Parameters
    ----------
    plant_response : complex or callable
        ``Y_c(j w_c)`` (control per rad), or a function of w (rad/s) returning it, or a
        ``control`` LTI model.
    wc_rad_s, delay_s, neuromuscular_s : float

    Returns
    -------
    CrossoverTuning
    """
    wc = positive("wc_rad_s", wc_rad_s)
    if isinstance(plant_response, (control.TransferFunction, control.StateSpace)):
        g = complex(control.evalfr(plant_response, 1j * wc))
    elif callable(plant_response):
        g = complex(plant_response(wc))
    else:
        g = complex(plant_response)
    if g == 0 or not np.isfinite(g):
        raise DesignError(f"plant_response at w_c must be finite and non-zero, got {g!r}")
    phi = math.atan2(g.imag, g.real)
    # Map the plant phase into (-pi, 0]... (-2pi, 0]: a plant of the loop lags.
    while phi > 0:
        phi -= 2 * math.pi
    lead = lag = 0.0
    if phi < -math.pi / 2:
        d = -math.pi / 2 - phi
        # A lead of more than ~75 deg is beyond a pilot; cap it.
        lead = math.tan(min(d, math.radians(75.0))) / wc
    elif phi > -math.pi / 2:
        lag = math.tan(min(phi + math.pi / 2, math.radians(75.0))) / wc
    s = 1j * wc
    eq = (lead * s + 1) / ((lag * s + 1) * (neuromuscular_s * s + 1))
    k = 1.0 / abs(eq * g)
    # Phase summed term by term (atan2 of the product would fold below -180 deg).
    ang = math.degrees(phi) + math.degrees(math.atan(lead * wc) - math.atan(lag * wc)
                                           - math.atan(neuromuscular_s * wc)) - math.degrees(wc * delay_s)
    pm = 180.0 + ang
    return CrossoverTuning(k, lead, lag, wc, g, pm)
