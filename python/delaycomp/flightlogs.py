"""Readers of flight logs: PX4 ULog (pyulog) and ArduPilot dataflash (pymavlink), roll,
pitch or yaw (unwrapped), their streams interpolated onto one uniform grid; and the
quaternion and Euler-angle kinematics they need. Called through
:func:`delaycomp.readers.read_run` (formats ``ulog`` and ``dataflash``)."""

import array
import math
import os
import warnings

import numpy as np

from .errors import DataError
from .readlimits import as_limits, check_gaps, check_grid, check_regular_file, quiet_library, read_regular_file
from .runs import DEFAULT_UNIFORM_TOLERANCE, Run, _frame_value
from .tables import causal_derivative

__all__ = ["AXES", "euler_from_quaternion", "body_to_euler_rates", "euler_yaw_rate", "read_ulog", "read_dataflash",
           "scan_dataflash", "read_dataflash_fields"]

#: Axes of the flight-log readers (and of JSBSim's); yaw is unwrapped.
AXES = ("roll", "pitch", "yaw")

#: How a reader derives y'' it does not find in the file (:func:`delaycomp.tables.causal_derivative`).
_DERIVED = "causal 3-point backward difference of dy"


# -- quaternions and Euler angles -----------------------------------------------
def euler_from_quaternion(q0, q1, q2, q3):
    """Roll, pitch, yaw (rad, ZYX / 3-2-1 order) of the unit quaternion
    ``q = q0 + q1 i + q2 j + q3 k`` (body to earth, PX4 convention)."""
    q0, q1, q2, q3 = (np.asarray(x, dtype=float) for x in (q0, q1, q2, q3))
    roll = np.arctan2(2 * (q0 * q1 + q2 * q3), 1 - 2 * (q1 * q1 + q2 * q2))
    pitch = np.arcsin(np.clip(2 * (q0 * q2 - q3 * q1), -1.0, 1.0))
    yaw = np.arctan2(2 * (q0 * q3 + q1 * q2), 1 - 2 * (q2 * q2 + q3 * q3))
    return roll, pitch, yaw


def body_to_euler_rates(phi, theta, p, q, r):
    """Euler angle rates from body rates (3-2-1 angles):
    phi' = p + (q sin phi + r cos phi) tan theta, theta' = q cos phi - r sin phi."""
    sphi, cphi = np.sin(phi), np.cos(phi)
    return p + (q * sphi + r * cphi) * np.tan(theta), q * cphi - r * sphi


def euler_yaw_rate(phi, theta, q, r):
    """Euler yaw rate from body rates (3-2-1 angles): psi' = (q sin phi + r cos phi) / cos theta."""
    return (q * np.sin(phi) + r * np.cos(phi)) / np.cos(theta)


def _euler_accels(phi, theta, dphi, dtheta, q, r, dp, dq, dr):
    """Second derivatives of roll and pitch from body rates and their derivatives
    (differentiating :func:`body_to_euler_rates`)."""
    sphi, cphi, tth = np.sin(phi), np.cos(phi), np.tan(theta)
    sec2 = 1.0 + tth * tth
    ddphi = dp + (dq * sphi + dr * cphi) * tth + (q * cphi - r * sphi) * dphi * tth + (q * sphi + r * cphi) * sec2 * dtheta
    ddtheta = dq * cphi - dr * sphi - (q * sphi + r * cphi) * dphi
    return ddphi, ddtheta


def _common_grid(path, t_list, frame_s, what, limits=None):
    """The uniform grid where the streams ``t_list`` overlap; its length is checked
    against ``limits`` (per sample of the first stream, the attitude) before it is made."""
    t0 = max(t[0] for t in t_list)
    t1 = min(t[-1] for t in t_list)
    if not t1 > t0:
        raise DataError(f"{path}: the {what} streams do not overlap in time")
    n = check_grid(path, t0, t1, frame_s, t_list[0].size, limits, what=f"the {what} streams")
    return t0 + frame_s * np.arange(n)


def _log_frame(path, frame_s, t_att, what, limits):
    """The grid's frame: ``frame_s`` validated, else the attitude's median interval;
    an attitude gap longer than ``limits.max_gap_frames`` frames is refused."""
    if t_att.size < 2:
        raise DataError(f"{path}: fewer than 2 {what} samples with increasing time stamps")
    if frame_s is None:
        frame_s = float(np.median(np.diff(t_att)))
        if not (math.isfinite(frame_s) and frame_s > 0):
            raise DataError(f"{path}: the {what} time stamps give no frame (median interval {frame_s!r})")
    else:
        frame_s = _frame_value(frame_s, path)
    check_gaps(path, t_att, frame_s, limits, lines=None)
    return frame_s


