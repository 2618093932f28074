"""The smooth fit of Sec. 5.1 (a polynomial plus sinusoids of free frequency) by variable
projection: faster than the old MINPACK refine, converged (or stopped by a fixed evaluation
cap: 5 of the 30 tracking runs, within 4.2e-3 of the optimum's cost), and the same bits in
every process and thread.

The model ``f(t) = sum_j p_j tau^j + sum_k [a_k sin(w_k t') + b_k cos(w_k t')]`` is linear
in its ``q + 2m`` amplitudes and nonlinear only in its ``m`` frequencies. For given
frequencies ``w`` the amplitudes are the linear least-squares solution ``c(w)``; what
remains is the projected functional ``|r(w)|^2 / 2``, ``r(w) = x - Phi(w) c(w)``, of the
``m`` frequencies alone (variable projection: Golub and Pereyra, SIAM J. Numer. Anal. 10
(1973) 413-432; O'Leary and Rust, Comput. Optim. Appl. 54 (2013) 579-593). Its gradient is
``-D^T r`` with ``D_k = dPhi/dw_k c = t' (a_k cos(w_k t') - b_k sin(w_k t'))``, and its
exact Hessian the Schur complement of the amplitudes' block in the joint Hessian
(:meth:`_Projected.evaluate` writes it out); Levenberg-Marquardt steps on that Newton system
(Marquardt's scaling, Nielsen's damping update: Madsen, Nielsen and Tingleff, *Methods for
Non-linear Least Squares Problems*, 2004, Eq. (3.16)), projected onto a box per frequency
(:func:`boxes`: without it the cost keeps falling as sinusoids merge into cancelling pairs).

Starting point: the greedy search the old fit used (spectral peaks of the residual, one
sinusoid at a time; :func:`greedy_frequencies`).

Stopping rule (fixed and documented): the refine ends when its next step would move no
frequency by more than :data:`STEP_TOL_RAD_S`, when no step lowers the cost any more, or
after :data:`MAX_EVALUATIONS` evaluations. Newton steps shrink quadratically near the
optimum, so a step accepted or not because of rounding would change the frequencies by less
than the tolerance; and the arithmetic is reproducible, so nothing flips between processes.

Why the old refine was not reproducible (``scripts/fit_bits.py`` logs the bits of every
evaluation): scipy's MINPACK ``lmder`` (``least_squares(method="lm")``), given bit-identical
residuals and Jacobians, returned a different next iterate in a Dask worker (whose tasks run
in a worker thread) and in a ``threading.Thread`` of the same process than in the main
thread; the unconverged 30-evaluation path then carried that difference to the fit. Here
the arithmetic is numpy elementwise functions, matrix products and LAPACK Cholesky and
triangular solves, whose results were checked not to depend on the arrays' alignment or on
the calling thread (tests/test_smoothfit.py), and no MINPACK.
"""

import math

import numpy as np
from scipy.linalg import solve_triangular

__all__ = ["BOX_HALF_WIDTH_CYCLES", "MAX_EVALUATIONS", "STEP_TOL_RAD_S", "greedy_frequencies", "boxes", "refine_frequencies", "fit"]

#: Half-width of each frequency's box about its greedy value, in cycles per fitted span.
BOX_HALF_WIDTH_CYCLES = 0.1875
#: Evaluations of the projected problem (basis, Gram matrices, Hessian) the refine may use.
MAX_EVALUATIONS = 40
#: The refine ends when its next step would move no frequency by more than this (rad/s).
STEP_TOL_RAD_S = 1e-9


def _polynomial(tp, t_half, order):
    """``N x (order + 1)`` columns ``tau^j``, ``tau = t' / t_half`` (Fortran order)."""
    tau = tp / t_half
    P = np.empty((tp.size, order + 1), order="F")
    P[:, 0] = 1.0
    for j in range(1, order + 1):
        P[:, j] = P[:, j - 1] * tau
    return P


