"""Dead reckoning of a networked 6-DoF entity (IEEE 1278.1 DIS): a sender that
issues a new entity state when the receiver's dead-reckoned pose drifts past a
threshold, the receiver that extrapolates the last state with the same model,
and the resulting packet rate against error.

The entity's track comes from a flight log (ArduPilot dataflash through
pymavlink, PX4 ULog through pyulog), resampled to a uniform frame like the
scalar readers do, or from a JSBSim flight (:func:`jsbsim_track`). The extrapolation is the core's
``dis_extrapolate`` (``core/src/pose.rs``), the function a receiving federate
calls every frame.

Protocol (IEEE 1278.1-2012, Sec. 5.2.5 and Annex E, as simulated here)
----------------------------------------------------------------------
* The sender knows the true state every frame. It keeps a copy of what the
  receivers compute: the last state sent, extrapolated by the model.
* It sends a new state when that copy's position error exceeds
  ``threshold_m`` or its orientation error exceeds ``threshold_deg`` (the
  standard's position and orientation thresholds, defaults 1 m and 3 deg),
  when ``heartbeat_s`` (default 5 s) passed since the last state, and never
  faster than ``max_rate_hz``.
* The receiver gets each state ``latency_s`` after it was sent and
  extrapolates it from its time stamp to the present.
* A fixed-rate policy (``rate_hz``) sends every ``1/rate_hz`` regardless.

The state sent: world position, orientation, world (``*W`` models) or body
(``*B``) velocity and acceleration, body angular velocity -- what an Entity
State PDU carries.
"""

import math
import os
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import DataError, DesignError
from ..flightlogs import _common_grid, _strict, read_dataflash_fields
from ..readlimits import as_limits, check_regular_file
from . import so3
from .. import catalog as _catalog
from .predictors import DIS_MODELS

__all__ = ["EntityTrack", "read_track", "jsbsim_track", "dead_reckon", "sweep", "DeadReckoningResult", "DEFAULT_THRESHOLDS",
           "DEFAULT_RATES_HZ", "quaternion_from_euler"]

#: (position m, orientation deg) threshold pairs of the default sweep.
DEFAULT_THRESHOLDS = _catalog.DEAD_RECKONING_THRESHOLDS

#: Fixed send rates of the default sweep, Hz.
DEFAULT_RATES_HZ = _catalog.DEAD_RECKONING_RATES_HZ


def quaternion_from_euler(roll, pitch, yaw):
    """Body-to-world quaternions ``[w, x, y, z]`` of 3-2-1 (yaw, pitch, roll) Euler angles.

    Parameters
    ----------
    roll, pitch, yaw : array_like
        Radians.

    Returns
    -------
    ndarray, shape (n, 4)
    """
    cr, sr = np.cos(np.asarray(roll) / 2), np.sin(np.asarray(roll) / 2)
    cp, sp = np.cos(np.asarray(pitch) / 2), np.sin(np.asarray(pitch) / 2)
    cy, sy = np.cos(np.asarray(yaw) / 2), np.sin(np.asarray(yaw) / 2)
    return np.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy], axis=-1)


@dataclass(frozen=True)
class EntityTrack:
    """A 6-DoF track on a uniform frame (world = local NED, metres).

    Attributes
    ----------
    t : ndarray, shape (n,)
    p : ndarray, shape (n, 3)
        World position.
    q : ndarray, shape (n, 4)
        Orientation, body to world.
    v : ndarray, shape (n, 3)
        World velocity.
    omega : ndarray, shape (n, 3)
        Body angular velocity, rad/s.
    frame_s : float
    name : str
    meta : dict
        ``source``, the messages used, how position and rates were obtained.
    """

    t: np.ndarray
    p: np.ndarray
    q: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    frame_s: float
    name: str = ""
    meta: dict = None

    def acceleration(self, window_frames=5):
        """Causal world acceleration: ``(v_k - v_{k-m}) / (m T)``.

        Parameters
        ----------
        window_frames : int
            ``m``; a longer window averages the noise of differentiated velocity.

        Returns
        -------
        ndarray, shape (n, 3)
        """
        return _causal_slope(self.v, window_frames, self.frame_s)

    def body_velocity(self):
        """Velocity in body coordinates ``R^T v``."""
        return so3.rotate(so3.conjugate(self.q), self.v)


def _causal_slope(x, m, T):
    m = max(1, int(m))
    k = np.arange(x.shape[0])
    j = np.maximum(k - m, 0)
    span = np.maximum(k - j, 1)[:, None] * T  # k = 0: x[0] - x[0] = 0
    return (x - x[j]) / span


