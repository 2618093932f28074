"""Bounds on what a reader may allocate, checked before it allocates.

A recorded file is input from outside: four rows whose last time is 1e9 s would ask
a resampler for 6e10 samples (447 GiB), a device such as ``/dev/zero`` never ends, a
FIFO blocks the first ``open``. Every reader of :mod:`delaycomp.readers` therefore

- refuses what is not a regular file (directory, FIFO, device, socket) before it opens
  it for reading, and a file larger than :attr:`ReadLimits.max_file_bytes`;
- refuses a gap longer than :attr:`ReadLimits.max_gap_frames` frames, naming the line
  (or the time, in a binary log) where it starts;
- computes the length of every resampled grid first, in floating point, and refuses
  one longer than :attr:`ReadLimits.max_samples` or more than
  :attr:`ReadLimits.max_resample_ratio` times the samples it is made from;
- for a dataflash log, refuses one whose corrupt bytes exceed
  :attr:`ReadLimits.max_corrupt_fraction` of the file.

So a reader's memory is bounded by a multiple of the file's size (measured in
``docs/robustness.md``, section "Files that must not exhaust memory"). Each message
names the file, the limit and its value; ``read_run(..., limits=ReadLimits(...))``
raises or lowers a limit.
"""

import contextlib
import io
import math
import os
import stat
import sys
import tempfile
from dataclasses import dataclass, fields, replace

import numpy as np

from .errors import DataError

__all__ = ["ReadLimits", "DEFAULT_LIMITS", "as_limits", "check_regular_file", "read_regular_file", "check_grid",
           "check_gaps", "quiet_library"]


@dataclass(frozen=True)
class ReadLimits:
    """What a reader may allocate (the defaults are :data:`DEFAULT_LIMITS`).

    Parameters
    ----------
    max_file_bytes : int
        Largest file read, in bytes (default 2 GiB).
    max_samples : int
        Most samples of a run after resampling (default 10,000,000: 46 h at 60 Hz,
        2.8 h at 1 kHz; about 0.5 GB for five signals).
    max_gap_frames : float
        Longest interval between two samples, in frames (default 10,000: 167 s at
        60 Hz; the ArduCopter sample log has an attitude gap of 1,238 frames). A
        longer gap would be filled by interpolating a straight line.
    max_resample_ratio : float
        Most samples a resampled grid may have per sample it is made from (default
        10): a grid that is nine tenths interpolation is no recording, and time stamps
        in bursts (a median interval of 1 us) ask for millions of samples.
    max_corrupt_fraction : float
        Largest fraction of a dataflash log's bytes that may be corrupt (skipped
        between messages) before the log is refused (default 0.01).
    """

    max_file_bytes: int = 2 * 1024 ** 3
    max_samples: int = 10_000_000
    max_gap_frames: float = 10000.0
    max_resample_ratio: float = 10.0
    max_corrupt_fraction: float = 0.01

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
                raise DataError(f"ReadLimits.{f.name} must be a number, got {v!r}")
            if not (math.isfinite(v) or (math.isinf(v) and v > 0)) or v <= 0:
                raise DataError(f"ReadLimits.{f.name} must be > 0, got {v!r}")
        if self.max_corrupt_fraction > 1:
            raise DataError(f"ReadLimits.max_corrupt_fraction must be at most 1, got {self.max_corrupt_fraction!r}")
        if self.max_resample_ratio < 1:
            raise DataError(f"ReadLimits.max_resample_ratio must be at least 1, got {self.max_resample_ratio!r}")

    def hint(self, name):
        """The sentence that says how to change limit ``name``.

        Parameters
        ----------
        name : str
            A field of :class:`ReadLimits`.

        Returns
        -------
        str
        """
        v = getattr(self, name)
        shown = f"{v:,}" if isinstance(v, (int, np.integer)) else f"{v:g}"
        return f"limit {name} = {shown}; read_run(..., limits=ReadLimits({name}=...)) changes it"


#: The limits a reader applies when none are given.
DEFAULT_LIMITS = ReadLimits()