def _peak_frequency(r, window, nfft, frame_s, f_lo, f_hi, taken, min_sep):
    """The highest peak (Hz) of the zero-padded Hann spectrum of ``r`` in ``[f_lo, f_hi]``,
    at least ``min_sep`` from every frequency ``taken``, interpolated between bins by a
    parabola through the log magnitudes; None if no bin is left."""
    spec = np.abs(np.fft.rfft(r * window, nfft))
    f = np.fft.rfftfreq(nfft, frame_s)
    ok = (f >= f_lo) & (f <= f_hi)
    for ft in taken:
        ok &= np.abs(f - ft) >= min_sep
    if not ok.any():
        return None
    idx = np.flatnonzero(ok)
    k = idx[np.argmax(spec[idx])]
    if 0 < k < spec.size - 1:
        a, b, c = np.log(spec[k - 1:k + 2] + 1e-300)
        den = a - 2 * b + c
        off = 0.5 * (a - c) / den if den != 0 else 0.0
        return float((k + np.clip(off, -0.5, 0.5)) * (f[1] - f[0]))
    return float(f[k])


def _orthonormalize(Q, k, v):
    """Column ``v`` orthogonalized against ``Q[:, :k]`` (classical Gram-Schmidt, twice:
    "twice is enough", Giraud et al., Numer. Math. 101 (2005) 87-100) and normalized into
    ``Q[:, k]``; False if ``v`` lies in their span."""
    n0 = math.sqrt(float(v @ v))
    for _ in range(2):
        if k:
            v = v - Q[:, :k] @ (Q[:, :k].T @ v)
    nv = math.sqrt(float(v @ v))
    if not nv > 1e-10 * n0:
        return False
    Q[:, k] = v / nv
    return True


def greedy_frequencies(tp, x, P, frame_s, n_sines, f_lo, f_hi, min_sep):
    """The greedy frequency search of :func:`fit`: ``n_sines`` times, the highest spectral
    peak of the current least-squares residual (:func:`_peak_frequency`, 8x zero padding)
    becomes a new sinusoid and the residual is projected off its sine and cosine
    (an incrementally orthonormalized basis, so each step costs ``O(N q)``).

    Parameters
    ----------
    tp : ndarray
        Centred times ``t - t_mid`` (s).
    x : ndarray
        The signal.
    P : ndarray
        The polynomial columns.
    frame_s : float
        Sampling interval (s).
    n_sines : int
        Sinusoids wanted.
    f_lo, f_hi : float
        Search band (Hz).
    min_sep : float
        Least separation between two frequencies (Hz).

    Returns
    -------
    ndarray
        The frequencies found (rad/s), in the order found (fewer than ``n_sines`` when the
        band is exhausted).
    """
    n = x.size
    Q = np.zeros((n, P.shape[1] + 2 * n_sines))
    k = 0
    for j in range(P.shape[1]):
        k += _orthonormalize(Q, k, P[:, j].copy())
    r = x - Q[:, :k] @ (Q[:, :k].T @ x)
    window = np.hanning(n)
    nfft = int(2 ** math.ceil(math.log2(n * 8)))
    freqs = []
    for _ in range(int(n_sines)):
        f = _peak_frequency(r, window, nfft, frame_s, f_lo, f_hi, freqs, min_sep)
        if f is None:
            break
        freqs.append(f)
        wt = (2 * np.pi * f) * tp
        k0 = k
        k += _orthonormalize(Q, k, np.sin(wt))
        k += _orthonormalize(Q, k, np.cos(wt))
        # project the residual off the new directions, twice (as the columns were)
        for _ in range(2):
            r = r - Q[:, k0:k] @ (Q[:, k0:k].T @ r)
    return 2 * np.pi * np.array(freqs, dtype=float)