def _dataflash(path_s, frame_s):
    keys = {"EKF1": ("Roll", "Pitch", "Yaw", "VN", "VE", "VD", "PN", "PE", "PD"), "IMU": ("GyrX", "GyrY", "GyrZ")}
    limits = as_limits(None)
    path_s, size = check_regular_file(path_s, limits)
    rows = read_dataflash_fields(path_s, size, keys, limits)
    if len(rows["EKF1"]) < 10:
        raise DataError(f"{path_s}: fewer than 10 EKF1 messages (needs attitude, velocity and position)")

    def series(kind):
        a = rows[kind]
        o = np.argsort(a[:, 0], kind="stable")
        return _strict(a[o, 0], a[o, 1:])

    te, e = series("EKF1")
    frame = float(frame_s or np.median(np.diff(te)))
    streams = [te]
    gyro = None
    if len(rows["IMU"]) >= 10:
        gyro = series("IMU")
        streams.append(gyro[0])
    grid = _common_grid(path_s, streams, frame, "flight-log")
    q_raw = so3.continuous(quaternion_from_euler(*np.radians(e[:, :3]).T))
    q = so3.continuous(so3.slerp(grid, te, q_raw))
    v = np.stack([np.interp(grid, te, e[:, 3 + i]) for i in range(3)], axis=1)
    pos = np.stack([np.interp(grid, te, e[:, 6 + i]) for i in range(3)], axis=1)
    meta = {"source": path_s, "format": "dataflash", "attitude": "EKF1 Roll/Pitch/Yaw (3-2-1)",
            "velocity": "EKF1 VN/VE/VD"}
    if np.ptp(pos[:, 0]) == 0 and np.ptp(pos[:, 1]) == 0:
        # No GPS: the EKF logs zero horizontal position while its velocity moves;
        # a consistent track integrates the velocity (trapezoid).
        pos = np.concatenate([[np.zeros(3)], np.cumsum(0.5 * (v[1:] + v[:-1]) * frame, axis=0)]) + pos[0]
        meta["position"] = "EKF1 PN/PE are zero (no GPS fix): position = trapezoidal integral of VN/VE/VD"
        warnings.warn(f"{path_s}: EKF1 PN/PE are all zero (no GPS); the position is the integral of the "
                      "EKF velocity", stacklevel=3)
    else:
        meta["position"] = "EKF1 PN/PE/PD"
    if gyro is not None:
        omega = np.stack([np.interp(grid, gyro[0], gyro[1][:, i]) for i in range(3)], axis=1)
        meta["omega"] = "IMU GyrX/GyrY/GyrZ"
    else:
        omega, _ = so3.body_rates(q, frame)
        meta["omega"] = "backward difference of the attitude on SO(3)"
    return grid, pos, q, v, omega, frame, meta, streams


def _ulog(path_s, frame_s):
    from ..optional import require
    ULog = require("pyulog", "reading PX4 ULog files").ULog

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            u = ULog(path_s, ["vehicle_attitude", "vehicle_local_position", "vehicle_angular_velocity",
                              "sensor_combined"])
    except Exception as e:
        raise DataError(f"{path_s}: corrupted ULog ({type(e).__name__}: {e})") from None
    d = {x.name: x.data for x in u.data_list if x.multi_id == 0}
    for need in ("vehicle_attitude", "vehicle_local_position"):
        if need not in d:
            raise DataError(f"{path_s}: no {need} messages")
    att, lp = d["vehicle_attitude"], d["vehicle_local_position"]
    ta, qa = _strict(att["timestamp"] * 1e-6, np.stack([att[f"q[{i}]"] for i in range(4)], axis=1))
    tl, lpv = _strict(lp["timestamp"] * 1e-6, np.stack([lp[k] for k in ("x", "y", "z", "vx", "vy", "vz")], axis=1))
    frame = float(frame_s or np.median(np.diff(tl)))
    streams = [ta, tl]
    grid = _common_grid(path_s, streams, frame, "flight-log")
    q = so3.continuous(so3.slerp(grid, ta, so3.continuous(so3.normalize(qa))))
    pos = np.stack([np.interp(grid, tl, lpv[:, i]) for i in range(3)], axis=1)
    v = np.stack([np.interp(grid, tl, lpv[:, 3 + i]) for i in range(3)], axis=1)
    meta = {"source": path_s, "format": "ulog", "attitude": "vehicle_attitude q",
            "position": "vehicle_local_position x/y/z", "velocity": "vehicle_local_position vx/vy/vz"}
    if "vehicle_angular_velocity" in d:
        av = d["vehicle_angular_velocity"]
        tw, w = _strict(av["timestamp"] * 1e-6, np.stack([av[f"xyz[{i}]"] for i in range(3)], axis=1))
        meta["omega"] = "vehicle_angular_velocity"
    elif "sensor_combined" in d:
        sc = d["sensor_combined"]
        tw, w = _strict(sc["timestamp"] * 1e-6, np.stack([sc[f"gyro_rad[{i}]"] for i in range(3)], axis=1))
        meta["omega"] = "sensor_combined gyro_rad"
    else:
        tw = None
    if tw is not None:
        omega = np.stack([np.interp(grid, tw, w[:, i]) for i in range(3)], axis=1)
    else:
        omega, _ = so3.body_rates(q, frame)
        meta["omega"] = "backward difference of the attitude on SO(3)"
    return grid, pos, q, v, omega, frame, meta, streams


