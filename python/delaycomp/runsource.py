"""Runs named by where they come from and made where the task runs, so that a
sweep's client holds a few hundred bytes per run instead of its arrays.

A *run source* is any picklable object with a ``name`` (str) and a ``load()``
method that returns a :class:`delaycomp.runs.Run`. :func:`delaycomp.evaluate.evaluate`
takes sources beside runs: the task loads the run in the worker (a process of
the pool, a Dask worker), evaluates it and drops it, so the client never holds
or ships the run's arrays (docs/distributed.md, "Flat client memory").

:class:`RunFile` is the source of a recorded file: the client reads each file
once (:meth:`RunFile.probe`: its name, frame and length for the delay checks, its
reader warnings) and keeps only the description; the worker reads it again.
The workers therefore need the files at the same path: on one machine always
(the pool, ``--cluster local:N``), on several a shared file system.
"""

import math
import os
from dataclasses import dataclass

__all__ = ["RunFile", "is_source", "load_run"]


def is_source(item):
    """Whether ``item`` is a run source (has ``load()``) rather than a run.

    Parameters
    ----------
    item : Run or run source

    Returns
    -------
    bool
    """
    return callable(getattr(item, "load", None))


def load_run(item):
    """The run of ``item``: ``item.load()`` for a source, ``item`` itself for a run.

    Parameters
    ----------
    item : Run or run source

    Returns
    -------
    delaycomp.runs.Run
    """
    return item.load() if is_source(item) else item


@dataclass(frozen=True)
class RunFile:
    """A recorded run named by its file and read by :func:`delaycomp.readers.read_run`
    where the task runs.

    Attributes
    ----------
    path : str
        As given (relative paths are resolved against ``cwd`` when the reading
        process has another working directory); the records' ``file`` field.
    format, axis, time_unit : str
        As for :func:`delaycomp.readers.read_run` (``axis`` None: the reader's default).
    mapping : tuple of (str, str)
        The column mapping as pairs (empty: none).
    cwd : str
        The working directory the path was given in.
    name : str
        The run's name (as the reader makes it).
    frame_s : float
        The run's frame, s.
    n : int
        Its number of samples.
    duration_s : float
        Its ``t[-1] - t[0]``, s.
    """

    path: str
    format: str = "cphs2017"
    mapping: tuple = ()
    axis: str = "roll"
    time_unit: str = "auto"
    cwd: str = ""
    name: str = ""
    frame_s: float = math.nan
    n: int = 0
    duration_s: float = math.nan

    @classmethod
    def probe(cls, path, format="cphs2017", mapping=None, axis="roll", time_unit="auto"):
        """Read ``path`` once and describe it (the run itself is dropped).

        Parameters
        ----------
        path : str or os.PathLike
        format, mapping, axis, time_unit
            As for :func:`delaycomp.readers.read_run` (``axis`` None: not passed).

        Returns
        -------
        RunFile

        Raises
        ------
        DataError
            As :func:`delaycomp.readers.read_run`.
        """
        src = cls(os.fspath(path), str(format), tuple(sorted((mapping or {}).items())), axis, time_unit,
                  os.getcwd())
        run = src._read()
        return cls(src.path, src.format, src.mapping, axis, time_unit, src.cwd, run.name, float(run.frame_s), run.n,
                   run.duration_s)

    def _read(self):
        from .readers import read_run

        path = self.path
        if self.cwd and not os.path.isabs(path) and os.getcwd() != self.cwd:
            path = os.path.join(self.cwd, path)
        kw = {} if self.axis is None else {"axis": self.axis}
        run = read_run(path, format=self.format, mapping=dict(self.mapping) or None, time_unit=self.time_unit, **kw)
        if path != self.path and run.meta.get("source") == path:
            run.meta["source"] = self.path  # the records name the file as it was given
        return run

    def load(self):
        """Read the run.

        Returns
        -------
        delaycomp.runs.Run

        Raises
        ------
        DataError
            The file cannot be read, or it changed since :meth:`probe` (another
            length or frame).
        """
        run = self._read()
        if self.n and (run.n != self.n or run.frame_s != self.frame_s or run.name != self.name):
            from .errors import DataError

            raise DataError(f"{self.path}: changed since it was first read ({self.n} samples of "
                            f"{self.frame_s * 1e3:.6g} ms then, {run.n} of {run.frame_s * 1e3:.6g} ms now)")
        return run
