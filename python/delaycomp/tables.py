"""Readers of a user's own tables: CSV through pandas, MATLAB ``.mat`` (scipy.io; v7.3
through h5py) and a pandas DataFrame, with a column mapping, time units, angle unwrapping
and causal derivatives of the signals a table lacks.

Every error is a :class:`delaycomp.errors.DataError` that names the file (and the line
for text); mapping errors speak the command line's words (``--map y=COLUMN``).

Derived signals
---------------
A predictor runs in real time, so a derivative the table lacks is derived *causally*,
from the current and two previous samples: the three-point backward difference, exact
for a quadratic (second order, no lag at low frequency; Fornberg, Math. Comp. 51(184),
1988), on the actual sample times ``t0 < t1 < t2`` (``h1 = t1 - t0``, ``h2 = t2 - t1``)::

    f'(t2) = f0 h2 / (h1 (h1 + h2)) - f1 (h1 + h2) / (h1 h2) + f2 (2 h2 + h1) / (h2 (h1 + h2))

which is ``(3 f2 - 4 f1 + f0) / (2 h)`` on a uniform grid; the second sample uses the
two-point difference, the first is set to the second's value. ``y'`` comes from ``y``,
``y''`` from ``y'`` (measured or derived). ``meta['derived']`` says which were derived.
"""

import io
import math
import os
import re
import warnings

import numpy as np

from .errors import DataError
from .readlimits import check_regular_file
from .runs import DEFAULT_UNIFORM_TOLERANCE, Run, _frame_value

__all__ = [
    "MAPPING_SIGNALS",
    "TIME_UNITS",
    "MAPPING_CANDIDATES",
    "causal_derivative",
    "detect_time_unit",
    "unwrap_angle",
    "resolve_mapping",
    "read_csv",
    "read_mat",
    "run_from_dataframe",
    "ANGLE_AXES",
]

#: The signals a mapping may name, in the ``--map SIGNAL=COLUMN`` of the command line.
MAPPING_SIGNALS = ("t", "y", "dy", "ddy", "u")

#: Time units and their factor to seconds.
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}

#: Axes whose angle is unwrapped (continuous through +-180 deg / 0-360 deg).
ANGLE_AXES = ("yaw", "heading")

#: Column names tried for each signal when the mapping does not name it (first found wins).
MAPPING_CANDIDATES = {
    "t": ("time", "t", "Time", "TIME", "time_s", "t_s", "time_ms", "t_ms", "time_us", "t_us", "time_ns",
          "timestamp", "Timestamp", "TimeUS", "TimeMS", "TimeS"),
    "y": ("y",),
    "dy": ("dy", "y_dot", "ydot"),
    "ddy": ("ddy", "y_ddot", "yddot"),
    "u": ("u",),
}

_UNIT_SUFFIX = re.compile(r"(?:^|[_\s(\[-])(s|sec|secs|seconds|ms|msec|us|usec|µs|ns|nsec)[)\]]?$", re.IGNORECASE)
_UNIT_NAMES = {"s": "s", "sec": "s", "secs": "s", "seconds": "s", "ms": "ms", "msec": "ms", "us": "us",
               "usec": "us", "µs": "us", "ns": "ns", "nsec": "ns"}


# ---------------------------------------------------------------------------
# signal helpers
# ---------------------------------------------------------------------------
def causal_derivative(x, t):
    """Causal three-point backward-difference derivative of ``x`` sampled at times ``t``
    (see the module notes).

    Parameters
    ----------
    x : array_like
        Samples.
    t : array_like or float
        Sample times (s), or the uniform frame (s).

    Returns
    -------
    ndarray
        ``x'`` at each sample, computed from that sample and the two before it.
    """
    x = np.asarray(x, float).reshape(-1)
    n = x.size
    if np.ndim(t) == 0:
        t = np.arange(n) * float(t)
    t = np.asarray(t, float).reshape(-1)
    out = np.zeros(n)
    if n < 2:
        return out
    h = np.diff(t)
    out[1] = (x[1] - x[0]) / h[0]
    if n > 2:
        h1, h2 = h[:-1], h[1:]
        f0, f1, f2 = x[:-2], x[1:-1], x[2:]
        out[2:] = (f0 * h2 / (h1 * (h1 + h2)) - f1 * (h1 + h2) / (h1 * h2)
                   + f2 * (2 * h2 + h1) / (h2 * (h1 + h2)))
    out[0] = out[1]
    return out