def read_track(path, format="auto", frame_s=None):
    """Read a 6-DoF track from a flight log.

    Parameters
    ----------
    path : str or os.PathLike
    format : {'auto', 'dataflash', 'ulog'}
        ``auto`` by extension (``.BIN``/``.bin`` dataflash, ``.ulg`` ULog).
    frame_s : float, optional
        Uniform frame to resample to (default the median interval of the
        attitude/position stream).

    Returns
    -------
    EntityTrack

    Raises
    ------
    DataError
        Missing file, unknown format, missing messages, corrupted log.

    Warns
    -----
    UserWarning
        The streams and rates interpolated onto the common grid; a position
        integrated from velocity (a log without GPS).
    """
    path_s = os.fspath(path)
    if not os.path.exists(path_s):
        raise DataError(f"{path_s}: no such file")
    fmt = format
    if fmt == "auto":
        ext = os.path.splitext(path_s)[1].lower()
        fmt = {".bin": "dataflash", ".ulg": "ulog"}.get(ext)
        if fmt is None:
            raise DataError(f"{path_s}: cannot tell the log format from {ext!r}; give format='dataflash' or 'ulog'")
    if fmt == "dataflash":
        grid, pos, q, v, omega, frame, meta, streams = _dataflash(path_s, frame_s)
    elif fmt == "ulog":
        grid, pos, q, v, omega, frame, meta, streams = _ulog(path_s, frame_s)
    else:
        raise DataError(f"unknown track format {format!r}; use auto, dataflash or ulog")
    rates = ", ".join(f"{1 / np.median(np.diff(s)):.3g} Hz" for s in streams)
    warnings.warn(f"{path_s}: streams ({rates}) interpolated onto a uniform {1 / frame:.4g} Hz grid "
                  f"({grid.size} frames; orientation by slerp)", stacklevel=2)
    return EntityTrack(grid, pos, q, v, omega, frame, os.path.basename(path_s), meta)