def _strict(t, *vals):
    """Drop samples whose time does not increase (duplicate stamps in logs)."""
    keep = np.concatenate(([True], np.diff(t) > 0))
    return (t[keep],) + tuple(v[keep] for v in vals)


_ULOG_TYPES = frozenset(b"BFIMPQARDLCSO")


def _check_log(path, axis, limits=None):
    """Path string and size of a flight log to read for ``axis``, or a DataError
    (a directory, FIFO or device is refused before any library opens it)."""
    path_s = os.fspath(path)
    if axis not in AXES:
        raise DataError(f"{path_s}: axis must be one of {', '.join(AXES)}, got {axis!r}")
    path_s, size = check_regular_file(path_s, limits)
    if size == 0:
        raise DataError(f"{path_s}: empty file (0 bytes)")
    return path_s, size


def _resampled_run(path_s, fmt, what, names, streams, grid, frame_s, axis, src, signals, tol, limits=None):
    """The Run of a flight log's streams interpolated onto ``grid``, with the warning that says so.

    ``names`` label ``streams`` (their time stamps) in the warning and in
    ``meta['resampled']``; ``signals`` are (y, dy, ddy, u) on the grid.
    """
    rates = ", ".join(f"{n} {1 / np.median(np.diff(s)):.3g} Hz" for n, s in zip(names, streams))
    # stacklevel/_warn_level count this helper, the reader and read_run.
    warnings.warn(
        f"{path_s}: {what} streams ({rates}) interpolated onto a common uniform {1 / frame_s:.4g} Hz grid "
        f"({grid.size} samples from t = {grid[0]:.6g} s)",
        stacklevel=4,
    )
    meta = {
        "format": fmt,
        "source": path_s,
        "axis": axis,
        "columns": src,
        "units": {"y": "rad", "dy": "rad/s", "ddy": "rad/s^2", "u": "norm"},
        "resampled": {"frame_s": frame_s, "method": "linear", "streams": rates},
    }
    return Run(grid, *signals, frame_s=frame_s, meta=meta, uniform_tolerance=tol, limits=limits, _warn_level=6)


def _scan_ulog(path, size, limits=None):
    """Walk the ULog message stream (16-byte header, then messages of
    ``uint16 size, uint8 type, payload``). Returns None if every message is
    well-formed, else ``(offset, reason, at_end)``; ``at_end`` marks a last
    message cut short (a log whose recording stopped)."""
    import struct

    data = read_regular_file(path, limits)
    size = len(data)
    off = 16
    if size < 16:
        return (size, "file shorter than the 16-byte ULog header", False)
    while off < size:
        if off + 3 > size:
            return (off, f"truncated message header ({size - off} of 3 bytes)", True)
        msg_size, = struct.unpack_from("<H", data, off)
        mtype = data[off + 2]
        if mtype not in _ULOG_TYPES:
            return (off, f"invalid message type 0x{mtype:02x}", False)
        if off + 3 + msg_size > size:
            return (off, f"message '{chr(mtype)}' of {msg_size} bytes runs past the end of the file (truncated)", True)
        off += 3 + msg_size
    return None


