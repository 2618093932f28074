"""Error metrics of delay compensation (Sec. 5.1): the error index of Eq. (5.1),
the gain error index and effective prediction from smooth fits, least-squares
time alignment, spikes (Sec. 4.1), frequency-domain gain and phase errors, and
spectral summaries."""

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize_scalar

from .errors import DataError, DesignError

__all__ = [
    "error_index",
    "rmse",
    "SmoothFit",
    "fit_smooth",
    "FitShift",
    "fit_shift",
    "effective_prediction_fit",
    "effective_prediction_align",
    "Alignment",
    "time_alignment",
    "index_spline",
    "SpikeStats",
    "spikes",
    "spike_ratio",
    "FrequencyError",
    "frequency_error",
    "psd",
    "band_power",
    "peak_frequency",
]


# ---------------------------------------------------------------------------
# Eq. (5.1)
# ---------------------------------------------------------------------------
def _pair(a, b, names=("y_c", "y")):
    a = np.asarray(a, dtype=float).reshape(-1)
    b = np.asarray(b, dtype=float).reshape(-1)
    if a.shape != b.shape:
        raise DataError(f"{names[0]} and {names[1]} must have the same length, got {a.size} and {b.size}")
    return a, b


def error_index(y_c, y):
    """The error index of Eq. (5.1), ``E = sum_i (y_c(i) - y(i))^2``.

    A plain sum over the samples given (the caller picks the evaluation
    window, which is why E grows with the run's length: compare runs of equal
    length, or use the RMS ``sqrt(E / N)`` = :func:`rmse`, or normalize by the
    uncompensated E). Samples where either signal is non-finite are skipped.

    Parameters
    ----------
    y_c : array_like
        The compensated signal: the prediction delayed by t_d.
    y : array_like
        The undelayed signal.

    Returns
    -------
    float
    """
    a, b = _pair(y_c, y)
    d = a - b
    d = d[np.isfinite(d)]
    return float(np.dot(d, d))


def rmse(y_c, y):
    """Root mean square of ``y_c - y`` over the finite samples (= sqrt(E/N), Eq. (5.1))."""
    a, b = _pair(y_c, y)
    d = a - b
    d = d[np.isfinite(d)]
    if d.size == 0:
        return math.nan
    return float(np.sqrt(np.dot(d, d) / d.size))


# ---------------------------------------------------------------------------
# Smooth fits: 4th-order polynomial plus 13 sinusoids (Sec. 5.1)
# ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SmoothFit:
    """The analytic fitting function of Sec. 5.1:
    ``f(t) = sum_j p_j tau^j + sum_k [a_k sin(w_k t') + b_k cos(w_k t')]``
    with ``t' = t - t_mid_s`` and ``tau = t' / t_half_s``.

    Attributes
    ----------
    w_rad_s : ndarray
        The sinusoids' frequencies.
    coef : ndarray
        ``[p_0..p_order, a_1, b_1, ..., a_m, b_m]``.
    poly_order : int
    t_mid_s, t_half_s : float
        Centre and half-span of the fitted interval.
    residual_rms : float
        RMS of the fitted signal minus the fit over the fitted samples.
    r2 : float
        Fraction of the signal's variance explained.
    """

    w_rad_s: np.ndarray
    coef: np.ndarray
    poly_order: int
    t_mid_s: float
    t_half_s: float
    residual_rms: float
    r2: float

    @property
    def n_coef(self):
        return self.poly_order + 1 + 2 * self.w_rad_s.size

    def basis(self, t_s):
        """The design matrix ``(len(t), n_coef)`` at times ``t_s``."""
        return _basis(np.asarray(t_s, dtype=float), self.w_rad_s, self.poly_order, self.t_mid_s, self.t_half_s)

    def __call__(self, t_s, coef=None):
        """Evaluate the fit (or the same basis with other coefficients ``coef``)."""
        return self.basis(t_s) @ (self.coef if coef is None else coef)

    def shifted_coef(self, shift_s, coef=None):
        """Coefficients of ``f(t - shift_s)`` in the same basis (exact: the
        polynomial by the binomial theorem, each sinusoid by a rotation).

        Parameters
        ----------
        shift_s : float or array_like
            One shift or ``S`` shifts.
        coef : array_like, optional
            Coefficients to shift (default :attr:`coef`).

        Returns
        -------
        ndarray
            ``(n_coef,)`` or ``(S, n_coef)``.
        """
        c = self.coef if coef is None else np.asarray(coef, dtype=float)
        s = np.atleast_1d(np.asarray(shift_s, dtype=float))
        q = self.poly_order + 1
        out = np.empty((s.size, c.size))
        sigma = -s / self.t_half_s
        # p(tau - sigma') with sigma' = s / t_half: new_i = sum_{j>=i} p_j C(j,i) (-s/h)^(j-i),
        # i.e. new = V(sigma) K with K[k, i] = c[i + k] C(i + k, i) (zero past the order)
        pw = sigma[:, None] ** np.arange(q)[None, :]
        out[:, :q] = pw @ _binomial_shift(c[:q])
        a = c[q::2]
        b = c[q + 1::2]
        ws = s[:, None] * self.w_rad_s[None, :]
        cw, sw = np.cos(ws), np.sin(ws)
        # a sin(w(t-s)) + b cos(w(t-s)) = (a cos ws + b sin ws) sin wt + (b cos ws - a sin ws) cos wt
        out[:, q::2] = a * cw + b * sw
        out[:, q + 1::2] = b * cw - a * sw
        return out[0] if np.ndim(shift_s) == 0 else out


