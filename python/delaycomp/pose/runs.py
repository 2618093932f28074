"""Pose runs: time, orientation (unit quaternion) and optional position, read
from text traces in any column order and quaternion convention, and put on a
uniform frame by slerp (``--format pose``)."""

import math
import os
import warnings
from dataclasses import dataclass, field

import numpy as np

from ..errors import DataError
from ..readlimits import as_limits, check_gaps, check_grid, read_regular_file
from ..runs import _frame_value
from . import so3

__all__ = ["PoseRun", "read_pose", "parse_pose_mapping", "resample", "TIME_UNITS", "RATE_UNITS", "MAPPING_KEYS"]

#: Seconds per unit of a trace's time column.
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9}

#: Signals a pose mapping may name.
MAPPING_KEYS = ("t", "qw", "qx", "qy", "qz", "px", "py", "pz", "wx", "wy", "wz")

#: Units of a trace's angular-velocity columns, in rad/s.
RATE_UNITS = {"rad/s": 1.0, "deg/s": math.pi / 180}

# Column names tried, in order, when the mapping does not name a signal.
_CANDIDATES = {
    "t": ("t", "time", "timestamp", "time_s", "stamp"),
    "qw": ("qw", "q_w", "quat_w", "w", "q0", "q[0]"),
    "qx": ("qx", "q_x", "quat_x", "x", "q1", "q[1]"),
    "qy": ("qy", "q_y", "quat_y", "y", "q2", "q[2]"),
    "qz": ("qz", "q_z", "quat_z", "z", "q3", "q[3]"),
    "px": ("px", "pos_x", "position_x", "tx"),
    "py": ("py", "pos_y", "position_y", "ty"),
    "pz": ("pz", "pos_z", "position_z", "tz"),
    "wx": ("wx", "gyro_x", "omega_x"),
    "wy": ("wy", "gyro_y", "omega_y"),
    "wz": ("wz", "gyro_z", "omega_z"),
}


@dataclass(frozen=True)
class PoseRun:
    """A pose trace on a uniform frame.

    Attributes
    ----------
    t : ndarray, shape (n,)
        Times, s, uniform with step ``frame_s``.
    q : ndarray, shape (n, 4)
        Unit quaternions ``[w, x, y, z]`` body to world, sign-continuous.
    p : ndarray, shape (n, 3) or None
        Positions, m (None when the trace has none).
    frame_s : float
        The frame, s.
    name : str
        The file's base name.
    meta : dict
        ``source``, ``mapping``, ``time_unit`` and ``resampled`` (raw rate,
        jitter, method) where it applies.
    omega : ndarray, shape (n, 3) or None
        Measured body angular velocity, rad/s (a gyro), when the trace has it;
        the predictors then take it instead of estimating it.
    """

    t: np.ndarray
    q: np.ndarray
    p: object
    frame_s: float
    name: str = ""
    meta: dict = field(default_factory=dict)
    omega: object = None

    @property
    def n(self):
        """Number of frames."""
        return int(self.t.size)

    @property
    def has_position(self):
        """True when the trace carries positions."""
        return self.p is not None

    def positions(self):
        """Positions, zeros when the trace has none (the core's pose kinds need seven inputs)."""
        return np.zeros((self.n, 3)) if self.p is None else self.p

    def slice(self, start_frac, stop_frac):
        """The part between fractions ``start_frac`` and ``stop_frac`` of the frames
        (for tuning on one part and testing on another).

        Parameters
        ----------
        start_frac, stop_frac : float
            0 <= start_frac < stop_frac <= 1.

        Returns
        -------
        PoseRun
        """
        if not (0 <= start_frac < stop_frac <= 1):
            raise DataError(f"slice needs 0 <= start < stop <= 1, got {start_frac}, {stop_frac}")
        a, b = int(round(start_frac * self.n)), int(round(stop_frac * self.n))
        meta = dict(self.meta, part=f"{start_frac:g}-{stop_frac:g}")
        return PoseRun(self.t[a:b], self.q[a:b], None if self.p is None else self.p[a:b], self.frame_s,
                       f"{self.name}[{start_frac:g}:{stop_frac:g}]", meta,
                       None if self.omega is None else self.omega[a:b])