def _read_ulog(path, axis="roll", frame_s=None, tol=DEFAULT_UNIFORM_TOLERANCE, strict=False, limits=None, **_):
    """PX4 ULog through pyulog.

    y: roll, pitch or yaw (unwrapped) from the ``vehicle_attitude`` quaternion; y':
    Euler rate from body rates (``vehicle_angular_velocity`` ``xyz``, else
    ``vehicle_attitude`` ``rollspeed...``, else ``sensor_combined`` gyro);
    y'': from ``vehicle_angular_acceleration`` if logged (roll, pitch), else the
    causal derivative of y' (:func:`delaycomp.tables.causal_derivative`); u:
    ``manual_control_setpoint`` roll/pitch/yaw stick if logged, else the controller's
    torque command ``actuator_controls_0`` ``control[0..2]``. All are
    interpolated onto a uniform grid at ``frame_s`` (default the attitude's
    median interval), with a warning.

    The message stream is checked first: an invalid message raises
    :class:`DataError` with its byte offset; a last message cut short (the
    recording stopped) only warns unless ``strict``. The grid is bounded by
    ``limits`` (:class:`delaycomp.readlimits.ReadLimits`) before it is made: an
    attitude gap longer than ``max_gap_frames``, or time stamps in bursts that
    make the median interval tiny, raise a DataError.
    """
    from .optional import require
    ULog = require("pyulog", "reading PX4 ULog files").ULog

    limits = as_limits(limits)
    path_s, size = _check_log(path, axis, limits)
    head = read_regular_file(path_s, limits, max_bytes=16)
    if head[:7] != b"ULog\x01\x12\x35":
        raise DataError(f"{path_s}: byte offset 0: not a ULog file (bad magic {head[:7]!r})")
    bad = _scan_ulog(path_s, size, limits)
    if bad is not None:
        off, why, at_end = bad
        if not at_end or strict:
            raise DataError(f"{path_s}: byte offset {off}: corrupted ULog ({why})")
        warnings.warn(f"{path_s}: byte offset {off}: {why}; read the messages before it", stacklevel=3)
    topics = ["vehicle_attitude", "vehicle_angular_velocity", "vehicle_angular_acceleration",
              "sensor_combined", "manual_control_setpoint", "actuator_controls_0"]
    try:
        with warnings.catch_warnings(), quiet_library():
            warnings.simplefilter("ignore")
            ulog = ULog(path_s, topics)
    except Exception as e:
        raise DataError(f"{path_s}: corrupted ULog ({type(e).__name__}: {e})") from None
    data = {}
    for d in ulog.data_list:
        if d.multi_id == 0 and d.name not in data:
            data[d.name] = d.data
    if "vehicle_attitude" not in data or len(data["vehicle_attitude"]["timestamp"]) < 2:
        corrupt = getattr(ulog, "file_corruption", False)
        where = f"byte offset {bad[0]}: {bad[1]}; " if bad is not None else ""
        raise DataError(
            f"{path_s}: {where}no vehicle_attitude messages"
            + (" (corrupted file; pyulog stopped reading it)" if corrupt and bad is None else "")
        )
    att = data["vehicle_attitude"]
    ta = att["timestamp"].astype(float) * 1e-6
    ta, q0, q1, q2, q3 = _strict(ta, att["q[0]"], att["q[1]"], att["q[2]"], att["q[3]"])
    phi, theta, psi = euler_from_quaternion(q0, q1, q2, q3)
    src = {"y": f"vehicle_attitude q -> {axis}"}
    if "vehicle_angular_velocity" in data:
        av = data["vehicle_angular_velocity"]
        tr = av["timestamp"].astype(float) * 1e-6
        tr, p, q, r = _strict(tr, av["xyz[0]"], av["xyz[1]"], av["xyz[2]"])
        src["dy"] = "vehicle_angular_velocity xyz"
    elif "rollspeed" in att:
        tr, p, q, r = _strict(att["timestamp"].astype(float) * 1e-6, att["rollspeed"], att["pitchspeed"], att["yawspeed"])
        src["dy"] = "vehicle_attitude rollspeed/pitchspeed/yawspeed"
    elif "sensor_combined" in data:
        sc = data["sensor_combined"]
        tr, p, q, r = _strict(sc["timestamp"].astype(float) * 1e-6, sc["gyro_rad[0]"], sc["gyro_rad[1]"], sc["gyro_rad[2]"])
        src["dy"] = "sensor_combined gyro_rad"
    else:
        raise DataError(f"{path_s}: no body rates (vehicle_angular_velocity, vehicle_attitude rates or sensor_combined)")
    streams = [ta, tr]
    acc = None
    if "vehicle_angular_acceleration" in data:
        aa = data["vehicle_angular_acceleration"]
        acc = _strict(aa["timestamp"].astype(float) * 1e-6, aa["xyz[0]"], aa["xyz[1]"], aa["xyz[2]"])
        streams.append(acc[0])
    man = None
    if "manual_control_setpoint" in data:
        mc = data["manual_control_setpoint"]
        # stick fields: roll/pitch/yaw (PX4 >= 1.14), else y/x/r
        key = {"roll": "roll" if "roll" in mc else "y", "pitch": "pitch" if "pitch" in mc else "x",
               "yaw": "yaw" if "yaw" in mc else "r"}[axis]
        if key in mc:
            man = _strict(mc["timestamp"].astype(float) * 1e-6, mc[key])
            streams.append(man[0])
            src["u"] = f"manual_control_setpoint {key}"
    if man is None and "actuator_controls_0" in data:
        # no stick logged: the attitude controller's torque command to the mixer
        # (control[0..2] = roll, pitch, yaw, normalised)
        ac = data["actuator_controls_0"]
        key = f"control[{AXES.index(axis)}]"
        if key in ac:
            man = _strict(ac["timestamp"].astype(float) * 1e-6, ac[key])
            streams.append(man[0])
            src["u"] = f"actuator_controls_0 {key} (no manual_control_setpoint)"
    frame_s = _log_frame(path_s, frame_s, ta, "vehicle_attitude", limits)
    grid = _common_grid(path_s, streams, frame_s, "ULog", limits)
    gi = lambda tt, v: np.interp(grid, tt, v)  # noqa: E731
    phi_g = gi(ta, np.unwrap(phi))
    theta_g = gi(ta, theta)
    p_g, q_g, r_g = gi(tr, p), gi(tr, q), gi(tr, r)
    dphi, dtheta = body_to_euler_rates(phi_g, theta_g, p_g, q_g, r_g)
    if axis == "yaw":
        # unwrapped before interpolation: a wrap between two samples would interpolate across 2 pi
        psi_g = gi(ta, np.unwrap(psi))
        dpsi = euler_yaw_rate(phi_g, theta_g, q_g, r_g)
        src["y"] = "vehicle_attitude q -> yaw (unwrapped)"
    if acc is not None:
        dp, dq, dr = (gi(acc[0], acc[k]) for k in (1, 2, 3))
        ddphi, ddtheta = _euler_accels(phi_g, theta_g, dphi, dtheta, q_g, r_g, dp, dq, dr)
        src["ddy"] = "vehicle_angular_acceleration xyz -> Euler"
    else:
        ddphi, ddtheta = causal_derivative(dphi, grid), causal_derivative(dtheta, grid)
        src["ddy"] = _DERIVED
    if axis == "yaw":
        # the Euler yaw acceleration needs p-dot terms the log may lack: derived from dy
        y, dy, ddy = psi_g, dpsi, causal_derivative(dpsi, grid)
        src["ddy"] = _DERIVED
    else:
        y, dy, ddy = (phi_g, dphi, ddphi) if axis == "roll" else (theta_g, dtheta, ddtheta)
    u = gi(man[0], man[1]) if man is not None else None
    return _resampled_run(path_s, "ulog", "ULog", ("attitude", "rates", "accel/stick", "stick"), streams,
                          grid, frame_s, axis, src, (y, dy, ddy, u), tol, limits)


