"""FlightGear's native FDM packet (``FGNetFDM`` version 24) in Python, and the
bridge's ``--record`` files.

This is an independent decoder of the wire format, written from the layout of
JSBSim's ``src/input_output/net_fdm.hxx`` (the same file as FlightGear's
``src/Network/net_fdm.hxx``): 408 bytes, big-endian, no padding. It reads a
packet the way FlightGear's native-fdm input does (``ntohl``/``ntohd`` of every
field) with :mod:`struct`, and shares no code with the Rust codec
(``core/src/fgnetfdm.rs``), so each checks the other.

A record file (``delaycomp bridge --record FILE``) is::

    b"DCFDMREC"            8 bytes, magic
    u32 LE                 length L of the JSON header
    L bytes                JSON header (bridge settings, start time)
    records, each 432 bytes:
        u64 LE  receive time, ns since the bridge started
        u64 LE  send time, ns since the bridge started (0: not sent)
        u32 LE  status: 0 predicted, 1 passed through (warm-up), 2 send failed
        u32 LE  0
        408     the packet as received (uncompensated)

:func:`read_record` returns every field as arrays; :func:`read_run` makes a
:class:`delaycomp.runs.Run` of one axis for ``evaluate`` (format
``fgnetfdm-record``).
"""

import json
import math
import os
import struct
from dataclasses import dataclass, field

import numpy as np

from .errors import DataError

__all__ = [
    "VERSION",
    "PACKET_BYTES",
    "V25_BYTES",
    "FIELDS",
    "STRUCT_FORMAT",
    "COLUMNS",
    "decode",
    "encode",
    "make_packet",
    "record_header",
    "read_record",
    "read_run",
    "Recording",
    "RECORD_MAGIC",
    "RECORD_BYTES",
    "AXES",
    "JSBSIM_DUMMY_TIME",
]

VERSION = 24
PACKET_BYTES = 408
V25_BYTES = 552
#: JSBSim's ``cur_time`` when its output directive sends no simulation time.
JSBSIM_DUMMY_TIME = 1234567890

#: ``(name, struct code, count)`` in wire order, as in ``net_fdm.hxx``.
FIELDS = (
    ("version", "I", 1), ("padding", "I", 1),
    ("longitude", "d", 1), ("latitude", "d", 1), ("altitude", "d", 1),
    ("agl", "f", 1), ("phi", "f", 1), ("theta", "f", 1), ("psi", "f", 1), ("alpha", "f", 1), ("beta", "f", 1),
    ("phidot", "f", 1), ("thetadot", "f", 1), ("psidot", "f", 1), ("vcas", "f", 1), ("climb_rate", "f", 1),
    ("v_north", "f", 1), ("v_east", "f", 1), ("v_down", "f", 1),
    ("v_wind_body_north", "f", 1), ("v_wind_body_east", "f", 1), ("v_wind_body_down", "f", 1),
    ("A_X_pilot", "f", 1), ("A_Y_pilot", "f", 1), ("A_Z_pilot", "f", 1),
    ("stall_warning", "f", 1), ("slip_deg", "f", 1),
    ("num_engines", "I", 1), ("eng_state", "I", 4), ("rpm", "f", 4), ("fuel_flow", "f", 4), ("fuel_px", "f", 4),
    ("egt", "f", 4), ("cht", "f", 4), ("mp_osi", "f", 4), ("tit", "f", 4), ("oil_temp", "f", 4), ("oil_px", "f", 4),
    ("num_tanks", "I", 1), ("fuel_quantity", "f", 4),
    ("num_wheels", "I", 1), ("wow", "I", 3), ("gear_pos", "f", 3), ("gear_steer", "f", 3), ("gear_compression", "f", 3),
    ("cur_time", "I", 1), ("warp", "i", 1), ("visibility", "f", 1),
    ("elevator", "f", 1), ("elevator_trim_tab", "f", 1), ("left_flap", "f", 1), ("right_flap", "f", 1),
    ("left_aileron", "f", 1), ("right_aileron", "f", 1), ("rudder", "f", 1), ("nose_wheel", "f", 1),
    ("speedbrake", "f", 1), ("spoilers", "f", 1),
)

STRUCT_FORMAT = ">" + "".join(f"{n}{c}" if n > 1 else c for _, c, n in FIELDS)
_STRUCT = struct.Struct(STRUCT_FORMAT)
assert _STRUCT.size == PACKET_BYTES

#: Column names of every scalar (arrays as ``rpm_0`` ... ``rpm_3``).
COLUMNS = tuple(nm if n == 1 else f"{nm}_{i}" for nm, _, n in FIELDS for i in range(n))

#: Axes of a recording for ``evaluate``: (angle field, Euler-rate field).
AXES = {"roll": ("phi", "phidot"), "pitch": ("theta", "thetadot"), "yaw": ("psi", "psidot")}

