"""The metrics of one run and delay for many predictions at once: the predictions of a
delay stacked as a ``(P, n)`` array and every metric of :func:`delaycomp.evaluate.evaluate_run`
computed for all rows together (Eq. (5.1) E and its normalized and RMS forms, the spikes of
Eq. (4.1), the least-squares time alignment, the smooth-fit shift of Sec. 5.1 and the Welch
gain and phase errors).

The per-prediction functions of :mod:`delaycomp.metrics` stay the public API and the
reference; this module repeats their arithmetic over rows so that each numpy call's fixed
cost (2-20 us) is paid once per delay instead of once per prediction. The metrics are the
reference's bit for bit, except the four fields of the smooth-fit shift: the batched forms
run the same IEEE operations in the same order (elementwise arithmetic over rows;
reductions as 2-D arrays whose rows are the reference's vectors; matrix-matrix products
whose rows are the reference's products), and where OpenBLAS rounds a row with its place in
the call or the buffer's alignment (its matrix-vector kernel) the call stays one per row.
The smooth-fit shift's window least squares takes all rows as the right-hand sides of one
matrix-matrix product, which rounds differently from the reference's matrix-vector
products: its gain error index and shift agree to the tolerances stated in
``tests/test_metrics_batch.py`` (the cancellation of a near-perfect fit's residual, and the
parabola through three nearly equal costs, amplify the last-bit differences), far inside
the 1e-4 to which these fields are reproducible between processes (the smooth fit's
MINPACK rounding, ``tests/test_backends.py``).

Rows whose prediction has a non-finite sample, and every row of a run whose ``y`` has one,
take the reference functions (their handling of missing samples is theirs), so their
records are today's.
"""

import math

import numpy as np

from . import metrics as M

__all__ = ["compensate_rows", "DelayMetrics", "delay_metrics"]


def compensate_rows(YP, delay_frames):
    """``Y_c[:, k] = Y_p[:, k - n]`` for every row, the first n samples holding each row's
    first sample: :func:`delaycomp.evaluate.compensate` over rows (the same copies).

    Parameters
    ----------
    YP : ndarray
        ``(P, N)`` predictions.
    delay_frames : int
        The delay n in frames.

    Returns
    -------
    ndarray
        ``(P, N)``.
    """
    n = int(delay_frames)
    YP = np.asarray(YP, dtype=float)
    out = np.empty_like(YP)
    out[:, n:] = YP[:, : YP.shape[1] - n]
    out[:, :n] = YP[:, :1]
    return out