#: Bytes at the end of a dataflash log that may be garbage without being corrupt
#: (pymavlink's own allowance: block-based logs pad their last page).
_DF_TAIL_BYTES = 528

#: Fields read from each dataflash message type.
_DF_FIELDS = {"ATT": ("Roll", "Pitch", "Yaw"), "IMU": ("GyrX", "GyrY", "GyrZ"), "RATE": ("R", "P", "Y"),
              "RCIN": ("C1", "C2", "C4")}


def scan_dataflash(data):
    """Walk the messages of an ArduPilot dataflash log and count the corrupt bytes.

    A message is ``0xA3 0x95 type`` and a body; its length comes from the ``FMT``
    message (type 0x80, 89 bytes) that defines the type. Bytes that do not start a
    message of a defined type are corrupt: they are skipped to the next ``0xA3 0x95``
    (as pymavlink does), and each run of them is one corrupt stretch. A last message
    cut short, and garbage in the last 528 bytes (pymavlink's allowance for a padded
    last block), are not counted.

    Parameters
    ----------
    data : bytes
        The log.

    Returns
    -------
    dict
        ``messages`` (well-formed), ``stretches`` and ``corrupt_bytes`` (skipped),
        ``first_offset`` (of the first stretch, or None).
    """
    lengths = {0x80: 89}
    n = len(data)
    off = msgs = stretches = bad = 0
    first = None
    while off + 3 <= n:
        if data[off] == 0xA3 and data[off + 1] == 0x95 and data[off + 2] in lengths:
            ln = lengths[data[off + 2]]
            if off + ln > n:
                break  # the last message cut short
            if data[off + 2] == 0x80 and data[off + 4] >= 3:
                lengths[data[off + 3]] = data[off + 4]
            off += ln
            msgs += 1
            continue
        nxt = data.find(b"\xa3\x95", off + 1)
        nxt = n if nxt < 0 else nxt
        if nxt >= n and n - off < _DF_TAIL_BYTES:
            break  # padding or garbage at the very end
        if first is None or off != last_end:
            stretches += 1
            first = off if first is None else first
        bad += nxt - off
        last_end = off = nxt
    return {"messages": msgs, "stretches": stretches, "corrupt_bytes": bad, "first_offset": first}