class _Projected:
    """Evaluations of the projected problem at frequencies ``w``. The columns are kept as
    the rows of one C-ordered array ``AT`` in the order ``[polynomial | m sines | m cosines
    | D | x]`` (each column contiguous, so that the sines and cosines are computed in
    place); :func:`interleaved` turns the amplitudes into SmoothFit's ``[p, a_1, b_1, ...]``."""

    def __init__(self, tp, x, P):
        self.tp, self.x = tp, x
        self.PT = np.ascontiguousarray(P.T)
        self.q = P.shape[1]

    def basis_t(self, w, rows=0):
        """The transposed basis ``(q + 2m + rows) x N`` at ``w`` (``rows`` more rows left
        for the caller)."""
        q, m = self.q, w.size
        AT = np.empty((q + 2 * m + rows, self.tp.size))
        AT[:q] = self.PT
        wt = w[:, None] * self.tp[None, :]
        np.sin(wt, out=AT[q:q + m])
        np.cos(wt, out=AT[q + m:q + 2 * m])
        return AT

    def evaluate(self, w):
        """``(H, -grad, c, ss)`` at ``w``: the Hessian and the negative gradient of
        ``|r(w)|^2 / 2`` in the frequencies, the amplitudes (block order) and the residual
        sum of squares ``|x - Phi c|^2``; None if ``Phi`` is numerically rank-deficient (two
        frequencies that have met)."""
        q, m = self.q, w.size
        n = q + 2 * m
        AT = self.basis_t(w, rows=m)
        BT = AT[:n]
        # the amplitudes by corrected semi-normal equations (Bjorck, *Numerical Methods for
        # Least Squares Problems*, 1996, Sec. 2.5.4): R11 the Cholesky factor of the Gram
        # matrix, then one refinement with the residual, which gives the accuracy of a QR
        # solve for these bases at a fraction of its cost
        R11 = _cholesky(BT @ BT.T)
        if R11 is None:
            return None
        x = self.x
        c = _solve_normal(R11, BT @ x)
        c = c + _solve_normal(R11, BT @ (x - c @ BT))
        r = x - c @ BT
        a, b = c[q:q + m], c[q + m:]
        S, C = AT[q:q + m], AT[q + m:n]
        # D_k = d/dw_k of a_k sin(w_k t') + b_k cos(w_k t') = t' (a_k cos - b_k sin)
        DT = AT[n:]
        np.multiply(self.tp[None, :], a[:, None] * C - b[:, None] * S, out=DT)
        # The exact Hessian of the projected functional |r(w)|^2 / 2: the Schur complement
        # of the amplitudes' block G in the joint Hessian of |x - Phi c|^2 / 2 at c = c(w),
        #   H = H_ww - H_wc G^-1 H_cw,  H_ww = D^T D + diag(sum r t'^2 (a_k sin_k + b_k cos_k)),
        #   H_cw = Phi^T D - V,  V[a_k, k] = sum r t' cos_k,  V[b_k, k] = -sum r t' sin_k
        # (the model's second derivatives: d2/dw_k^2 = -t'^2 (a_k sin + b_k cos),
        # d2/dw_k da_k = t' cos, d2/dw_k db_k = -t' sin); the gradient is -D^T r.
        # Gauss-Newton (Kaufman's J^T J alone) converged only linearly here, by a factor
        # near 0.25 per evaluation: the residual's curvature in the frequencies is not small.
        H = DT @ AT.T
        tr = self.tp * r
        ttr = self.tp * tr
        k = np.arange(m)
        V = np.zeros((n, m))
        V[q + k, k] = C @ tr
        V[q + m + k, k] = -(S @ tr)
        Z = solve_triangular(R11, H[:, :n].T - V, trans="T", check_finite=False)
        Hw = H[:, n:] + np.diag((S @ ttr) * a + (C @ ttr) * b) - Z.T @ Z
        return 0.5 * (Hw + Hw.T), DT @ r, c, float(r @ r)


def interleaved(c, q):
    """Block-ordered amplitudes ``[p, a_1..a_m, b_1..b_m]`` as ``[p, a_1, b_1, ...]``."""
    m = (c.size - q) // 2
    out = np.empty(c.size)
    out[:q] = c[:q]
    out[q::2] = c[q:q + m]
    out[q + 1::2] = c[q + m:]
    return out


def _cholesky(G):
    """Upper Cholesky factor of ``G``; None if ``G`` is not numerically positive definite
    (a pivot below ``1e-6`` of the largest column norm, i.e. a condition number of the
    basis above about 10^6)."""
    from scipy.linalg import LinAlgError, cholesky

    d = np.diag(G)
    if not d.size or not np.all(np.isfinite(G)) or not np.all(d > 0):
        return None
    try:
        R = cholesky(G, lower=False, check_finite=False)
    except LinAlgError:
        return None
    if not np.abs(np.diag(R)).min() > 1e-6 * math.sqrt(d.max()):
        return None
    return R