def _binomial_shift(p):
    """``K[k, i] = p[i + k] C(i + k, i)`` (0 where ``i + k`` is past the order): the
    polynomial part of :meth:`SmoothFit.shifted_coef` as one matrix product."""
    idx, table = _binomial_table(p.size)
    return np.concatenate((p, np.zeros(p.size)))[idx] * table


@functools.lru_cache(maxsize=16)
def _binomial_table(q):
    # index i + k into p padded with zeros, and C(i + k, i) (0 past the order)
    k, i = np.indices((q, q))
    table = np.array([[math.comb(a + b, a) if a + b < q else 0 for a in range(q)] for b in range(q)], dtype=float)
    idx = k + i
    idx.setflags(write=False)
    table.setflags(write=False)
    return idx, table


def _basis(t, w, order, t_mid, t_half):
    tp = t - t_mid
    tau = tp / t_half
    q = order + 1
    B = np.empty((t.size, q + 2 * w.size))
    B[:, 0] = 1.0
    for j in range(1, q):
        B[:, j] = B[:, j - 1] * tau
    wt = tp[:, None] * w[None, :]
    B[:, q::2] = np.sin(wt)
    B[:, q + 1::2] = np.cos(wt)
    return B


def fit_smooth(t_s, x, n_sines=13, poly_order=4, refine=True, f_max_hz=None):
    """Fit ``x(t)`` with a polynomial plus sinusoids of free frequency,
    amplitude and phase: the smooth fitting function of Sec. 5.1 (a 4th-order
    polynomial and 13 sinusoids by default).

    The frequencies are found greedily (the highest peak of the zero-padded,
    Hann-windowed spectrum of the current residual, interpolated between bins,
    then a linear least-squares refit of all terms), then, when ``refine`` is
    true, refined to the least-squares optimum with each frequency kept within
    3/16 cycle per fitted span of its greedy value
    (:data:`delaycomp.smoothfit.BOX_HALF_WIDTH_CYCLES`; and in its own cell between
    its neighbours) by variable projection: damped Newton steps on the
    frequencies, the amplitudes the linear least-squares solution at every
    step (:mod:`delaycomp.smoothfit`, which states the method, its sources and
    its stopping rule; the result is the same bit for bit in every process and
    thread). Frequencies are searched at or above 0.75 cycles per fitted span,
    where a sinusoid is no longer distinguishable from the polynomial.

    Parameters
    ----------
    t_s, x : array_like
        Uniformly sampled times (s) and signal; non-finite samples are skipped.
    n_sines : int, optional
    poly_order : int, optional
    refine : bool, optional
    f_max_hz : float, optional
        Highest frequency considered (default 0.4 of the sampling rate).

    Returns
    -------
    SmoothFit
    """
    t = np.asarray(t_s, dtype=float).reshape(-1)
    x = np.asarray(x, dtype=float).reshape(-1)
    if t.shape != x.shape:
        raise DataError(f"t_s and x must have the same length, got {t.size} and {x.size}")
    if int(n_sines) != n_sines or n_sines < 0:
        raise DesignError(f"n_sines must be a whole number >= 0, got {n_sines!r}")
    if int(poly_order) != poly_order or poly_order < 0:
        raise DesignError(f"poly_order must be a whole number >= 0, got {poly_order!r}")
    ok = np.isfinite(x) & np.isfinite(t)
    t, x = t[ok], x[ok]
    n_coef = poly_order + 1 + 2 * n_sines
    if t.size < 2 * n_coef:
        raise DataError(f"fit_smooth needs at least {2 * n_coef} finite samples, got {t.size}")
    from . import smoothfit

    fit = smoothfit.fit(t, x, n_sines=int(n_sines), poly_order=int(poly_order), refine=refine, f_max_hz=f_max_hz)
    w, c, r, t_mid, t_half = fit["w_rad_s"], fit["coef"], fit["residual"], fit["t_mid_s"], fit["t_half_s"]
    var = float(np.var(x))
    res_ss = float(r @ r)
    return SmoothFit(
        w_rad_s=np.array(w, dtype=float),
        coef=np.array(c, dtype=float),
        poly_order=int(poly_order),
        t_mid_s=float(t_mid),
        t_half_s=float(t_half),
        residual_rms=math.sqrt(res_ss / x.size),
        r2=(1.0 - res_ss / (var * x.size)) if var > 0 else 1.0,
    )