def detect_time_unit(name, t):
    """The unit of a time column: from its name (``time_ms``, ``TimeUS``, ``t (s)``...),
    else from its median step (the largest unit, of s, ms, us, ns, that makes the frame
    at most 0.5 s: a step of 16.7 reads as 16.7 ms, 16667 as 16.7 ms in us).

    Parameters
    ----------
    name : str
        The column's name.
    t : array_like
        Its values.

    Returns
    -------
    (str, str)
        The unit (a key of :data:`TIME_UNITS`) and a sentence saying how it was chosen.
    """
    nm = str(name).strip()
    m = _UNIT_SUFFIX.search(nm)
    if m:
        unit = _UNIT_NAMES[m.group(1).lower()] if m.group(1) != "µs" else "us"
        return unit, f"time unit {unit} from the column name {nm!r}"
    low = nm.lower()
    for tag, unit in (("timeus", "us"), ("timems", "ms"), ("timens", "ns")):
        if low == tag:
            return unit, f"time unit {unit} from the column name {nm!r}"
    t = np.asarray(t, float)
    d = np.diff(t[np.isfinite(t)])
    d = d[d > 0]
    if d.size == 0:
        return "s", "time unit s (default: the time column has no increasing step)"
    step = float(np.median(d))
    for unit in ("s", "ms", "us", "ns"):
        frame = step * TIME_UNITS[unit]
        if frame <= 0.5:
            break
    return unit, (f"time unit {unit} from the median step {step:.6g} of {nm!r} (a frame of "
                  f"{frame * 1e3:.4g} ms, {1 / frame:.4g} Hz); give --time-unit to override")


def unwrap_angle(y, name="", unit=None):
    """Unwrap a yaw or heading angle (remove the jumps at +-180 deg or 0/360 deg).

    Parameters
    ----------
    y : array_like
        The angle.
    name : str
        Its column name: ``deg`` in it means degrees, ``rad`` radians.
    unit : {'deg', 'rad'}, optional
        Overrides the name; else degrees if the name says so or the values span more
        than 2 pi + 0.5 (they cannot be radians of a wrapped angle), radians otherwise.

    Returns
    -------
    (ndarray, str)
        The unwrapped angle (same unit) and what was done.
    """
    y = np.asarray(y, float)
    low = str(name).lower()
    if unit is None:
        fin = y[np.isfinite(y)]
        span = float(fin.max() - fin.min()) if fin.size else 0.0
        if "deg" in low:
            unit, why = "deg", "the name says degrees"
        elif "rad" in low:
            unit, why = "rad", "the name says radians"
        elif span > 2 * math.pi + 0.5:
            unit, why = "deg", f"the values span {span:.4g} > 2 pi"
        else:
            unit, why = "rad", f"the values span {span:.4g} <= 2 pi"
    else:
        why = "as given"
    period = 360.0 if unit == "deg" else 2 * math.pi
    out = y.copy()
    ok = np.isfinite(y)
    out[ok] = np.unwrap(y[ok], period=period)
    jumps = int(np.count_nonzero(np.abs(np.diff(out[ok]) - np.diff(y[ok])) > period / 2))
    return out, f"unwrapped with period {period:g} ({unit}: {why}); {jumps} wrap(s) removed"