def read_dataflash_fields(path_s, size, fields, limits):
    """The fields ``fields`` of an ArduPilot dataflash log, one array per message type.

    The log is scanned first (:func:`scan_dataflash`): more corrupt bytes than
    ``limits.max_corrupt_fraction`` of the file raise a DataError naming the first
    offset; fewer give one warning with the count. pymavlink's own messages are
    silenced (:func:`delaycomp.readlimits.quiet_library`). Only the fields asked for
    are kept, as flat floats (a dict per message would cost a kilobyte each).

    Parameters
    ----------
    path_s : str
        The log, already checked to be a regular file (:func:`check_regular_file`).
    size : int
        Its size in bytes.
    fields : dict
        Message type -> field names, e.g. ``{"ATT": ("Roll", "Pitch")}``.
    limits : ReadLimits

    Returns
    -------
    dict
        Message type -> array ``(n, 1 + len(fields[type]))`` of (time s, fields...) in
        the log's order; a field a message lacks, or that is not a number, is NaN.
    """
    from .optional import require
    mavutil = require("pymavlink.mavutil", "reading ArduPilot dataflash logs")

    scan = scan_dataflash(read_regular_file(path_s, limits))
    frac = scan["corrupt_bytes"] / size
    if scan["stretches"]:
        what = (f"{scan['stretches']:,} corrupt stretch(es), {scan['corrupt_bytes']:,} of {size:,} bytes "
                f"({frac:.2%} of the file), the first at byte offset {scan['first_offset']:,}")
        if frac > limits.max_corrupt_fraction:
            raise DataError(f"{path_s}: byte offset {scan['first_offset']:,}: corrupted dataflash log: {what}; "
                            f"{scan['messages']:,} messages readable ({limits.hint('max_corrupt_fraction')})")
        warnings.warn(f"{path_s}: {what} skipped ({scan['messages']:,} messages read)", stacklevel=4)
    # flat float arrays, one row of (time, fields...) per message: 8 bytes a value
    rows = {k: array.array("d") for k in fields}
    try:
        with warnings.catch_warnings(), quiet_library():
            warnings.simplefilter("ignore")
            mlog = mavutil.mavlink_connection(path_s, dialect="ardupilotmega")
            while True:
                m = mlog.recv_match(type=list(rows))
                if m is None:
                    break
                kind = m.get_type()
                ts = getattr(m, "TimeUS", None)
                ts = ts * 1e-6 if ts is not None else getattr(m, "TimeMS", math.nan) * 1e-3
                # only the fields used: a dict per message would cost a kilobyte each
                rows[kind].append(ts)
                rows[kind].extend(_df_value(getattr(m, k, math.nan)) for k in fields[kind])
            mlog.close()
    except Exception as e:
        raise DataError(f"{path_s}: corrupted dataflash log ({type(e).__name__}: {e})") from None
    return {k: np.frombuffer(v, dtype=float).reshape(-1, 1 + len(fields[k])) for k, v in rows.items()}


def _df_value(v):
    """A dataflash field as a float (NaN if it is not a number)."""
    try:
        return float(v)
    except (TypeError, ValueError):
        return math.nan