@dataclass(frozen=True)
class FitShift:
    """Result of :func:`fit_shift`.

    Attributes
    ----------
    shift_s : float
        The lag s of the compensated signal's fit behind the reference fit:
        ``fit_c(t) ~ fit_y(t - s)``.
    gain_error_index : float
        Eq. (5.1) between the compensated signal and its own smooth fit
        (the report's gain error index, Sec. 5.1).
    n : int
        Samples in the window.
    coef : ndarray
        The compensated signal's fit coefficients (basis of the reference fit).
    """

    shift_s: float
    gain_error_index: float
    n: int
    coef: np.ndarray


class _WindowBasis:
    """Precomputed basis of a SmoothFit over one evaluation window: the Gram matrix
    ``G = B^T B`` (for the shift costs) and its Cholesky factor, for the linear refit.

    The refit solves the normal equations and corrects once with the residual
    (corrected semi-normal equations, Bjorck, *Numerical Methods for Least Squares
    Problems*, Sec. 2.5.4), which is as accurate as a QR solve for the well-conditioned
    bases of a smooth fit (condition numbers below about 10^3) and lets a sweep derive
    every window's G from one full-run basis (:class:`_RunBasis`) instead of a QR per
    delay. Rank-deficient bases fall back to ``numpy.linalg.lstsq``.
    """

    def __init__(self, fit, t_window, B=None, G=None):
        from scipy.linalg import LinAlgError, cho_factor

        self.fit = fit
        self.B = fit.basis(t_window) if B is None else B
        self.G = self.B.T @ self.B if G is None else G
        self._cho = None
        self._grids = {}
        d = np.diag(self.G)
        if d.size and np.all(d > 0):
            try:
                cho = cho_factor(self.G, check_finite=False)
                r = np.abs(np.diag(cho[0]))
                if r.min() > 1e-6 * r.max():
                    self._cho = cho
            except LinAlgError:
                pass

    def lstsq(self, y):
        """``(coef, E)``: the least-squares coefficients of ``y`` in the basis and the
        residual sum of squares ``|y - B coef|^2``."""
        if self._cho is None:
            coef = np.linalg.lstsq(self.B, y, rcond=None)[0]
        else:
            from scipy.linalg import cho_solve

            coef = cho_solve(self._cho, self.B.T @ y, check_finite=False)
            r = y - self.B @ coef
            coef = coef + cho_solve(self._cho, self.B.T @ r, check_finite=False)
        r = y - self.B @ coef
        return coef, float(r @ r)


    def shift_grids(self, fit, s_min_s, s_max_s, step_s):
        """The :class:`_ShiftGrids` of ``fit`` for this search range (kept)."""
        key = (id(fit), float(s_min_s), float(s_max_s), float(step_s))
        if key not in self._grids:
            self._grids[key] = _ShiftGrids(fit, s_min_s, s_max_s, step_s)
        return self._grids[key]


class _ShiftGrids:
    """The shift grids of :func:`fit_shift` (coarse at 10 steps; fine at one step within a
    coarse step of a coarse point) with the reference fit's shifted coefficients on them,
    computed once per fit and search range."""

    def __init__(self, fit, s_min_s, s_max_s, step_s):
        self.fit = fit
        self.step_s = step_s
        self.coarse = np.arange(s_min_s, s_max_s + 5 * step_s, 10 * step_s)
        self.coarse_coef = fit.shifted_coef(self.coarse)
        self._fine = {}

    def fine(self, kc):
        """``(grid, shifted coefficients)`` of the fine grid around coarse point ``kc``."""
        if kc not in self._fine:
            c, h = self.coarse[kc], self.step_s
            grid = np.arange(c - 10 * h, c + 10.5 * h, h)
            self._fine[kc] = (grid, self.fit.shifted_coef(grid))
        return self._fine[kc]


class _RunBasis:
    """A SmoothFit's basis over a whole run, from which the window bases of every delay
    (the samples from a warm-up index on) are views, their Gram matrices the full one
    minus the rows before the window."""

    def __init__(self, fit, t_s):
        self.fit = fit
        self.B = fit.basis(t_s)
        self.G = self.B.T @ self.B

    def window(self, start):
        """The :class:`_WindowBasis` of samples ``start:``."""
        head = self.B[:start]
        return _WindowBasis(self.fit, None, B=self.B[start:], G=self.G - head.T @ head)


