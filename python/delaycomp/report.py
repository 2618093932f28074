"""A self-contained HTML report of an offline evaluation: the tables of Chapter 5,
time histories with zoomed windows, gain and phase error against frequency,
and the sensitivity to delay (Sec. 5.3)."""

import base64
import html
import io
from datetime import datetime, timezone

import numpy as np

from . import metrics as M
from . import predictors as P
from .evaluate import compensate, predict, warmup_frames

__all__ = ["write_report", "render_report", "FIGURE_PREDICTORS"]

#: Predictors drawn in the time-history and frequency figures (if evaluated).
FIGURE_PREDICTORS = ("none", "mcfarland", "mcfarland-sr", "sa", "state-space", "oracle")

#: Frequency-domain gain and phase are drawn only where the coherence reaches this.
COHERENCE_MIN = 0.5


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return f'<img alt="figure" src="data:image/png;base64,{base64.b64encode(buf.getvalue()).decode()}"/>'


def _table_html(ev, metric, fmt, with_std=True):
    s = ev.summary((metric,))
    head = "".join(f"<th>{html.escape(p)}</th>" for p in ev.predictors)
    rows = []
    for dms, g in s.groupby("delay_ms", sort=True):
        by = {r["predictor"]: r for _, r in g.iterrows()}
        cells = []
        for p in ev.predictors:
            r = by.get(p)
            if r is None:
                cells.append("<td>n/a</td>")
                continue
            m = r[f"{metric}_mean"]
            sd = r[f"{metric}_std"]
            txt = fmt.format(m)
            if with_std and sd == sd:
                txt += f" <small>({fmt.format(sd)})</small>"
            cls = ' class="limit"' if not P.get(p).causal else ""
            cells.append(f"<td{cls}>{txt}</td>")
        rows.append(f"<tr><th>{dms:.4g}</th>{''.join(cells)}</tr>")
    return f"<table><tr><th>t_d (ms)</th>{head}</tr>{''.join(rows)}</table>"


def _pick(ev, runs):
    """The run and delay for the time-history figures: the first run, the
    delay nearest 200 ms."""
    run = runs[0]
    ds = sorted({r["delay_frames"] for r in ev.records if r["run"] == run.name})
    n = min(ds, key=lambda d: abs(d * run.frame_s - 0.2)) if ds else max(1, round(0.2 / run.frame_s))
    return run, n