def parse_pose_mapping(items):
    """Parse ``SIGNAL=COLUMN`` strings of ``--map`` into a pose mapping.

    Parameters
    ----------
    items : sequence of str or dict
        ``qw=w``, ``qx=-x`` (a leading ``-`` negates the column: a conjugate or
        left-handed convention), ``t=stamp``, ``time_unit=ms`` (s, ms, us, ns),
        ``delimiter=,``. A dict is taken as already parsed.

    Returns
    -------
    dict
        Signal -> ``(column, sign)``, plus ``time_unit`` and ``delimiter`` if given.

    Raises
    ------
    DataError
        An unknown signal or time unit, or an item without ``=``.
    """
    out = {}
    if isinstance(items, dict):
        parsed = {k: v for k, v in items.items() if isinstance(v, tuple)}
        out.update(parsed)
        items = [f"{k}={v}" for k, v in items.items() if k not in parsed]
    for it in items or ():
        if "=" not in it:
            raise DataError(f"--map expects SIGNAL=COLUMN, got {it!r}")
        k, v = (s.strip() for s in it.split("=", 1))
        if k == "time_unit":
            if v not in TIME_UNITS:
                raise DataError(f"--map time_unit={v!r}: unknown unit; use {', '.join(TIME_UNITS)}")
            out[k] = v
        elif k == "rate_unit":
            if v not in RATE_UNITS:
                raise DataError(f"--map rate_unit={v!r}: unknown unit; use {', '.join(RATE_UNITS)}")
            out[k] = v
        elif k == "delimiter":
            out[k] = v
        elif k in MAPPING_KEYS:
            sign = -1.0 if v.startswith("-") else 1.0
            out[k] = (v.lstrip("-+"), sign)
        else:
            raise DataError(f"--map {k}=...: unknown signal {k!r} for a pose trace; use {', '.join(MAPPING_KEYS)}, "
                            "time_unit, rate_unit or delimiter")
    return out


def _read_table(path, delimiter=None, limits=None):
    path = os.fspath(path)
    raw = read_regular_file(path, limits)  # a FIFO or device is refused, the size bounded
    try:
        lines = raw.decode("utf-8").splitlines()
    except UnicodeDecodeError as e:
        line = raw[: e.start].count(b"\n") + 1
        raise DataError(f"{path}: line {line} (byte offset {e.start}): not UTF-8 text") from None
    del raw
    rows = [(i, s.strip()) for i, s in enumerate(lines, start=1) if s.strip() and not s.lstrip().startswith("#")]
    if not rows:
        raise DataError(f"{path}: empty file (no header line)")
    hline, header = rows[0]
    if delimiter is None:
        delimiter = "," if "," in header else None  # None: runs of whitespace
    names = [c.strip() for c in header.split(delimiter)]
    if not rows[1:]:
        raise DataError(f"{path}: no data rows after the header on line {hline}")
    data = np.empty((len(rows) - 1, len(names)))
    for j, (ln, s) in enumerate(rows[1:]):
        fields = s.split(delimiter)
        if len(fields) != len(names):
            raise DataError(f"{path}: line {ln}: expected {len(names)} fields ({' '.join(names)}), got {len(fields)}")
        try:
            data[j] = [float(x) for x in fields]
        except ValueError:
            bad = next(k for k, x in enumerate(fields) if not _is_float(x))
            raise DataError(f"{path}: line {ln}, column {bad + 1} ({names[bad]}): not a number: {fields[bad]!r}") from None
    return names, data, np.array([ln for ln, _ in rows[1:]])


def _is_float(x):
    try:
        float(x)
        return True
    except ValueError:
        return False


