"""The effect of added delay on the pilot-aircraft loop (Sec. 2.1): margins per delay and Figs. 2.4-2.6.

Fig. 2.4 (open-loop Bode) and Fig. 2.5 (closed-loop steps) show the loop of Fig. 2.3
(pilot Eq. (2.10), aircraft Eq. (2.11)) with 0, 200 and 400 ms added; Fig. 2.6 the steps
of System I and System II (w_n = 1.95 rad/s) with 0, 150 and 300 ms. The report reads
them by the phase margin alone (Eq. (2.12)); :func:`delay_margins` puts the gain margin
beside it, from python-control's ``stability_margins`` on the loop's exact frequency
response (an FRD with the delays as exponentials; a rational model with high-order Pade
delays overflows python-control's polynomial root search): a loop whose phase margin looks
comfortable can be a fraction of a dB from instability.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import control
import numpy as np

from ._validate import nonnegative
from .compare import Comparison, _continuous_curve
from .errors import DesignError
from .loop import Loop, aircraft_model, pilot_model

__all__ = [
    "SYSTEM_WN_RAD_S",
    "DelayMargins",
    "delay_margins",
    "StepMetrics",
    "step_metrics",
    "delay_comparison",
    "systems_comparison",
    "SystemsComparison",
]

#: Aircraft natural frequency of Systems I and II (Table 2.1), rad/s.
SYSTEM_WN_RAD_S = {"I": 1.8788, "II": 1.95}

#: Frequency grid of the FRD in :func:`delay_margins` (rad/s): python-control
#: interpolates between its points.
DEFAULT_W_RAD_S = np.logspace(-2, 2, 4000)


def _system(system):
    if system not in SYSTEM_WN_RAD_S:
        raise DesignError(f"system must be 'I' or 'II', got {system!r}")
    return Loop(pilot_model() * aircraft_model(SYSTEM_WN_RAD_S[system]))


@dataclass(frozen=True)
class DelayMargins:
    """Stability margins of the Fig. 2.3 loop with one added delay.

    Attributes
    ----------
    delay_s : float
        Added transport delay t_d.
    system : str
        'I' or 'II'.
    crossover_rad_s, phase_margin_deg : float
        Gain crossover and phase margin (python-control).
    phase_crossover_rad_s, gain_margin_db : float
        Phase crossover (-180 deg) and gain margin, dB (inf: no phase crossover).
    max_added_delay_s : float
        PM / w_c (Eq. (2.12)): further delay the loop tolerates.
    stable : bool
        Closed-loop stability (:meth:`delaycomp.loop.Loop.stable`: poles of a
        high-order Pade model).
    method : str
    """

    delay_s: float
    system: str
    crossover_rad_s: float
    phase_margin_deg: float
    phase_crossover_rad_s: float
    gain_margin_db: float
    max_added_delay_s: float
    stable: bool
    method: str

    def to_dict(self):
        return asdict(self)


def delay_margins(delay_s, system="I", w_rad_s=None):
    """Gain and phase margins of the loop of Fig. 2.3 with ``delay_s`` added.

    ``control.stability_margins`` of ``control.frd`` of the exact open loop
    ``L(jw) = P(jw) e^{-jw (0.3 + t_d)}`` (:meth:`delaycomp.loop.Loop.open_loop`).

    Parameters
    ----------
    delay_s : float
        Added delay t_d, s (>= 0).
    system : {'I', 'II'}, optional
        Table 2.1's System I (Eq. (2.11)) or II (w_n = 1.95 rad/s).
    w_rad_s : array_like, optional
        Frequency grid of the FRD (default 4000 points, 0.01-100 rad/s).

    Returns
    -------
    DelayMargins

    Examples
    --------
    >>> m = delay_margins(0.4)
    >>> round(m.phase_margin_deg, 1), round(m.gain_margin_db, 2)
    (26.0, 1.03)
    """
    td = nonnegative("delay_s", delay_s)
    w = DEFAULT_W_RAD_S if w_rad_s is None else np.asarray(w_rad_s, dtype=float).reshape(-1)
    if w.size < 10 or not np.all(np.isfinite(w)) or np.any(w <= 0) or np.any(np.diff(w) <= 0):
        raise DesignError("w_rad_s must be at least 10 increasing positive frequencies")
    loop = _system(system).with_delay(td)
    gm, pm, _sm, wpc, wgc, _wms = control.stability_margins(control.frd(loop.open_loop(w), w))
    gm_db = 20 * math.log10(gm) if np.isfinite(gm) and gm > 0 else math.inf
    method = f"control.stability_margins of control.frd(exact L, {w.size} points {w[0]:.3g}-{w[-1]:.3g} rad/s)"
    return DelayMargins(td, system, float(wgc), float(pm), float(wpc), float(gm_db),
                        math.radians(float(pm)) / float(wgc), loop.stable(), method)


@dataclass(frozen=True)
class StepMetrics:
    """Closed-loop step response summary.

    Attributes
    ----------
    overshoot_pct : float
        Peak above the final value 1, percent of 1.
    rise_time_s : float
        10 % to 90 % of 1 (first crossings).
    peak_time_s : float
    settling_time_s : float
        Last time outside 1 +- 5 % (inf if it has not settled within the record).
    """

    overshoot_pct: float
    rise_time_s: float
    peak_time_s: float
    settling_time_s: float

    def to_dict(self):
        return asdict(self)


def step_metrics(t_s, y, band=0.05):
    """Overshoot, rise, peak and settling times of a unit-step response (final value 1).

    Parameters
    ----------
    t_s, y : array_like
        Time and response.
    band : float, optional
        Settling band (default 5 %).

    Returns
    -------
    StepMetrics
    """
    t = np.asarray(t_s, float)
    y = np.asarray(y, float)

    def first(level):
        i = np.flatnonzero(y >= level)
        return float(t[i[0]]) if i.size else math.inf

    k = int(np.argmax(y))
    out = np.flatnonzero(np.abs(y - 1.0) > band)
    if out.size == 0:
        settle = 0.0
    elif out[-1] == y.size - 1:
        settle = math.inf
    else:
        settle = float(t[out[-1] + 1])
    return StepMetrics(float(100 * (y[k] - 1.0)), first(0.9) - first(0.1), float(t[k]), settle)


def _margins_note(label, m):
    return (f"{label}: w_c {m.crossover_rad_s:.3f} rad/s, PM {m.phase_margin_deg:.1f} deg, "
            f"w_180 {m.phase_crossover_rad_s:.3f} rad/s, GM {m.gain_margin_db:.2f} dB"
            f"{'' if m.stable else ' (unstable)'}")


def _step_note(label, c):
    if not c.stable:
        return f"{label}: unstable"
    s = step_metrics(c.t_s, c.y)
    settle = (f"settles (5 %) at {s.settling_time_s:.2f} s" if math.isfinite(s.settling_time_s)
              else f"not settled (5 %) within {c.t_s[-1]:g} s")
    return (f"{label}: overshoot {s.overshoot_pct:.1f} %, rise {s.rise_time_s:.2f} s, "
            f"peak at {s.peak_time_s:.2f} s, {settle}")


def delay_comparison(delays_s=(0.0, 0.2, 0.4), system="I"):
    """The uncompensated loop with several added delays: Figs. 2.4 (Bode) and 2.5 (steps).

    Parameters
    ----------
    delays_s : sequence of float, optional
        Added delays (default the report's 0, 200 and 400 ms).
    system : {'I', 'II'}, optional

    Returns
    -------
    Comparison
        One curve per delay (the first is the reference of the tracking
        errors); ``notes`` hold each delay's margins (:func:`delay_margins`)
        and step metrics (:func:`step_metrics`).
    """
    delays = [nonnegative("delays_s", d) for d in delays_s]
    if not delays:
        raise DesignError("delays_s needs at least one delay")
    base = _system(system)
    styles = ("-", "--", "-.", ":")
    curves, notes = [], []
    for i, d in enumerate(delays):
        label = f"{d * 1e3:.0f} ms"
        c = _continuous_curve(label, base.with_delay(d), style=styles[i % 4])
        curves.append(c)
        notes.append(_margins_note(label, delay_margins(d, system)))
        notes.append(_step_note(label, c))
    name = "delay-" + "-".join(f"{d * 1e3:.0f}" for d in delays) + "ms" + ("" if system == "I" else "-ii")
    return Comparison(name, f"System {system} with added delay", "Figs. 2.4-2.5", tuple(curves),
                      reference=curves[0].label, notes=tuple(notes))


@dataclass(frozen=True)
class SystemsComparison(Comparison):
    """Fig. 2.6: the steps of System I (upper panel) and System II (lower panel)."""

    def plot(self, fig=None):
        """Two panels of closed-loop step responses, one per system."""
        if fig is None:
            from matplotlib.figure import Figure

            fig = Figure(figsize=(8, 7), constrained_layout=True)
        axes = fig.subplots(2, 1, sharex=True)
        for ax, system in zip(axes, ("I", "II")):
            for c in self.curves:
                if not c.label.startswith(f"System {system},"):
                    continue
                lab = c.label.split(", ", 1)[1]
                if c.stable:
                    ax.plot(c.t_s, c.y, c.style, label=lab)
                else:
                    ax.plot([], [], c.style, label=f"{lab} (unstable)")
            ax.set_title(f"System {system} (w_n = {SYSTEM_WN_RAD_S[system]} rad/s)")
            ax.set_ylabel("y")
            ax.set_ylim(-0.5, 2.0)
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=8, loc="lower right")
        axes[-1].set_xlabel("time (s)")
        fig.suptitle(f"{self.title} ({self.figure} of NASA/CR-2007-215095)")
        return fig


def systems_comparison(delays_s=(0.0, 0.15, 0.3)):
    """System I against System II with added delays: Fig. 2.6.

    Parameters
    ----------
    delays_s : sequence of float, optional
        Added delays (default the report's 0, 150 and 300 ms).

    Returns
    -------
    SystemsComparison
        Curves ``"System I, 0 ms"``, ...; ``notes`` hold margins and step metrics.
    """
    delays = [nonnegative("delays_s", d) for d in delays_s]
    if not delays:
        raise DesignError("delays_s needs at least one delay")
    styles = ("-", "--", "-.", ":")
    curves, notes = [], []
    for system in ("I", "II"):
        base = _system(system)
        for i, d in enumerate(delays):
            label = f"System {system}, {d * 1e3:.0f} ms"
            c = _continuous_curve(label, base.with_delay(d), style=styles[i % 4])
            curves.append(c)
            notes.append(_margins_note(label, delay_margins(d, system)))
            notes.append(_step_note(label, c))
    name = "systems-" + "-".join(f"{d * 1e3:.0f}" for d in delays) + "ms"
    return SystemsComparison(name, "Systems I and II with added delay", "Fig. 2.6", tuple(curves),
                             reference=curves[0].label, notes=tuple(notes))