def fit_shift(fit_y, t_s, y_c, s_min_s, s_max_s, step_s, _wb=None):
    """The report's phase-error method (Sec. 5.1): fit ``y_c`` with the same
    smooth basis as the undelayed signal's fit ``fit_y`` (same frequencies,
    amplitudes, phases and polynomial refitted by linear least squares), then
    find the shift ``s`` that best aligns the two analytic curves,
    ``min_s sum_i (fit_c(t_i) - fit_y(t_i - s))^2``, searched on a grid of
    ``10 step_s`` within ``[s_min_s, s_max_s]``, then on a grid of ``step_s``
    around the best point, and refined by a parabola through the three best
    grid points. The gain error index is Eq. (5.1) between
    ``y_c`` and ``fit_c``.

    The shift cost is evaluated exactly in coefficient space,
    ``(c_c - c(s))^T G (c_c - c(s))`` with the window's Gram matrix G and
    :meth:`SmoothFit.shifted_coef`, so the fine grid costs no resampling.
    """
    t = np.asarray(t_s, dtype=float)
    yc = np.asarray(y_c, dtype=float)
    if not np.all(np.isfinite(yc)):
        ok = np.isfinite(yc)
        t, yc = t[ok], yc[ok]
        _wb = None
    wb = _wb if _wb is not None else _WindowBasis(fit_y, t)
    coef, gei = wb.lstsq(yc)

    def costs(shifted):
        D = coef[None, :] - shifted
        return np.sum((D @ wb.G) * D, axis=1)

    # coarse grid at 10 steps, then the fine grid within one coarse step of its minimum;
    # the grids and their shifted coefficients depend on the fit and the delay only, so a
    # window basis shared by a delay's predictors keeps them (_ShiftGrids)
    grids = wb.shift_grids(fit_y, s_min_s, s_max_s, step_s) if _wb is not None else _ShiftGrids(fit_y, s_min_s, s_max_s, step_s)
    kc = int(np.argmin(costs(grids.coarse_coef)))
    grid, fine_coef = grids.fine(kc)
    cost = costs(fine_coef)
    k = int(np.argmin(cost))
    s = float(grid[k])
    if 0 < k < grid.size - 1:
        a, b, c = cost[k - 1:k + 2]
        den = a - 2 * b + c
        if den > 0:
            s += float(np.clip(0.5 * (a - c) / den, -0.5, 0.5)) * step_s
    return FitShift(shift_s=s, gain_error_index=gei, n=int(yc.size), coef=coef)


def effective_prediction_fit(t_s, y_c, fit_y, delay_s, frame_s, search_frames=5, step_frames=0.1, _wb=None):
    """Effective prediction (s) by the report's method (Sec. 5.1): ``t_d - s``
    where ``s`` is the lag of the smooth fit of ``y_c`` behind ``fit_y``
    (:func:`fit_shift`). Searched for predictions in
    ``[-t_d - search, 2 t_d + search]``.

    Returns
    -------
    (float, FitShift)
        The effective prediction in seconds and the fit result (which holds
        the gain error index).
    """
    d = float(delay_s)
    m = search_frames * frame_s
    fs = fit_shift(fit_y, t_s, y_c, -d - m, 2 * d + m, step_frames * frame_s, _wb=_wb)
    return d - fs.shift_s, fs


@dataclass(frozen=True)
class Alignment:
    """Result of :func:`time_alignment`.

    Attributes
    ----------
    shift_frames : float
        The lag s (frames) of ``y_c`` behind ``y``: ``y_c(k) ~ y(k - s)``.
    residual_index : float
        Eq. (5.1) between ``y_c`` and the aligned ``y(k - s)``: the error left
        once the phase error is removed (the gain distortion alone).
    n : int
        Samples compared.
    """

    shift_frames: float
    residual_index: float
    n: int


