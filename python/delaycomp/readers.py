"""Readers of recorded runs: the dispatcher :func:`read_run` and the formats with a
fixed layout (JSBSim CSV output, the CPHS2017 tracking CSV, the project's own
``delaycomp-csv``). The flight logs (PX4 ULog, ArduPilot dataflash) are read by
:mod:`delaycomp.flightlogs`. A user's own tables (CSV through pandas,
MATLAB ``.mat``, Parquet, a pandas DataFrame, with ``--map``, time units, unwrapping and
causal derivatives) are read by :mod:`delaycomp.tables`."""

import json
import math
import os

import numpy as np

from .errors import DataError
from .readlimits import DEFAULT_LIMITS, ReadLimits, as_limits, check_regular_file, read_regular_file
from .runs import DEFAULT_UNIFORM_TOLERANCE, Run, _frame_value

from .flightlogs import (_DERIVED, AXES, _read_dataflash, _read_ulog, body_to_euler_rates, euler_from_quaternion,
                         euler_yaw_rate)
from .tables import (MAPPING_SIGNALS, TIME_UNITS, _build_run, _check_mapping, causal_derivative, read_csv, read_mat,
                     resolve_mapping, run_from_dataframe)

__all__ = ["read_run", "read_runs", "FORMATS", "AXES", "MAPPING_SIGNALS", "TIME_UNITS", "detect_format",
           "euler_from_quaternion", "body_to_euler_rates", "euler_yaw_rate", "ReadLimits", "DEFAULT_LIMITS"]


#: Known format names.
FORMATS = ("cphs2017", "delaycomp-csv", "csv", "mat", "parquet", "ulog", "dataflash", "jsbsim", "dataframe",
           "fgnetfdm-record")


#: Columns of the CPHS2017 tracking CSV, in file order.
CPHS2017_COLUMNS = ("time", "realtime", "ref", "inp", "dis", "q", "dq")


# ---------------------------------------------------------------------------
# text tables
# ---------------------------------------------------------------------------
def _read_text(path, limits=None):
    """The UTF-8 text of a regular file, read with a bound (:mod:`delaycomp.readlimits`)."""
    path = os.fspath(path)
    raw = read_regular_file(path, limits)
    if not raw.strip():
        raise DataError(f"{path}: empty file ({len(raw)} bytes)")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise DataError(f"{path}: line {line} (byte offset {e.start}): not UTF-8 text") from None


class _Table:
    """Parsed numeric text table: ``names``, ``data`` (rows x cols), ``lines``
    (1-based line number of each row), ``comments`` (leading comment lines)."""

    def __init__(self, names, data, lines, comments):
        self.names = names
        self.data = data
        self.lines = lines
        self.comments = comments

    def column(self, name):
        return self.data[:, self.names.index(name)]