def _read_dataflash(path, axis="roll", frame_s=None, tol=DEFAULT_UNIFORM_TOLERANCE, limits=None, **_):
    """ArduPilot dataflash (.BIN) through pymavlink.

    y: ``ATT`` Roll, Pitch or Yaw (deg -> rad; Yaw, a heading in [0, 360), unwrapped);
    y': ``RATE`` R/P/Y (deg/s) if logged, else ``IMU`` GyrX/GyrY/GyrZ (rad/s) converted
    to Euler rates with the attitude; y'': the causal derivative of y'
    (:func:`delaycomp.tables.causal_derivative`); u: ``RCIN`` C1 (roll), C2 (pitch) or
    C4 (yaw), PWM mapped to
    [-1, 1] about 1500 us. The streams are stamped TimeUS or TimeMS and
    arrive at different, uneven rates; all are interpolated onto a uniform grid
    at ``frame_s`` (default the ATT median interval), with a warning.

    The log is scanned first (:func:`scan_dataflash`): more corrupt bytes than
    ``limits.max_corrupt_fraction`` of the file raise a DataError naming the first
    offset; fewer give one warning with the count. pymavlink's own messages (one line
    per bad byte) are silenced (:func:`delaycomp.readlimits.quiet_library`). The grid
    is bounded by ``limits`` as for ULog.
    """
    limits = as_limits(limits)
    path_s, size = _check_log(path, axis, limits)
    rows = read_dataflash_fields(path_s, size, _DF_FIELDS, limits)
    counts = {k: len(a) for k, a in rows.items()}
    if counts["ATT"] < 2:
        raise DataError(f"{path_s}: no ATT messages (not an ArduPilot dataflash log, or corrupted)")

    def series(kind, *keys):
        a = rows[kind]
        ts = a[:, 0]
        vals = [a[:, 1 + _DF_FIELDS[kind].index(k)] for k in keys]
        order = np.argsort(ts, kind="stable")
        return _strict(ts[order], *(v[order] for v in vals))

    ta, roll, pitch, yaw = series("ATT", "Roll", "Pitch", "Yaw")
    # ATT Yaw is a heading in [0, 360) deg: unwrapped before interpolation
    roll, pitch, yaw = np.deg2rad(roll), np.deg2rad(pitch), np.unwrap(np.deg2rad(yaw))
    src = {"y": f"ATT {axis.capitalize()}" + (" (unwrapped)" if axis == "yaw" else "")}
    streams = [ta]
    rate = None
    if counts["RATE"] >= 2:
        tr, rr, rp, ry = series("RATE", "R", "P", "Y")
        rate = (tr, np.deg2rad(rr), np.deg2rad(rp), np.deg2rad(ry), None)
        src["dy"] = "RATE R/P/Y"
    elif counts["IMU"] >= 2:
        tr, gx, gy, gz = series("IMU", "GyrX", "GyrY", "GyrZ")
        rate = (tr, gx, gy, gz)
        src["dy"] = "IMU GyrX/GyrY/GyrZ -> Euler rates"
    else:
        raise DataError(f"{path_s}: no RATE or IMU messages for the rate")
    streams.append(rate[0])
    rc = None
    if counts["RCIN"] >= 2:
        ch = {"roll": "C1", "pitch": "C2", "yaw": "C4"}[axis]
        rc = series("RCIN", ch)
        streams.append(rc[0])
        src["u"] = f"RCIN {ch}"
    frame_s = _log_frame(path_s, frame_s, ta, "ATT", limits)
    grid = _common_grid(path_s, streams, frame_s, "dataflash", limits)
    gi = lambda tt, v: np.interp(grid, tt, v)  # noqa: E731
    phi, theta, psi = gi(ta, roll), gi(ta, pitch), gi(ta, yaw)
    if len(rate) == 5:
        dphi, dtheta, dpsi = gi(rate[0], rate[1]), gi(rate[0], rate[2]), gi(rate[0], rate[3])
    else:
        q_g, r_g = gi(rate[0], rate[2]), gi(rate[0], rate[3])
        dphi, dtheta = body_to_euler_rates(phi, theta, gi(rate[0], rate[1]), q_g, r_g)
        dpsi = euler_yaw_rate(phi, theta, q_g, r_g)
    y, dy = {"roll": (phi, dphi), "pitch": (theta, dtheta), "yaw": (psi, dpsi)}[axis]
    u = (gi(rc[0], rc[1]) - 1500.0) / 500.0 if rc is not None else None
    src["ddy"] = _DERIVED
    return _resampled_run(path_s, "dataflash", "dataflash", ("ATT", "rate", "RCIN"), streams,
                          grid, frame_s, axis, src, (y, dy, causal_derivative(dy, grid), u), tol, limits)


#: Public names of the two readers (``read_run`` calls them by format).
read_ulog = _read_ulog
read_dataflash = _read_dataflash