def time_alignment(y_c, y, delay_frames, start, stop=None, search_frames=5, spline=None):
    """Least-squares time alignment at sub-frame resolution:
    ``s = argmin sum_i (y_c(i) - y(i - s))^2`` over samples ``start <= i < stop``.
    ``s`` is searched at whole frames in ``[-n - search, 2n + search]``
    (n = ``delay_frames``), then refined between the neighbours of the best
    frame with a cubic spline of ``y``: on each frame interval the cost is a
    degree-6 polynomial in the fractional shift, minimized exactly (roots of
    its derivative).

    Parameters
    ----------
    y_c, y : array_like
        Compensated and undelayed signals over the whole run (same length).
    delay_frames : float
    start, stop : int
        The evaluation window (indices); it is trimmed at the end so that
        every candidate shift stays inside the record.
    spline : scipy.interpolate.CubicSpline, optional
        A precomputed spline of ``y`` over the sample index.
    search_frames : float, optional
        How far beyond ``[-delay_frames, 2 delay_frames]`` the shift is searched, in frames.

    Returns
    -------
    Alignment
    """
    yc, yy = _pair(y_c, y)
    n = yc.size
    stop = n if stop is None else int(stop)
    lo_m = int(math.floor(-delay_frames - search_frames))
    hi_m = int(math.ceil(2 * delay_frames + search_frames))
    i0 = max(int(start), hi_m + 1, 0)
    i1 = min(stop, n + lo_m - 1) if lo_m < 0 else stop
    if i1 - i0 < 10:
        raise DataError(f"evaluation window too short for alignment ({i1 - i0} samples)")
    target = yc[i0:i1]
    fin = np.isfinite(target)
    allfin = bool(fin.all()) and bool(np.all(np.isfinite(yy)))
    ms = np.arange(lo_m, hi_m + 1)
    costs = _shift_costs(target, yy, i0, i1, ms, allfin)
    k = int(np.argmin(costs))
    if spline is None:
        spline = index_spline(yy)
    m0 = int(ms[k])
    best = (float(m0), float(costs[k]))
    if allfin:
        # exact minimum of the spline cost on the two frames around m0: on each
        # one the cost is a degree-6 polynomial in the fractional shift
        for m, (u, c) in zip((m0 - 1, m0), _spline_cost_mins(spline.c, target, i0, i1, (m0 - 1, m0))):
            if c < best[1]:
                best = (m + 1.0 - u, c)
    else:
        idx = np.arange(i0, i1, dtype=float)

        def cost(s_frames):
            d = target - spline(idx - s_frames)
            d = d[np.isfinite(d)]
            return float(d @ d)

        res = minimize_scalar(cost, bounds=(m0 - 1.0, m0 + 1.0), method="bounded", options={"xatol": 1e-4})
        if res.fun < best[1]:
            best = (float(res.x), float(res.fun))
    return Alignment(best[0], best[1], int(i1 - i0))


def _shift_costs(target, yy, i0, i1, ms, allfin):
    """``sum_i (target_i - yy[i - m])^2`` over ``i0 <= i < i1`` for every whole shift m
    of ``ms`` (ascending, consecutive).

    With finite data, all shifts at once: ``|t|^2 - 2 t.y_m + |y_m|^2``, the cross terms
    by one ``np.correlate`` and the window energies by a running sum. That form loses
    digits to cancellation where the cost is small against ``|t|^2``, so it only
    locates the minimum; the best shift and its neighbours are then recomputed as sums
    of squared differences, the same numbers as a shift-at-a-time loop gives.
    """
    costs = np.empty(ms.size)
    if not allfin:
        for j, m in enumerate(ms):
            d = target - yy[i0 - m:i1 - m]
            d = d[np.isfinite(d)]
            costs[j] = d @ d
        return costs
    L = i1 - i0
    lo, hi = int(ms[0]), int(ms[-1])
    # correlate(seg, t, 'valid')[j] = sum_i seg[j + i] t_i, with seg[j + i] = yy[i0 - (hi - j) + i]
    cross = np.correlate(yy[i0 - hi:i1 - lo], target, "valid")[::-1]
    sq = np.concatenate(([0.0], np.cumsum(yy * yy)))
    start = i0 - ms
    costs[:] = float(target @ target) - 2.0 * cross + (sq[start + L] - sq[start])
    k = int(np.argmin(costs))
    exact = np.full(ms.size, np.inf)
    for j in range(max(k - 1, 0), min(k + 2, ms.size)):
        d = target - yy[i0 - ms[j]:i1 - ms[j]]
        exact[j] = d @ d
    return exact


def _spline_cost_min(c, target, i0, i1, m):
    """min over u in [0, 1] of sum_i (target_i - Y(i - m - 1 + u))^2 with Y the
    cubic spline of coefficients ``c`` (scipy's PPoly layout, highest power
    first); i.e. the shift s = m + 1 - u. Returns ``(u, cost)``."""
    return _spline_cost_mins(c, target, i0, i1, (m,))[0]


