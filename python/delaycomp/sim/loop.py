"""The piloted closed loop: aircraft -> compensator -> visual delay -> pilot -> aircraft,
one frame at a time; and identification of an aircraft axis for pilot tuning."""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass, field

import numpy as np

from ..errors import DesignError

__all__ = ["VisualPath", "SimResult", "fly", "identify_axis", "AxisIdentification", "compensator_stepper"]


def compensator_stepper(comp):
    """A function ``f(y, dy, ddy, u) -> y_p`` calling ``comp`` once per frame.

    ``comp`` is None (identity), a :class:`delaycomp.filters.Filter` or any object with
    ``step(...)`` and ``inputs`` (names among ``y, dy, ddy, u``); a plain callable of
    ``(y, dy)`` also works. Returns ``(f, needs_ddy)``.
    """
    if comp is None:
        return None, False
    names = tuple(getattr(comp, "inputs", ("y", "dy")))
    unknown = [n for n in names if n not in ("y", "dy", "ddy", "u")]
    if unknown:
        raise DesignError(f"compensator takes unknown input(s) {unknown}; the loop provides y, dy, ddy, u")
    core = getattr(comp, "_core", None)
    if core is not None and hasattr(core, "step_scalar"):
        step = core.step_scalar
        if names == ("y", "dy"):
            return (lambda y, dy, ddy, u: step([y, dy])), False
        if names == ("y",) or names == ("x",):
            return (lambda y, dy, ddy, u: step([y])), False
        if names == ("y", "dy", "ddy", "u"):
            return (lambda y, dy, ddy, u: step([y, dy, ddy, u])), True
        idx = [("y", "dy", "ddy", "u").index(n) for n in names]
        return (lambda y, dy, ddy, u: step([(y, dy, ddy, u)[i] for i in idx])), "ddy" in names
    if hasattr(comp, "step"):
        step = comp.step
        if names == ("y", "dy"):
            return (lambda y, dy, ddy, u: float(step(y, dy))), False
        idx = [("y", "dy", "ddy", "u").index(n) for n in names]
        return (lambda y, dy, ddy, u: float(step(*[(y, dy, ddy, u)[i] for i in idx]))), "ddy" in names
    if callable(comp):
        return (lambda y, dy, ddy, u: float(comp(y, dy))), False
    raise DesignError(f"compensator must be None, a Filter or have step(); got {type(comp).__name__}")