# ---------------------------------------------------------------------------
# mapping
# ---------------------------------------------------------------------------
def _check_mapping(mapping, source):
    mapping = dict(mapping or {})
    bad = [k for k in mapping if k not in MAPPING_SIGNALS]
    if bad:
        raise DataError(f"{source}: --map: unknown signal {bad[0]!r} (in --map {bad[0]}={mapping[bad[0]]}); use one of "
                        f"{', '.join(MAPPING_SIGNALS)}")
    return mapping


def _listing(names, limit=20):
    names = list(names)
    more = f", ... ({len(names)} in all)" if len(names) > limit else ""
    return ", ".join(map(repr, names[:limit])) + more


def resolve_mapping(source, names, mapping, what="column", require=("t", "y")):
    """Map run signals to the table's columns: the user's mapping, then the defaults.

    Parameters
    ----------
    source : str
        The file, for the messages.
    names : sequence of str
        The table's columns (or variables).
    mapping : dict or None
        Signal -> column (``--map SIGNAL=COLUMN``); a value None leaves the signal out.
    what : str
        ``'column'`` or ``'variable'``, for the messages.
    require : tuple of str
        Signals that must be found.

    Returns
    -------
    dict
        Signal -> column.
    """
    mapping = _check_mapping(mapping, source)
    names = list(names)
    out = {}
    for key, cands in MAPPING_CANDIDATES.items():
        if key in mapping:
            col = mapping[key]
            if col is None:
                continue
            if col not in names:
                close = [n for n in names if n.strip().lower() == str(col).strip().lower()]
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise DataError(f"{source}: --map {key}={col}: no {what} {col!r}{hint}; the file has {_listing(names)}")
            out[key] = col
        else:
            for c in cands:
                if c in names:
                    out[key] = c
                    break
    missing = [k for k in require if k not in out]
    if missing:
        raise DataError(f"{source}: no {what} for {', '.join(missing)}: name it with "
                        f"{' '.join(f'--map {k}=COLUMN' for k in missing)}; the file has {_listing(names)}")
    return out


# ---------------------------------------------------------------------------
# the run from columns
# ---------------------------------------------------------------------------
def _build_run(source, fmt, cols, used, *, axis=None, time_unit="auto", frame_s=None,
               tol=DEFAULT_UNIFORM_TOLERANCE, lines=None, name="", warn_level=5, limits=None):
    """A Run from named float columns (keys of MAPPING_SIGNALS): time unit, unwrapping,
    causal derivatives; ``used`` maps each signal to where it came from."""
    meta = {"format": fmt, "source": source, "mapping": dict(used)}
    if "t" in cols:
        t = np.asarray(cols["t"], float)
        if time_unit in (None, "auto"):
            unit, how = detect_time_unit(used.get("t", "t"), t)
            meta["time_unit"] = {"unit": unit, "how": how}
            if unit != "s":
                warnings.warn(f"{source}: {how}", stacklevel=warn_level)
        else:
            if time_unit not in TIME_UNITS:
                raise DataError(f"{source}: unknown time unit {time_unit!r}; use {', '.join(TIME_UNITS)} or auto")
            unit = time_unit
            meta["time_unit"] = {"unit": unit, "how": f"time unit {unit} as given"}
        fin = t[np.isfinite(t)]
        t0 = float(fin[0]) if fin.size else 0.0
        t = t * TIME_UNITS[unit]
        if abs(t0 * TIME_UNITS[unit]) > 1e6:
            # an absolute clock (epoch): the run starts at 0, the clock's start is kept
            t = (np.asarray(cols["t"], float) - t0) * TIME_UNITS[unit]
            meta["t0_s"] = t0 * TIME_UNITS[unit]
    elif frame_s is not None:
        n = len(cols["y"])
        frame_s = _frame_value(frame_s, source)
        t = np.arange(n) * frame_s
        meta["time_unit"] = {"unit": "s", "how": f"no time column: samples {frame_s:g} s apart (frame_s)"}
    else:
        raise DataError(f"{source}: no time column: name it with --map t=COLUMN (or give frame_s)")
    y = np.asarray(cols["y"], float)
    derived = {}
    if axis in ANGLE_AXES:
        y, how = unwrap_angle(y, used.get("y", ""))
        meta["unwrapped"] = how
    dy = cols.get("dy")
    if dy is None:
        dy = causal_derivative(_held(y), t)
        derived["dy"] = "causal 3-point backward difference of y"
    ddy = cols.get("ddy")
    if ddy is None:
        ddy = causal_derivative(_held(np.asarray(dy, float)), t)
        derived["ddy"] = "causal 3-point backward difference of dy" + (" (itself derived)" if "dy" in derived else "")
    if derived:
        meta["derived"] = derived
    return Run(t, y, dy, ddy, cols.get("u"), frame_s=frame_s, name=name, meta=meta, uniform_tolerance=tol,
               limits=limits, _lines=lines, _warn_level=warn_level + 1)