def _spline_cost_mins(c, target, i0, i1, ms):
    """:func:`_spline_cost_min` for each shift of ``ms``.

    The cost on an interval is ``sum_p sum_q G_pq u^(p+q)`` (degree 6); its minimum on
    [0, 1] is at an end or a real root of the derivative. The roots of every interval
    come from one batched eigenvalue call on the companion matrices that
    ``numpy.polynomial.polynomial.polyroots`` builds, and the small polynomial
    arithmetic runs on Python floats (the same IEEE operations in the same order as
    ``polyder``/``polyval``; numpy's per-call overhead was most of this function's time).
    """
    L = i1 - i0
    polys = []
    for m in ms:
        j0 = i0 - m - 1
        # the intervals j = i - m - 1 are consecutive: slices, not a gather
        a3, a2, a1, a0 = c[0, j0:j0 + L], c[1, j0:j0 + L], c[2, j0:j0 + L], c[3, j0:j0 + L]
        B = np.vstack([target - a0, -a1, -a2, -a3])  # residual = sum_p B_p u^p
        G = (B @ B.T).tolist()
        poly = [0.0] * 7
        for p_ in range(4):
            for q in range(4):
                poly[p_ + q] += G[p_][q]
        polys.append(poly)
    ders = [[j * poly[j] for j in range(1, 7)] for poly in polys]
    roots = [None] * len(polys)
    batch = [i for i, d in enumerate(ders) if d[-1] != 0.0]
    if batch:
        comp = np.zeros((len(batch), 5, 5))
        for b, i in enumerate(batch):
            d = ders[i]
            # polycompanion: ones on the subdiagonal, -d[:-1] / d[-1] in the last column
            comp[b, 1:, :-1] = np.eye(4)
            comp[b, :, -1] -= np.array(d[:-1]) / d[-1]
        for i, r in zip(batch, np.linalg.eigvals(comp)):
            r.sort()
            roots[i] = r
    out = []
    for poly, der, rts in zip(polys, ders, roots):
        if rts is None:
            rts = np.polynomial.polynomial.polyroots(der)
        cand = [0.0, 1.0]
        for r in rts.tolist():
            r = complex(r)
            if abs(r.imag) < 1e-9 and 0.0 < r.real < 1.0:
                cand.append(float(r.real))
        best = None
        for u in cand:
            # Horner, as polyval: v = poly[-1] + u*0, then v = poly[-i] + v*u
            v = poly[6] + u * 0.0
            for i in range(5, -1, -1):
                v = poly[i] + v * u
            if best is None or v < best[1]:
                best = (u, v)
        out.append((best[0], float(max(best[1], 0.0))))
    return out


def index_spline(y):
    """Cubic spline of ``y`` over the sample index (non-finite samples
    interpolated linearly first), for :func:`time_alignment`."""
    yf = np.asarray(y, dtype=float).copy()
    bad = ~np.isfinite(yf)
    if bad.any():
        idx = np.arange(yf.size)
        yf[bad] = np.interp(idx[bad], idx[~bad], yf[~bad])
    return CubicSpline(np.arange(yf.size, dtype=float), yf)


def effective_prediction_align(y_c, y, delay_frames, frame_s, start, stop=None, search_frames=5, spline=None):
    """Effective prediction (s) by least-squares time alignment: ``t_d - s`` with
    ``s`` from :func:`time_alignment`."""
    a = time_alignment(y_c, y, delay_frames, start, stop, search_frames, spline)
    return (delay_frames - a.shift_frames) * frame_s


# ---------------------------------------------------------------------------
# Spikes, Sec. 4.1
# ---------------------------------------------------------------------------
@dataclass(frozen=True)
class SpikeStats:
    """Spikes of a prediction by the criterion of Eq. (4.1).

    Attributes
    ----------
    mu : float
        Threshold.
    count : int
        Frames with ``r_d >= mu``.
    events : int
        Runs of consecutive such frames (distinct spikes).
    max_ratio : float
        Largest ``r_d`` in the window.
    mean_excess : float
        Mean of ``r_d - mu`` over the spike frames (0 without spikes).
    """

    mu: float
    count: int
    events: int
    max_ratio: float
    mean_excess: float


def _spike_reference(yy, reference):
    """``md(k)`` of Eq. (4.1) for the undelayed signal ``yy``: the same for every
    prediction of it (a sweep computes it once per run)."""
    dy = np.abs(np.diff(yy, prepend=yy[:1]))
    dy = np.where(np.isfinite(dy), dy, 0.0)
    if reference == "running":
        return np.maximum.accumulate(dy)
    if reference == "global":
        return np.full(dy.shape, dy.max())
    raise DesignError(f"reference must be 'running' or 'global', got {reference!r}")


def spike_ratio(y_p, y, reference="running", _md=None):
    """``r_d(k) = |y_p(k) - y_p(k-1)| / md(k)``, Eq. (4.1), with
    ``md(k) = max_{i<=k} |y(i) - y(i-1)|`` (``reference='running'``, as in
    Eq. (4.1)) or the maximum over the whole record (``'global'``).
    ``r_d(0) = 0``; frames where md is 0 get 0 (no motion yet)."""
    yp, yy = _pair(y_p, y, ("y_p", "y"))
    dp = np.abs(np.diff(yp, prepend=yp[:1]))
    md = _spike_reference(yy, reference) if _md is None else _md
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(md > 0, dp / md, 0.0)
    return np.where(np.isfinite(r), r, 0.0)