class VisualPath:
    """The image generator's path: compensator, then a delay of ``delay_frames`` whole
    frames plus an optional periodic asynchronous part (Sec. 2.2.3).

    Parameters
    ----------
    delay_frames : int
        Added transport delay n, whole frames (Eq. (2.5)).
    compensator : Filter or None
        Runs on the undelayed y (and y', y'', u as it needs) every frame.
    async_delays_s : sequence of float
        One period of the asynchronous delay pattern t_d(m) of Eq. (2.13) (e.g.
        ``delaycomp.delay.async_delay(T, T').delays_s``), each in [0, T); at frame k the
        displayed value is delayed by a further ``async_delays_s[k mod N]``, linearly
        interpolated between frames. Empty for synchronous transfer.
    frame_s : float
        Needed with ``async_delays_s``.

    Notes
    -----
    Causal by construction: the output at frame k uses the compensator's outputs up to
    frame ``k - n`` only. Before ``n`` frames have passed, the first output is repeated
    (the display primed with the first image, as the core's filters prime their history).
    """

    def __init__(self, delay_frames=0, compensator=None, async_delays_s=(), frame_s=None):
        if isinstance(delay_frames, bool) or int(delay_frames) != delay_frames or delay_frames < 0:
            raise DesignError(f"delay_frames must be a whole number >= 0, got {delay_frames!r}")
        self.delay_frames = int(delay_frames)
        self.compensator = compensator
        self._comp, self.needs_ddy = compensator_stepper(compensator)
        #: Whether the compensator reads y' (the loop need not compute it otherwise).
        self.needs_dy = compensator is not None and (
            "dy" in tuple(getattr(compensator, "inputs", ("y", "dy"))) or not hasattr(compensator, "inputs"))
        pat = [float(x) for x in async_delays_s]
        if pat:
            if frame_s is None or not frame_s > 0:
                raise DesignError("frame_s is needed with async_delays_s")
            bad = [x for x in pat if not 0.0 <= x < frame_s + 1e-12]
            if bad:
                raise DesignError(f"async_delays_s must lie in [0, frame_s); got {bad[:3]}")
            self._frac = [x / frame_s for x in pat]
        else:
            self._frac = []
        self.mean_async_s = float(np.mean(pat)) if pat else 0.0
        self.frame_s = frame_s
        self.reset()

    @property
    def mean_delay_s(self):
        """Mean total delay of the path: ``n T`` plus the mean asynchronous part (s)."""
        return self.delay_frames * (self.frame_s or 0.0) + self.mean_async_s

    def reset(self):
        """Forget the history (the compensator too, if it has ``reset``)."""
        if self.compensator is not None and hasattr(self.compensator, "reset"):
            self.compensator.reset()
        # A closure over local state replaces step() on the instance (per-frame speed).
        self.step = self._make_step()

    def step(self, y, dy=0.0, ddy=0.0, u=0.0):  # replaced per instance by reset()
        """One frame: the aircraft's y (and y', y'', u) in, the displayed value out."""
        return self.step(y, dy, ddy, u)

    def _make_step(self):
        if not self._frac:
            fast = self._make_step_sync()
            if fast is not None:
                return fast
        return self._make_step_general()

    def _make_step_sync(self):
        """The synchronous path's step for no compensator or a core filter on (y, y') or
        (y, y', y'', u): the core's ``step_scalar`` called directly and the delay line a
        deque primed with the first output (the general step's values, fewer operations
        per frame). None for other compensators."""
        comp = self.compensator
        if comp is None:
            mode = 0
        else:
            core = getattr(comp, "_core", None)
            names = tuple(getattr(comp, "inputs", ("y", "dy")))
            if core is None or not hasattr(core, "step_scalar"):
                return None
            if names == ("y", "dy"):
                mode = 1
            elif names == ("y", "dy", "ddy", "u"):
                mode = 2
            else:
                return None
            sc = core.step_scalar
            # The core's scalar entries (step2/step4) take the floats directly: the
            # same filter step as step_scalar without building a list per frame.
            sc2 = getattr(core, "step2", None) if mode == 1 else getattr(core, "step4", None)
            if sc2 is not None:
                mode += 2
                sc = sc2
        nd = self.delay_frames
        # After appending output k, dl[0] is output k - nd (the first output until then).
        dl = collections.deque(maxlen=nd + 1)
        push = dl.append

        def prime(yp):
            dl.extend([yp] * (nd + 1))
            return yp

        if mode == 0:

            def step(y, dy=0.0, ddy=0.0, u=0.0):
                if dl:
                    push(y)
                    return dl[0]
                return prime(y)
        elif mode == 1:

            def step(y, dy=0.0, ddy=0.0, u=0.0):
                yp = sc([y, dy])
                if dl:
                    push(yp)
                    return dl[0]
                return prime(yp)
        elif mode == 2:

            def step(y, dy=0.0, ddy=0.0, u=0.0):
                yp = sc([y, dy, ddy, u])
                if dl:
                    push(yp)
                    return dl[0]
                return prime(yp)
        elif mode == 3:

            def step(y, dy=0.0, ddy=0.0, u=0.0):
                yp = sc(y, dy)
                if dl:
                    push(yp)
                    return dl[0]
                return prime(yp)
        else:

            def step(y, dy=0.0, ddy=0.0, u=0.0):
                yp = sc(y, dy, ddy, u)
                if dl:
                    push(yp)
                    return dl[0]
                return prime(yp)

        return step

    def _make_step_general(self):
        comp = self._comp
        nd = self.delay_frames
        L = nd + 2
        buf = [0.0] * L
        fr = list(self._frac)
        nfr = len(fr)
        k = 0
        first = 0.0

        def step(y, dy=0.0, ddy=0.0, u=0.0):
            nonlocal k, first
            yp = comp(y, dy, ddy, u) if comp is not None else y
            buf[k % L] = yp
            if k == 0:
                first = yp
            j = k - nd
            v = buf[j % L] if j >= 0 else first
            if nfr:
                f = fr[k % nfr]
                if f:
                    v1 = buf[(j - 1) % L] if j >= 1 else first
                    v = (1.0 - f) * v + f * v1
            k += 1
            return v

        return step