def _time_figures(run, n, preds, options):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    w0 = warmup_frames(n, run.frame_s)
    series = {}
    for p in preds:
        try:
            yp = predict(run, p, n, options, warmup=w0)
        except P.PredictorUnavailable:
            continue
        series[p] = yp
    out = []
    if not series:
        return out
    comp = {p: compensate(yp, n) for p, yp in series.items()}  # y_c of each predictor
    t = run.t
    # zoom on the largest McFarland (or first predictor) spike after the warm-up, as in Figs. 3.9, 4.2
    key = "mcfarland" if "mcfarland" in series else next(iter(series))
    # against the whole run's largest step, so that early small steps do not win
    r = M.spike_ratio(series[key], run.y, reference="global")
    r[: w0] = 0
    what = f"largest {key} spike"
    if r.max() >= 2.5:
        k = int(np.argmax(r))
    else:  # no spike: zoom on the largest compensation error instead
        err = np.abs(comp[key] - run.y)
        err[: w0] = 0
        k = int(np.argmax(err))
        what = f"largest {key} error |y_c - y|; no spike r_d >= 2.5"
    half = int(round(2.0 / run.frame_s))
    lo, hi = max(k - half, 0), min(k + half, run.n)
    colors = _colors(series)
    fig, axes = plt.subplots(2, 1, figsize=(11, 7))
    for ax, sl, title in ((axes[0], slice(0, run.n), "whole run"), (axes[1], slice(lo, hi), f"zoom at t = {t[k]:.2f} s ({what})")):
        ax.plot(t[sl], run.y[sl], "k", lw=2, label="y (undelayed)")
        for p, yc in comp.items():
            ax.plot(t[sl], yc[sl], lw=1, color=colors[p],
                    label=f"{p}: y_c" if p != "none" else "none: y delayed")
        if sl.start == 0:
            ax.axvspan(t[0], t[min(w0, run.n - 1)], color="0.9", zorder=-1)
        ax.set_title(f"{run.name}: t_d = {n * run.frame_s * 1e3:.4g} ms ({n} frames), {title}", fontsize=9)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7, ncol=4)
    fig.tight_layout()
    out.append(("Time histories (Figs. 3.9, 4.2, 4.7-4.11): compensated y_c = y_p delayed by t_d against y; "
                "grey = warm-up excluded from the metrics", _png(fig)))
    # predictions themselves, with the spike ratio
    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    sl = slice(lo, hi)
    axes[0].plot(t[sl], run.y[sl], "k", lw=2, label="y")
    for p, yp in series.items():
        if p == "none":
            continue
        axes[0].plot(t[sl], yp[sl], lw=1, color=colors[p], label=f"{p}: y_p")
        axes[1].plot(t[sl], M.spike_ratio(yp, run.y)[sl], lw=1, color=colors[p], label=p)
    axes[1].axhline(2.5, color="r", ls="--", lw=1, label="mu = 2.5")
    axes[0].set_title("predictions y_p (before the delay) and the spike ratio r_d of Eq. (4.1)", fontsize=9)
    axes[1].set_xlabel("t (s)")
    axes[1].set_ylabel("r_d")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4)
    fig.tight_layout()
    out.append(("Predictions and spikes (Sec. 4.1, Figs. 4.1-4.2)", _png(fig)))
    # frequency-domain gain and phase error
    fig, axes = plt.subplots(3, 1, figsize=(11, 8), sharex=True)
    for p, yc in comp.items():
        fe = M.frequency_error(yc[w0:], run.y[w0:], run.frame_s)
        sel = (fe.f_hz > 0) & (fe.f_hz <= 10)
        # gain and phase only where the coherence says they mean something
        good = np.where(fe.coherence >= COHERENCE_MIN, 1.0, np.nan)
        axes[0].semilogx(fe.f_hz[sel], (fe.gain_db * good)[sel], lw=1, color=colors[p], label=p)
        axes[1].semilogx(fe.f_hz[sel], (fe.phase_deg * good)[sel], lw=1, color=colors[p], label=p)
        axes[2].semilogx(fe.f_hz[sel], fe.coherence[sel], lw=1, color=colors[p], label=p)
    axes[0].set_ylabel("gain error (dB)")
    axes[1].set_ylabel("phase error (deg)")
    axes[2].set_ylabel("coherence")
    axes[2].set_xlabel("f (Hz)")
    axes[2].axhline(COHERENCE_MIN, color="k", ls=":", lw=1)
    axes[0].set_title("gain and phase of y_c / y from Welch cross-spectra (0 dB, 0 deg = perfect compensation); "
                      f"drawn where coherence >= {COHERENCE_MIN}", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7, ncol=6)
    fig.tight_layout()
    out.append((f"Gain and phase error against frequency ({run.name}, t_d = {n * run.frame_s * 1e3:.4g} ms)", _png(fig)))
    return out


def _colors(names):
    import matplotlib

    pal = list(matplotlib.colormaps["tab10"].colors) + list(matplotlib.colormaps["Dark2"].colors)
    return {p: pal[i % len(pal)] for i, p in enumerate(names)}


def _sensitivity_figure(ev):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = ev.summary(("gain_error_index", "effective_prediction_ms"))
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5))
    colors = _colors(ev.predictors)
    for p in ev.predictors:
        g = s[s.predictor == p].sort_values("delay_ms")
        if g.empty:
            continue
        ls = "--" if not P.get(p).causal else "-"
        axes[0].semilogy(g.delay_ms, g.gain_error_index_mean, ls, marker="o", ms=3, color=colors[p], label=p)
        if p != "none":  # its shortfall is t_d itself
            axes[1].plot(g.delay_ms, g.delay_ms - g.effective_prediction_ms_mean, ls, marker="o", ms=3,
                         color=colors[p], label=p)
    axes[0].set_xlabel("t_d (ms)")
    axes[0].set_ylabel("mean gain error index E")
    axes[1].set_xlabel("t_d (ms)")
    axes[1].set_ylabel("t_d - effective prediction (ms)")
    axes[0].set_title("gain error against delay (Sec. 5.3)", fontsize=9)
    axes[1].set_title("prediction shortfall against delay (Sec. 5.3)", fontsize=9)
    for ax in axes:
        ax.grid(alpha=0.3, which="both")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return _png(fig)