def spikes(y_p, y, mu=2.5, start=0, stop=None, reference="running", _md=None):
    """Count and size the spikes of a prediction ``y_p`` of ``y`` (Sec. 4.1):
    frames ``start <= k < stop`` where ``r_d = |dy_p| / md >= mu``, Eq. (4.1).

    Returns
    -------
    SpikeStats
    """
    mu = float(mu)
    if not mu > 0:
        raise DesignError(f"mu must be > 0, got {mu!r}")
    r = spike_ratio(y_p, y, reference, _md=_md)[int(start):stop]
    hit = r >= mu
    count = int(hit.sum())
    events = int(np.count_nonzero(np.diff(np.concatenate(([0], hit.astype(np.int8)))) == 1))
    return SpikeStats(
        mu=mu,
        count=count,
        events=events,
        max_ratio=float(r.max()) if r.size else 0.0,
        mean_excess=float((r[hit] - mu).mean()) if count else 0.0,
    )


# ---------------------------------------------------------------------------
# Spectra
# ---------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class FrequencyError:
    """Gain and phase error of compensation against frequency, from the
    cross-spectrum of ``y`` (input) and ``y_c`` (output):
    ``H(f) = P_{y y_c}(f) / P_{y y}(f)``.

    Attributes
    ----------
    f_hz : ndarray
    gain : ndarray
        ``|H|`` (1 = no gain error).
    phase_deg : ndarray
        ``angle(H)`` in degrees (0 = no phase error, negative = lag left over).
    coherence : ndarray
        Magnitude-squared coherence of y and y_c; values near 1 mark the
        frequencies where gain and phase are trustworthy.
    """

    f_hz: np.ndarray
    gain: np.ndarray
    phase_deg: np.ndarray
    coherence: np.ndarray

    @property
    def gain_db(self):
        """``20 log10 |H|``."""
        with np.errstate(divide="ignore"):
            return 20 * np.log10(self.gain)

    def to_pandas(self):
        import pandas as pd

        return pd.DataFrame(
            {"f_hz": self.f_hz, "gain": self.gain, "gain_db": self.gain_db, "phase_deg": self.phase_deg,
             "coherence": self.coherence}
        )


def _clean(x):
    x = np.asarray(x, dtype=float).reshape(-1)
    if not np.all(np.isfinite(x)):
        idx = np.arange(x.size)
        ok = np.isfinite(x)
        if not ok.any():
            raise DataError("signal has no finite samples")
        x = np.interp(idx, idx[ok], x[ok])
    return x


def _welch(signals, frame_s, nperseg):
    """Welch spectra of several equal-length signals at once: Hann window, 50 %
    overlap, linear detrend per segment, one-sided density scaling -- the
    conventions of ``scipy.signal.welch``/``csd`` with those options (the
    tests check equality), vectorized over segments.

    Returns ``f_hz`` and the list of segment spectra ``X_i`` (segments x bins),
    scaled so that ``mean(conj(X_i) X_j)`` is the cross-spectral density."""
    n = signals[0].size
    nper = int(min(nperseg, n))
    step = nper - nper // 2
    nseg = 1 + (n - nper) // step
    idx = np.arange(nper)[None, :] + step * np.arange(nseg)[:, None]
    win = _hann(nper)
    # least-squares line per segment, in closed form (x centred)
    x = np.arange(nper) - (nper - 1) / 2.0
    sxx = float(x @ x)
    fs = 1.0 / frame_s
    scale = np.sqrt(1.0 / (fs * float(win @ win)))
    out = []
    for s in signals:
        seg = s[idx]
        seg = seg - seg.mean(axis=1, keepdims=True) - np.outer((seg @ x) / sxx, x)
        out.append(np.fft.rfft(seg * win, axis=1) * scale)
    f = np.fft.rfftfreq(nper, frame_s)
    return f, out


@functools.lru_cache(maxsize=8)
def _hann(nper):
    # scipy.signal imported here, not with the module: it costs the CLI's start-up
    from scipy import signal

    w = signal.get_window("hann", nper)
    w.setflags(write=False)
    return w


def _density(X, Y, nper):
    p = np.mean(np.conj(X) * Y, axis=0)
    # one-sided: double all bins but DC (and Nyquist for even nper)
    if nper % 2:
        p[1:] *= 2
    else:
        p[1:-1] *= 2
    return p


def frequency_error(y_c, y, frame_s, nperseg=512):
    """Gain and phase error against frequency (Welch cross-spectra with a
    Hann window, 50 % overlap, linear detrend), with coherence:
    ``H = P_{y y_c} / P_{y y}``, ``C = |P_{y y_c}|^2 / (P_{y y} P_{y_c y_c})``
    (equal to ``scipy.signal.csd``/``coherence`` with the same options).

    Parameters
    ----------
    y_c, y : array_like
        Compensated and undelayed signals over the evaluation window.
    frame_s : float
    nperseg : int, optional
        Segment length (default 512, clipped to the signal length).

    Returns
    -------
    FrequencyError
    """
    yc, yy = _pair(y_c, y)
    return _WelchReference(yy, frame_s, nperseg).frequency_error(yc)