RECORD_MAGIC = b"DCFDMREC"
RECORD_BYTES = 24 + PACKET_BYTES


def decode(datagram):
    """Decode one version-24 packet into a dict (arrays as lists).

    Parameters
    ----------
    datagram : bytes
        The UDP payload.

    Returns
    -------
    dict
        Field name -> value, names as in ``net_fdm.hxx``.

    Raises
    ------
    DataError
        If it is not 408 bytes of version 24 (FlightGear ignores such a packet).
    """
    b = bytes(datagram)
    if len(b) >= 4:
        v = struct.unpack_from(">I", b)[0]
        if v != VERSION:
            raise DataError(f"FGNetFDM version {v} ({len(b)} bytes); version {VERSION} has {PACKET_BYTES}")
    if len(b) != PACKET_BYTES:
        raise DataError(f"FGNetFDM packet of {len(b)} bytes, version {VERSION} has {PACKET_BYTES}")
    vals = _STRUCT.unpack(b)
    out, i = {}, 0
    for name, _, n in FIELDS:
        out[name] = vals[i] if n == 1 else list(vals[i:i + n])
        i += n
    return out


def encode(fields):
    """Encode a dict of fields (as :func:`decode` returns) into 408 bytes.

    Parameters
    ----------
    fields : dict
        Every field of :data:`FIELDS`; arrays as sequences of their length.

    Returns
    -------
    bytes
    """
    vals = []
    for name, _, n in FIELDS:
        v = fields[name]
        if n == 1:
            vals.append(v)
        else:
            v = list(v)
            if len(v) != n:
                raise DataError(f"field {name!r} needs {n} values, got {len(v)}")
            vals.extend(v)
    return _STRUCT.pack(*vals)


def make_packet(**values):
    """A version-24 packet with every field 0 except ``values`` (and version 24).

    Parameters
    ----------
    **values
        Field name -> value (e.g. ``phi=0.1, cur_time=16667``).

    Returns
    -------
    bytes
    """
    f = {name: (0 if n == 1 else [0] * n) for name, _, n in FIELDS}
    f["version"] = VERSION
    unknown = set(values) - set(f)
    if unknown:
        raise DataError(f"unknown FGNetFDM field(s) {sorted(unknown)}")
    f.update(values)
    return encode(f)


def record_header(path, meta):
    """Create ``path`` and write a record file's magic and JSON header.

    Parameters
    ----------
    path : str or os.PathLike
    meta : dict
        JSON-serializable settings (delay, predictor, addresses, start time).
    """
    text = json.dumps(meta, sort_keys=True).encode("utf-8")
    with open(path, "wb") as fh:
        fh.write(RECORD_MAGIC + struct.pack("<I", len(text)) + text)


@dataclass(frozen=True)
class Recording:
    """The packets of a record file.

    Attributes
    ----------
    fields : dict
        Column name (see ``COLUMNS``) -> float array, one value per packet.
    recv_s, send_s : ndarray
        Receive and send time, s since the bridge started (send NaN if not sent).
    status : ndarray
        0 predicted, 1 passed through, 2 send failed.
    meta : dict
        The file's JSON header.
    """

    fields: dict = field(repr=False)
    recv_s: np.ndarray = field(repr=False)
    send_s: np.ndarray = field(repr=False)
    status: np.ndarray = field(repr=False)
    meta: dict = field(default_factory=dict)

    @property
    def n(self):
        """Number of packets."""
        return int(self.recv_s.size)

    def to_pandas(self):
        """A DataFrame with ``recv_s``, ``send_s``, ``status`` and every field."""
        import pandas as pd

        d = {"recv_s": self.recv_s, "send_s": self.send_s, "status": self.status}
        d.update(self.fields)
        return pd.DataFrame(d)


def _dtype():
    parts = []
    for name, code, n in FIELDS:
        np_code = {"I": ">u4", "i": ">i4", "f": ">f4", "d": ">f8"}[code]
        parts.append((name, np_code, (n,)) if n > 1 else (name, np_code))
    return np.dtype(parts)