class DelayMetrics:
    """The per-(run, delay) quantities shared by every prediction of that delay, and the
    batched metrics of :func:`delay_metrics`.

    Parameters
    ----------
    ctx : delaycomp.evaluate.RunContext
        The run's cached analysis (smooth fit, spline, window bases, Welch and spike
        references).
    delay_frames : int
        The delay n.
    start : int
        The first sample of the evaluation window (the warm-up).
    spike_mu : float
        Threshold mu of Eq. (4.1).
    """

    def __init__(self, ctx, delay_frames, start, spike_mu):
        run = ctx.run
        self.ctx = ctx
        self.n = int(delay_frames)
        self.w0 = int(start)
        self.T = float(run.frame_s)
        self.mu = float(spike_mu)
        if not self.mu > 0:
            raise M.DesignError(f"mu must be > 0, got {spike_mu!r}")
        self.y = np.asarray(run.y, dtype=float)
        self.t = np.asarray(run.t, dtype=float)
        self.y_finite = bool(np.all(np.isfinite(self.y)))

    # -- the reference path, one prediction ------------------------------------------
    def reference(self, y_p, spectra):
        """The metrics of one prediction by the per-prediction functions (the code
        :func:`delaycomp.evaluate.evaluate_run` ran before the batched path)."""
        from .evaluate import compensate

        ctx, n, w0, T, y = self.ctx, self.n, self.w0, self.T, self.y
        y_w = y[w0:]
        y_c = compensate(y_p, n)
        yc_w = y_c[w0:]
        E = M.error_index(yc_w, y_w)
        p_fit, fs = M.effective_prediction_fit(self.t[w0:], yc_w, ctx.fit, n * T, T, _wb=ctx.window_basis(w0))
        al = M.time_alignment(y_c, y, n, w0, spline=ctx.spline)
        sp = M.spikes(y_p, y, mu=self.mu, start=max(w0 - n, 0), _md=ctx.spike_reference)
        nfin = int(np.count_nonzero(np.isfinite(yc_w - y_w)))
        out = {
            "E": E, "nfin": nfin, "gain_error_fit": fs.gain_error_index, "shift_fit_s": fs.shift_s,
            "p_fit_s": p_fit, "align_shift_frames": al.shift_frames, "align_residual": al.residual_index,
            "spike_count": sp.count, "spike_events": sp.events, "max_spike_ratio": sp.max_ratio,
        }
        if spectra:
            out["freq"] = ctx.welch_reference(w0).frequency_error(yc_w)
        return out

    # -- the batched path ----------------------------------------------------------
    def batch(self, YP, spectra):
        """The metrics of every row of ``YP`` (``(P, N)``, all finite, with finite
        ``y``); a list of dicts with the keys of :meth:`reference`."""
        n, w0 = self.n, self.w0
        YC = compensate_rows(YP, n)
        P_ = YP.shape[0]
        D = YC[:, w0:] - self.y[w0:]
        # Eq. (5.1): one BLAS dot per row, as error_index computes it (the same bits)
        E = [float(np.dot(d, d)) for d in D]
        nfin = D.shape[1]
        count, events, max_ratio = self._spikes(YP)
        p_fit, shift_fit, gei = self._fit_shift(YC)
        al_shift, al_res = self._alignment(YC)
        freqs = self._frequency_errors(YC) if spectra else None
        out = []
        for i in range(P_):
            rec = {
                "E": E[i], "nfin": nfin, "gain_error_fit": gei[i], "shift_fit_s": shift_fit[i],
                "p_fit_s": p_fit[i], "align_shift_frames": al_shift[i], "align_residual": al_res[i],
                "spike_count": count[i], "spike_events": events[i], "max_spike_ratio": max_ratio[i],
            }
            if spectra:
                rec["freq"] = freqs[i]
            out.append(rec)
        return out

    def _spikes(self, YP):
        """Eq. (4.1) per row (:func:`delaycomp.metrics.spikes`, elementwise: the same bits)."""
        md = self.ctx.spike_reference
        dp = np.abs(np.diff(YP, axis=1, prepend=YP[:, :1]))
        with np.errstate(divide="ignore", invalid="ignore"):
            r = np.where(md > 0, dp / md, 0.0)
        r = np.where(np.isfinite(r), r, 0.0)[:, max(self.w0 - self.n, 0):]
        hit = r >= self.mu
        count = hit.sum(axis=1)
        h8 = np.zeros((hit.shape[0], hit.shape[1] + 1), dtype=np.int8)
        h8[:, 1:] = hit
        events = np.count_nonzero(np.diff(h8, axis=1) == 1, axis=1)
        mx = r.max(axis=1) if r.shape[1] else np.zeros(r.shape[0])
        return [int(c) for c in count], [int(e) for e in events], [float(m) for m in mx]

    def _fit_shift(self, YC):
        """:func:`delaycomp.metrics.effective_prediction_fit` per row: the window least
        squares (corrected semi-normal equations, :class:`metrics._WindowBasis`) with every
        row as a right-hand side, then the coarse and fine shift grids of
        :func:`metrics.fit_shift` for all rows. Returns (prediction s, shift s, gain error
        index) per row."""
        ctx, n, w0, T = self.ctx, self.n, self.w0, self.T
        wb = ctx.window_basis(w0)
        coef, gei = _window_lstsq_rows(wb, YC[:, w0:])
        d = float(n * T)
        m = 5 * T
        step = 0.1 * T
        grids = wb.shift_grids(ctx.fit, -d - m, 2 * d + m, step)
        G = wb.G
        kcs = np.argmin(_grid_costs(coef, grids.coarse_coef[None, :, :], G), axis=1)
        fine = [grids.fine(int(kc)) for kc in kcs]
        if len({g.size for g, _ in fine}) == 1:
            # every row's fine grid has the same length (the usual case): one stacked product
            grid = np.stack([g for g, _ in fine])
            costs = _grid_costs(coef, np.stack([fc for _, fc in fine]), G)
        else:
            grid = costs = None
        shifts = []
        for r_ in range(coef.shape[0]):
            if costs is None:
                g_r, fc = fine[r_]
                Dr = coef[r_] - fc
                cost = np.sum((Dr @ G) * Dr, axis=1)
            else:
                g_r, cost = grid[r_], costs[r_]
            k = int(np.argmin(cost))
            s = float(g_r[k])
            if 0 < k < g_r.size - 1:
                a, b, c = cost[k - 1:k + 2].tolist()
                den = a - 2 * b + c
                if den > 0:
                    s += min(max(0.5 * (a - c) / den, -0.5), 0.5) * step
            shifts.append(s)
        return [d - s for s in shifts], shifts, gei

    def _alignment(self, YC):
        """:func:`delaycomp.metrics.time_alignment` per row (finite rows and y): the
        whole-frame costs of all shifts of all rows as one matrix product (they locate the
        minimum only), the best shift and its neighbours recomputed per row as sums of
        squared differences (the reference's numbers), and the spline-cost minima of all
        rows' two intervals from one batched eigenvalue call, with the polynomial
        arithmetic of :func:`metrics._spline_cost_mins` done elementwise over rows (the
        same IEEE operations in the same order). Returns (shift frames, residual) per row."""
        n, yy = self.n, self.y
        N = yy.size
        lo_m = int(math.floor(-n - 5))
        hi_m = int(math.ceil(2 * n + 5))
        i0 = max(self.w0, hi_m + 1, 0)
        i1 = min(N, N + lo_m - 1) if lo_m < 0 else N
        if i1 - i0 < 10:
            raise M.DataError(f"evaluation window too short for alignment ({i1 - i0} samples)")
        L = i1 - i0
        ms = np.arange(lo_m, hi_m + 1)
        TG = YC[:, i0:i1]
        # window j of W is yy[i0 - ms[j] : i1 - ms[j]] (ms ascending: the windows run
        # backwards); copied, so that the product below runs in BLAS, not numpy's loop
        W = np.ascontiguousarray(_windows(yy[i0 - hi_m:i1 - lo_m], L)[::-1])
        sq = np.concatenate(([0.0], np.cumsum(yy * yy)))
        st = i0 - ms
        energy = sq[st + L] - sq[st]
        tt = np.einsum("ij,ij->i", TG, TG)
        approx = tt[:, None] - 2.0 * (TG @ W.T) + energy[None, :]
        ks = np.argmin(approx, axis=1)
        P_ = TG.shape[0]
        m0s = np.empty(P_, dtype=np.int64)
        best_c = np.empty(P_)
        for i in range(P_):
            k = int(ks[i])
            ex_best, ex_j = math.inf, -1
            for j in range(max(k - 1, 0), min(k + 2, ms.size)):
                dd = TG[i] - yy[i0 - ms[j]:i1 - ms[j]]
                v = dd @ dd
                if v < ex_best or ex_j < 0:
                    ex_best, ex_j = v, j
            m0s[i] = ms[ex_j]
            best_c[i] = float(ex_best)
        best_s = m0s.astype(float)
        # spline-cost minima on the intervals m0 - 1 and m0 of every row (2P polynomials)
        c = self.ctx.spline.c
        mm = np.concatenate([m0s - 1, m0s])
        rows = np.concatenate([np.arange(P_), np.arange(P_)])
        # interval j = i - m - 1 of sample i: row m's coefficients are the slice from
        # i0 - m - 1 of each power's (windowed) coefficients
        j0 = i0 - mm - 1
        Bs = np.empty((mm.size, 4, L))
        for p_, row in ((0, 3), (1, 2), (2, 1), (3, 0)):
            cw = _windows(c[row], L)[j0]
            if p_ == 0:
                np.subtract(TG[rows], cw, out=Bs[:, 0])
            else:
                np.negative(cw, out=Bs[:, p_])
        Gs = Bs @ Bs.transpose(0, 2, 1)
        us, vs = _spline_minima(Gs)
        for h in range(2):
            for i in range(P_):
                j = h * P_ + i
                if vs[j] < best_c[i]:
                    best_s[i] = float(mm[j]) + 1.0 - us[j]
                    best_c[i] = vs[j]
        return [float(s) for s in best_s], [float(v) for v in best_c]

    def _frequency_errors(self, YC):
        """:meth:`metrics._WelchReference.frequency_error` per row, the segments of all rows
        in one detrend and one rfft call."""
        wr = self.ctx.welch_reference(self.w0)
        if wr._seg is None:
            wr._seg = M._WelchSegments(wr.n, wr.frame_s, wr.nper)
        seg_ = wr._seg
        x = seg_.x
        # each row's segments gathered into a fresh array and its detrend slopes by one
        # matrix-vector product, as the reference does: OpenBLAS's gemv rounds a row
        # differently with its place in a block of rows and with the buffer's alignment,
        # so a product over the stacked rows (or over a view into them) would not give
        # the reference's bits
        segs = [yc[seg_.idx] for yc in YC[:, self.w0:]]
        slope = np.stack([s @ x for s in segs]) / seg_.sxx
        S = np.stack(segs)  # (P, segments, nper)
        P_, nseg, nper_ = S.shape
        # the segment means as one 2-D reduction (the reference's, row by row)
        mean = S.reshape(P_ * nseg, nper_).mean(axis=1, keepdims=True).reshape(P_, nseg, 1)
        S = S - mean - slope[:, :, None] * x
        C = np.fft.rfft(S * seg_.win, axis=2) * seg_.scale
        nper = wr.nper
        pcc = _density_rows(C, C, nper).real
        pyc = _density_rows(wr.Y[None], C, nper)
        with np.errstate(divide="ignore", invalid="ignore"):
            h = pyc / wr.pyy
            coh = np.abs(pyc) ** 2 / (wr.pyy * pcc)
        gain = np.abs(h)
        phase = np.degrees(np.angle(h))
        coh = np.nan_to_num(coh, nan=0.0)
        return [M.FrequencyError(f_hz=wr.f, gain=gain[i], phase_deg=phase[i], coherence=coh[i])
                for i in range(C.shape[0])]