def _held(x):
    """Non-finite samples held at the last finite value (so a derivative does not spread NaN)."""
    x = np.asarray(x, float)
    bad = ~np.isfinite(x)
    if not bad.any():
        return x
    idx = np.where(~bad, np.arange(x.size), 0)
    np.maximum.accumulate(idx, out=idx)
    out = x[idx]
    out[~np.isfinite(out)] = 0.0
    return out


# ---------------------------------------------------------------------------
# CSV through pandas
# ---------------------------------------------------------------------------
def _separator(header, first):
    """The field separator of a CSV from its header and first data line."""
    for sep in (",", ";", "\t"):
        if sep in header and (first is None or sep in first):
            return sep, {",": "comma", ";": "semicolon", "\t": "tab"}[sep]
    return r"\s+", "whitespace"


def _check_field_counts(src, header, data, sep, sep_name):
    """Every data line has the header's number of fields (quotes respected), else a
    DataError naming the line: pandas would pad a short row with NaN silently."""
    import csv

    if sep == r"\s+":
        count = lambda ln: len(ln.split())  # noqa: E731
    else:
        count = lambda ln: len(next(csv.reader([ln], delimiter=sep, skipinitialspace=True)))  # noqa: E731
    want = count(header)
    for j, (lineno, ln) in enumerate(data):
        got = count(ln)
        if got != want:
            hint = " (truncated file?)" if j == len(data) - 1 and got < want else ""
            raise DataError(f"{src}: line {lineno}: expected {want} fields ({sep_name}-separated, as the header), "
                            f"got {got}{hint}")