def jsbsim_track(aircraft="737", duration_s=120.0, frame_s=1 / 30, turbulence=True, seed=0):
    """Fly a JSBSim aircraft through S-turns and gentle climbs and record its 6-DoF track.

    A bank-angle and pitch-attitude hold (proportional-derivative on the
    aileron and elevator, about trim) follows ``phi_cmd = 25 deg sin(2 pi t /
    40 s)`` (from t = 5 s) and ``theta_cmd = theta_trim + 3 deg sin(2 pi t /
    30 s)``: continuous turns in both directions, the manoeuvring a remote
    aircraft shows a DIS federate.

    Parameters
    ----------
    aircraft : str
        A name of :data:`delaycomp.sim.aircraft.AIRCRAFT` (default the 737 at
        2000 ft, 150 kt).
    duration_s : float
    frame_s : float
        Frame of the simulation and of the track (default 1/30 s).
    turbulence : bool
        Light Dryden turbulence (MIL-F-8785C, 15 ft/s at 20 ft).
    seed : int
        JSBSim's random seed (the turbulence).

    Returns
    -------
    EntityTrack
        Position in a local flat-earth NED frame at the start (m), velocity
        ``velocities/v-{north,east,down}-fps``, orientation from
        ``attitude/{phi,theta,psi}-rad`` (3-2-1), body rate
        ``velocities/{p,q,r}-rad_sec``.
    """
    from ..sim.aircraft import JSBSimAircraft, Turbulence

    if not (duration_s > 0 and frame_s > 0):
        raise DesignError(f"duration_s and frame_s must be > 0, got {duration_s!r}, {frame_s!r}")
    ac = JSBSimAircraft(aircraft, frame_s=frame_s, track_lateral=False, seed=seed,
                        turbulence=Turbulence() if turbulence else None).start()
    fdm = ac.fdm
    ft = 0.3048
    n = int(round(duration_s / frame_s))
    rec = np.empty((n, 13))
    for k in range(n):
        t = k * frame_s
        phi_cmd = math.radians(25.0) * math.sin(2 * math.pi * t / 40.0) if t > 5.0 else 0.0
        th_cmd = ac.trim["theta_rad"] + math.radians(3.0) * math.sin(2 * math.pi * t / 30.0)
        phi, theta, p, q = fdm["attitude/phi-rad"], fdm["attitude/theta-rad"], fdm["velocities/p-rad_sec"], \
            fdm["velocities/q-rad_sec"]
        ac.act(0.8 * (phi_cmd - phi) - 0.4 * p, 2.0 * (th_cmd - theta) - 1.0 * q)
        rec[k] = [t, fdm["attitude/phi-rad"], fdm["attitude/theta-rad"], fdm["attitude/psi-rad"],
                  fdm["position/lat-geod-rad"], fdm["position/long-gc-rad"], fdm["position/h-sl-meters"],
                  fdm["velocities/v-north-fps"] * ft, fdm["velocities/v-east-fps"] * ft,
                  fdm["velocities/v-down-fps"] * ft, fdm["velocities/p-rad_sec"], fdm["velocities/q-rad_sec"],
                  fdm["velocities/r-rad_sec"]]
    r_earth = 6371008.8
    lat0, lon0, h0 = rec[0, 4:7]
    pos = np.stack([(rec[:, 4] - lat0) * r_earth, (rec[:, 5] - lon0) * r_earth * math.cos(lat0),
                    -(rec[:, 6] - h0)], axis=1)
    q = so3.continuous(quaternion_from_euler(rec[:, 1], rec[:, 2], rec[:, 3]))
    meta = {"source": f"jsbsim:{aircraft}", "format": "jsbsim", "manoeuvre": "S-turns +-25 deg (40 s), pitch +-3 deg (30 s)",
            "position": "lat/lon/h -> local flat-earth NED", "omega": "velocities/[pqr]-rad_sec",
            "turbulence": bool(turbulence)}
    return EntityTrack(rec[:, 0], pos, q, rec[:, 7:10], rec[:, 10:13], float(frame_s), f"jsbsim-{aircraft}", meta)


@dataclass(frozen=True)
class DeadReckoningResult:
    """One model and send policy on one track.

    Attributes
    ----------
    model : str
        DIS model (``static`` ... ``fvb``).
    policy : str
        ``threshold 0.5 m / 3 deg`` or ``fixed 10 Hz``.
    threshold_m, threshold_deg, rate_hz : float or None
    packets : int
    packets_per_s : float
    position_mean_m, position_p99_m, position_max_m : float
        Receiver's position error over every frame.
    angle_mean_deg, angle_p99_deg, angle_max_deg : float
        Receiver's full rotation angle error.
    """

    model: str
    policy: str
    threshold_m: object
    threshold_deg: object
    rate_hz: object
    packets: int
    packets_per_s: float
    position_mean_m: float
    position_p99_m: float
    position_max_m: float
    angle_mean_deg: float
    angle_p99_deg: float
    angle_max_deg: float

    def to_dict(self):
        """The fields as a dict."""
        return dict(self.__dict__)