def as_limits(limits):
    """A :class:`ReadLimits` from None (the defaults), a ReadLimits or a dict of its fields.

    Parameters
    ----------
    limits : ReadLimits, dict or None

    Returns
    -------
    ReadLimits
    """
    if limits is None:
        return DEFAULT_LIMITS
    if isinstance(limits, ReadLimits):
        return limits
    if isinstance(limits, dict):
        known = {f.name for f in fields(ReadLimits)}
        bad = [k for k in limits if k not in known]
        if bad:
            raise DataError(f"limits: unknown key {bad[0]!r}; use {', '.join(sorted(known))}")
        return replace(DEFAULT_LIMITS, **limits)
    raise DataError(f"limits must be a ReadLimits or a dict, got {type(limits).__name__}")


# ---------------------------------------------------------------------------
# files
# ---------------------------------------------------------------------------
_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


def _refuse_mode(path, mode):
    if stat.S_ISDIR(mode):
        raise DataError(f"{path}: is a directory, not a file")
    for test, kind in _KINDS:
        if test(mode):
            raise DataError(f"{path}: is {kind}, not a regular file: refused before reading (give a recorded file)")
    raise DataError(f"{path}: not a regular file: refused before reading")


def _check_size(path, size, limits):
    if size > limits.max_file_bytes:
        raise DataError(f"{path}: {size:,} bytes, larger than a reader accepts ({limits.hint('max_file_bytes')})")


