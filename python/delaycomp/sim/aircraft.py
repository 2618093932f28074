"""JSBSim aircraft for the piloted loop: trimmed at a chosen condition, stepped per frame,
observed as Euler angles and rates, recorded with y'' from Appendix F."""

from __future__ import annotations

import contextlib
import math
import os
import re
import shutil
import tempfile
from dataclasses import dataclass, field

import numpy as np

from ..errors import DesignError
from ..topodetic import euler_accelerations_step

__all__ = [
    "JSBSimAircraft",
    "Turbulence",
    "AIRCRAFT",
    "aircraft_names",
    "silence_stdout",
]

#: Known aircraft: CLI name -> (JSBSim model, default trim condition). The conditions were
#: checked to trim with ``simulation/do_simple_trim`` in JSBSim 1.3.3.
AIRCRAFT = {
    "737": ("737", {"altitude_ft": 2000.0, "speed_kts": 150.0, "flaps": 0.5}),
    "737-cruise": ("737", {"init": "cruise_init"}),
    "b747": ("B747", {"altitude_ft": 5000.0, "speed_kts": 250.0}),
    "md11": ("MD11", {"altitude_ft": 5000.0, "speed_kts": 250.0}),
    "a320": ("A320", {"altitude_ft": 5000.0, "speed_kts": 250.0}),
    "f16": ("f16", {"altitude_ft": 5000.0, "speed_kts": 300.0}),
    "c172p": ("c172p", {"altitude_ft": 3000.0, "speed_kts": 100.0}),
    "c172x": ("c172x", {"altitude_ft": 3000.0, "speed_kts": 100.0}),
}


def aircraft_names():
    """Names accepted by :class:`JSBSimAircraft` (and ``--aircraft``)."""
    return list(AIRCRAFT)


@contextlib.contextmanager
def silence_stdout():
    """Silence JSBSim's banner and trim messages, which would corrupt ``--json`` output:
    they go through its Python logger to ``sys.stdout`` (JSBSim 1.3) or to the C-level
    stdout (fd 1), so both are redirected."""
    import io
    import sys

    try:
        sys.stdout.flush()
    except Exception:  # pragma: no cover
        pass
    try:
        fd = os.dup(1)
    except OSError:  # pragma: no cover - no fd 1 (embedded interpreter)
        with contextlib.redirect_stdout(io.StringIO()):
            yield
        return
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        with contextlib.redirect_stdout(io.StringIO()):
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)
        os.close(devnull)


# Top-level <input port=...> / <output name=... type=...> elements open sockets or files
# (the 737 opens TCP 5137 and UDP 5139): drop them. FCS components' <input>x</input> and
# <output>x</output> have no attributes and are kept.
_IO_ELEMENT = re.compile(r"<(input|output)\s[^>]*?/>|<(input|output)\s[^>]*>.*?</\2\s*>", re.S)


