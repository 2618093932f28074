"""Reading recorded runs from the command line: the options every data command
shares (``--format``, ``--map``, ``--axis``) and one reader loop that reports
the readers' warnings once each, with a count."""

import sys
import warnings
from collections import Counter

from ._common import UsageError

__all__ = ["add_run_arguments", "mapping_arg", "read_cli_runs", "FORMAT_HELP"]

FORMAT_HELP = "file format: cphs2017, delaycomp-csv, csv, mat, parquet, ulog, dataflash, jsbsim, fgnetfdm-record or auto"


def add_run_arguments(p, default_format="cphs2017", axes_help="axis for ulog/dataflash/jsbsim (default: roll)",
                      multi_axis=False):
    """Add ``FILE...``, ``--format``, ``--map`` and ``--axis`` to parser ``p``."""
    p.add_argument("files", nargs="+", metavar="FILE", help="recorded runs")
    p.add_argument("--format", default=default_format, help=f"{FORMAT_HELP} (default: {default_format})")
    if multi_axis:
        p.add_argument("--axis", default=None, metavar="A[,B...]",
                       help="axes to tune, comma-separated (roll, pitch, yaw; ulog/dataflash/jsbsim; default: roll, "
                            "or 'y' for formats with one signal)")
    else:
        p.add_argument("--axis", default="roll", choices=["roll", "pitch", "yaw"], help=axes_help)
    p.add_argument("--time-unit", default="auto", choices=["auto", "s", "ms", "us", "ns"],
                   help="unit of the time column of csv/mat/parquet tables (default: detected, and said)")
    p.add_argument("--map", action="append", default=[], metavar="SIGNAL=COLUMN",
                   help="column mapping for csv/parquet/jsbsim, e.g. --map t=time --map y=roll --map dy=p (repeatable)")


def mapping_arg(items, option="--map"):
    """``['y=roll', 't=time']`` -> ``{'y': 'roll', 't': 'time'}``, or UsageError in CLI words.

    Parameters
    ----------
    items : list of str
        The repeated ``SIGNAL=COLUMN`` arguments.
    option : str
        The option's name, for the message.

    Returns
    -------
    dict or None
    """
    from ..readers import MAPPING_SIGNALS

    out = {}
    for it in items:
        if "=" not in it:
            raise UsageError(f"{option} expects SIGNAL=COLUMN (e.g. {option} y=roll), got {it!r}")
        k, v = (s.strip() for s in it.split("=", 1))
        if k not in MAPPING_SIGNALS:
            raise UsageError(f"{option} {it}: unknown signal {k!r}; use one of {', '.join(MAPPING_SIGNALS)}")
        if not v:
            raise UsageError(f"{option} {it}: no column name after '='")
        if k in out and out[k] != v:
            raise UsageError(f"{option}: signal {k!r} given twice ({out[k]!r} and {v!r})")
        out[k] = v
    return out or None


def read_cli_runs(args, axis=None, command="evaluate", sources=False):
    """Read ``args.files`` with ``args.format``/``args.map`` (and ``axis``, default
    ``args.axis``); the readers' warnings go to stderr once each, with a count.
    With ``sources``, each file is read once and only its description is kept
    (:class:`delaycomp.runsource.RunFile`: name, frame, length), for a sweep
    whose workers read the files themselves."""
    from ..readers import read_run

    mapping = mapping_arg(args.map)
    axis = args.axis if axis is None else axis
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        kw = {} if axis is None else {"axis": axis}
        kw["time_unit"] = getattr(args, "time_unit", "auto")
        if sources:
            from ..runsource import RunFile

            runs = [RunFile.probe(f, format=args.format, mapping=mapping, axis=axis, time_unit=kw["time_unit"])
                    for f in args.files]
        else:
            runs = [read_run(f, format=args.format, mapping=mapping, **kw) for f in args.files]
    seen = Counter()
    first = {}
    for m in caught:
        # the same warning for many files is said once, with how many files
        text = str(m.message)
        key = text.split(": ", 1)[-1] if ": " in text else text
        seen[key] += 1
        first.setdefault(key, text)
    for key, count in seen.items():
        more = f" (and {count - 1} more file(s) alike)" if count > 1 else ""
        print(f"delaycomp {command}: warning: {first[key]}{more}", file=sys.stderr)
    return runs