def _resolve(path, names, mapping):
    cols = {}
    for key in MAPPING_KEYS:
        if key in mapping:
            col, sign = mapping[key]
            if col not in names:
                raise DataError(f"{path}: mapping {key} -> {col!r}: no such column; the file has {', '.join(names)}")
            cols[key] = (names.index(col), sign)
            continue
        for c in _CANDIDATES[key]:
            if c in names and all(names.index(c) != i for i, _ in cols.values()):
                cols[key] = (names.index(c), 1.0)
                break
    missing = [k for k in ("t", "qw", "qx", "qy", "qz") if k not in cols]
    if missing:
        raise DataError(f"{path}: no column for {', '.join(missing)} (give --map {missing[0]}=COLUMN); "
                        f"the file has {', '.join(names)}")
    for group in (("px", "py", "pz"), ("wx", "wy", "wz")):
        found = [k for k in group if k in cols]
        if found and len(found) != 3:
            raise DataError(f"{path}: {'position' if group[0] == 'px' else 'angular velocity'} needs "
                            f"{', '.join(group)}; found only {', '.join(found)}")
    return cols


def resample(t, q, p, frame_s, limits=None, source="<pose>"):
    """Put an uneven pose series on the uniform grid ``t[0] + k frame_s``.

    Parameters
    ----------
    t : ndarray
        Increasing times, s.
    q : ndarray, shape (n, 4)
        Unit quaternions.
    p : ndarray, shape (n, 3) or None
        Positions.
    frame_s : float
        Grid step, s.
    limits : ReadLimits or dict, optional
        Bounds on the grid, checked before it is made
        (:class:`delaycomp.readlimits.ReadLimits`).
    source : str
        The file, for the messages.

    Returns
    -------
    grid, q_grid, p_grid : ndarray
        Orientation by :func:`delaycomp.pose.so3.slerp` (constant rate between
        two samples), position by linear interpolation. Each grid sample
        depends on the raw samples on either side of it, i.e. on at most one
        raw interval after it: the predictors are causal on the resampled
        stream, which lags the live one by that interval at most.
    """
    n = check_grid(source, t[0], t[-1], frame_s, t.size, limits, what="the pose trace")
    grid = t[0] + frame_s * np.arange(n)
    qg = so3.continuous(so3.slerp(grid, t, q))
    pg = None if p is None else np.stack([np.interp(grid, t, p[:, i]) for i in range(3)], axis=1)
    return grid, qg, pg