def _window_lstsq_rows(wb, Y):
    """:meth:`metrics._WindowBasis.lstsq` of each row of ``Y`` (``(P, m)``) at once: the
    corrected semi-normal equations with the rows as the right-hand sides of one
    matrix-matrix product per step (``numpy.linalg.lstsq`` with all of them for a
    rank-deficient basis). One product per row would give the reference's bits, at about
    eight calls' fixed cost per row; the matrix-matrix product rounds differently
    (``tests/test_metrics_batch.py`` states by how much). Returns the coefficients
    ``(P, n_coef)`` and the residual sums of squares."""
    B = wb.B
    Yt = Y.T  # (m, P)
    if wb._cho is None:
        coef = np.linalg.lstsq(B, Yt, rcond=None)[0]
    else:
        from scipy.linalg import lapack

        c, lower = wb._cho
        potrs = lapack.get_lapack_funcs(("potrs",), (c,))[0]
        # LAPACK potrs directly, as scipy's cho_solve calls it (without its wrapper's cost)
        coef, info = potrs(c, B.T @ Yt, lower=lower)
        R = Yt - B @ coef
        corr, info2 = potrs(c, B.T @ R, lower=lower)
        if info or info2:
            raise M.DataError(f"potrs failed (info {info or info2})")
        coef = coef + corr
    R = Yt - B @ coef
    return np.ascontiguousarray(coef.T), [float(g) for g in np.einsum("ij,ij->j", R, R)]


