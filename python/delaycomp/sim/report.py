"""Self-contained HTML reports of closed-loop experiments (tables and figures inline)."""

from __future__ import annotations

import base64
import html
import io

import numpy as np

__all__ = ["figure_png", "experiment_figures", "experiment_section", "write_html"]

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
table{border-collapse:collapse;margin:1em 0;font-size:0.9em}
th,td{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f0f0f0} td:first-child,th:first-child{text-align:left}
img{max-width:100%} .note{color:#555;font-size:0.9em} code{background:#f4f4f4;padding:0 3px}
"""


def figure_png(fig):
    """A matplotlib figure as an inline ``<img>`` (base64 PNG); closes the figure."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight")
    plt.close(fig)
    return f'<img src="data:image/png;base64,{base64.b64encode(buf.getvalue()).decode()}">'


def _df_html(df, floatfmt="{:.4g}"):
    cols = list(df.columns)
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in cols)
    rows = []
    for r in df.itertuples(index=False):
        cells = []
        for v in r:
            if isinstance(v, (float, np.floating)):
                cells.append("" if not np.isfinite(v) else floatfmt.format(v))
            else:
                cells.append(html.escape(str(v)))
        rows.append("<tr>" + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(rows)}</table>"


def experiment_figures(result):
    """The figures of an :class:`~delaycomp.sim.experiment.ExperimentResult` as HTML."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..metrics import psd

    s = result.summary()
    out = []
    fig, axs = plt.subplots(1, 3, figsize=(13, 3.6))
    for c, g in s.groupby("compensator", sort=False):
        axs[0].plot(g.delay_ms, g.rmse_deg, "o-", label=c)
        axs[1].plot(g.delay_ms, g.phase_margin_deg, "o-", label=c)
        axs[2].plot(g.delay_ms, g.band_power, "o-", label=c)
    base = s[(s.delay_frames == 0)].rmse_deg.mean()
    axs[0].axhline(1.2 * base, color="k", ls=":", lw=1, label="+20 % of 0 ms")
    axs[0].set(xlabel="added visual delay (ms)", ylabel="tracking RMSE (deg)", title="Tracking error")
    axs[1].set(xlabel="added visual delay (ms)", ylabel="phase margin (deg)", title="Phase margin from data")
    lo, hi = result.band_hz
    axs[2].set(xlabel="added visual delay (ms)", ylabel="stick PSD in band", title=f"Stick power {lo}-{hi} Hz")
    axs[0].legend(fontsize=8)
    for a in axs:
        a.grid(alpha=0.3)
    out.append(figure_png(fig))
    # Time histories and stick PSD at the delay nearest 200 ms.
    frames = sorted({k[1] for k in result.examples})
    if frames:
        target = int(round(0.2 / result.setup.frame_s))
        n = min(frames, key=lambda f: abs(f - target))
        fig, axs = plt.subplots(1, 2, figsize=(13, 3.6))
        for (c, f), r in result.examples.items():
            if f != n:
                continue
            w = r.window
            sl = slice(w.start, min(w.start + int(15 / r.frame_s), r.t.size))
            axs[0].plot(r.t[sl], np.degrees(r.y[sl]), lw=1, label=c)
            fr, p = psd(r.u[w], r.frame_s, nperseg=1024)
            axs[1].semilogy(fr, p, lw=1, label=c)
        if (("none", 0) in result.examples):
            r0 = result.examples[("none", 0)]
            w = r0.window
            sl = slice(w.start, min(w.start + int(15 / r0.frame_s), r0.t.size))
            axs[0].plot(r0.t[sl], np.degrees(r0.command[sl]), "k--", lw=1, label="command")
        axs[0].set(xlabel="t (s)", ylabel="angle (deg)", title=f"Time history, {n * result.setup.frame_s * 1e3:.0f} ms")
        axs[1].set(xlabel="f (Hz)", ylabel="stick PSD (1/Hz)", xlim=(0, 5), title="Stick PSD")
        axs[1].axvspan(lo, hi, color="y", alpha=0.2)
        for a in axs:
            a.grid(alpha=0.3)
            a.legend(fontsize=8)
        out.append(figure_png(fig))
    return "\n".join(out)


def experiment_section(result, title="Closed-loop comparison"):
    """HTML of the experiment's summary table, the 20 % verdict and the figures."""
    s = result.summary()
    restored = result.restored(200.0)
    st = result.setup
    desc = (f"Aircraft <code>{html.escape(st.aircraft)}</code>, task <code>{html.escape(result.task)}</code>, "
            f"frame {st.frame_s * 1e3:.4g} ms (JSBSim {st.substeps} steps per frame), pilot "
            f"<code>{st.pilot}</code> (crossover {st.wc_rad_s} rad/s, tau_e {st.pilot_delay_s} s, "
            f"T_N {st.neuromuscular_s} s, remnant {st.remnant_ratio:g} of control power), seeds "
            f"{sorted(set(result.table.seed))}.")
    verdict = ", ".join(f"{k} ({v:.2f})" for k, v in restored.items()) or "none"
    return (f"<h2>{html.escape(title)}</h2><p>{desc}</p>"
            f"<p>Within 20 % of the undelayed RMSE at 200 ms: <b>{html.escape(verdict)}</b>.</p>"
            + _df_html(s) + experiment_figures(result))


def write_html(path, title, sections):
    """Write one self-contained HTML file from a list of HTML section strings."""
    body = "\n".join(sections)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
                 f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>{body}</body></html>")