def read_csv(path, mapping=None, *, axis=None, time_unit="auto", frame_s=None, tol=DEFAULT_UNIFORM_TOLERANCE,
             delimiter=None, comment="#", text=None, limits=None):
    """A numeric CSV with a header line, read with pandas.

    Handles quoted fields and names, a UTF-8 byte-order mark, ``#`` comment lines, and
    comma, comma-plus-space, semicolon, tab or whitespace separators (detected from the
    header and first data line unless ``delimiter`` is given). Every data row must have as
    many fields as the header; every field must be a number (an empty field reads as NaN).

    Parameters
    ----------
    path : str or os.PathLike
    mapping : dict, optional
        Signal -> column (:func:`resolve_mapping`); t and y must be found.
    axis : str, optional
        ``'yaw'`` or ``'heading'`` unwraps y.
    time_unit : {'auto', 's', 'ms', 'us', 'ns'}
        Unit of the time column (:func:`detect_time_unit` for auto).
    frame_s : float, optional
        The frame, if the table has no time column.
    tol : float
        Sampling tolerance before resampling (:class:`delaycomp.runs.Run`).
    delimiter : str, optional
        The separator (default: detected).
    comment : str
        Comment prefix of whole lines.
    text : str, optional
        The decoded text, if already read.
    limits : ReadLimits or dict, optional
        Bounds on the file and on resampling (:class:`delaycomp.readlimits.ReadLimits`).

    Returns
    -------
    Run
    """
    import pandas as pd

    from .readers import _read_text

    src = os.fspath(path)
    if text is None:
        text = _read_text(src, limits)
    text = text.lstrip("\ufeff")
    lines = text.splitlines()
    body = [(i + 1, ln) for i, ln in enumerate(lines) if ln.strip() and not (comment and ln.lstrip().startswith(comment))]
    del lines, text  # the peak is while pandas parses: hold one copy of the text, not three
    if not body:
        raise DataError(f"{src}: no header line and no data rows")
    header_line, header = body[0]
    data = body[1:]
    if not data:
        raise DataError(f"{src}: no data rows after the header on line {header_line}")
    if delimiter is None:
        sep, sep_name = _separator(header, data[0][1])
    else:
        sep, sep_name = delimiter, repr(delimiter)
    _check_field_counts(src, header, data, sep, sep_name)
    kw = dict(sep=sep, header=0, dtype=str, keep_default_na=False, skip_blank_lines=True, comment=None,
              skipinitialspace=True, engine="python" if sep == r"\s+" else "c")
    clean = "\n".join(ln for _, ln in body)
    try:
        buf = io.StringIO(clean)
        del clean
        df = pd.read_csv(buf, **kw)
        del buf
    except pd.errors.ParserError as e:
        msg = str(e)
        m = re.search(r"Expected (\d+) fields in line (\d+), saw (\d+)", msg)
        if m:
            k = int(m.group(2)) - 1  # line in the cleaned text, 1-based, the header first
            where = f"line {body[k][0]}" if 0 <= k < len(body) else "a line"
            raise DataError(f"{src}: {where}: expected {m.group(1)} fields ({sep_name}-separated header), "
                            f"got {m.group(3)}") from None
        raise DataError(f"{src}: not a readable CSV ({sep_name}-separated): {msg.strip()}") from None
    names = [str(c).strip() for c in df.columns]
    df.columns = names
    if len(df) != len(data):
        raise DataError(f"{src}: read {len(df)} rows from {len(data)} data lines (a quoted field spanning lines?)")
    row_lines = np.array([ln for ln, _ in data])
    used = resolve_mapping(src, names, mapping)
    cols = {}
    for key, col in used.items():
        raw = df[col]
        missing = raw.isna().to_numpy()
        if missing.any():
            j = int(np.flatnonzero(missing)[0])
            nf = len(re.split(sep, data[j][1].strip())) if sep == r"\s+" else data[j][1].count(sep) + 1
            hint = " (truncated file?)" if j == len(data) - 1 else ""
            raise DataError(f"{src}: line {row_lines[j]}: expected {len(names)} fields, got {nf}{hint}")
        s = raw.str.strip().str.strip('"').str.strip("'")
        vals = pd.to_numeric(s.where(s != "", "nan"), errors="coerce").to_numpy(dtype=float)
        bad = np.isnan(vals) & ~s.str.lower().isin(["", "nan", "na", "n/a", "null"]).to_numpy()
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            hint = " (truncated file?)" if j == len(data) - 1 else ""
            raise DataError(f"{src}: line {row_lines[j]}, column {names.index(col) + 1} ({col}): not a number: "
                            f"{raw.iloc[j]!r}{hint}")
        cols[key] = vals
    run = _build_run(src, "csv", cols, used, axis=axis, time_unit=time_unit, frame_s=frame_s, tol=tol,
                     lines=row_lines if "t" in cols else None, limits=limits)
    run.meta["separator"] = sep_name
    return run