def check_regular_file(path, limits=None):
    """Refuse what is not a regular file of at most ``max_file_bytes``, before any read.

    For readers that hand the path to a library (pyulog, pymavlink, scipy, pyarrow).

    Parameters
    ----------
    path : str or os.PathLike
    limits : ReadLimits, optional

    Returns
    -------
    (str, int)
        The path as a string and the file's size in bytes.

    Raises
    ------
    DataError
        Missing, a directory, a FIFO, a device or socket, unreadable, or too large.
    """
    limits = as_limits(limits)
    p = os.fspath(path)
    try:
        st = os.stat(p)
    except FileNotFoundError:
        raise DataError(f"{p}: no such file") from None
    except OSError as e:
        raise DataError(f"{p}: cannot read it ({e.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        _refuse_mode(p, st.st_mode)
    _check_size(p, st.st_size, limits)
    if not os.access(p, os.R_OK):
        raise DataError(f"{p}: permission denied")
    return p, int(st.st_size)


def read_regular_file(path, limits=None, max_bytes=None):
    """The bytes of a regular file, read with a bound.

    The file is opened non-blocking (a FIFO does not block the open) and checked
    with ``fstat`` on the open descriptor, so what is read is what was checked.

    Parameters
    ----------
    path : str or os.PathLike
    limits : ReadLimits, optional
    max_bytes : int, optional
        Read at most this many bytes (a file's head); default the whole file.

    Returns
    -------
    bytes

    Raises
    ------
    DataError
        As :func:`check_regular_file`, or if the file grows past its limit while read.
    """
    limits = as_limits(limits)
    p = os.fspath(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(p, flags)
    except FileNotFoundError:
        raise DataError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise DataError(f"{p}: is a directory, not a file") from None
    except PermissionError:
        raise DataError(f"{p}: permission denied") from None
    except OSError as e:
        raise DataError(f"{p}: cannot open it ({e.strerror})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            _refuse_mode(p, st.st_mode)
        if max_bytes is None:
            _check_size(p, st.st_size, limits)
            want = limits.max_file_bytes + 1
        else:
            want = int(max_bytes)
        chunks, got = [], 0
        while got < want:
            b = os.read(fd, min(1 << 22, want - got))
            if not b:
                break
            chunks.append(b)
            got += len(b)
        data = b"".join(chunks)
    finally:
        os.close(fd)
    if max_bytes is None:
        _check_size(p, len(data), limits)
    return data


# ---------------------------------------------------------------------------
# time axes and grids
# ---------------------------------------------------------------------------
def check_grid(source, t_first, t_last, frame_s, n_from, limits=None, what="the run", key=None):
    """The number of samples of the grid ``t_first + k frame_s`` up to ``t_last``,
    refused before it is allocated if it breaks a limit.

    Parameters
    ----------
    source : str
        The file, for the message.
    t_first, t_last : float
        First and last time of the grid (s).
    frame_s : float
        Its step (s).
    n_from : int
        Samples the grid is made from (for ``max_resample_ratio``).
    limits : ReadLimits, optional
    what : str
        What is resampled, for the message (``'the run'``, ``'the ULog streams'``).
    key : str, optional
        Prefix naming where ``frame_s`` came from (``'line 3: frame_s'``), for the message.

    Returns
    -------
    int
        The grid's length.

    Raises
    ------
    DataError
        A non-finite length, more than ``max_samples``, or more than
        ``max_resample_ratio * n_from``.
    """
    limits = as_limits(limits)
    span = float(t_last) - float(t_first)
    n_f = math.floor(span / float(frame_s) + 1e-9) + 1 if math.isfinite(span / float(frame_s)) else math.inf
    where = f"{key} = {frame_s:.6g} s: " if key else ""
    head = (f"{source}: {where}resampling {what} ({n_from:,} samples over {span:.6g} s) at a "
            f"{frame_s * 1e3:.4g} ms frame would make {n_f:,.0f} samples")
    if n_f > limits.max_resample_ratio * max(int(n_from), 1):
        ratio = n_f / max(int(n_from), 1)
        raise DataError(f"{head}, {ratio:,.4g} per sample read (time stamps in bursts, or a frame_s too short?; "
                        f"{limits.hint('max_resample_ratio')})")
    if n_f > limits.max_samples:
        raise DataError(f"{head}, more than a run may have ({limits.hint('max_samples')})")
    return int(n_f)


def check_gaps(source, t, frame_s, limits=None, lines=None, unit="line"):
    """Refuse the first interval of ``t`` longer than ``max_gap_frames`` frames.

    Parameters
    ----------
    source : str
        The file, for the message.
    t : ndarray
        Increasing times (s).
    frame_s : float
        The frame (s).
    limits : ReadLimits, optional
    lines : array_like, optional
        The file's line number of each sample (the message names the line after the gap).
    unit : str
        What ``lines`` counts (``'line'``), for the message.

    Raises
    ------
    DataError
        Naming the line (or the time) where the gap ends, its length in s and frames.
    """
    limits = as_limits(limits)
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return
    with np.errstate(over="ignore", invalid="ignore"):
        d = np.diff(t)
        bad = np.flatnonzero(~(d <= limits.max_gap_frames * float(frame_s)))
    if not bad.size:
        return
    i = int(bad[0]) + 1
    where = f"{unit} {lines[i]}: " if lines is not None else f"t = {t[i]:.9g} s: "
    gap = float(t[i]) - float(t[i - 1])
    raise DataError(f"{source}: {where}time jumps by {gap:.6g} s ({gap / float(frame_s):,.4g} frames of "
                    f"{float(frame_s) * 1e3:.4g} ms) after t = {t[i - 1]:.9g} s: a gap that long is refused "
                    f"(split the file there; {limits.hint('max_gap_frames')})")


# ---------------------------------------------------------------------------
# a library that prints
# ---------------------------------------------------------------------------
class _Captured:
    """What a library printed inside :func:`quiet_library`."""

    def __init__(self):
        self.text = ""

    @property
    def lines(self):
        """The printed lines (empty ones left out)."""
        return [ln for ln in self.text.splitlines() if ln.strip()]


@contextlib.contextmanager
def quiet_library(max_chars=1 << 20):
    """Silence a library that prints: ``sys.stdout``/``sys.stderr`` and the file
    descriptors 1 and 2 (for compiled code) go to a temporary file while inside.

    The descriptors are process-wide: output of other threads inside the block is
    captured too (the readers run it before any progress bar starts).

    Parameters
    ----------
    max_chars : int
        At most this many characters of what was printed are kept in ``.text``.

    Yields
    ------
    object
        With ``.text`` (what was printed) and ``.lines`` once the block has ended.
    """
    cap = _Captured()
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        saved = []
        for s in (sys.stdout, sys.stderr):
            try:
                s.flush()
            except (AttributeError, OSError, ValueError):
                pass
        for fd in (1, 2):
            try:
                saved.append((fd, os.dup(fd)))
                os.dup2(tmp.fileno(), fd)
            except OSError:
                pass
        buf = io.StringIO()
        try:
            with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
                yield cap
        finally:
            for fd, old in saved:
                os.dup2(old, fd)
                os.close(old)
            tmp.seek(0)
            raw = tmp.read(max_chars).decode("utf-8", "replace")
            cap.text = buf.getvalue()[:max_chars] + raw
