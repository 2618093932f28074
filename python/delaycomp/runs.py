"""Recorded runs: time histories of y, y', y'' and u with metadata, validated and
written in the project's own ``delaycomp-csv`` format."""

import json
import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .errors import DataError
from .readlimits import check_gaps, check_grid

__all__ = ["Run", "RunCheck", "write_run", "DEFAULT_UNIFORM_TOLERANCE", "SIGNALS"]

#: Optional and required signal names of a run, in column order of ``delaycomp-csv``.
SIGNALS = ("y", "dy", "ddy", "u")

#: Largest accepted deviation of a sampling interval from the frame, as a
#: fraction of the frame, before a run is resampled (5 %).
DEFAULT_UNIFORM_TOLERANCE = 0.05

#: An interval longer than this many frames is reported as a gap.
_GAP_FRAMES = 1.5


@dataclass(frozen=True)
class RunCheck:
    """What :meth:`Run.check` found in a run.

    Attributes
    ----------
    n : int
        Number of samples.
    frame_s : float
        The frame (sampling interval) in seconds.
    duration_s : float
        ``t[-1] - t[0]``.
    max_jitter : float
        Largest ``|dt - frame_s| / frame_s`` over the run (0 for a uniform run).
    gaps : tuple of (float, float)
        ``(t_start_s, length_s)`` of every interval longer than 1.5 frames (in the
        samples as read, before any resampling, see ``meta['resampled']``).
    nan_times : dict
        Signal name -> tuple of the times (s) of its non-finite samples.
    resampled : dict or None
        ``meta['resampled']`` if the reader or constructor resampled the run.
    """

    n: int
    frame_s: float
    duration_s: float
    max_jitter: float
    gaps: tuple
    nan_times: dict
    resampled: object = None

    @property
    def ok(self):
        """True if the run has no gaps, no non-finite samples and was not resampled."""
        return not self.gaps and not any(self.nan_times.values()) and self.resampled is None

    def __str__(self):
        lines = [f"{self.n} samples, frame {self.frame_s * 1e3:.4g} ms, {self.duration_s:.4g} s"]
        if self.resampled:
            lines.append(f"resampled: {self.resampled}")
        for t0, dt in self.gaps:
            lines.append(f"gap of {dt * 1e3:.4g} ms at t = {t0:.6g} s")
        for name, times in self.nan_times.items():
            if times:
                lines.append(f"{len(times)} non-finite {name} samples, first at t = {times[0]:.6g} s")
        return "\n".join(lines)


def _source(meta):
    return str(meta.get("source") or meta.get("name") or "<run>")


def _as_signal(name, value, n, source):
    if value is None:
        return None
    a = np.array(value, dtype=float).reshape(-1)
    if a.size != n:
        raise DataError(f"{source}: signal {name!r} has {a.size} samples, time has {n}")
    a.setflags(write=False)
    return a


def _check_time(t, source, lines=None):
    """Raise DataError at the first non-finite or non-increasing time."""
    where = (lambda i: f"line {lines[i]}") if lines is not None else (lambda i: f"row {i}")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        i = int(bad[0])
        raise DataError(f"{source}: {where(i)}: time is not finite ({t[i]!r})")
    if t.size >= 2:
        d = np.diff(t)
        bad = np.flatnonzero(d <= 0)
        if bad.size:
            i = int(bad[0]) + 1
            raise DataError(
                f"{source}: {where(i)}: time is not increasing (t = {t[i]:.9g} s after {t[i - 1]:.9g} s)"
            )


def _frame_of(t):
    """The nominal frame of a time vector: the median interval."""
    return float(np.median(np.diff(t)))


def _frame_value(frame_s, source):
    """``frame_s`` as a positive finite float, or a DataError naming the source."""
    try:
        if isinstance(frame_s, (str, bytes, bool, np.bool_)):
            raise TypeError
        frame_s = float(frame_s)
    except (TypeError, ValueError):
        raise DataError(f"{source}: frame_s must be a number of seconds, got {frame_s!r}") from None
    if not (math.isfinite(frame_s) and frame_s > 0):
        raise DataError(f"{source}: frame_s must be a finite number of seconds > 0, got {frame_s!r}")
    return frame_s


def _gaps(t, frame_s):
    d = np.diff(t)
    idx = np.flatnonzero(d > _GAP_FRAMES * frame_s)
    return tuple((float(t[i]), float(d[i])) for i in idx)