# ---------------------------------------------------------------------------
# MATLAB .mat
# ---------------------------------------------------------------------------
def _mat_variables(src):
    """Flat dict name -> 1-D or 2-D float array of a .mat file (v4-v7 by scipy.io,
    v7.3 by h5py); struct fields as ``struct.field``."""
    import scipy.io

    try:
        raw = scipy.io.loadmat(src, squeeze_me=True, struct_as_record=False)
    except NotImplementedError:
        return _mat73_variables(src), "v7.3 (HDF5, h5py)"
    except FileNotFoundError:
        raise DataError(f"{src}: no such file") from None
    except Exception as e:  # scipy raises ValueError/TypeError/MatReadError on garbage
        raise DataError(f"{src}: not a readable MATLAB .mat file ({type(e).__name__}: {e})") from None
    out = {}

    def walk(prefix, v):
        if hasattr(v, "_fieldnames"):
            for f in v._fieldnames:
                walk(f"{prefix}.{f}", getattr(v, f))
            return
        a = np.asarray(v)
        if a.dtype.kind in "biuf" and a.size >= 1:
            out[prefix] = a.astype(float)

    for k, v in raw.items():
        if not k.startswith("__"):
            walk(k, v)
    return out, "v4-v7 (scipy.io)"


def _mat73_variables(src):
    from .optional import require

    h5py = require("h5py", f"{src}: a MATLAB v7.3 file")
    out = {}
    try:
        with h5py.File(src, "r") as fh:
            def visit(name, obj):
                if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "biuf" and not name.startswith("#"):
                    # MATLAB stores column-major: h5py sees the transpose
                    out[name.replace("/", ".")] = np.asarray(obj[()], dtype=float).T
            fh.visititems(visit)
    except OSError as e:
        raise DataError(f"{src}: not a readable MATLAB v7.3 (HDF5) file: {e}") from None
    return out


_COLUMN_REF = re.compile(r"^(?P<var>[^()]+)\(\s*:\s*,\s*(?P<col>\d+)\s*\)$")


def _mat_column(src, variables, ref):
    m = _COLUMN_REF.match(ref)
    var, col = (m.group("var").strip(), int(m.group("col"))) if m else (ref, None)
    a = variables[var]
    if col is None:
        if a.ndim > 1 and min(a.shape) > 1:
            raise DataError(f"{src}: variable {var!r} is a {a.shape[0]}x{a.shape[1]} matrix: name a column, "
                            f"e.g. --map y='{var}(:,2)'")
        return a.reshape(-1)
    a2 = a.reshape(-1, 1) if a.ndim == 1 else a
    if not 1 <= col <= a2.shape[1]:
        raise DataError(f"{src}: {ref}: variable {var!r} has {a2.shape[1]} column(s)")
    return a2[:, col - 1]


def read_mat(path, mapping=None, *, axis=None, time_unit="auto", frame_s=None, tol=DEFAULT_UNIFORM_TOLERANCE,
             limits=None):
    """A MATLAB ``.mat`` file: vectors (or matrix columns) named by the mapping.

    Versions 4-7 are read with ``scipy.io.loadmat``, 7.3 (HDF5) with h5py. A mapping
    value is a variable (``roll``), a struct field (``log.roll``) or a matrix column,
    1-based as in MATLAB (``data(:,2)``); unnamed signals are looked up under the
    default names (:data:`MAPPING_CANDIDATES`).

    Parameters
    ----------
    path : str or os.PathLike
    mapping : dict, optional
        Signal -> variable.
    axis : str, optional
        ``'yaw'`` or ``'heading'`` unwraps y.
    time_unit : {'auto', 's', 'ms', 'us', 'ns'}
        Unit of the time vector.
    frame_s : float, optional
        The frame, if the file has no time vector.
    tol : float
        Sampling tolerance before resampling.
    limits : ReadLimits or dict, optional
        Bounds on the file and on resampling (:class:`delaycomp.readlimits.ReadLimits`).

    Returns
    -------
    Run
    """
    src, size = check_regular_file(path, limits)
    if size == 0:
        raise DataError(f"{src}: empty file (0 bytes)")
    variables, version = _mat_variables(src)
    if not variables:
        raise DataError(f"{src}: no numeric variables in the .mat file")
    mapping = _check_mapping(mapping, src)
    names = list(variables)
    # a column reference is valid if its variable exists
    for k, v in list(mapping.items()):
        if v is not None:
            m = _COLUMN_REF.match(v)
            if m and m.group("var").strip() in variables:
                names.append(v)
    require = ("y",) if frame_s is not None else ("t", "y")
    used = resolve_mapping(src, names, mapping, what="variable", require=require)
    cols = {k: _mat_column(src, variables, ref) for k, ref in used.items()}
    n = cols["y"].size
    for k, v in cols.items():
        if v.size != n:
            raise DataError(f"{src}: {used[k]!r} ({k}) has {v.size} samples, {used['y']!r} (y) has {n}")
    run = _build_run(src, "mat", cols, used, axis=axis, time_unit=time_unit, frame_s=frame_s, tol=tol, limits=limits)
    run.meta["mat_version"] = version
    return run