class _WelchReference:
    """The undelayed signal's Welch segment spectra and density over one window, for
    :func:`frequency_error` of many compensated signals against the same ``y`` (a sweep
    computes them once per run and delay instead of once per predictor)."""

    def __init__(self, y, frame_s, nperseg=512):
        yy = _clean(np.asarray(y, dtype=float).reshape(-1))
        self.n = yy.size
        self.frame_s = frame_s
        self.nper = int(min(nperseg, yy.size))
        self.f, (self.Y,) = _welch([yy], frame_s, self.nper)
        self.pyy = _density(self.Y, self.Y, self.nper).real
        self._seg = None

    def frequency_error(self, y_c):
        yc = _clean(np.asarray(y_c, dtype=float).reshape(-1))
        if yc.size != self.n:
            raise DataError(f"y_c and y must have the same length, got {yc.size} and {self.n}")
        if self._seg is None:
            self._seg = _WelchSegments(self.n, self.frame_s, self.nper)
        C = self._seg.spectra(yc)
        return _frequency_error_from(self.f, self.Y, self.pyy, C, self.nper)


class _WelchSegments:
    """The signal-independent parts of :func:`_welch` for one length (segment indices,
    window, detrend abscissa, scale), kept so that the spectra of many signals of that
    length cost only their own arithmetic; :meth:`spectra` is :func:`_welch`'s loop body,
    the same operations in the same order."""

    def __init__(self, n, frame_s, nperseg):
        nper = int(min(nperseg, n))
        step = nper - nper // 2
        nseg = 1 + (n - nper) // step
        self.idx = np.arange(nper)[None, :] + step * np.arange(nseg)[:, None]
        self.win = _hann(nper)
        self.x = np.arange(nper) - (nper - 1) / 2.0
        self.sxx = float(self.x @ self.x)
        self.scale = np.sqrt(1.0 / ((1.0 / frame_s) * float(self.win @ self.win)))

    def spectra(self, s):
        """The segment spectra of ``s`` (segments x bins), as :func:`_welch` gives them."""
        x = self.x
        seg = s[self.idx]
        seg = seg - seg.mean(axis=1, keepdims=True) - np.outer((seg @ x) / self.sxx, x)
        return np.fft.rfft(seg * self.win, axis=1) * self.scale


def _frequency_error_of(f, Y, pyy, yc, frame_s, nper):
    _, (C,) = _welch([yc], frame_s, nper)
    return _frequency_error_from(f, Y, pyy, C, nper)


def _frequency_error_from(f, Y, pyy, C, nper):
    pcc = _density(C, C, nper).real
    pyc = _density(Y, C, nper)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = pyc / pyy
        coh = np.abs(pyc) ** 2 / (pyy * pcc)
    return FrequencyError(
        f_hz=f, gain=np.abs(h), phase_deg=np.degrees(np.angle(h)), coherence=np.nan_to_num(coh, nan=0.0)
    )


def psd(x, frame_s, nperseg=512):
    """One-sided Welch power spectral density (Hann, 50 % overlap, linear
    detrend; as ``scipy.signal.welch`` with those options). Returns
    ``(f_hz, P)`` with P in units^2/Hz."""
    x = _clean(x)
    nper = int(min(nperseg, x.size))
    f, (X,) = _welch([x], frame_s, nper)
    return f, _density(X, X, nper).real


def band_power(f_hz, p, band_hz):
    """Integral of a PSD over ``band_hz = (f_lo, f_hi)`` by the trapezoidal rule
    (the band's edges interpolated), in units^2."""
    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(p, dtype=float)
    lo, hi = (float(b) for b in band_hz)
    if not lo < hi:
        raise DesignError(f"band_hz must be (low, high) with low < high, got {band_hz!r}")
    lo, hi = max(lo, f[0]), min(hi, f[-1])
    if not lo < hi:
        return 0.0
    inside = (f > lo) & (f < hi)
    ff = np.concatenate(([lo], f[inside], [hi]))
    pp = np.concatenate(([np.interp(lo, f, p)], p[inside], [np.interp(hi, f, p)]))
    return float(np.trapezoid(pp, ff)) if hasattr(np, "trapezoid") else float(np.trapz(pp, ff))


def peak_frequency(f_hz, p, band_hz=None, skip_dc=True):
    """Frequency (Hz) of the highest PSD value (within ``band_hz`` if given;
    the DC bin skipped by default)."""
    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(p, dtype=float)
    ok = np.ones(f.size, bool)
    if skip_dc:
        ok &= f > 0
    if band_hz is not None:
        ok &= (f >= band_hz[0]) & (f <= band_hz[1])
    if not ok.any():
        raise DataError("no PSD bins in the band")
    idx = np.flatnonzero(ok)
    return float(f[idx[np.argmax(p[idx])]])