def read_record(path, limits=None):
    """Read a ``delaycomp bridge --record`` file.

    Parameters
    ----------
    path : str or os.PathLike
    limits : ReadLimits or dict, optional
        The largest file read (:class:`delaycomp.readlimits.ReadLimits`).

    Returns
    -------
    Recording

    Raises
    ------
    DataError
        Not a regular file, not a record file, a damaged header, or a cut last record (named by
        its byte offset; the complete records before it are kept only if the
        cut is at the very end, which is what an interrupted bridge leaves).
    """
    from .readlimits import read_regular_file

    p = os.fspath(path)
    raw = read_regular_file(p, limits)  # a FIFO or device is refused, the size bounded
    if raw[:8] != RECORD_MAGIC:
        raise DataError(f"{p}: byte 0: not a delaycomp bridge record (no {RECORD_MAGIC!r} magic)")
    if len(raw) < 12:
        raise DataError(f"{p}: byte 8: header length missing (file of {len(raw)} bytes)")
    hlen = struct.unpack_from("<I", raw, 8)[0]
    if 12 + hlen > len(raw):
        raise DataError(f"{p}: byte 12: header of {hlen} bytes runs past the end ({len(raw)} bytes)")
    try:
        meta = json.loads(raw[12:12 + hlen].decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DataError(f"{p}: byte 12: header is not JSON: {e}") from None
    body = raw[12 + hlen:]
    n, rest = divmod(len(body), RECORD_BYTES)
    if rest:
        import warnings

        warnings.warn(f"{p}: byte {12 + hlen + n * RECORD_BYTES}: last record cut short ({rest} of "
                      f"{RECORD_BYTES} bytes), ignored", stacklevel=2)
    rec = np.frombuffer(body, dtype=np.dtype([("recv", "<u8"), ("send", "<u8"), ("status", "<u4"), ("pad", "<u4"),
                                              ("pkt", _dtype())]), count=n)
    fields = {}
    for name, _, cnt in FIELDS:
        col = rec["pkt"][name].astype(float)
        if cnt == 1:
            fields[name] = col
        else:
            for i in range(cnt):
                fields[f"{name}_{i}"] = col[:, i].copy()
    send = rec["send"].astype(float) * 1e-9
    send[rec["send"] == 0] = math.nan
    return Recording(fields=fields, recv_s=rec["recv"].astype(float) * 1e-9, send_s=send,
                     status=rec["status"].astype(int), meta=meta)


def read_run(path, axis="roll", tol=None, limits=None, **_):
    """A recorded bridge stream as a :class:`delaycomp.runs.Run` of one axis.

    ``y`` is the Euler angle (``phi``, ``theta`` or ``psi``; heading unwrapped),
    ``y'`` its Euler rate from the same packet, ``y''`` the causal three-point difference
    of ``y'``. Time is the simulation time in ``cur_time`` when the header says
    its resolution (``cur_time_resolution_s``) and it increases, else the
    packet index times the median receive interval: each packet is one frame
    of the flight model, and the receive jitter belongs to the network, not to
    the data. A restart of the sender inside the record (``cur_time`` back) ends
    the run at the packet before it.

    Parameters
    ----------
    path : str or os.PathLike
    axis : {'roll', 'pitch', 'yaw'}
    tol : float, optional
        Uniform-time tolerance passed to :class:`~delaycomp.runs.Run`.
    limits : ReadLimits or dict, optional
        What the reader may allocate (:class:`delaycomp.readlimits.ReadLimits`).

    Returns
    -------
    Run
    """
    from .runs import DEFAULT_UNIFORM_TOLERANCE, Run

    if axis not in AXES:
        raise DataError(f"{os.fspath(path)}: axis must be one of {', '.join(AXES)} for format fgnetfdm-record, got {axis!r}")
    rec = read_record(path, limits)
    p = os.fspath(path)
    if rec.n < 2:
        raise DataError(f"{p}: {rec.n} packet(s) recorded; a run needs at least 2")
    ang, rate = AXES[axis]
    y = rec.fields[ang].copy()
    dy = rec.fields[rate].copy()
    if axis in ("roll", "yaw"):
        y = np.unwrap(y)
    res = rec.meta.get("cur_time_resolution_s")
    ct = rec.fields["cur_time"]
    n = rec.n
    back = np.flatnonzero(np.diff(ct) < 0)
    if res and back.size:
        n = int(back[0]) + 1
    if res and n >= 2 and np.all(np.diff(ct[:n]) > 0):
        t = ct[:n] * float(res)
        how = "cur_time"
    else:
        frame = float(np.median(np.diff(rec.recv_s)))
        if not frame > 0:
            raise DataError(f"{p}: receive times do not increase; cannot form a time axis")
        t = np.arange(n) * frame
        how = "packet index x median receive interval"
    y, dy = y[:n], dy[:n]
    from .tables import causal_derivative

    ddy = causal_derivative(dy, t)  # causal, as the other readers derive y''
    meta = {"format": "fgnetfdm-record", "source": p, "axis": axis, "time": how,
            "columns": {"y": ang, "dy": rate}, "units": {"y": "rad", "dy": "rad/s"}, "bridge": rec.meta}
    return Run(t, y, dy, ddy, None, meta=meta,
               uniform_tolerance=DEFAULT_UNIFORM_TOLERANCE if tol is None else tol, limits=limits, _warn_level=5)