def _sanitized_root(model):
    """A JSBSim root directory in which ``model`` has no socket or file I/O.

    Engines and systems are symlinks to the package's; the aircraft directory holds
    symlinks to the original files except ``<model>.xml``, a copy without I/O elements.
    The directory is ``<tmp>/delaycomp-jsbsim-<uid>-<hash>`` with the hash of the JSBSim
    root and the model file's text, built once and shared by every process (worker
    processes end without running ``atexit``, so per-process directories would be left
    behind); it is built under a private name and renamed into place atomically.
    """
    import hashlib

    from ..optional import require
    jsbsim = require("jsbsim", "flying JSBSim aircraft")

    src = jsbsim.get_default_root_dir()
    adir = os.path.join(src, "aircraft", model)
    xml = os.path.join(adir, model + ".xml")
    if not os.path.isfile(xml):
        raise DesignError(f"aircraft: JSBSim has no model {model!r} in {os.path.join(src, 'aircraft')}")
    with open(xml, encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    digest = hashlib.sha256((src + "\0" + model + "\0" + text).encode()).hexdigest()[:16]
    uid = os.getuid() if hasattr(os, "getuid") else 0
    root = os.path.join(tempfile.gettempdir(), f"delaycomp-jsbsim-{uid}-{digest}")
    if os.path.isfile(os.path.join(root, "aircraft", model, model + ".xml")):
        return root
    tmp = tempfile.mkdtemp(prefix="delaycomp-jsbsim-build-")
    try:
        for sub in ("engine", "systems"):
            if os.path.isdir(os.path.join(src, sub)):
                os.symlink(os.path.join(src, sub), os.path.join(tmp, sub))
        dst = os.path.join(tmp, "aircraft", model)
        os.makedirs(dst)
        for name in os.listdir(adir):
            if name == model + ".xml":
                with open(os.path.join(dst, name), "w", encoding="utf-8") as fh:
                    fh.write(_IO_ELEMENT.sub("", text))
            else:
                os.symlink(os.path.join(adir, name), os.path.join(dst, name))
        try:
            os.rename(tmp, root)
        except OSError:  # another process got there first: use its copy
            shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return root


@dataclass(frozen=True)
class Turbulence:
    """JSBSim's MIL-F-8785C / MIL-HDBK-1797 Dryden turbulence (``atmosphere/turb-type`` = 3).

    Attributes
    ----------
    windspeed_at_20ft_fps : float
        ``atmosphere/turbulence/milspec/windspeed_at_20ft_ft_sec`` (15 ft/s is light,
        30 moderate, 45 severe in MIL-F-8785C low-altitude terms).
    severity : int
        ``atmosphere/turbulence/milspec/severity`` (probability-of-exceedance index 0..7)
        for the high-altitude model.
    """

    windspeed_at_20ft_fps: float = 15.0
    severity: int = 3

    def apply(self, fdm):
        """Switch the turbulence on in ``fdm``."""
        fdm["atmosphere/turb-type"] = 3
        fdm["atmosphere/turbulence/milspec/windspeed_at_20ft_ft_sec"] = float(self.windspeed_at_20ft_fps)
        fdm["atmosphere/turbulence/milspec/severity"] = int(self.severity)


@dataclass
class JSBSimAircraft:
    """A JSBSim aircraft trimmed in straight and level flight, stepped per frame.

    Parameters
    ----------
    name : str
        One of :data:`AIRCRAFT` (``'737'`` default: flaps 0.5, 2000 ft, 150 kt, an
        approach-like condition; ``'737-cruise'``: its ``cruise_init``, 30,000 ft, 750 ft/s)
        or any JSBSim model name in the pip package (then give altitude and speed).
    frame_s : float
        The frame T (default 1/60 s).
    substeps : int
        JSBSim steps per frame (default 2, i.e. JSBSim at 120 Hz for a 60 Hz frame);
        JSBSim's dt is ``frame_s / substeps``.
    altitude_ft, speed_kts, flaps, init : optional
        Trim condition: altitude, calibrated airspeed, flap command (0..1), or a JSBSim
        initialization file of the aircraft (``init='cruise_init'``) instead.
    turbulence : Turbulence or None
    track_lateral : bool
        Integrate the cross-track position per frame (for the offset approach; off saves
        two property reads per frame).
    seed : int
        ``simulation/randomseed`` (JSBSim's turbulence generator), so runs repeat bit for bit.

    Notes
    -----
    Controls: ``fcs/aileron-cmd-norm`` (roll) and ``fcs/elevator-cmd-norm`` (pitch) are set
    to the trim value plus the pilot's command, clipped to [-1, 1]. Observations are taken
    at frame boundaries, after the substeps: ``attitude/phi-rad``, ``attitude/theta-rad``
    and the body rates ``velocities/[pqr]-rad_sec``; the Euler rates follow from Eq. (F.1)
    and, after the run, the Euler accelerations from Eq. (F.4) with the body accelerations
    ``accelerations/[pqr]dot-rad_sec2`` (:func:`delaycomp.topodetic.euler_accelerations`).
    Signs: :meth:`act` takes commands that increase the axis's angle (right roll, nose
    up); a positive ``elevator-cmd-norm`` pitches the nose down, so the pitch command is
    subtracted from the elevator's trim.
    """

    name: str = "737"
    frame_s: float = 1.0 / 60.0
    substeps: int = 2
    altitude_ft: float | None = None
    speed_kts: float | None = None
    flaps: float | None = None
    init: str | None = None
    turbulence: Turbulence | None = None
    seed: int = 0
    track_lateral: bool = True
    _fdm: object = field(default=None, init=False, repr=False)

    axes = ("roll", "pitch")

    def __post_init__(self):
        key = str(self.name).lower()
        if key in AIRCRAFT:
            model, cond = AIRCRAFT[key]
        else:
            model, cond = str(self.name), {}
        if self.init is None and self.altitude_ft is None and self.speed_kts is None:
            self.init = cond.get("init")
        if self.init is None:
            if self.altitude_ft is None:
                self.altitude_ft = cond.get("altitude_ft")
            if self.speed_kts is None:
                self.speed_kts = cond.get("speed_kts")
            if self.flaps is None:
                self.flaps = cond.get("flaps", 0.0)
            if self.altitude_ft is None or self.speed_kts is None:
                raise DesignError(
                    f"aircraft {self.name!r}: give altitude_ft and speed_kts (or init=...); "
                    f"known aircraft: {', '.join(AIRCRAFT)}"
                )
        self.model = model
        if int(self.substeps) != self.substeps or self.substeps < 1:
            raise DesignError(f"substeps must be a whole number >= 1, got {self.substeps!r}")
        if not (self.frame_s > 0 and math.isfinite(self.frame_s)):
            raise DesignError(f"frame_s must be > 0, got {self.frame_s!r}")

    # -- set-up --------------------------------------------------------
    def start(self):
        """Load the model, trim it and bind the properties; returns ``self``.

        Raises
        ------
        DesignError
            If the model cannot be loaded or does not trim at the condition.
        """
        from ..optional import require
        jsbsim = require("jsbsim", "flying JSBSim aircraft")

        root = _sanitized_root(self.model)
        with silence_stdout():
            fdm = jsbsim.FGFDMExec(root)
            fdm.set_debug_level(0)
            if not fdm.load_model(self.model):
                raise DesignError(f"aircraft: JSBSim could not load {self.model!r}")
            fdm.set_dt(self.frame_s / self.substeps)
            fdm["simulation/randomseed"] = int(self.seed)
            if self.init:
                if not fdm.load_ic(self.init, True):
                    raise DesignError(f"aircraft {self.name!r}: no initialization file {self.init!r}")
            else:
                fdm["ic/h-sl-ft"] = float(self.altitude_ft)
                fdm["ic/vc-kts"] = float(self.speed_kts)
                fdm["ic/gamma-deg"] = 0.0
                fdm["ic/psi-true-deg"] = 0.0
                fdm["ic/lat-geod-deg"] = 37.0
                fdm["ic/long-gc-deg"] = -76.0
            if self.flaps:
                fdm["fcs/flap-cmd-norm"] = float(self.flaps)
            fdm.run_ic()
            fdm["propulsion/set-running"] = -1
            try:
                fdm["simulation/do_simple_trim"] = 1
            except Exception as e:  # jsbsim.TrimFailureError
                cond = self.init or f"{self.altitude_ft:g} ft, {self.speed_kts:g} kt, flaps {self.flaps:g}"
                raise DesignError(f"aircraft {self.name!r} does not trim at {cond}: {e}") from None
            if self.turbulence is not None:
                self.turbulence.apply(fdm)
        self._fdm = fdm
        pm = fdm.get_property_manager()
        g = lambda p: pm.get_node(p).get_double_value  # noqa: E731
        self._get = tuple(
            g(p)
            for p in (
                "attitude/phi-rad",
                "attitude/theta-rad",
                "velocities/p-rad_sec",
                "velocities/q-rad_sec",
                "velocities/r-rad_sec",
                "accelerations/pdot-rad_sec2",
                "accelerations/qdot-rad_sec2",
                "accelerations/rdot-rad_sec2",
            )
        )
        self._v_north = g("velocities/v-north-fps")
        self._v_east = g("velocities/v-east-fps")
        self._set_ail = pm.get_node("fcs/aileron-cmd-norm").set_double_value
        self._set_elev = pm.get_node("fcs/elevator-cmd-norm").set_double_value
        self.trim = {
            "aileron": fdm["fcs/aileron-cmd-norm"],
            "elevator": fdm["fcs/elevator-cmd-norm"],
            "theta_rad": fdm["attitude/theta-rad"],
            "phi_rad": fdm["attitude/phi-rad"],
            "pitch_trim": fdm["fcs/pitch-trim-cmd-norm"],
            "vc_kts": fdm["velocities/vc-kts"],
            "h_ft": fdm["position/h-sl-ft"],
        }
        # The observed frames, flat (8 floats per frame: a flat list of floats converts
        # to an array ten times faster than a list of tuples).
        self._log = []
        self._half_dt = 0.5 * self.frame_s / self.substeps
        self._xy = [0.0, 0.0]
        psi0 = fdm["attitude/psi-rad"]
        self._cn, self._ce = -math.sin(psi0), math.cos(psi0)
        return self

    @property
    def fdm(self):
        """The underlying ``jsbsim.FGFDMExec`` (after :meth:`start`)."""
        return self._fdm

    def describe(self):
        """JSON-able description for run metadata."""
        d = {
            "aircraft": self.name,
            "jsbsim_model": self.model,
            "frame_s": self.frame_s,
            "jsbsim_dt_s": self.frame_s / self.substeps,
            "substeps": self.substeps,
            "seed": self.seed,
        }
        if self.init:
            d["init"] = self.init
        else:
            d.update(altitude_ft=self.altitude_ft, speed_kts=self.speed_kts, flaps=self.flaps)
        if self.turbulence is not None:
            d["turbulence"] = {"type": "milspec", "windspeed_at_20ft_fps": self.turbulence.windspeed_at_20ft_fps,
                               "severity": self.turbulence.severity}
        if getattr(self, "trim", None):
            d["trim"] = dict(self.trim)
        return d

    # -- per frame -----------------------------------------------------
    def frame_functions(self, axis, rate=True, accel=False):
        """Per-frame closures for a loop with ``axis`` as the task axis (after :meth:`start`).

        Returns ``(observe, act)``: ``observe() -> (y, y', y_other)``, the task axis's angle
        and rate and the other axis's angle (with ``accel``, ``(y, y', y_other, y'')``, y''
        as :meth:`ddy_now`; with ``rate=False`` y' is not computed and given as 0.0, for a
        visual path that does not use it), and ``act(u_task, u_other) -> applied``, the
        task axis's applied command relative to trim. The same expressions as
        :meth:`observe`, :meth:`ddy_now` and :meth:`act` (bit for bit), without what the
        loop does not use (this is the loop's per-frame path); every frame is logged.
        """
        if axis not in self.axes:
            raise DesignError(f"axis must be 'roll' or 'pitch', got {axis!r}")
        g_phi, g_theta, g_p, g_q, g_r, g_pd, g_qd, g_rd = self._get
        log = self._log.extend
        h = self._half_dt
        sin, cos, tan = math.sin, math.cos, math.tan
        ta = self.trim["aileron"]
        te = self.trim["elevator"]
        set_ail, set_elev = self._set_ail, self._set_elev
        run = self._fdm.run
        substeps = self.substeps
        track = bool(getattr(self, "track_lateral", True))
        xy = self._xy
        cross_rate = self._cross_rate
        T = self.frame_s
        roll = axis == "roll"
        rate = rate or accel
        if not rate:

            def observe():
                phi = g_phi()
                theta = g_theta()
                log((phi, theta, g_p(), g_q(), g_r(), g_pd(), g_qd(), g_rd()))
                return (phi, 0.0, theta) if roll else (theta, 0.0, phi)
        elif axis == "roll":

            def observe():
                phi = g_phi()
                theta = g_theta()
                p = g_p()
                q = g_q()
                r = g_r()
                pd = g_pd()
                qd = g_qd()
                rd = g_rd()
                log((phi, theta, p, q, r, pd, qd, rd))
                sp = sin(phi)
                cp = cos(phi)
                tt = tan(theta)
                a = q * sp + r * cp
                ad = qd * sp + rd * cp
                dphi = p + a * tt - h * (pd + ad * tt)
                if accel:
                    # y'' of Eq. (F.4) with its Q term, the operations of
                    # topodetic.euler_accelerations_step (tan as sin/cos there).
                    ct = cos(theta)
                    t2 = sin(theta) / ct
                    b = q * cp - r * sp
                    return phi, dphi, theta, pd + ad * t2 + (t2 * b * (p + a * t2) + a / (ct * ct) * b)
                return phi, dphi, theta
        else:

            def observe():
                phi = g_phi()
                theta = g_theta()
                p = g_p()
                q = g_q()
                r = g_r()
                pd = g_pd()
                qd = g_qd()
                rd = g_rd()
                log((phi, theta, p, q, r, pd, qd, rd))
                sp = sin(phi)
                cp = cos(phi)
                dth = q * cp - r * sp - h * (qd * cp - rd * sp)
                if accel:
                    # As for roll: Eq. (F.4), the operations of euler_accelerations_step.
                    a = q * sp + r * cp
                    return theta, dth, phi, qd * cp - rd * sp - a * (p + a * (sin(theta) / cos(theta)))
                return theta, dth, phi

        if substeps == 2 and not track and roll:

            def act(u, u_other):
                a = ta + u
                e = te - u_other
                a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
                set_ail(a)
                set_elev(-1.0 if e < -1.0 else (1.0 if e > 1.0 else e))
                run()
                run()
                return a - ta
        elif substeps == 2 and not track:

            def act(u, u_other):
                a = ta + u_other
                e = te - u
                e = -1.0 if e < -1.0 else (1.0 if e > 1.0 else e)
                set_ail(-1.0 if a < -1.0 else (1.0 if a > 1.0 else a))
                set_elev(e)
                run()
                run()
                return te - e
        else:

            def act(u, u_other):
                if roll:
                    a = ta + u
                    e = te - u_other
                else:
                    a = ta + u_other
                    e = te - u
                a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
                e = -1.0 if e < -1.0 else (1.0 if e > 1.0 else e)
                set_ail(a)
                set_elev(e)
                for _ in range(substeps):
                    run()
                if track:
                    xy[1] += cross_rate() * T
                return a - ta if roll else te - e

        return observe, act

    def observe(self):
        """``(phi, phi', theta, theta')`` now (rad, rad/s), Eq. (F.1); logs the frame.

        The rates are moved back half a JSBSim step (see :meth:`history`).
        """
        phi, theta, p, q, r, pd, qd, rd = [g() for g in self._get]
        self._log.extend((phi, theta, p, q, r, pd, qd, rd))
        sp = math.sin(phi)
        cp = math.cos(phi)
        tt = math.tan(theta)
        a = q * sp + r * cp
        h = self._half_dt
        # Eq. (F.8) (P times the body accelerations) for the half-step correction.
        return (phi, p + a * tt - h * (pd + (qd * sp + rd * cp) * tt),
                theta, q * cp - r * sp - h * (qd * cp - rd * sp))

    def ddy_now(self, axis):
        """y'' of ``axis`` at the last observed frame, Eq. (F.4) (for compensators that
        take y'')."""
        phid, thetad, _ = euler_accelerations_step(*self._log[-8:])
        return phid if axis == "roll" else thetad

    def lateral(self):
        """``(cross_ft, cross_rate_fps)``: displacement to the right of the initial track
        and its rate, from ``velocities/v-north-fps`` and ``v-east-fps`` (position
        integrated per frame)."""
        return self._xy[1], self._cross_rate()

    def act(self, u_roll, u_pitch):
        """Apply the commands (added to trim, clipped to [-1, 1]) and advance one frame.

        Returns ``(roll, pitch)``: the commands actually applied, relative to trim (they
        differ from the arguments when the surface command saturates).
        """
        ta = self.trim["aileron"]
        te = self.trim["elevator"]
        a = ta + u_roll
        e = te - u_pitch
        a = -1.0 if a < -1.0 else (1.0 if a > 1.0 else a)
        e = -1.0 if e < -1.0 else (1.0 if e > 1.0 else e)
        self._set_ail(a)
        self._set_elev(e)
        run = self._fdm.run
        for _ in range(self.substeps):
            run()
        if self.track_lateral:
            self._xy[1] += self._cross_rate() * self.frame_s
        return a - ta, te - e

    def _cross_rate(self):
        return self._cn * self._v_north() + self._ce * self._v_east()

    # -- linear model ----------------------------------------------------
    def linear_model(self, axis="roll", order=4, full=False):
        """``y/u`` of ``axis`` linearized at the trim by ``jsbsim.FGLinearization``, reduced
        to ``order`` by square-root balanced truncation.

        The navigation modes (|lambda| < 1e-4 rad/s: latitude, longitude, altitude, heading
        drift) are split off first (:func:`delaycomp.refmodels.split_slow_modes`), the
        fast part is truncated (:func:`delaycomp.refmodels.balanced_truncation`), and the
        numerator's leading terms that round-off leaves above degree ``order - 2`` are
        zeroed, giving the Eq. (4.31) form (relative degree 2). u is this class's command:
        ``aileron-cmd-norm`` for roll, minus ``elevator-cmd-norm`` for pitch (nose up).
        Call after :meth:`start`; the aircraft should not be flown afterwards (the
        linearization perturbs its state).

        If the fast part is not stable (balanced truncation needs a stable model, e.g. the
        c172x's spiral mode), the reduction falls back to modal truncation: the ``order``
        slowest fast modes, the numerator refitted by least squares to the full model's
        response over 0.3-10 rad/s.

        Returns
        -------
        (num, den) : lists of float, highest power first, den monic; with ``full=True``
        also a function ``w -> C (j w I - A)^-1 B`` of the full linear model.
        """
        from ..optional import require
        jsbsim = require("jsbsim", "flying JSBSim aircraft")
        from scipy.signal import ss2tf

        import control

        from ..refmodels import balanced_truncation, split_slow_modes

        with silence_stdout():
            lin = jsbsim.FGLinearization(self._fdm)
        A, B, C, _ = (np.asarray(m, dtype=float) for m in lin.state_space)
        un, yn = list(lin.u_names), list(lin.y_names)
        uname, yname, sign = {"roll": ("DaCmd", "Phi", 1.0), "pitch": ("DeCmd", "Theta", -1.0)}[axis]
        j, i = un.index(uname), yn.index(yname)
        Bj, Ci = B[:, [j]], C[[i], :]
        n_all = A.shape[0]

        def response(w):
            w = np.atleast_1d(np.asarray(w, dtype=float))
            return sign * np.array([(Ci @ np.linalg.solve(1j * x * np.eye(n_all) - A, Bj)).item() for x in w])

        (af, bf, cf), _slow = split_slow_modes(A, Bj, Ci, 1e-4)
        try:
            red, _ = balanced_truncation(control.ss(af, bf, cf, 0), order)
            num, den = ss2tf(red.A, red.B, red.C, red.D)
            num = np.atleast_1d(np.squeeze(num)).astype(float)
            den = np.asarray(den, dtype=float)
            num = np.concatenate([np.zeros(order + 1 - num.size), num])
            num[:2] = 0.0  # keep degree <= order - 2 (relative degree 2)
            num = np.trim_zeros(num, "f") * sign / den[0]
            den = den / den[0]
        except Exception:  # unstable fast part: keep the `order` slowest modes, refit N
            lam = np.linalg.eigvals(af)
            lam = lam[np.argsort(np.abs(lam))]
            keep = list(lam[:order])
            if np.iscomplex(keep[-1]) and np.conj(keep[-1]) not in keep:
                keep[-1] = keep[-1].real
            den = np.real(np.poly(keep))
            w = np.logspace(np.log10(0.3), 1, 60)
            h = response(w)
            sj = 1j * w
            basis = np.stack([sj**k for k in range(order - 2, -1, -1)], axis=1) / np.polyval(den, sj)[:, None]
            coef, *_ = np.linalg.lstsq(np.vstack([basis.real, basis.imag]), np.concatenate([h.real, h.imag]),
                                       rcond=None)
            num = coef
        if full:
            return list(map(float, num)), list(map(float, den)), response
        return list(map(float, num)), list(map(float, den))

    # -- after the run -------------------------------------------------
    def history(self):
        """The logged frames: dict axis -> (y, dy, ddy) arrays.

        y' from Eq. (F.1) and y'' from Eq. (F.4) (with its Q term) on JSBSim's body rates
        and accelerations. JSBSim's body rates lead its Euler angles by half an
        integration step (its default rotational integrators are rectangular Euler and
        the attitude integrates the updated rate: the central difference of phi matches
        p at t - dt/2 to 5e-5 relative RMS, at t to only 1e-2), so y' is moved back by
        ``dt/2 * y''`` (the Eq. (F.8) part) to refer to the same instant as y.
        """
        from ..topodetic import euler_accelerations, euler_rates

        a = np.asarray(self._log, dtype=float).reshape(-1, 8)
        phi, theta, p, q, r, pd, qd, rd = a.T
        dphi, dtheta, _ = euler_rates(phi, theta, p, q, r)
        ddphi, ddtheta, _ = euler_accelerations(phi, theta, p, q, r, pd, qd, rd, include_q_term=True)
        # The same correction as observe() (Eq. (F.8) part of y''), so the recording and
        # the loop see identical y'.
        sp, cp, tt = np.sin(phi), np.cos(phi), np.tan(theta)
        h = self._half_dt
        dphi = dphi - h * (pd + (qd * sp + rd * cp) * tt)
        dtheta = dtheta - h * (qd * cp - rd * sp)
        return {"roll": (phi, dphi, ddphi), "pitch": (theta, dtheta, ddtheta)}