def _grid_costs(coef, shifted, G):
    """``(c_p - c(s))^T G (c_p - c(s))`` for each row p of ``coef`` and each shifted
    coefficient vector of ``shifted`` (``(1 or P, S, n_coef)``), as :func:`metrics.fit_shift`
    computes them for one row: the differences of all rows as one 2-D array, its product
    with G and the row sums (one matrix-matrix product and one 2-D reduction give each row
    the reference's bits). Returns ``(P, S)``."""
    D = coef[:, None, :] - shifted
    P_, S, nc = D.shape
    D2 = D.reshape(P_ * S, nc)
    return np.sum((D2 @ G) * D2, axis=1).reshape(P_, S)


def _windows(x, L):
    """The read-only ``(x.size - L + 1, L)`` view of every window of length L of the
    contiguous 1-D ``x`` (``sliding_window_view`` without its checks' cost)."""
    x = np.ascontiguousarray(x)
    return np.lib.stride_tricks.as_strided(x, shape=(x.size - L + 1, L), strides=(x.itemsize, x.itemsize),
                                           writeable=False)


def _density_rows(X, Y, nper):
    """:func:`metrics._density` of each row's segments (axis 1)."""
    p = np.mean(np.conj(X) * Y, axis=1)
    if nper % 2:
        p[:, 1:] *= 2
    else:
        p[:, 1:-1] *= 2
    return p