@dataclass(frozen=True, eq=False)
class Run:
    """One recorded run: y (the signal to predict), its rate y', optionally y''
    and the control input u, sampled at a uniform frame.

    Parameters
    ----------
    t : array_like
        Time in seconds, strictly increasing.
    y, dy : array_like
        The signal and its time derivative (units per second).
    ddy, u : array_like or None
        Second derivative and control input, if known.
    frame_s : float, optional
        The frame; default the median interval of ``t``.
    name : str, optional
        A short name (default: the file name stem in ``meta['source']``).
    meta : dict, optional
        Free metadata (JSON-able): ``aircraft``, ``task``, ``seed``, ``delay``,
        ``units``, ``source`` (the file), ``format``...
    uniform_tolerance : float, optional
        Keyword-only. If an interval differs from ``frame_s`` by more than this
        fraction of it (default 0.05), the run is resampled by linear
        interpolation onto the uniform grid ``t[0] + k frame_s`` with a
        warning that says by how much; ``meta['resampled']`` records it.
    limits : ReadLimits or dict, optional
        Keyword-only. Bounds on that resampling, checked before the grid is
        allocated (:class:`delaycomp.readlimits.ReadLimits`: at most
        ``max_gap_frames`` frames between two samples, at most ``max_samples``
        samples and ``max_resample_ratio`` per sample given).

    Raises
    ------
    DataError
        Non-finite or non-increasing time (naming the source and the row),
        signals of the wrong length, fewer than 2 samples, a frame that is not a
        positive finite number, a resampling beyond ``limits``.

    Notes
    -----
    Non-finite samples in the signals are kept (the filters hold the last
    finite value, the metrics skip them) and reported by :meth:`check` and by
    one warning naming the first time. Arrays are stored read-only.
    """

    t: np.ndarray
    y: np.ndarray
    dy: np.ndarray
    ddy: object = None
    u: object = None
    frame_s: float = None
    name: str = ""
    meta: dict = field(default_factory=dict)

    def __init__(self, t, y, dy, ddy=None, u=None, frame_s=None, name="", meta=None, *,
                 uniform_tolerance=DEFAULT_UNIFORM_TOLERANCE, limits=None, _lines=None, _warn_level=3):
        meta = dict(meta or {})
        source = _source(meta)
        t = np.array(t, dtype=float).reshape(-1)
        if t.size < 2:
            raise DataError(f"{source}: a run needs at least 2 samples, got {t.size}")
        _check_time(t, source, _lines)
        sig = {k: _as_signal(k, v, t.size, source) for k, v in zip(SIGNALS, (y, dy, ddy, u))}
        if sig["y"] is None or sig["dy"] is None:
            raise DataError(f"{source}: a run needs y and dy")
        if frame_s is None:
            frame_s = _frame_of(t)
        frame_s = _frame_value(frame_s, source)
        with np.errstate(over="ignore", invalid="ignore"):
            jitter = float(np.max(np.abs(np.diff(t) - frame_s)) / frame_s)
        if not jitter <= uniform_tolerance:
            # bounded before anything of the grid's size is allocated
            check_gaps(source, t, frame_s, limits, lines=_lines)
            n_new = check_grid(source, t[0], t[-1], frame_s, t.size, limits)
            gaps = _gaps(t, frame_s)
            grid = t[0] + frame_s * np.arange(n_new)
            for k, v in sig.items():
                if v is not None:
                    a = np.interp(grid, t, v)
                    a.setflags(write=False)
                    sig[k] = a
            how = {
                "from_samples": int(t.size),
                "to_samples": int(n_new),
                "frame_s": frame_s,
                "max_jitter": jitter,
                "gaps": [list(g) for g in gaps],
                "method": "linear",
            }
            meta.setdefault("resampled", how)
            gap_txt = f"; {len(gaps)} gap(s), the longest {max(g[1] for g in gaps) * 1e3:.4g} ms at t = {max(gaps, key=lambda g: g[1])[0]:.6g} s" if gaps else ""
            warnings.warn(
                f"{source}: sampling is not uniform (intervals deviate from the {frame_s * 1e3:.4g} ms frame "
                f"by up to {jitter * 100:.3g} %{gap_txt}); resampled {t.size} samples to {n_new} at a uniform "
                f"{1 / frame_s:.6g} Hz by linear interpolation",
                stacklevel=_warn_level,
            )
            t = grid
        t.setflags(write=False)
        for k, v in sig.items():
            if v is not None and not np.all(np.isfinite(v)):
                bad = np.flatnonzero(~np.isfinite(v))
                warnings.warn(
                    f"{source}: {bad.size} non-finite {k} sample(s), the first at t = {t[bad[0]]:.6g} s",
                    stacklevel=_warn_level,
                )
        if not name:
            src = meta.get("source")
            name = str(src).replace("\\", "/").rsplit("/", 1)[-1].rsplit(".", 1)[0] if src else ""
        object.__setattr__(self, "t", t)
        for k, v in sig.items():
            object.__setattr__(self, k, v)
        object.__setattr__(self, "frame_s", frame_s)
        object.__setattr__(self, "name", str(name))
        object.__setattr__(self, "meta", meta)

    # -- views ---------------------------------------------------------
    def __len__(self):
        return int(self.t.size)

    @property
    def n(self):
        """Number of samples."""
        return int(self.t.size)

    @property
    def duration_s(self):
        """``t[-1] - t[0]`` in seconds."""
        return float(self.t[-1] - self.t[0])

    @property
    def source(self):
        """The file the run came from (or its name)."""
        return _source(self.meta) if (self.meta.get("source") or not self.name) else self.name

    def signals(self):
        """Dict of the present signals (``y``, ``dy`` and, if known, ``ddy``, ``u``)."""
        return {k: getattr(self, k) for k in SIGNALS if getattr(self, k) is not None}

    def check(self):
        """Report sampling, gaps and non-finite samples.

        Returns
        -------
        RunCheck
        """
        d = np.diff(self.t)
        jitter = float(np.max(np.abs(d - self.frame_s)) / self.frame_s)
        res = self.meta.get("resampled")
        gaps = tuple(tuple(g) for g in res.get("gaps", ())) if isinstance(res, dict) else _gaps(self.t, self.frame_s)
        nan_times = {
            k: tuple(float(x) for x in self.t[~np.isfinite(v)]) for k, v in self.signals().items()
        }
        return RunCheck(
            n=self.n,
            frame_s=self.frame_s,
            duration_s=self.duration_s,
            max_jitter=jitter,
            gaps=gaps,
            nan_times=nan_times,
            resampled=res,
        )

    def slice(self, start_s=None, stop_s=None):
        """The part of the run with ``start_s <= t < stop_s`` (seconds)."""
        lo = 0 if start_s is None else int(np.searchsorted(self.t, start_s - 1e-9 * self.frame_s))
        hi = self.n if stop_s is None else int(np.searchsorted(self.t, stop_s - 1e-9 * self.frame_s))
        s = {k: (None if getattr(self, k) is None else getattr(self, k)[lo:hi]) for k in SIGNALS}
        return Run(self.t[lo:hi], frame_s=self.frame_s, name=self.name, meta=self.meta, **s)

    def to_pandas(self):
        """The samples as a DataFrame with columns ``time, y, dy[, ddy][, u]``."""
        import pandas as pd

        cols = {"time": self.t, **self.signals()}
        return pd.DataFrame(cols)

    def __repr__(self):
        extra = "".join(f", {k}" for k in ("ddy", "u") if getattr(self, k) is not None)
        return (
            f"Run(name={self.name!r}, n={self.n}, frame_s={self.frame_s:.6g}, "
            f"duration_s={self.duration_s:.6g}, signals=y, dy{extra})"
        )