def read_pose(path, mapping=None, frame_s=None, uniform_tolerance=0.05, limits=None):
    """Read a pose trace (``--format pose``).

    Parameters
    ----------
    path : str or os.PathLike
        A text table with a header line (comma- or whitespace-separated; ``#``
        comment lines are skipped).
    mapping : dict or sequence of str, optional
        See :func:`parse_pose_mapping`. Without it the columns are found by
        name (``timestamp``/``time``/``t``; ``qw``/``w``, ``qx``/``x``, ...;
        ``px``... for position), time in seconds. The quaternion may be in any
        order and sign convention the mapping states (e.g. scalar-last
        ``qw=q3``, or world-to-body ``qx=-x --map qy=-y --map qz=-z``).
        Optional body angular velocity ``wx, wy, wz`` (a gyro; ``rate_unit``
        rad/s or deg/s), used by the predictors instead of their estimate.
    frame_s : float, optional
        Grid step for resampling; default the median raw interval.
    uniform_tolerance : float, optional
        A trace whose intervals all lie within this fraction of the frame is
        used as it is; otherwise it is resampled with a warning giving the
        jitter (default 0.05).
    limits : ReadLimits or dict, optional
        What the reader may allocate (:class:`delaycomp.readlimits.ReadLimits`):
        the file's size, the longest gap in frames, the resampled length.

    Returns
    -------
    PoseRun

    Raises
    ------
    DataError
        Unreadable file, not a regular file, wrong columns, a non-number (file
        and line named), non-increasing time, a zero or non-finite quaternion, a
        gap or resampled length beyond ``limits``.

    Warns
    -----
    UserWarning
        When the trace is resampled: raw rate, interval range and jitter;
        when samples with repeated time stamps are dropped.
    """
    path_s = os.fspath(path)
    limits = as_limits(limits)
    m = parse_pose_mapping(mapping)
    names, data, lines = _read_table(path_s, m.get("delimiter"), limits)
    cols = _resolve(path_s, names, m)
    get = lambda k: data[:, cols[k][0]] * cols[k][1]  # noqa: E731
    unit = m.get("time_unit", "s")
    t = get("t") * TIME_UNITS[unit]
    q = np.stack([get(k) for k in ("qw", "qx", "qy", "qz")], axis=1)
    p = np.stack([get(k) for k in ("px", "py", "pz")], axis=1) if "px" in cols else None
    w = (np.stack([get(k) for k in ("wx", "wy", "wz")], axis=1) * RATE_UNITS[m.get("rate_unit", "rad/s")]
         if "wx" in cols else None)
    bad = ~np.isfinite(t) | ~np.all(np.isfinite(q), axis=1) | (p is not None and ~np.all(np.isfinite(p), axis=1))
    if w is not None:
        bad |= ~np.all(np.isfinite(w), axis=1)
    norm = np.linalg.norm(q, axis=1)
    bad |= ~(norm > 1e-6)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise DataError(f"{path_s}: line {lines[j]}: non-finite value or zero quaternion")
    if np.any(np.abs(norm - 1) > 1e-3):
        j = int(np.argmax(np.abs(norm - 1)))
        warnings.warn(f"{path_s}: line {lines[j]}: quaternion norm {norm[j]:.6g} (normalized)", stacklevel=2)
    q = q / norm[:, None]
    dt = np.diff(t)
    if np.any(dt < 0):
        j = int(np.flatnonzero(dt < 0)[0]) + 1
        raise DataError(f"{path_s}: line {lines[j]}: time goes backwards ({t[j - 1]:.9g} -> {t[j]:.9g} s)")
    if np.any(dt == 0):
        keep = np.concatenate([[True], dt > 0])
        warnings.warn(f"{path_s}: {int((~keep).sum())} sample(s) with a repeated time stamp dropped", stacklevel=2)
        t, q, lines = t[keep], q[keep], lines[keep]
        p = None if p is None else p[keep]
        w = None if w is None else w[keep]
        dt = np.diff(t)
    if t.size < 3:
        raise DataError(f"{path_s}: only {t.size} sample(s); a pose trace needs at least 3")
    med = float(np.median(dt))
    frame = _frame_value(frame_s, path_s) if frame_s is not None else med
    if not (frame > 0 and math.isfinite(frame)):
        raise DataError(f"{path_s}: frame_s must be > 0, got {frame_s!r}")
    meta = {"format": "pose", "source": path_s, "time_unit": unit,
            "mapping": {k: (names[i], s) for k, (i, s) in cols.items()}, "raw_samples": int(t.size)}
    jitter = float(np.max(np.abs(dt - frame)) / frame)
    if jitter <= uniform_tolerance and frame_s is None:
        grid, qg, pg, wg = t, so3.continuous(q), p, w
    else:
        sd_ms = float(np.std(dt)) * 1e3
        msg = (f"{path_s}: uneven time stamps (median {med * 1e3:.4g} ms = {1 / med:.4g} Hz, intervals "
               f"{dt.min() * 1e3:.4g}-{dt.max() * 1e3:.4g} ms, jitter std {sd_ms:.3g} ms, max |dt - frame| "
               f"{100 * jitter:.0f} % of the frame): resampled by slerp onto a uniform {1 / frame:.4g} Hz grid")
        check_gaps(path_s, t, frame, limits, lines=lines)
        warnings.warn(msg, stacklevel=2)
        grid, qg, pg = resample(t, q, p, frame, limits, path_s)
        wg = None if w is None else np.stack([np.interp(grid, t, w[:, i]) for i in range(3)], axis=1)
        meta["resampled"] = {"frame_s": frame, "method": "slerp (orientation), linear (position)",
                             "raw_median_s": med, "raw_min_s": float(dt.min()), "raw_max_s": float(dt.max()),
                             "jitter_std_s": float(np.std(dt))}
    return PoseRun(grid, qg, pg, frame, os.path.basename(path_s), meta, wg)