def dead_reckon(track, model, threshold_m=None, threshold_deg=None, rate_hz=None, heartbeat_s=5.0,
                max_rate_hz=30.0, latency_s=0.0, accel_window_frames=5):
    """Simulate sender and receiver of one entity with one DIS model.

    Parameters
    ----------
    track : EntityTrack
    model : str
        One of ``static, fpw, rpw, rvw, fvw, fpb, rpb, rvb, fvb``.
    threshold_m, threshold_deg : float, optional
        Send thresholds (threshold policy; both needed).
    rate_hz : float, optional
        Fixed send rate (instead of thresholds).
    heartbeat_s : float
        Longest interval between states (threshold policy).
    max_rate_hz : float
        Highest send rate (threshold policy); default 30 Hz.
    latency_s : float
        Network delay from sender to receiver.
    accel_window_frames : int
        Window of the causal acceleration estimate (:meth:`EntityTrack.acceleration`).

    Returns
    -------
    DeadReckoningResult
    """
    from .. import _core

    if model not in DIS_MODELS:
        raise DesignError(f"unknown DIS model {model!r}; use {', '.join(DIS_MODELS)}")
    fixed = rate_hz is not None
    if fixed and not (rate_hz > 0):
        raise DesignError(f"rate_hz must be > 0, got {rate_hz!r}")
    if not fixed and not (threshold_m is not None and threshold_deg is not None
                          and threshold_m > 0 and threshold_deg > 0):
        raise DesignError("give rate_hz, or threshold_m and threshold_deg (both > 0)")
    if latency_s < 0:
        raise DesignError(f"latency_s must be >= 0, got {latency_s!r}")
    T = track.frame_s
    body = model.endswith("b")
    a_w = track.acceleration(accel_window_frames)
    v_b = track.body_velocity()
    lin_v = v_b if body else track.v
    lin_a = _causal_slope(v_b, accel_window_frames, T) if body else a_w
    states = np.concatenate([track.p, track.q, lin_v, lin_a, track.omega], axis=1)
    n = track.t.size
    t = track.t
    min_gap = 0.0 if fixed else 1.0 / max_rate_hz
    sent = [0]
    if fixed:
        # the first frame at or after each tick t0 + j/rate: the mean rate is the
        # rate even when it does not divide the frame rate
        ticks = t[0] + np.arange(1, int((t[-1] - t[0]) * rate_hz + 1e-9) + 1) / rate_hz
        ks = np.unique(np.searchsorted(t, ticks - 1e-9))
        sent.extend(int(k) for k in ks if 0 < k < n)
    else:
        # The sender's copy of the receiver: extrapolate the last state over the
        # frames up to the heartbeat at once, send at the first frame (at least
        # 1/max_rate_hz later) whose error exceeds a threshold.
        # Chunks of growing length keep the work near the frames actually scanned.
        last, start, width = 0, 1, 8
        while start < n:
            ks = np.arange(start, min(n, start + width))
            o = _dr(_core, model, states[last], t[ks] - t[last])
            bad = (np.linalg.norm(o[:, 4:] - track.p[ks], axis=1) > threshold_m) | (
                so3.angle_between_deg(o[:, :4], track.q[ks]) > threshold_deg)
            bad |= t[ks] - t[last] >= heartbeat_s - 1e-9
            bad &= t[ks] - t[last] >= min_gap - 1e-9
            hit = np.flatnonzero(bad)
            if hit.size == 0:
                start, width = int(ks[-1]) + 1, width * 2
                continue
            last = int(ks[hit[0]])
            sent.append(last)
            start, width = last + 1, 8
    sent_k = np.asarray(sent)
    # The receiver: the newest state whose arrival time (sent + latency) has come.
    j = np.searchsorted(t[sent_k] + latency_s, t + 1e-12, side="right") - 1
    ok = j >= 0
    src = sent_k[np.maximum(j, 0)]
    o = _dr(_core, model, states[src], t - t[src])
    pos_err = np.where(ok, np.linalg.norm(o[:, 4:] - track.p, axis=1), np.nan)
    ang_err = np.where(ok, so3.angle_between_deg(o[:, :4], track.q), np.nan)
    pe, ae = pos_err[np.isfinite(pos_err)], ang_err[np.isfinite(ang_err)]
    dur = t[-1] - t[0] + T
    policy = f"fixed {rate_hz:g} Hz" if fixed else f"threshold {threshold_m:g} m / {threshold_deg:g} deg"
    return DeadReckoningResult(
        model, policy, None if fixed else float(threshold_m), None if fixed else float(threshold_deg),
        float(rate_hz) if fixed else None, int(sent_k.size), float(sent_k.size / dur),
        float(pe.mean()), float(np.percentile(pe, 99)), float(pe.max()),
        float(ae.mean()), float(np.percentile(ae, 99)), float(ae.max()))


def _dr(core, model, states, dt):
    states = np.ascontiguousarray(np.broadcast_to(states, (dt.size, 16)))
    return core.dis_extrapolate_many(model, states, np.ascontiguousarray(dt, dtype=float))


def sweep(track, models=DIS_MODELS, thresholds=DEFAULT_THRESHOLDS, rates_hz=DEFAULT_RATES_HZ, **kwargs):
    """:func:`dead_reckon` for every model and send policy.

    Parameters
    ----------
    track : EntityTrack
    models : sequence of str
    thresholds : sequence of (float, float)
        ``(threshold_m, threshold_deg)`` pairs.
    rates_hz : sequence of float
        Fixed send rates.
    **kwargs
        Passed to :func:`dead_reckon` (``heartbeat_s``, ``max_rate_hz``, ``latency_s``, ...).

    Returns
    -------
    list of DeadReckoningResult
    """
    out = []
    for m in models:
        for th_m, th_d in thresholds:
            out.append(dead_reckon(track, m, threshold_m=th_m, threshold_deg=th_d, **kwargs))
        for r in rates_hz:
            out.append(dead_reckon(track, m, rate_hz=r, **kwargs))
    return out