def _num(x):
    """Shortest text that reads back to the same float (bit-exact round trip)."""
    return repr(float(x))


def write_run(run, path):
    """Write ``run`` as ``delaycomp-csv``.

    The file starts with ``# delaycomp-csv: 1``, then one ``# key: value`` line
    per metadata entry (``name``, ``frame_s``, then ``run.meta``; values as
    JSON), then the header ``time,y,dy,ddy,u`` (absent optional signals left
    out) and one row per sample. Numbers are written with ``repr``, so they
    read back bit-exact with ``read_run(path, format='delaycomp-csv')``.

    Parameters
    ----------
    run : Run
    path : str or os.PathLike
    """
    from os import fspath

    path = fspath(path)
    meta = {"name": run.name, "frame_s": run.frame_s}
    meta.update({k: v for k, v in run.meta.items() if k not in ("source", "format")})
    cols = ["time"] + [k for k in SIGNALS if getattr(run, k) is not None]
    data = np.column_stack([run.t] + [getattr(run, k) for k in cols[1:]])
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("# delaycomp-csv: 1\n")
        for k, v in meta.items():
            key = str(k)
            if ":" in key or "\n" in key:
                raise DataError(f"{path}: metadata key {key!r} may not contain ':' or a newline")
            fh.write(f"# {key}: {json.dumps(v, default=_json_default)}\n")
        fh.write(",".join(cols) + "\n")
        fh.write("\n".join(",".join(map(_num, row)) for row in data.tolist()))
        fh.write("\n")


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, np.generic):
        return o.item()
    raise TypeError(f"metadata value of type {type(o).__name__} is not JSON serializable")