def _solve_normal(R, v):
    """``(R^T R)^-1 v``."""
    return solve_triangular(R, solve_triangular(R, v, trans="T", check_finite=False), check_finite=False)


def refine_frequencies(tp, x, P, w, lo, hi):
    """Levenberg-Marquardt on the variable-projection functional of :func:`fit` from the
    frequencies ``w`` (rad/s), each kept in its box ``[lo_k, hi_k]``.

    Each iteration solves ``(H + lambda S^2) delta = -grad`` (``H`` the exact Hessian of
    :meth:`_Projected.evaluate`; a ``lambda`` too small for a positive definite matrix is
    raised) over the free frequencies (those not on a bound that the gradient pushes them
    through: an active set), with Marquardt's scaling ``S^2`` (the running maximum of
    ``diag(H)``, as MINPACK's ``diag``), projects ``w + delta`` onto the boxes (projected LM: Kanzow, Yamashita and
    Fukushima, J. Comput. Appl. Math. 172 (2004) 375-397) and accepts the point if it
    lowers the cost; ``lambda`` follows Nielsen's update (Madsen, Nielsen and Tingleff,
    *Methods for Non-linear Least Squares Problems*, 2004, Eq. (3.16)). Ends when the next
    step would move no frequency by more than :data:`STEP_TOL_RAD_S`, when no step lowers
    the cost any more (``lambda`` past ``1e16``), or after :data:`MAX_EVALUATIONS`
    evaluations.

    Parameters
    ----------
    tp, x, P : ndarray
        Centred times (s), the signal, the polynomial columns.
    w : ndarray
        Starting frequencies (rad/s), inside their boxes.
    lo, hi : ndarray
        The boxes (rad/s).

    Returns
    -------
    (w, c, ss, evaluations)
        Frequencies, amplitudes, residual sum of squares and the evaluations used (the
        starting point's own least-squares fit if no step lowered the cost).
    """
    from scipy.linalg import LinAlgError, cho_factor, cho_solve

    prob = _Projected(tp, x, P)
    cur = prob.evaluate(w)
    if cur is None:
        raise FloatingPointError("the starting frequencies give a rank-deficient basis")
    evals = 1
    lam, nu = 1e-3, 2.0
    scale2 = np.zeros(w.size)
    for _ in range(4 * MAX_EVALUATIONS):
        if evals >= MAX_EVALUATIONS:
            break
        Hw, g, c, ss = cur
        scale2 = np.maximum(scale2, np.diag(Hw))
        # g = -J^T r is the descent direction: a frequency on a bound it points through
        # stays there this step
        free = ~(((w <= lo) & (g < 0)) | ((w >= hi) & (g > 0)))
        delta = np.zeros(w.size)
        if free.any():
            K = Hw[np.ix_(free, free)] + np.diag(lam * np.where(scale2[free] > 0, scale2[free], 1.0))
            try:
                delta[free] = cho_solve(cho_factor(K, check_finite=False), g[free], check_finite=False)
            except LinAlgError:
                lam, nu = lam * nu, nu * 2
                continue
        w_new = np.clip(w + delta, lo, hi)
        delta = w_new - w
        if float(np.max(np.abs(delta))) <= STEP_TOL_RAD_S:
            break  # converged: the next step would move no frequency by more than the tolerance
        # decrease of |r|^2 the quadratic model predicts
        pred = 2.0 * float(delta @ g) - float(delta @ (Hw @ delta))
        new = prob.evaluate(w_new) if pred > 0 else None
        evals += new is not None
        if new is not None and new[3] < ss:
            rho = (ss - new[3]) / pred
            w, cur = w_new, new
            lam *= max(1 / 3, 1 - (2 * rho - 1) ** 3)
            nu = 2.0
        else:
            lam, nu = lam * nu, nu * 2
            if lam > 1e16:
                break
    return w, cur[2], cur[3], evals