@dataclass(frozen=True)
class SimResult:
    """One piloted run.

    Attributes
    ----------
    t : ndarray
        Time (s), ``k T``.
    command, y, dy, ddy : ndarray
        Task axis: the commanded angle (rad, absolute), the aircraft's angle y, y' and y''
        (rad, rad/s, rad/s^2; y'' from Eq. (F.4) for JSBSim).
    y_visual : ndarray
        What the pilot saw (compensated and delayed y).
    u : ndarray
        The task-axis pilot's output (control units; added to the trim command).
    u_applied : ndarray
        The control the aircraft received, relative to trim (u after the surface
        command's saturation at +-1); the recording's u.
    other : dict
        The regulated axis: ``y``, ``u``.
    lateral_ft : ndarray or None
        Cross-track position (offset approach).
    frame_s : float
    lead_in_s : float
        Start of the measurement window.
    meta : dict
        JSON-able: aircraft, task, seed, delay, compensator, pilot parameters.
    """

    t: np.ndarray
    command: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    ddy: np.ndarray
    y_visual: np.ndarray
    u: np.ndarray
    u_applied: np.ndarray
    other: dict
    lateral_ft: object
    frame_s: float
    lead_in_s: float
    meta: dict = field(default_factory=dict)

    @property
    def window(self):
        """Index slice of the measurement window (after the lead-in)."""
        return slice(int(round(self.lead_in_s / self.frame_s)), self.t.size)

    def to_run(self, name=None):
        """The recording as a :class:`delaycomp.runs.Run` (y, y', y'' and u = the applied
        control, :attr:`u_applied`)."""
        from ..runs import Run

        return Run(self.t, self.y, self.dy, ddy=self.ddy, u=self.u_applied, frame_s=self.frame_s,
                   name=name or self.meta.get("name", ""), meta=dict(self.meta))

    def to_pandas(self):
        """The time histories as a DataFrame."""
        import pandas as pd

        d = {"time": self.t, "command": self.command, "y": self.y, "dy": self.dy, "ddy": self.ddy,
             "y_visual": self.y_visual, "u": self.u, "u_applied": self.u_applied}
        for k, v in self.other.items():
            d[f"other_{k}"] = v
        if self.lateral_ft is not None:
            d["lateral_ft"] = self.lateral_ft
        return pd.DataFrame(d)