def _parse_table(path, text, names=None, delimiter=",", comment="#", header_in_comment=False):
    """Parse a numeric CSV. If ``names`` is None the first non-comment line is
    the header. Every row must have as many fields as the header; every field
    must be a number (empty fields read as NaN)."""
    comments = []
    rows = []
    lines = []
    header_line = None
    for i, line in enumerate(text.splitlines(), start=1):
        s = line.strip()
        if not s:
            continue
        if comment and s.startswith(comment):
            if not rows:
                comments.append(s[len(comment):].strip())
            continue
        if names is None:
            names = [c.strip() for c in s.split(delimiter)]
            header_line = i
            continue
        rows.append(s)
        lines.append(i)
    if names is None:
        raise DataError(f"{path}: no header line and no data rows")
    if not rows:
        where = f" after the header on line {header_line}" if header_line else ""
        raise DataError(f"{path}: no data rows{where}")
    ncol = len(names)
    counts = np.fromiter((r.count(delimiter) + 1 for r in rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(counts != ncol)
    if bad.size:
        j = int(bad[0])
        hint = " (truncated file?)" if j == len(rows) - 1 and counts[j] < ncol else ""
        raise DataError(
            f"{path}: line {lines[j]}: expected {ncol} fields ({delimiter.join(names)}), got {counts[j]}{hint}"
        )
    try:
        data = np.array(
            [[float(x) if x.strip() else math.nan for x in r.split(delimiter)] for r in rows], dtype=float
        )
    except ValueError:
        for j, r in enumerate(rows):
            for k, x in enumerate(r.split(delimiter)):
                try:
                    float(x) if x.strip() else None
                except ValueError:
                    hint = " (truncated file?)" if j == len(rows) - 1 else ""
                    raise DataError(
                        f"{path}: line {lines[j]}, column {k + 1} ({names[k]}): not a number: {x.strip()!r}{hint}"
                    ) from None
        raise
    return _Table(names, data, np.asarray(lines), comments)


def _require(path, available, wanted, what="column"):
    missing = [w for w in wanted if w not in available]
    if missing:
        raise DataError(
            f"{path}: missing {what}(s) {', '.join(map(repr, missing))}; the file has {', '.join(map(repr, available))}"
        )


def _run_from_columns(path, cols, lines, meta, frame_s=None, tol=DEFAULT_UNIFORM_TOLERANCE, name="", limits=None):
    return Run(
        cols["t"],
        cols["y"],
        cols["dy"],
        cols.get("ddy"),
        cols.get("u"),
        frame_s=frame_s,
        name=name,
        meta=meta,
        uniform_tolerance=tol,
        limits=limits,
        _lines=lines,
        _warn_level=5,
    )


# ---------------------------------------------------------------------------
# formats
# ---------------------------------------------------------------------------
def _read_cphs2017(path, tol=DEFAULT_UNIFORM_TOLERANCE, limits=None, **_):
    """CPHS2017 tracking CSV (Yamagami et al. 2019): ``#`` comment lines, a
    comment header ``time,realtime,ref,inp,dis,state...`` and 7 numbers a row.

    The plant is q'' = inp + dis - q', so y = q, y' = dq, u = inp + dis and
    y'' = u - dq (exact for the simulated plant). Frame 1/60 s.
    """
    text = _read_text(path, limits)
    t = _parse_table(path, text, names=list(CPHS2017_COLUMNS))
    header = [c for c in t.comments if c.startswith("time")]
    if header and not header[0].replace(" ", "").startswith("time,realtime,ref,inp,dis"):
        raise DataError(f"{path}: header {header[0]!r} is not time,realtime,ref,inp,dis,state... (format cphs2017)")
    time = t.column("time")
    u = t.column("inp") + t.column("dis")
    dq = t.column("dq")
    meta = {
        "format": "cphs2017",
        "source": os.fspath(path),
        "units": {"t": "s", "y": "screen units", "dy": "1/s", "ddy": "1/s^2", "u": "screen units/s^2"},
        "plant": "cphs2017-plant",
        "reference_model": "cphs2017-plant",
        "task": "tracking",
    }
    base = os.path.basename(os.fspath(path))
    meta.update(_cphs_name_fields(base))
    return _run_from_columns(
        path,
        {"t": time, "y": t.column("q"), "dy": dq, "ddy": u - dq, "u": u},
        t.lines,
        meta,
        frame_s=1.0 / 60.0,
        tol=tol,
        limits=limits,
    )


def _cphs_name_fields(base):
    out = {}
    stem = base.rsplit(".", 1)[0]
    for part in stem.split("_"):
        if part.startswith("r-"):
            out["reference"] = part[2:]
        elif part.startswith("d-"):
            out["disturbance"] = part[2:]
        elif part in ("+1", "-1"):
            out["sign"] = int(part)
    return out


def _header_frame(path, value, lineno, time, limits):
    """The ``# frame_s:`` of a delaycomp-csv header: a number of seconds > 0 that agrees
    with the time column (within a factor 2 of its median interval: the header states
    the frame of the rows below it), or a DataError naming file, line and key."""
    where = f"{path}: line {lineno}: frame_s"
    try:
        frame_s = _frame_value(value, where)
    except DataError as e:
        raise DataError(str(e).replace(f"{where}: frame_s", where)) from None
    d = np.diff(time)
    d = d[np.isfinite(d) & (d > 0)]
    if d.size:
        med = float(np.median(d))
        if not 0.5 * med <= frame_s <= 2.0 * med:
            raise DataError(f"{where} = {frame_s:.6g} s disagrees with the time column, whose median interval is "
                            f"{med:.6g} s (the header's frame must be within a factor 2 of it)")
    return frame_s


def _read_delaycomp_csv(path, tol=DEFAULT_UNIFORM_TOLERANCE, limits=None, **_):
    """The project's CSV (see :func:`delaycomp.runs.write_run`)."""
    text = _read_text(path, limits)
    t = _parse_table(path, text)
    meta = {}
    key_lines = {}
    lineno = 0
    for line in text.splitlines():
        lineno += 1
        s = line.strip()
        if not s:
            continue
        if not s.startswith("#"):
            break
        body = s[1:].strip()
        if ":" not in body:
            continue
        k, v = body.split(":", 1)
        try:
            meta[k.strip()] = json.loads(v)
            key_lines[k.strip()] = lineno
        except json.JSONDecodeError as e:
            raise DataError(f"{path}: line {lineno}: metadata {k.strip()!r} is not JSON: {e.msg}") from None
    if "delaycomp-csv" not in meta:
        raise DataError(f"{path}: line 1: not a delaycomp-csv file (no '# delaycomp-csv: 1' line)")
    meta.pop("delaycomp-csv")
    _require(path, t.names, ["time", "y", "dy"])
    unknown = [c for c in t.names if c not in ("time", "y", "dy", "ddy", "u")]
    if unknown:
        raise DataError(f"{path}: unknown column(s) {unknown}; delaycomp-csv has time,y,dy,ddy,u")
    frame_s = meta.pop("frame_s", None)
    if frame_s is not None:
        frame_s = _header_frame(path, frame_s, key_lines["frame_s"], t.column("time"), limits)
    name = meta.pop("name", "")
    if not isinstance(name, str):
        raise DataError(f"{path}: line {key_lines['name']}: name must be a JSON string, got {name!r}")
    meta["source"] = os.fspath(path)
    meta["format"] = "delaycomp-csv"
    cols = {"t": t.column("time"), "y": t.column("y"), "dy": t.column("dy")}
    for k in ("ddy", "u"):
        if k in t.names:
            cols[k] = t.column(k)
    return _run_from_columns(path, cols, t.lines, meta, frame_s=frame_s, tol=tol, name=name, limits=limits)


def _read_csv(path, mapping=None, tol=DEFAULT_UNIFORM_TOLERANCE, delimiter=None, axis=None, time_unit="auto",
              frame_s=None, limits=None, **_):
    """Any numeric CSV with a header line, through pandas (:func:`delaycomp.tables.read_csv`)."""
    return read_csv(path, mapping, axis=axis, time_unit=time_unit, frame_s=frame_s, tol=tol, delimiter=delimiter,
                    limits=limits)


def _read_mat(path, mapping=None, tol=DEFAULT_UNIFORM_TOLERANCE, axis=None, time_unit="auto", frame_s=None,
              limits=None, **_):
    """MATLAB .mat (:func:`delaycomp.tables.read_mat`)."""
    return read_mat(path, mapping, axis=axis, time_unit=time_unit, frame_s=frame_s, tol=tol, limits=limits)


def _read_parquet(path, mapping=None, tol=DEFAULT_UNIFORM_TOLERANCE, axis=None, time_unit="auto", frame_s=None,
                  limits=None, **_):
    """Parquet with a column mapping (read with pyarrow), as a CSV table."""
    from .optional import require
    pq = require("pyarrow.parquet", "reading Parquet files")

    path_s, size = check_regular_file(path, limits)
    if size == 0:
        raise DataError(f"{path_s}: empty file (0 bytes)")
    try:
        table = pq.read_table(path_s)
    except FileNotFoundError:
        raise DataError(f"{path_s}: no such file") from None
    except Exception as e:  # pyarrow raises ArrowInvalid/OSError with an offset in the text
        raise DataError(f"{path_s}: not a readable Parquet file: {e}") from None
    names = list(table.column_names)
    m = resolve_mapping(path_s, names, mapping, require=("y",) if frame_s is not None else ("t", "y"))
    cols = {}
    for k, c in m.items():
        try:
            cols[k] = np.asarray(table.column(c).to_numpy(zero_copy_only=False), dtype=float)
        except (TypeError, ValueError) as e:
            raise DataError(f"{path_s}: column {c!r} is not numeric: {e}") from None
    if cols["y"].size == 0:
        raise DataError(f"{path_s}: no rows")
    return _build_run(path_s, "parquet", cols, m, axis=axis, time_unit=time_unit, frame_s=frame_s, tol=tol,
                      limits=limits)


# -- JSBSim -----------------------------------------------------------------
_JSBSIM_AXES = {
    # axis: (angle candidates, rate candidates, acceleration candidates, control candidates)
    "roll": (
        ("attitude/phi-rad", "attitude/roll-rad", "Phi (rad)", "attitude/phi-deg", "Phi (deg)"),
        ("velocities/phidot-rad_sec", "velocities/p-rad_sec", "P (rad/s)", "P (rad/sec)", "P (deg/s)"),
        ("accelerations/pdot-rad_sec2", "P dot (rad/s^2)", "P dot (deg/s^2)"),
        ("fcs/aileron-cmd-norm", "Aileron Command (norm)", "fcs/aileron-pos-norm"),
    ),
    "pitch": (
        ("attitude/theta-rad", "attitude/pitch-rad", "Theta (rad)", "attitude/theta-deg", "Theta (deg)"),
        ("velocities/thetadot-rad_sec", "velocities/q-rad_sec", "Q (rad/s)", "Q (rad/sec)", "Q (deg/s)"),
        ("accelerations/qdot-rad_sec2", "Q dot (rad/s^2)", "Q dot (deg/s^2)"),
        ("fcs/elevator-cmd-norm", "Elevator Command (norm)", "fcs/elevator-pos-norm"),
    ),
    "yaw": (
        ("attitude/psi-rad", "attitude/heading-true-rad", "Psi (rad)", "attitude/psi-deg", "Psi (deg)"),
        ("velocities/psidot-rad_sec", "velocities/r-rad_sec", "R (rad/s)", "R (rad/sec)", "R (deg/s)"),
        ("accelerations/rdot-rad_sec2", "R dot (rad/s^2)", "R dot (deg/s^2)"),
        ("fcs/rudder-cmd-norm", "Rudder Command (norm)", "fcs/rudder-pos-norm"),
    ),
}


def _jsbsim_key(name):
    n = name.strip()
    if n.startswith("/fdm/jsbsim/"):
        n = n[len("/fdm/jsbsim/"):]
    return n


def _read_jsbsim(path, mapping=None, axis="roll", tol=DEFAULT_UNIFORM_TOLERANCE, limits=None, **_):
    """JSBSim CSV output (``<output type="CSV">``): a ``Time`` column and
    property columns named by path (``attitude/phi-rad`` or
    ``/fdm/jsbsim/attitude/phi-rad``) or by JSBSim's group labels
    (``Phi (deg)``, ``P (deg/s)``...). Degrees are converted to radians.

    Axis roll, pitch or yaw (``attitude/psi-rad``, unwrapped). y' is the Euler rate if
    recorded (``velocities/phidot-rad_sec``), else the body rate; y'' is the causal
    derivative of the Euler rate (:func:`delaycomp.tables.causal_derivative`), or
    with a body rate the recorded body angular acceleration
    (``accelerations/pdot-rad_sec2``, ``P dot (deg/s^2)``) if present.
    ``mapping`` may override any column.
    """
    if axis not in _JSBSIM_AXES:
        raise DataError(f"{os.fspath(path)}: axis must be one of {', '.join(AXES)} for jsbsim, got {axis!r}")
    text = _read_text(path, limits)
    t = _parse_table(path, text)
    keys = [_jsbsim_key(n) for n in t.names]
    mapping = _check_mapping(mapping, os.fspath(path))
    cands = dict(zip(("y", "dy", "ddy", "u"), _JSBSIM_AXES[axis]))
    cands["t"] = ("Time", "time", "simulation/sim-time-sec")
    cols, used = {}, {}
    for k in ("t", "y", "dy", "ddy", "u"):
        choices = (_jsbsim_key(mapping[k]),) if k in mapping else cands[k]
        if k == "ddy" and k not in mapping and "dot-rad_sec" in _jsbsim_key(used.get("dy", "")):
            # y' is the Euler rate: its derivative is y''; the body-axis p-dot is not
            continue
        for c in choices:
            if c in keys:
                j = keys.index(c)
                v = t.data[:, j].copy()
                if "deg" in c:
                    v = np.deg2rad(v)
                cols[k] = v
                used[k] = t.names[j]
                break
        else:
            if k in mapping:
                raise DataError(f"{path}: --map {k}={mapping[k]}: no column {mapping[k]!r}; the file has "
                                f"{', '.join(map(repr, t.names[:20]))}")
    if "t" not in cols or "y" not in cols:
        want = "Time" if "t" not in cols else " or ".join(cands["y"][:2])
        raise DataError(f"{path}: missing column {want} (format jsbsim, axis {axis}); the file has {', '.join(t.names[:12])}")
    if "dy" not in cols:
        raise DataError(f"{path}: missing a rate column ({' or '.join(cands['dy'][:2])}) for axis {axis}")
    if axis == "yaw":
        # psi is logged wrapped to (-pi, pi] (or heading to [0, 2 pi)): unwrap it
        cols["y"] = np.unwrap(cols["y"])
        used["y"] = f"{used['y']} (unwrapped)"
    if "ddy" not in cols:
        cols["ddy"] = causal_derivative(cols["dy"], cols["t"])
        used["ddy"] = _DERIVED
    meta = {"format": "jsbsim", "source": os.fspath(path), "axis": axis, "columns": used, "units": {"y": "rad"}}
    return _run_from_columns(path, cols, t.lines, meta, tol=tol, limits=limits)


def _read_fgnetfdm_record(path, **kw):
    """``delaycomp bridge --record`` files (:func:`delaycomp.fgnetfdm.read_run`)."""
    from .fgnetfdm import read_run

    return read_run(path, **kw)


_READERS = {
    "cphs2017": _read_cphs2017,
    "delaycomp-csv": _read_delaycomp_csv,
    "csv": _read_csv,
    "mat": _read_mat,
    "parquet": _read_parquet,
    "ulog": _read_ulog,
    "dataflash": _read_dataflash,
    "jsbsim": _read_jsbsim,
    "fgnetfdm-record": _read_fgnetfdm_record,
}

_ALIASES = {"delaycomp": "delaycomp-csv", "ulg": "ulog", "px4": "ulog", "bin": "dataflash", "ardupilot": "dataflash",
            "matlab": "mat", "pandas": "dataframe"}


def detect_format(path):
    """Guess the format of ``path`` from its extension and first line."""
    p = os.fspath(path)
    ext = p.rsplit(".", 1)[-1].lower() if "." in os.path.basename(p) else ""
    if ext == "ulg":
        return "ulog"
    if ext in ("bin", "log"):
        return "dataflash"
    if ext in ("parquet", "pq"):
        return "parquet"
    if ext == "mat":
        return "mat"
    if ext == "fdmrec":
        return "fgnetfdm-record"
    # a FIFO or device is refused here, before anything blocks on it
    head = read_regular_file(p, max_bytes=4096).decode("utf-8", errors="replace")
    if head.startswith("# delaycomp-csv"):
        return "delaycomp-csv"
    if "# time,realtime,ref,inp,dis" in head:
        return "cphs2017"
    first = head.lstrip().split("\n", 1)[0]
    if first.startswith("Time") and ("/" in first or "(" in first):
        return "jsbsim"
    return "csv"


def read_run(path, format="cphs2017", mapping=None, *, axis="roll", frame_s=None,
             uniform_tolerance=DEFAULT_UNIFORM_TOLERANCE, time_unit="auto", limits=None, **options):
    """Read one recorded run.

    Parameters
    ----------
    path : str, os.PathLike or pandas.DataFrame
        A file, or a DataFrame (read as a table, whatever ``format`` says unless it is
        ``'dataframe'``).
    format : str, optional
        One of :data:`FORMATS` (default ``'cphs2017'``) or ``'auto'``.
    mapping : dict, optional
        For ``csv``, ``mat``, ``parquet``, ``dataframe`` and ``jsbsim``: run signal ->
        column (or MAT variable), keys ``t, y, dy, ddy, u`` (e.g. ``{'t': 'time', 'y':
        'roll', 'dy': 'p'}``), as ``--map y=roll`` on the command line.
    axis : str
        For ``ulog``, ``dataflash``, ``jsbsim`` and ``fgnetfdm-record``: ``'roll'``, ``'pitch'``
        or ``'yaw'`` (yaw unwrapped); for the tables, ``'yaw'`` or ``'heading'`` unwraps y.
    frame_s : float, optional
        For ``ulog`` and ``dataflash``: the common frame to resample to; for the tables:
        the frame when there is no time column.
    uniform_tolerance : float, optional
        See :class:`delaycomp.runs.Run` (default 0.05 of a frame).
    time_unit : {'auto', 's', 'ms', 'us', 'ns'}
        Unit of the time column of the tables; ``'auto'`` detects it and says how in
        ``meta['time_unit']`` (and a warning when it is not seconds).
    limits : ReadLimits or dict, optional
        What the reader may allocate (default :data:`DEFAULT_LIMITS`): the file's size,
        the longest gap in frames, the samples of a resampled run and their ratio to the
        samples read, the corrupt fraction of a dataflash log
        (:class:`delaycomp.readlimits.ReadLimits`). Checked before allocating; a file
        beyond them raises a DataError naming the limit.
    **options
        ``delimiter`` for ``csv`` (default: detected).

    Returns
    -------
    Run

    Raises
    ------
    DataError
        Unreadable, empty, truncated or malformed file, wrong or missing
        columns, non-monotonic time, not a regular file (a directory, FIFO or
        device), beyond ``limits``; the message names the file and the line
        (text formats) or the offset/cause (binary formats).
    """
    limits = as_limits(limits)
    if _is_dataframe(path):
        kw = {k: v for k, v in options.items() if k == "name"}
        return run_from_dataframe(path, mapping, axis=axis, time_unit=time_unit, frame_s=frame_s,
                                  tol=uniform_tolerance, limits=limits, **kw)
    fmt = str(format).lower()
    fmt = _ALIASES.get(fmt, fmt)
    if fmt == "auto":
        fmt = detect_format(path)
    if fmt not in _READERS:
        raise DataError(f"{os.fspath(path)}: unknown format {format!r}; use one of {', '.join(FORMATS)} or 'auto'")
    if mapping is not None and fmt not in ("csv", "mat", "parquet", "jsbsim"):
        raise DataError(f"{os.fspath(path)}: --map applies to csv, mat, parquet and jsbsim files, not to {fmt}")
    kw = dict(options)
    kw.update(mapping=mapping, axis=axis, tol=uniform_tolerance, time_unit=time_unit, limits=limits)
    if frame_s is not None:
        kw["frame_s"] = frame_s
    return _READERS[fmt](path, **kw)


def _is_dataframe(obj):
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is a dependency
        return False
    return isinstance(obj, pd.DataFrame)


def read_runs(paths, format="cphs2017", **kwargs):
    """Read several runs (see :func:`read_run`); returns a list."""
    return [read_run(p, format=format, **kwargs) for p in paths]