def _spline_minima(Gs):
    """The minima on u in [0, 1] of the degree-6 costs ``sum_pq G_pq u^(p+q)`` of a stack
    of 4x4 Gram matrices, as :func:`metrics._spline_cost_mins` finds them (end points and
    the real roots of the derivative in (0, 1) from the eigenvalues of its companion
    matrix, numpy's ``polycompanion`` layout); the polynomial arithmetic elementwise over
    the stack, in the reference's order. Returns (u, cost) arrays."""
    K = Gs.shape[0]
    poly = np.zeros((K, 7))
    for p_ in range(4):
        for q in range(4):
            poly[:, p_ + q] += Gs[:, p_, q]
    der = poly[:, 1:] * np.arange(1, 7, dtype=float)
    U = np.full((K, 7), np.nan)
    U[:, 0] = 0.0
    U[:, 1] = 1.0
    ok = der[:, -1] != 0.0
    if ok.any():
        d = der[ok]
        comp = np.zeros((d.shape[0], 5, 5))
        comp[:, 1:, :-1] = np.eye(4)
        comp[:, :, -1] -= d[:, :-1] / d[:, -1:]
        roots = np.sort(np.linalg.eigvals(comp), axis=1)
        good = (np.abs(roots.imag) < 1e-9) & (roots.real > 0.0) & (roots.real < 1.0)
        U[ok, 2:] = np.where(good, roots.real, np.nan)
    for j in np.flatnonzero(~ok):
        # a derivative of lower degree: numpy's polyroots, as the reference
        rts = np.polynomial.polynomial.polyroots(der[j])
        vals = [float(complex(r).real) for r in rts.tolist()
                if abs(complex(r).imag) < 1e-9 and 0.0 < complex(r).real < 1.0]
        U[j, 2:2 + len(vals)] = vals
    # Horner, as polyval: v = poly[6] + u*0, then v = poly[i] + v*u
    Uz = np.where(np.isnan(U), 0.0, U)
    v = poly[:, 6:7] + Uz * 0.0
    for i in range(5, -1, -1):
        v = poly[:, i:i + 1] + v * Uz
    v = np.where(np.isnan(U), np.inf, v)
    k = np.argmin(v, axis=1)
    u = U[np.arange(K), k]
    cost = np.maximum(v[np.arange(K), k], 0.0)
    return u, cost


def delay_metrics(ctx, delay_frames, start, predictions, spike_mu=2.5, spectra=False):
    """The metrics of every prediction of one run and delay.

    Parameters
    ----------
    ctx : delaycomp.evaluate.RunContext
        The run's cached analysis.
    delay_frames : int
        The delay n in frames.
    start : int
        First sample of the evaluation window (the warm-up).
    predictions : sequence of ndarray
        The predictions ``y_p`` (each of the run's length).
    spike_mu : float, optional
        Threshold mu of Eq. (4.1).
    spectra : bool, optional
        Also the Welch gain and phase errors (key ``freq``).

    Returns
    -------
    list of dict
        Per prediction, in order: ``E`` (Eq. (5.1)), ``nfin`` (finite samples of
        ``y_c - y`` in the window), ``gain_error_fit``, ``shift_fit_s`` and ``p_fit_s``
        (:func:`delaycomp.metrics.effective_prediction_fit`), ``align_shift_frames`` and
        ``align_residual`` (:func:`delaycomp.metrics.time_alignment`), ``spike_count``,
        ``spike_events``, ``max_spike_ratio`` (:func:`delaycomp.metrics.spikes`) and with
        ``spectra`` ``freq`` (:func:`delaycomp.metrics.frequency_error`).
    """
    dm = DelayMetrics(ctx, delay_frames, start, spike_mu)
    preds = [np.asarray(p, dtype=float) for p in predictions]
    out = [None] * len(preds)
    fast = []
    for i, p in enumerate(preds):
        if dm.y_finite and p.shape == dm.y.shape and bool(np.isfinite(p).all()):
            fast.append(i)
        else:
            out[i] = dm.reference(p, spectra)
    if fast:
        for i, rec in zip(fast, dm.batch(np.stack([preds[i] for i in fast]), spectra)):
            out[i] = rec
    return out