def fly(aircraft, task, pilot, regulator=None, visual=None, meta=None, native=None):
    """Fly ``task`` with ``pilot`` on ``aircraft`` through the visual path.

    Parameters
    ----------
    aircraft : JSBSimAircraft or LTIAircraft
        Started here (:meth:`start`: load and trim, or reset); the pilots and the visual
        path are reset here too.
    task : Task
    pilot : LinearPilot
        The task axis's pilot; sees ``command - y_visual``.
    regulator : LinearPilot or None
        Holds the other axis at its trim angle; sees that axis undelayed, so the
        experiment isolates the task axis's visual path. None leaves the other axis's
        control at trim.
    visual : VisualPath or None
        The task axis's visual path (None: no delay, no compensator).
    meta : dict, optional
        Added to the result's metadata.
    native : bool or None
        Fly the frames in the core (:mod:`delaycomp.sim.native_loop`: the same numbers
        to the bit, at a fraction of the per-frame cost): None (default) where it
        applies, else the Python loop; False always the Python loop; True or a
        :class:`~delaycomp.errors.DesignError` saying why not.

    Returns
    -------
    SimResult

    Notes
    -----
    Frame k: read the aircraft at t = kT; the visual path gives the displayed angle; the
    pilot's output u(k) is applied (plus trim) and held while JSBSim runs its substeps to
    (k+1)T. The compensator's u input is the previous frame's applied control, the last
    control the aircraft has received.
    """
    if visual is None:
        visual = VisualPath(0, frame_s=aircraft.frame_s)
    if hasattr(aircraft, "track_lateral"):
        aircraft.track_lateral = task.offset is not None
    aircraft.start()
    # Start from rest: objects reused from an earlier run keep no history (the remnant's
    # generator continues its stream; pass a fresh pilot to repeat a run).
    visual.reset()
    pilot.reset()
    if regulator is not None:
        regulator.reset()
    frame_s = aircraft.frame_s
    n = int(round(task.duration_s / frame_s))
    t = np.arange(n) * frame_s
    axis = task.axis
    roll = axis == "roll"
    trim = getattr(aircraft, "trim", {}) or {}
    y0 = trim.get("phi_rad", 0.0) if roll else trim.get("theta_rad", 0.0)
    y0_other = trim.get("theta_rad", 0.0) if roll else trim.get("phi_rad", 0.0)
    # Roll commands are absolute (wings level = 0), pitch commands are about trim.
    base = 0.0 if roll else y0
    cmd = (base + task.commands(t)).tolist()
    off = task.offset
    if off is not None and not roll:
        raise DesignError("the offset approach is a roll-axis task")
    if off is not None:
        ky, kv = off.gains()
        start_k = int(round(off.start_s / frame_s))
        nd = visual.delay_frames
        lat_buf = []
        c_prev = 0.0
        dmax = off.max_roll_rate_rad_s * frame_s
    pstep = pilot.step
    rstep = regulator.step if regulator is not None else None
    vstep = visual.step
    lateral = aircraft.lateral
    needs_ddy = visual.needs_ddy
    if needs_ddy and getattr(aircraft, "ddy_now", None) is None:
        raise DesignError("the compensator needs y'' but the aircraft cannot give it per frame")
    observe, act = _frame_functions(aircraft, axis, rate=visual.needs_dy, accel=needs_ddy)
    if getattr(task, "events", ()):
        from .events import schedule

        observe, act = schedule(task.events, aircraft, frame_s, observe, act)
    yv_log = [0.0] * n
    u_log = [0.0] * n
    ua_log = [0.0] * n
    ur_log = [0.0] * n
    cmd_log = cmd if off is None else [0.0] * n
    lat_log = [0.0] * n if off is not None else None
    u_prev = 0.0
    use_native = False
    if native is None or native:
        from . import native_loop

        why_not = native_loop.unsupported(aircraft, task, pilot, regulator, visual)
        if why_not and native:
            raise DesignError(f"native=True, but the native loop cannot fly this run: {why_not}")
        use_native = why_not is None
    if use_native:
        yv_log, u_log, ua_log, ur_log = native_loop.run(aircraft, axis, cmd, pilot, regulator, visual, y0_other)
    # The common case (tracking with a regulator) has its own loops, without the
    # per-frame branches of the general one.
    elif off is None and rstep is not None and needs_ddy:
        for k in range(n):
            y, dy, yo, ddy = observe()
            yv = vstep(y, dy, ddy, u_prev)
            u = pstep(cmd[k] - yv)
            ur = rstep(y0_other - yo)
            u_prev = act(u, ur)
            yv_log[k] = yv
            u_log[k] = u
            ua_log[k] = u_prev
            ur_log[k] = ur
    elif off is None and rstep is not None:
        for k in range(n):
            y, dy, yo = observe()
            yv = vstep(y, dy, 0.0, u_prev)
            u = pstep(cmd[k] - yv)
            ur = rstep(y0_other - yo)
            u_prev = act(u, ur)
            yv_log[k] = yv
            u_log[k] = u
            ua_log[k] = u_prev
            ur_log[k] = ur
    else:
        for k in range(n):
            o = observe()
            y, dy, yo = o[0], o[1], o[2]
            yv = vstep(y, dy, o[3] if needs_ddy else 0.0, u_prev)
            if off is not None:
                cross, vcross = lateral()
                lat_buf.append((cross, vcross))
                lat_log[k] = cross
                cr, vr = lat_buf[k - nd] if k >= nd else lat_buf[0]
                target = off.offset_ft if k >= start_k else 0.0
                c = ky * (target - cr) - kv * vr
                c = -off.max_bank_rad if c < -off.max_bank_rad else (off.max_bank_rad if c > off.max_bank_rad else c)
                dc = c - c_prev
                c = c_prev + (-dmax if dc < -dmax else (dmax if dc > dmax else dc))
                c_prev = c
                cmd_log[k] = c
            else:
                c = cmd[k]
            u = pstep(c - yv)
            ur = rstep(y0_other - yo) if rstep is not None else 0.0
            u_prev = act(u, ur)
            yv_log[k] = yv
            u_log[k] = u
            ua_log[k] = u_prev
            ur_log[k] = ur
    hist = aircraft.history()
    ya, dya, ddya = hist[axis]
    other_axis = "pitch" if roll else "roll"
    m = {
        **aircraft.describe(),
        **task.describe(),
        "pilot": pilot.describe(),
        "regulator": regulator.describe() if regulator is not None else None,
        "delay_frames": visual.delay_frames,
        "delay_s": visual.mean_delay_s,
        "async_delays_s": [x * frame_s for x in visual._frac] if visual._frac else [],
        "signal": f"{'phi' if roll else 'theta'} (rad)",
        "units": {"y": "rad", "dy": "rad/s", "ddy": "rad/s^2", "u": "control (norm)"},
        "generator": "delaycomp.sim",
    }
    if meta:
        m.update(meta)
    return SimResult(
        t=t,
        command=np.asarray(cmd_log, dtype=float),
        y=np.asarray(ya, dtype=float),
        dy=np.asarray(dya, dtype=float),
        ddy=np.asarray(ddya, dtype=float),
        y_visual=np.asarray(yv_log, dtype=float),
        u=np.asarray(u_log, dtype=float),
        u_applied=np.asarray(ua_log, dtype=float),
        other={"y": np.asarray(hist[other_axis][0], dtype=float), "u": np.asarray(ur_log, dtype=float)},
        lateral_ft=None if lat_log is None else np.asarray(lat_log, dtype=float),
        frame_s=frame_s,
        lead_in_s=task.lead_in_s,
        meta=m,
    )