_CSS = """body{font-family:sans-serif;max-width:1250px;margin:auto;padding:1em;color:#222}
table{border-collapse:collapse;margin:0.5em 0 1.5em 0;font-size:0.85em}
td,th{border:1px solid #bbb;padding:2px 6px;text-align:right}th{background:#eee}
td.limit{background:#f4f4ff;font-style:italic}small{color:#666}img{max-width:100%}
.note{color:#444;font-size:0.9em}"""


def render_report(ev, runs, options=None, title="delaycomp offline evaluation"):
    """The report as an HTML string (figures embedded as base64 PNG)."""
    runs = list(runs)
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
             f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>"]
    fr = sorted({round(r.frame_s * 1e3, 4) for r in runs})
    parts.append(
        f"<p class='note'>{len(runs)} run(s), frame {', '.join(map(str, fr))} ms; predictors "
        f"{', '.join(ev.predictors)}; warm-up {'2 t_d + 1 s' if ev.config.get('warmup_s') is None else str(ev.config['warmup_s']) + ' s'}"
        f" excluded; spike threshold mu = {ev.config.get('spike_mu')}. Defaults: McFarland by sinusoidal tuning "
        f"with w0 = 6 pi rad/s; mcfarland-sr with mu = {P.SPIKE_MU}; adaptive predictors with their documented "
        f"defaults; state-space reference model "
        f"{html.escape(str((options or {}).get('reference_model') or 'the format plant (cphs2017-plant for cphs2017)'))}."
        f" Generated "
        f"{datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')}.</p>"
    )
    parts.append(
        "<p class='note'>Protocol (Sec. 5.2): y_p is computed causally from the recorded y, y' (and y'', u for the "
        "state-space predictor), delayed by t_d to give y_c, and compared with the undelayed y. "
        "<b>E</b> = sum (y_c - y)^2, Eq. (5.1), over the samples after the warm-up. Effective prediction by the "
        "report's method: fit y and y_c with a 4th-order polynomial plus 13 sinusoids and measure the shift. "
        "Italic columns are the oracles: least-squares optimal fixed coefficients fitted non-causally on the run "
        "itself, the limit of each family, not usable predictors.</p>"
    )
    for name, why in ev.unavailable().items():
        parts.append(f"<p class='note'>Not evaluated: <b>{html.escape(name)}</b>: {html.escape(why)}</p>")
    for run, r2 in ev.poor_fits().items():
        parts.append(f"<p class='note'>Run <b>{html.escape(run)}</b>: the smooth fit explains only {100 * r2:.0f} % "
                     "of y, so the report's effective-prediction method is unreliable there; read the alignment "
                     "method.</p>")
    tables = (
        ("Mean effective prediction (std), ms — report's fit method (Table 5.1 layout)", "effective_prediction_ms", "{:.1f}"),
        ("Mean effective prediction (std), ms — least-squares time alignment", "effective_prediction_align_ms", "{:.1f}"),
        ("Mean gain error index E, Eq. (5.1) (std) (Table 5.2 layout)", "gain_error_index", "{:.4g}"),
        ("Mean E normalized by the uncompensated E", "gain_error_normalized", "{:.3g}"),
        ("Mean E after removing the phase error (y aligned by least squares)", "gain_error_aligned", "{:.4g}"),
        ("Mean E between y_c and its smooth fit (report's separated gain error; includes the fit floor)", "gain_error_fit", "{:.4g}"),
        ("Mean spike count (frames with r_d >= mu per run)", "spike_count", "{:.1f}"),
        ("Mean largest spike ratio r_d, Eq. (4.1)", "max_spike_ratio", "{:.2f}"),
    )
    for cap, metric, fmt in tables:
        parts.append(f"<h3>{html.escape(cap)}</h3>")
        parts.append(_table_html(ev, metric, fmt))
    parts.append("<h2>Sensitivity to the delay (Sec. 5.3)</h2>")
    parts.append(_sensitivity_figure(ev))
    run, n = _pick(ev, runs)
    preds = [p for p in FIGURE_PREDICTORS if p in ev.predictors]
    for cap, img in _time_figures(run, n, preds, options or {}):
        parts.append(f"<h2>{html.escape(cap)}</h2>{img}")
    parts.append("</body></html>")
    return "\n".join(parts)


def write_report(ev, runs, path, options=None, title="delaycomp offline evaluation"):
    """Write :func:`render_report` to ``path`` (one self-contained HTML file)."""
    text = render_report(ev, runs, options=options, title=title)
    from pathlib import Path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)
    return path