# ---------------------------------------------------------------------------
# a pandas DataFrame
# ---------------------------------------------------------------------------
def run_from_dataframe(df, mapping=None, *, axis=None, time_unit="auto", frame_s=None,
                       tol=DEFAULT_UNIFORM_TOLERANCE, name="dataframe", limits=None):
    """A Run from a pandas DataFrame (columns named by the mapping, as for CSV).

    A ``DatetimeIndex`` or ``TimedeltaIndex`` is the time when no time column is
    mapped; a time column of datetimes or timedeltas is converted to seconds.

    Parameters
    ----------
    df : pandas.DataFrame
    mapping : dict, optional
        Signal -> column.
    axis : str, optional
        ``'yaw'`` or ``'heading'`` unwraps y.
    time_unit : {'auto', 's', 'ms', 'us', 'ns'}
        Unit of a numeric time column.
    frame_s : float, optional
        The frame, if there is no time.
    tol : float
        Sampling tolerance before resampling.
    name : str
        Name of the run (and its source in messages).
    limits : ReadLimits or dict, optional
        Bounds on resampling (:class:`delaycomp.readlimits.ReadLimits`).

    Returns
    -------
    Run
    """
    import pandas as pd

    src = f"<DataFrame {name}>"
    if not isinstance(df, pd.DataFrame):
        raise DataError(f"{src}: expected a pandas DataFrame, got {type(df).__name__}")
    if len(df) == 0:
        raise DataError(f"{src}: no rows")
    names = [str(c) for c in df.columns]
    cols, used = {}, {}
    mapping = _check_mapping(mapping, src)
    idx = df.index
    time_from_index = "t" not in mapping and not any(c in names for c in MAPPING_CANDIDATES["t"]) and isinstance(
        idx, (pd.DatetimeIndex, pd.TimedeltaIndex))
    require = ("y",) if (time_from_index or frame_s is not None) else ("t", "y")
    m = resolve_mapping(src, names, mapping, require=require)
    for k, c in m.items():
        s = df[df.columns[names.index(c)]]
        if k == "t" and (pd.api.types.is_datetime64_any_dtype(s) or pd.api.types.is_timedelta64_dtype(s)):
            v = (s - s.iloc[0]).dt.total_seconds().to_numpy(dtype=float)
            time_unit_k = "s"
        else:
            try:
                v = pd.to_numeric(s, errors="raise").to_numpy(dtype=float)
            except (TypeError, ValueError) as e:
                raise DataError(f"{src}: column {c!r} ({k}) is not numeric: {e}") from None
            time_unit_k = time_unit
        cols[k] = v
        used[k] = c
        if k == "t":
            time_unit = time_unit_k
    if time_from_index:
        cols["t"] = np.asarray((idx - idx[0]).total_seconds(), dtype=float)
        used["t"] = "<index>"
        time_unit = "s"
    return _build_run(src, "dataframe", cols, used, axis=axis, time_unit=time_unit, frame_s=frame_s, tol=tol,
                      name=name, warn_level=4, limits=limits)
