"""Compensator comparisons in the pilot-aircraft loop: Figs. 3.4-3.7, 3.13-3.15 and 4.3-4.4 as data and figures."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import control
import numpy as np

from ._validate import positive
from .errors import DelaycompError
from .loop import (
    DiscreteLoop,
    Loop,
    LoopAnalysis,
    aircraft_model,
    mcfarland_compensator,
    pilot_model,
)

__all__ = [
    "RICARD_TAU_D_S",
    "ComparisonUnavailable",
    "Curve",
    "Comparison",
    "tracking_error",
    "leadlag_comparison",
    "mcfarland_comparison",
    "sobiski_comparison",
    "all_comparison",
    "fdls_comparison",
    "plot_comparison",
    "COMPARISONS",
]

#: Ricard's denominator time constants, Table 3.2 (tau_n = t_d).
RICARD_TAU_D_S = {0.2: 0.1859, 0.4: 0.2105, 0.8: 0.1695}


class ComparisonUnavailable(DelaycompError):
    """A comparison needs a design function that is not available (yet)."""


@dataclass(frozen=True)
class Curve:
    """One loop of a comparison: its open-loop response, step response and analysis.

    ``open_loop`` is L at ``w_rad_s`` (complex; for a sampled loop at
    z = e^{jwT}); ``y`` the closed-loop step response of the aircraft
    output at ``t_s``.
    """

    label: str
    w_rad_s: np.ndarray
    open_loop: np.ndarray
    t_s: np.ndarray
    y: np.ndarray
    analysis: LoopAnalysis | None = None
    stable: bool = True
    style: str = "-"

    def to_dict(self):
        return {
            "label": self.label,
            "stable": self.stable,
            "analysis": None if self.analysis is None else self.analysis.to_dict(),
        }


@dataclass(frozen=True)
class Comparison:
    """A set of loops to compare, with the report figure they reproduce."""

    name: str
    title: str
    figure: str
    curves: tuple
    reference: str = "undelayed"
    notes: tuple = field(default_factory=tuple)

    def curve(self, label):
        """The curve with this label."""
        for c in self.curves:
            if c.label == label:
                return c
        raise KeyError(label)

    def tracking_errors(self, t_end_s=10.0):
        """RMS step-tracking error of every curve against the reference curve, see :func:`tracking_error`."""
        ref = self.curve(self.reference)
        return {c.label: tracking_error(c, ref, t_end_s) for c in self.curves if c.label != self.reference}

    def to_dict(self):
        return {
            "name": self.name,
            "title": self.title,
            "figure": self.figure,
            "curves": [c.to_dict() for c in self.curves],
            "tracking_rms": self.tracking_errors(),
            "notes": list(self.notes),
        }

    def plot(self, fig=None):
        """Bode diagram (magnitude, phase) of the open loops and the step responses."""
        return plot_comparison(self, fig)


def tracking_error(curve, reference, t_end_s=10.0):
    """RMS difference of two closed-loop step responses over [0, t_end_s].

    The metric of the tracking claims: e = sqrt(mean((y - y_ref)^2)) on the
    reference's time grid (``curve`` interpolated linearly onto it). An
    unstable loop gives inf.
    """
    if not curve.stable:
        return math.inf
    t = reference.t_s[reference.t_s <= t_end_s + 1e-12]
    y = np.interp(t, curve.t_s, curve.y)
    yr = np.interp(t, reference.t_s, reference.y)
    e = float(np.sqrt(np.mean((y - yr) ** 2)))
    return e if np.isfinite(e) else math.inf


# --------------------------------------------------------------------------- builders

_W = np.logspace(-1, 1.5, 600)
_T_END = 10.0


def _continuous_curve(label, loop, w=_W, style="-", pade_order=6, analyze=True):
    stable = loop.stable()
    step = loop.step(np.linspace(0, _T_END, 1001), pade_order=pade_order)
    a = loop.analyze(direct_method="nyquist") if analyze else None
    return Curve(label, w, loop.open_loop(w), step.t, step.y, a, stable, style)


def _discrete_curve(label, loop, style="-", analyze=True):
    nyq = math.pi / loop.frame_s
    w = _W[_W < nyq]
    stable = loop.stable()
    step = loop.step(_T_END)
    a = loop.analyze(direct=False) if analyze else None
    return Curve(label, w, loop.open_loop(w), step.t, step.y, a, stable, style)


def _ricard_tau_d(delay_s, ricard_tau_d_s):
    if ricard_tau_d_s is not None:
        return positive("ricard_tau_d_s", ricard_tau_d_s)
    for k, v in RICARD_TAU_D_S.items():
        if abs(k - delay_s) < 1e-9:
            return v
    return None


def leadlag_comparison(delay_s, wc_rad_s=2.0, eta=0.5, ricard_tau_d_s=None, plant=None):
    """Lead/lag in front of the delay, Figs. 3.4-3.5.

    Curves: undelayed, delayed, modified Crane (Eq. (3.7)) with unity gain,
    modified Crane with the gain that puts the loop's crossover back at w_c
    (Fig. 3.4's dotted curve: the report's 0.833 at 400 ms; 0.865 here), and Ricard (Table 3.2, when t_d is 0.2, 0.4 or 0.8 s
    or ``ricard_tau_d_s`` is given). Continuous loop, exact delays in the
    frequency domain, Pade-6 in the step responses.
    """
    from .leadlag import crane_modified, ricard

    td = positive("delay_s", delay_s)
    P = plant
    curves = [
        _continuous_curve("undelayed", Loop(P)),
        _continuous_curve(f"delayed {td * 1e3:.0f} ms", Loop(P, delay_s=td), style="--"),
    ]
    d = crane_modified(td, wc_rad_s, eta=eta)
    curves.append(_continuous_curve("Crane mod. k=1", Loop(P, delay_s=td, compensator=d.tf()), style="-."))
    # Fig. 3.4's dotted curve: the filter gain that moves the loop's crossover back to w_c.
    k = 1.0 / abs(Loop(P, delay_s=td, compensator=d.tf()).open_loop(wc_rad_s)[0])
    curves.append(_continuous_curve(f"Crane mod. k={k:.3f} (w_c = {wc_rad_s:g} rad/s)",
                                    Loop(P, delay_s=td, compensator=k * d.tf()), style="-."))
    tdr = _ricard_tau_d(td, ricard_tau_d_s)
    notes = []
    if tdr is not None:
        r = ricard(td, tdr)
        curves.append(_continuous_curve(f"Ricard tau_d={tdr}", Loop(P, delay_s=td, compensator=r.tf()), style=":"))
    else:
        notes.append(f"no Ricard time constant for t_d = {td} s (Table 3.2 has 0.2, 0.4, 0.8 s)")
    return Comparison(f"leadlag-{td * 1e3:.0f}ms", f"Lead/lag compensation of {td * 1e3:.0f} ms", "Figs. 3.4-3.5",
                      tuple(curves), notes=tuple(notes))


def _leadlag_discrete(td, T, wc_rad_s, eta):
    from .leadlag import crane_modified, discretize_leadlag

    d = crane_modified(td, wc_rad_s, eta=eta)
    b, a = discretize_leadlag(d.tau_n, d.tau_d, T, k=d.k)
    return control.tf(b, a, T)


def mcfarland_comparison(delay_s, frame_s=0.016, w0_rad_s=6 * math.pi, wc_rad_s=2.0, eta=0.5, plant=None):
    """McFarland against lead/lag in the sampled loop, Figs. 3.6-3.7.

    The loop is discretized with a ZOH at T (:class:`DiscreteLoop`, exact
    pilot and transport delays); McFarland's v is the sampled rate of the
    aircraft output. Curves: undelayed, delayed, McFarland (sinusoidal
    tuning, Eqs. (3.14)-(3.16)), modified Crane lead/lag (Tustin).
    """
    from .mcfarland import sinusoidal_tuning

    td = positive("delay_s", delay_s)
    T = positive("frame_s", frame_s)
    m = sinusoidal_tuning(td, T, w0_rad_s)
    curves = [
        _discrete_curve("undelayed", DiscreteLoop(plant, delay_s=0.0, frame_s=T)),
        _discrete_curve(f"delayed {td * 1e3:.0f} ms", DiscreteLoop(plant, delay_s=td, frame_s=T), style="--"),
        _discrete_curve("McFarland", DiscreteLoop(plant, delay_s=td, frame_s=T, compensator=mcfarland_compensator(m.b, T)), style="-."),
        _discrete_curve("lead/lag (Crane mod.)", DiscreteLoop(plant, delay_s=td, frame_s=T, compensator=_leadlag_discrete(td, T, wc_rad_s, eta)), style=":"),
    ]
    return Comparison(f"mcfarland-{td * 1e3:.0f}ms", f"McFarland compensation of {td * 1e3:.0f} ms (T = {T * 1e3:.0f} ms)",
                      "Figs. 3.6-3.7", tuple(curves), notes=(f"b = {tuple(round(x, 4) for x in m.b)}",))


def _sobiski_predictor(P, td):
    """The Sobiski/Cardullo predictor u -> y_p of delaycomp.statespace."""
    try:
        from .statespace import sobiski_cardullo
    except ImportError as e:
        raise ComparisonUnavailable(
            f"delaycomp.statespace.sobiski_cardullo is not available ({e}); skipping the Sobiski/Cardullo comparison"
        ) from None
    import warnings

    from .stm import AccuracyWarning

    with warnings.catch_warnings():
        # stm's a-priori error bound for expm is pessimistic (1e-10 level) for this 10-state model.
        warnings.simplefilter("ignore", AccuracyWarning)
        return sobiski_cardullo(P, td).compensated()


def _pade_plant(plant, pilot_pade_order):
    if plant is not None:
        return control.ss(plant)
    return control.ss(pilot_model(delay="pade", pade_order=pilot_pade_order) * aircraft_model())


def sobiski_comparison(delay_s, plant=None, pilot_pade_order=2):
    """Sobiski/Cardullo prediction before the delay (Fig. 3.12), Figs. 3.13-3.14.

    The predictor of ``delaycomp.statespace.sobiski_cardullo`` on the
    rational plant (pilot delay as Pade of ``pilot_pade_order``), in
    Sobiski's place in the loop; the added delay stays exact. Raises
    :class:`ComparisonUnavailable` if that module is missing.
    """
    td = positive("delay_s", delay_s)
    P = _pade_plant(plant, pilot_pade_order)
    pred = _sobiski_predictor(P, td)
    curves = [
        _continuous_curve("undelayed", Loop(P, pilot_delay_s=0.0)),
        _continuous_curve(f"delayed {td * 1e3:.0f} ms", Loop(P, pilot_delay_s=0.0, delay_s=td), style="--"),
        _continuous_curve("Sobiski/Cardullo", Loop(P, pilot_delay_s=0.0, delay_s=td, compensator=pred, placement="sobiski"), style="-."),
    ]
    return Comparison(f"sobiski-{td * 1e3:.0f}ms", f"Sobiski/Cardullo compensation of {td * 1e3:.0f} ms",
                      "Figs. 3.13-3.14", tuple(curves),
                      notes=(f"pilot delay as Pade-{pilot_pade_order} inside the predictor's model",))


def all_comparison(delay_s=0.2, frame_s=0.016, wc_rad_s=2.0, eta=0.5):
    """Lead/lag, McFarland and Sobiski/Cardullo side by side, Fig. 3.15.

    Lead/lag and Sobiski/Cardullo in the continuous loop (Pade-6 steps),
    McFarland in the sampled loop at ``frame_s``. Sobiski/Cardullo is left
    out with a note if ``delaycomp.statespace`` is missing.
    """
    from .leadlag import crane_modified
    from .mcfarland import sinusoidal_tuning

    td = positive("delay_s", delay_s)
    T = positive("frame_s", frame_s)
    d = crane_modified(td, wc_rad_s, eta=eta)
    m = sinusoidal_tuning(td, T)
    curves = [
        _continuous_curve("undelayed", Loop()),
        _continuous_curve(f"delayed {td * 1e3:.0f} ms", Loop(delay_s=td), style="--"),
        _continuous_curve("lead/lag (Crane mod.)", Loop(delay_s=td, compensator=d.tf()), style=":"),
        _discrete_curve("McFarland", DiscreteLoop(delay_s=td, frame_s=T, compensator=mcfarland_compensator(m.b, T)), style="-."),
    ]
    notes = []
    try:
        P = _pade_plant(None, 2)
        pred = _sobiski_predictor(P, td)
        curves.append(_continuous_curve("Sobiski/Cardullo", Loop(P, pilot_delay_s=0.0, delay_s=td, compensator=pred, placement="sobiski"), style="-"))
    except ComparisonUnavailable as e:
        notes.append(str(e))
    return Comparison(f"all-{td * 1e3:.0f}ms", f"Three compensators, {td * 1e3:.0f} ms", "Fig. 3.15", tuple(curves), notes=tuple(notes))


def fdls_comparison(delay_s=0.2, frame_s=0.016, w_rad_s=None):
    """McFarland by frequency-domain least squares against sinusoidal tuning, Figs. 4.3-4.4.

    Coefficients from ``delaycomp.adaptive.fd_least_squares`` (Eqs. (4.3)-(4.9)
    as corrected) and ``delaycomp.mcfarland.sinusoidal_tuning``, both in the
    sampled loop. Raises :class:`ComparisonUnavailable` if the former is missing.
    """
    from .mcfarland import sinusoidal_tuning

    try:
        from .adaptive import fd_least_squares
    except ImportError as e:
        raise ComparisonUnavailable(
            f"delaycomp.adaptive.fd_least_squares is not available ({e}); skipping the FD-LS comparison"
        ) from None
    td = positive("delay_s", delay_s)
    T = positive("frame_s", frame_s)
    bs = sinusoidal_tuning(td, T).b
    fd = fd_least_squares(td, T) if w_rad_s is None else fd_least_squares(td, T, w_rad_s)
    bl = tuple(float(x) for x in fd.b)
    curves = [
        _discrete_curve("undelayed", DiscreteLoop(delay_s=0.0, frame_s=T)),
        _discrete_curve(f"delayed {td * 1e3:.0f} ms", DiscreteLoop(delay_s=td, frame_s=T), style="--"),
        _discrete_curve("McFarland (sinusoidal)", DiscreteLoop(delay_s=td, frame_s=T, compensator=mcfarland_compensator(bs, T)), style=":"),
        _discrete_curve("McFarland (FD least squares)", DiscreteLoop(delay_s=td, frame_s=T, compensator=mcfarland_compensator(bl, T)), style="-."),
    ]
    return Comparison(f"fdls-{td * 1e3:.0f}ms", f"McFarland designs, {td * 1e3:.0f} ms", "Figs. 4.3-4.4", tuple(curves),
                      notes=(f"sinusoidal b = {tuple(round(x, 4) for x in bs)}", f"FD-LS b = {tuple(round(x, 4) for x in bl)}"))


#: Name -> builder, as used by ``delaycomp loop compare --compensator``.
COMPARISONS = {
    "leadlag": leadlag_comparison,
    "mcfarland": mcfarland_comparison,
    "sobiski": sobiski_comparison,
    "all": all_comparison,
    "fdls": fdls_comparison,
}


# --------------------------------------------------------------------------- figure


def plot_comparison(comp, fig=None):
    """A matplotlib figure: open-loop magnitude and phase (left), closed-loop steps (right).

    Returns the ``matplotlib.figure.Figure`` (created without pyplot, so no
    GUI backend is needed); the caller saves it.
    """
    if fig is None:
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11, 6.5), constrained_layout=True)
    gs = fig.add_gridspec(2, 2)
    ax_m = fig.add_subplot(gs[0, 0])
    ax_p = fig.add_subplot(gs[1, 0], sharex=ax_m)
    ax_s = fig.add_subplot(gs[:, 1])
    for c in comp.curves:
        mag = 20 * np.log10(np.abs(c.open_loop))
        ph = np.degrees(np.unwrap(np.angle(c.open_loop)))
        ax_m.semilogx(c.w_rad_s, mag, c.style, label=c.label)
        ax_p.semilogx(c.w_rad_s, ph, c.style, label=c.label)
        lab = c.label if c.stable else f"{c.label} (unstable)"
        if c.stable:
            ax_s.plot(c.t_s, c.y, c.style, label=lab)
        else:
            ax_s.plot([], [], c.style, label=lab)
    ax_m.axhline(0, color="0.6", lw=0.8)
    ax_p.axhline(-180, color="0.6", lw=0.8)
    ax_m.set_ylabel("|L| (dB)")
    ax_p.set_ylabel("phase of L (deg)")
    ax_p.set_xlabel("frequency (rad/s)")
    ax_p.set_ylim(max(-900, ax_p.get_ylim()[0]), ax_p.get_ylim()[1])
    ax_m.set_ylim(-40, 40)
    ax_m.set_title("open loop")
    ax_s.set_title("closed-loop step response (aircraft output y)")
    ax_s.set_xlabel("time (s)")
    ax_s.set_ylabel("y")
    ax_s.set_ylim(-0.5, 2.0)
    for ax in (ax_m, ax_p, ax_s):
        ax.grid(True, which="both", alpha=0.3)
    ax_s.legend(fontsize=8, loc="lower right")
    fig.suptitle(f"{comp.title} ({comp.figure} of NASA/CR-2007-215095)")
    return fig