def boxes(w, f_lo_hz, f_hi_hz, span_s):
    """The refine's box of each greedy frequency ``w`` (rad/s): within
    :data:`BOX_HALF_WIDTH_CYCLES` cycles per span of its greedy value, and inside its cell
    between the midpoints to its neighbours (in frequency) less ``0.125 / span`` on each
    side, so that two sinusoids keep their order and stay at least ``0.25 / span`` Hz apart;
    never below half the search's lower edge ``f_lo_hz`` nor above ``f_hi_hz``.

    Parameters
    ----------
    w : array_like
        Greedy frequencies (rad/s).
    f_lo_hz, f_hi_hz : float
        The greedy search's band (Hz).
    span_s : float
        The fitted span (s).

    Returns
    -------
    (lo, hi) : ndarrays (rad/s)

    Without the boxes the least-squares cost keeps falling as sinusoids gather into
    clusters of nearly equal frequency whose large amplitudes cancel (measured on a tracking
    run: five frequencies within 0.07 rad/s with amplitudes near 2000 and the cost still
    falling after 30 evaluations), a fit that has stopped describing the signal's spectrum.
    """
    w = np.asarray(w, dtype=float)
    order = np.argsort(w, kind="stable")
    ws = w[order]
    margin = 2 * np.pi * 0.125 / span_s
    mid = 0.5 * (ws[1:] + ws[:-1])
    lo_s = np.concatenate([[2 * np.pi * 0.5 * f_lo_hz], mid + margin])
    hi_s = np.concatenate([mid - margin, [2 * np.pi * f_hi_hz]])
    h = 2 * np.pi * BOX_HALF_WIDTH_CYCLES / span_s
    lo_s = np.minimum(np.maximum(lo_s, ws - h), ws)
    hi_s = np.maximum(np.minimum(hi_s, ws + h), ws)
    lo, hi = np.empty_like(w), np.empty_like(w)
    lo[order], hi[order] = lo_s, hi_s
    return lo, hi


def fit(t, x, n_sines=13, poly_order=4, refine=True, f_max_hz=None):
    """The smooth fit of Sec. 5.1 on finite, uniformly sampled ``t`` (s) and ``x``: greedy
    frequencies (:func:`greedy_frequencies`) refined by variable projection
    (:func:`refine_frequencies`). Frequencies are searched in ``[0.75 / span, f_max_hz]``
    (default 0.4 of the sampling rate) at least ``0.5 / span`` apart, and kept above half
    the lower bound by the refine.

    Parameters
    ----------
    t, x : ndarray
        Times (s) and signal, finite, at least ``2 (poly_order + 1 + 2 n_sines)`` samples.
    n_sines : int, optional
    poly_order : int, optional
    refine : bool, optional
    f_max_hz : float, optional

    Returns
    -------
    dict
        ``w_rad_s``, ``coef``, ``residual`` (x minus the fit), ``t_mid_s``, ``t_half_s``,
        ``evaluations`` (of the refine; 0 without it), and the refine's boxes ``lo_rad_s``,
        ``hi_rad_s`` (:func:`boxes`).
    """
    frame_s = float(np.median(np.diff(t)))
    t_mid = 0.5 * (t[0] + t[-1])
    t_half = max(0.5 * (t[-1] - t[0]), frame_s)
    span = t[-1] - t[0]
    f_lo = 0.75 / span
    f_hi = 0.4 / frame_s if f_max_hz is None else float(f_max_hz)
    tp = t - t_mid
    P = _polynomial(tp, t_half, int(poly_order))
    w = greedy_frequencies(tp, x, P, frame_s, int(n_sines), f_lo, f_hi, 0.5 / span)
    evals = 0
    lo, hi = boxes(w, f_lo, f_hi, span)
    prob = _Projected(tp, x, P)
    if refine and w.size:
        w, c, _, evals = refine_frequencies(tp, x, P, w, lo, hi)
    else:
        BT = prob.basis_t(w)
        R = np.linalg.qr(np.vstack([BT, x]).T, mode="r")
        c = solve_triangular(R[:-1, :-1], R[:-1, -1], check_finite=False)
    r = x - c @ prob.basis_t(w)
    c = interleaved(c, P.shape[1])
    return {"w_rad_s": w, "coef": c, "residual": r, "t_mid_s": t_mid, "t_half_s": t_half, "evaluations": evals,
            "lo_rad_s": lo, "hi_rad_s": hi}
