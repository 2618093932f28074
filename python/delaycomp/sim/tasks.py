"""Piloting tasks: sum-of-sines tracking (roll, pitch), bank-to-bank, the offset approach
of Sec. 2.3 and disturbance rejection in turbulence."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .._validate import positive
from ..errors import DesignError
from .aircraft import Turbulence

__all__ = [
    "SumOfSines",
    "standard_forcing",
    "Task",
    "OffsetApproach",
    "make_task",
    "TASKS",
    "FORCING_K",
    "FORCING_PERIOD_S",
]

#: Cycles of each component over the forcing period: primes, so no component is a
#: harmonic of another (the quasi-random, non-harmonic forcing of tracking experiments).
FORCING_K = (2, 5, 11, 13, 17, 23, 37, 59, 97)
#: Forcing (measurement) period in seconds: w_i = 2 pi k_i / 40 s, i.e. 0.314 to 15.2 rad/s.
FORCING_PERIOD_S = 40.0
#: Fixed phases (rad) of the components, drawn once with numpy.random.default_rng(0) and
#: frozen here (``np.round(default_rng(0).uniform(0, 2 pi, 9), 4)``) so the task does not
#: depend on numpy's generator.
FORCING_PHASES = (4.0021, 1.6951, 0.2574, 0.1038, 5.1099, 5.735, 3.8116, 4.5836, 3.4157)
#: Lead-in before the measurement window, s (the forcing fades in over it).
LEAD_IN_S = 5.0


@dataclass(frozen=True)
class SumOfSines:
    """``r(t) = sum_i A_i sin(w_i t + phi_i)``, ``w_i = 2 pi k_i / period_s``.

    Every component completes a whole number of cycles over ``period_s``, so the DFT of a
    window of that length has each component in one bin (no leakage).
    """

    k: tuple
    amplitude: tuple
    phase_rad: tuple
    period_s: float

    @property
    def w_rad_s(self):
        """Component frequencies (rad/s)."""
        return 2 * np.pi * np.asarray(self.k, dtype=float) / self.period_s

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        w = self.w_rad_s
        return np.sum(np.asarray(self.amplitude)[:, None] * np.sin(w[:, None] * t[None, :] + np.asarray(self.phase_rad)[:, None]), axis=0)

    @property
    def rms(self):
        """RMS over a period: ``sqrt(sum A_i^2 / 2)``."""
        return float(np.sqrt(np.sum(np.square(self.amplitude)) / 2))

    def describe(self):
        """JSON-able description."""
        return {
            "k": list(self.k),
            "period_s": self.period_s,
            "w_rad_s": [round(float(x), 6) for x in self.w_rad_s],
            "amplitude_rad": [float(a) for a in self.amplitude],
            "phase_rad": [float(p) for p in self.phase_rad],
            "rms_rad": self.rms,
        }


def standard_forcing(rms_deg=3.0, k=FORCING_K, period_s=FORCING_PERIOD_S, phases=FORCING_PHASES,
                     break_rad_s=1.5):
    """The standard quasi-random forcing function of this package.

    Amplitudes follow a second-order low-pass, ``A_i ~ 1/|1 + j w_i/w_b|^2`` with
    ``w_b = break_rad_s`` (most power below crossover, as in classical tracking
    experiments), scaled to the given RMS.

    ======  =====  =======  ==========
    k_i     w_i    A_i/A_1  (default)
    ======  =====  =======  ==========
    2       0.314  1.000
    5       0.785  0.819
    11      1.728  0.449
    13      2.042  0.366
    17      2.670  0.250
    23      3.613  0.153
    37      5.812  0.065
    59      9.268  0.027
    97      15.24  0.010
    ======  =====  =======  ==========
    """
    positive("rms_deg", rms_deg)
    w = 2 * np.pi * np.asarray(k, dtype=float) / period_s
    a = 1.0 / (1.0 + (w / break_rad_s) ** 2)
    a = a * math.radians(rms_deg) / np.sqrt(np.sum(a**2) / 2)
    return SumOfSines(tuple(int(x) for x in k), tuple(float(x) for x in a), tuple(phases[: len(k)]), float(period_s))


@dataclass(frozen=True)
class OffsetApproach:
    """The offset approach (sidestep) of Sec. 2.3 (Middendorf et al.): lined up with one
    runway, the pilot transitions to a parallel one ``offset_ft`` to the side.

    The pilot's outer loop turns lateral error into a bank command,
    ``phi_c = clip((w^2 e_y - 2 zeta w y') / g, +-max_bank)``, a second-order lateral
    response of natural frequency ``w_rad_s`` and damping ``zeta`` (g tan phi ~ g phi is the
    lateral acceleration), changed at most ``max_roll_rate_rad_s`` per second; it acts on
    the displayed (delayed) position.
    """

    offset_ft: float = 800.0
    start_s: float = 3.0
    w_rad_s: float = 0.15
    zeta: float = 0.8
    max_bank_rad: float = math.radians(20.0)
    max_roll_rate_rad_s: float = math.radians(10.0)

    def gains(self):
        """(K_y rad/ft, K_v rad/(ft/s))."""
        g = 32.174
        return self.w_rad_s**2 / g, 2 * self.zeta * self.w_rad_s / g


@dataclass(frozen=True)
class Task:
    """A piloting task.

    Attributes
    ----------
    name : str
    axis : {'roll', 'pitch'}
        The task axis: its visual path carries the delay and the compensator; the other
        axis is a regulator holding trim.
    duration_s : float
    lead_in_s : float
        Excluded from the metrics (transients, fade-in).
    command : callable or None
        ``command(t) -> rad`` for the task axis, added to the trim angle; None for 0.
    forcing : SumOfSines or None
        The forcing function of a tracking task (for the crossover estimate).
    offset : OffsetApproach or None
    turbulence : Turbulence or None
    """

    name: str
    axis: str
    duration_s: float
    lead_in_s: float = 0.0
    command: object = None
    forcing: SumOfSines | None = None
    offset: OffsetApproach | None = None
    turbulence: Turbulence | None = None
    info: dict = field(default_factory=dict)
    #: Mid-run changes (:class:`delaycomp.sim.events.Event`), fired by the loop.
    events: tuple = ()

    def commands(self, t):
        """The task axis's command at the times t (rad, relative to trim)."""
        t = np.asarray(t, dtype=float)
        return np.zeros_like(t) if self.command is None else np.asarray(self.command(t), dtype=float)

    def describe(self):
        """JSON-able description for run metadata."""
        d = {"task": self.name, "axis": self.axis, "duration_s": self.duration_s, "lead_in_s": self.lead_in_s,
             **self.info}
        if self.forcing is not None:
            d["forcing"] = self.forcing.describe()
        if self.offset is not None:
            d["offset_ft"] = self.offset.offset_ft
        if self.turbulence is not None:
            d["turbulence_fps"] = self.turbulence.windspeed_at_20ft_fps
        if self.events:
            d["events"] = [e.describe() for e in self.events]
            d["change_time_s"] = min(e.time_s for e in self.events)
        return d


def _faded(f, lead_in_s):
    def cmd(t):
        t = np.asarray(t, dtype=float)
        # Raised-cosine fade-in over the lead-in, so the pilot does not start on a step.
        w = np.where(t >= lead_in_s, 1.0, 0.5 - 0.5 * np.cos(np.pi * np.clip(t, 0, None) / lead_in_s))
        return w * f(t - lead_in_s)

    return cmd


def _bank_to_bank(amplitude_rad, hold_s, start_s, rate_rad_s):
    def cmd(t):
        t = np.asarray(t, dtype=float)
        n = np.floor((t - start_s) / hold_s)
        s = t - start_s - n * hold_s
        target = np.where(n % 2 == 0, amplitude_rad, -amplitude_rad)
        prev = np.where(n == 0, 0.0, -target)
        # Rolled in at a constant rate from the previous bank (a pilot's roll-in, not a step).
        v = prev + np.sign(target - prev) * np.minimum(rate_rad_s * s, np.abs(target - prev))
        return np.where(t < start_s, 0.0, v)

    return cmd


#: Task names accepted by :func:`make_task` (and ``--task``).
from .task_names import TASKS  # noqa: E402 (one list, also read by the CLI at start-up)


def make_task(name, duration_s=None, seed=0, turbulence_fps=None, rms_deg=None, events=()):
    """Build a task by name.

    ``roll-tracking``
        Sum-of-sines roll command (:func:`standard_forcing`, 3 deg RMS), 5 s fade-in plus
        one 40 s forcing period (45 s).
    ``pitch-tracking``
        The same forcing on pitch at 1.5 deg RMS.
    ``bank-to-bank``
        +-15 deg bank, each held 8 s from t = 2 s, rolled into at 10 deg/s (50 s).
    ``offset-approach``
        Sidestep to a parallel runway (:class:`OffsetApproach`), offset 500-1000 ft to a
        side drawn from ``seed``, in light turbulence (15 ft/s at 20 ft) (60 s).
    ``disturbance``
        Wings level and pitch hold in moderate turbulence (30 ft/s) (45 s).

    Parameters
    ----------
    name : str
    duration_s : float, optional
        Override the default duration.
    seed : int
        Draws the task's random parameters (offset approach).
    turbulence_fps : float, optional
        Override the turbulence (0 switches it off).
    rms_deg : float, optional
        Override the forcing RMS of a tracking task.
    events : sequence of Event or str, optional
        Mid-run changes (:mod:`delaycomp.sim.events`; strings as ``KIND@TIME=VALUE``).
    """
    if name not in TASKS:
        raise DesignError(f"task must be one of {', '.join(TASKS)}; got {name!r}")
    rng = np.random.default_rng([int(seed), 7])
    turb = None
    if name in ("roll-tracking", "pitch-tracking"):
        f = standard_forcing(rms_deg if rms_deg else (3.0 if name == "roll-tracking" else 1.5))
        dur = duration_s or LEAD_IN_S + FORCING_PERIOD_S
        task = dict(name=name, axis=name.split("-")[0], duration_s=dur, lead_in_s=LEAD_IN_S,
                    command=_faded(f, LEAD_IN_S), forcing=f)
    elif name == "bank-to-bank":
        task = dict(name=name, axis="roll", duration_s=duration_s or 50.0, lead_in_s=2.0,
                    command=_bank_to_bank(math.radians(15.0), 8.0, 2.0, math.radians(10.0)),
                    info={"bank_deg": 15.0, "hold_s": 8.0, "roll_rate_deg_s": 10.0})
    elif name == "offset-approach":
        off = float(rng.uniform(500.0, 1000.0)) * (1 if rng.uniform() < 0.5 else -1)
        turb = Turbulence(15.0, 3)
        task = dict(name=name, axis="roll", duration_s=duration_s or 60.0, lead_in_s=3.0,
                    offset=OffsetApproach(offset_ft=off))
    else:  # disturbance
        turb = Turbulence(30.0, 4)
        task = dict(name=name, axis="roll", duration_s=duration_s or 45.0, lead_in_s=5.0)
    if turbulence_fps is not None:
        turb = Turbulence(float(turbulence_fps), 3) if turbulence_fps > 0 else None
    if events:
        from .events import parse_event

        task["events"] = tuple(e if not isinstance(e, str) else parse_event(e) for e in events)
    return Task(turbulence=turb, **task)