def _frame_functions(aircraft, axis, rate=True, accel=False):
    """``(observe, act)`` for the loop on ``axis``: ``observe() -> (y, y', y_other)`` (and
    y'' last with ``accel``; y' may be 0.0 without ``rate``), ``act(u_task, u_other) ->
    applied task command``; the aircraft's own specialized closures if it has them
    (:meth:`JSBSimAircraft.frame_functions`), else built on its :meth:`observe`,
    :meth:`act` and :meth:`ddy_now`."""
    ff = getattr(aircraft, "frame_functions", None)
    if ff is not None:
        return ff(axis, rate=rate, accel=accel)
    obs, act, ddy_now = aircraft.observe, aircraft.act, getattr(aircraft, "ddy_now", None)
    roll = axis == "roll"

    def observe():
        phi, dphi, th, dth = obs()
        o = (phi, dphi, th) if roll else (th, dth, phi)
        return o + (ddy_now(axis),) if accel else o

    if roll:
        return observe, (lambda u, u_other: act(u, u_other)[0])
    return observe, (lambda u, u_other: act(u_other, u)[1])


@dataclass(frozen=True)
class AxisIdentification:
    """Frequency response of one aircraft axis from an open-loop multisine.

    Attributes
    ----------
    axis : str
    w_rad_s : ndarray
    response : ndarray of complex
        ``y/u`` (rad per control unit) at ``w_rad_s``.
    gain, tau_s : float
        Least-squares fit of ``K / (s (tau s + 1))`` (roll subsidence / attitude response)
        to the response.
    """

    axis: str
    w_rad_s: np.ndarray
    response: np.ndarray
    gain: float
    tau_s: float

    def at(self, w):
        """The measured response interpolated (log-frequency, real and imaginary parts)."""
        lw = np.log(self.w_rad_s)
        return complex(np.interp(np.log(w), lw, self.response.real) + 1j * np.interp(np.log(w), lw, self.response.imag))

    def tf(self):
        """The fitted ``K / (s (tau s + 1))`` as a ``control.TransferFunction``."""
        import control

        return control.tf([self.gain], [self.tau_s, 1.0, 0.0])


def identify_axis(aircraft, axis="roll", k=(2, 3, 5, 7, 11, 13), period_s=20.0, settle_s=5.0, amplitude=0.03):
    """Measure ``y/u`` of one axis at ``w_i = 2 pi k_i / period_s`` (default 0.63 to
    4.1 rad/s, with 2.20 rad/s at k = 7) by an open-loop multisine of the control.

    The run is ``settle_s`` plus one period; the response is the DFT ratio over the
    period (whole cycles, no leakage) after removing a linear drift of y. ``aircraft``
    is started (trimmed) here; the other axis is left at trim.
    """
    aircraft.start()
    T = aircraft.frame_s
    n_per = int(round(period_s / T))
    n_set = int(round(settle_s / T))
    w = 2 * np.pi * np.asarray(k, dtype=float) / (n_per * T)
    tt = np.arange(n_set + n_per) * T
    rng = np.random.default_rng(1)
    ph = rng.uniform(0, 2 * np.pi, len(k))
    u = (amplitude / math.sqrt(len(k))) * np.sum(np.sin(w[:, None] * tt[None, :] + ph[:, None]), axis=0)
    roll = axis == "roll"
    for ui in u.tolist():
        aircraft.observe()
        aircraft.act(ui, 0.0) if roll else aircraft.act(0.0, ui)
    y = np.asarray(aircraft.history()[axis][0])[n_set:]
    uu = u[n_set:]
    idx = np.arange(n_per)
    y = y - np.polyval(np.polyfit(idx, y, 1), idx)
    Y = np.fft.rfft(y)
    U = np.fft.rfft(uu)
    kk = np.asarray(k)
    G = Y[kk] / U[kk]
    # Fit 1/G = (j w - w^2 tau)/K: Re = -w^2 tau/K, Im = w/K, linear in (1/K, tau/K).
    inv = 1.0 / G
    A = np.concatenate([np.column_stack([np.zeros_like(w), -w**2]), np.column_stack([w, np.zeros_like(w)])])
    bvec = np.concatenate([inv.real, inv.imag])
    (a1, a2), *_ = np.linalg.lstsq(A, bvec, rcond=None)
    K = 1.0 / a1
    tau = a2 * K
    return AxisIdentification(axis, w, G, float(K), float(max(tau, 0.0)))
