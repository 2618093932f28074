"""Evaluation records streamed to disk as a Parquet dataset: one file per
finished task (run), so that a sweep of 10^4 runs need not hold its records in
the client's memory, and a sweep that stops half-way leaves every finished run
on disk.

The dataset is a directory of ``part-<task index>.parquet`` files, each with the
columns :data:`delaycomp.evaluate.RECORD_KEYS` in a fixed schema (floats as
float64, exactly as computed; ``freq`` spectra are not stored). It reads with
pandas or pyarrow (``pandas.read_parquet(DIR)``), with Dask
(``dask.dataframe.read_parquet(DIR)``), or with :func:`read_records` in the
sweep's order. :func:`summary` computes the tables of
:meth:`delaycomp.evaluate.Evaluation.summary` from it in bounded memory.
"""

import math
import os
from pathlib import Path

__all__ = ["PARQUET_HINT", "prepare_directory", "write_part", "part_files", "read_records", "summary", "scan"]

PARQUET_HINT = "install pyarrow: pip install 'delaycomp[dask]' (or pyarrow>=12)"

_STR = ("file", "run", "predictor", "family", "error")
_INT = ("delay_frames", "warmup_frames", "n_samples", "spike_count", "spike_events")
_BOOL = ("causal",)

#: The metrics of the summary, as in :meth:`delaycomp.evaluate.Evaluation.summary`.
SUMMARY_METRICS = ("effective_prediction_ms", "gain_error_index", "gain_error_normalized",
                   "effective_prediction_align_ms", "gain_error_fit", "gain_error_aligned",
                   "spike_count", "max_spike_ratio")


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        from .errors import DesignError

        raise DesignError(f"records_parquet: writing Parquet needs pyarrow; {PARQUET_HINT}") from None
    return pa, pq


def _schema():
    from .evaluate import RECORD_KEYS

    pa, _ = _pa()
    fields = []
    for k in RECORD_KEYS:
        t = pa.string() if k in _STR else pa.int64() if k in _INT else pa.bool_() if k in _BOOL else pa.float64()
        fields.append(pa.field(k, t))
    return pa.schema(fields)


def prepare_directory(directory):
    """Create ``directory`` for a new dataset (parents too).

    Parameters
    ----------
    directory : path

    Returns
    -------
    Path

    Raises
    ------
    DesignError
        It is a file, or it already holds part files (of another sweep).
    """
    from .errors import DesignError

    _pa()
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise DesignError(f"records_parquet {d}: exists and is not a directory")
    d.mkdir(parents=True, exist_ok=True)
    if part_files(d):
        raise DesignError(f"records_parquet {d}: already holds part-*.parquet files of another sweep; give an empty "
                          f"or new directory")
    return d


def write_part(directory, index, records):
    """Write one task's ``records`` (list of dict, keys ``RECORD_KEYS``) as
    ``directory/part-<index>.parquet`` (written to a temporary name and renamed,
    so a reader never sees half a file).

    Parameters
    ----------
    directory : path
    index : int
        The task's index in the sweep (the file order is the sweep's order).
    records : list of dict

    Returns
    -------
    Path
    """
    pa, pq = _pa()
    schema = _schema()
    cols = {}
    for f in schema:
        v = [r.get(f.name) for r in records]
        if f.name in _STR:
            v = [None if x is None else str(x) for x in v]
        elif f.name in _INT:
            v = [None if x is None else int(x) for x in v]
        elif f.name in _BOOL:
            v = [None if x is None else bool(x) for x in v]
        else:
            v = [None if x is None else float(x) for x in v]
        cols[f.name] = pa.array(v, type=f.type)
    table = pa.table(cols, schema=schema)
    path = Path(directory) / f"part-{int(index):06d}.parquet"
    tmp = path.with_suffix(".parquet.tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, path)
    return path


def part_files(directory):
    """The dataset's part files in the sweep's order.

    Parameters
    ----------
    directory : path

    Returns
    -------
    list of Path
    """
    return sorted(Path(directory).glob("part-*.parquet"))


def read_records(directory, columns=None):
    """The whole dataset as one table, in the sweep's order (this holds every
    record in memory: for big sweeps use :func:`summary` or read columns).

    Parameters
    ----------
    directory : path
    columns : sequence of str, optional

    Returns
    -------
    pandas.DataFrame
    """
    import pandas as pd

    from .errors import DataError

    _pa()
    files = part_files(directory)
    if not files:
        raise DataError(f"{directory}: no part-*.parquet files")
    return pd.concat([pd.read_parquet(f, columns=columns) for f in files], ignore_index=True)


def _moments(df, keys, metric):
    g = df.groupby(keys, sort=False)[metric]
    n = g.count().astype(float)
    return {"n": n, "mean": g.mean().fillna(0.0), "M2": (g.var(ddof=0) * n).fillna(0.0)}


def _combine(a, b):
    """Chan et al.'s pairwise update of count, mean and sum of squared deviations."""
    if a is None:
        return b
    idx = a["n"].index.union(b["n"].index)
    na, ma, sa = (a[k].reindex(idx, fill_value=0.0) for k in ("n", "mean", "M2"))
    nb, mb, sb = (b[k].reindex(idx, fill_value=0.0) for k in ("n", "mean", "M2"))
    n = na + nb
    d = mb - ma
    w = (nb / n).fillna(0.0)
    return {"n": n, "mean": ma + d * w, "M2": sa + sb + d * d * (na * w)}


def scan(directory, metrics=SUMMARY_METRICS, predictors=None, batch_files=256):
    """One pass over the dataset in batches of ``batch_files`` parts: the
    summary table, the unavailable predictors and the poor smooth fits.

    Parameters
    ----------
    directory : path
    metrics : sequence of str
    predictors : sequence of str, optional
        Row order of the summary (default: as met).
    batch_files : int
        Part files read at a time (bounds the memory).

    Returns
    -------
    (pandas.DataFrame, dict, dict)
        The summary (as :meth:`Evaluation.summary`), ``{predictor: reason}``,
        ``{run: R^2}`` of runs with ``fit_r2 < 0.95``.
    """
    import numpy as np
    import pandas as pd

    from .errors import DataError

    files = part_files(directory)
    if not files:
        raise DataError(f"{directory}: no part-*.parquet files")
    keys = ["delay_frames", "predictor"]
    cols = list(dict.fromkeys(keys + list(metrics) + ["delay_ms", "error", "run", "fit_r2"]))
    acc = {m: None for m in (*metrics, "delay_ms")}
    size = None
    unavailable, poor, seen = {}, {}, []
    for k in range(0, len(files), batch_files):
        df = pd.concat([pd.read_parquet(f, columns=cols) for f in files[k:k + batch_files]], ignore_index=True)
        for p, e in zip(df["predictor"], df["error"]):
            if e:
                unavailable.setdefault(p, e)
        low = df[df["fit_r2"] < 0.95]
        for r, v in zip(low["run"], low["fit_r2"]):
            poor[r] = float(v)
        seen.extend(p for p in dict.fromkeys(df["predictor"]) if p not in seen)
        df = df[df["error"] == ""]
        if df.empty:
            continue
        for m in acc:
            acc[m] = _combine(acc[m], _moments(df, keys, m))
        s = df.groupby(keys, sort=False).size().astype(float)
        size = s if size is None else size.add(s, fill_value=0.0)
    if size is None:
        return pd.DataFrame(), unavailable, poor
    idx = size.index
    out = pd.DataFrame(index=idx)
    for m in metrics:
        n = acc[m]["n"].reindex(idx)
        out[f"{m}_mean"] = acc[m]["mean"].reindex(idx).where(n > 0)
        # the sample standard deviation (ddof 1), as pandas' std in Evaluation.summary
        out[f"{m}_std"] = np.sqrt(acc[m]["M2"].reindex(idx) / (n - 1)).where(n > 1)
    out["runs"] = size.astype(int)
    out["delay_ms"] = acc["delay_ms"]["mean"].reindex(idx)
    out = out.reset_index()
    order = {p: i for i, p in enumerate(predictors or seen)}
    out["_o"] = out["predictor"].map(lambda p: order.get(p, math.inf))
    out = out.sort_values(["delay_frames", "_o"]).drop(columns="_o").reset_index(drop=True)
    return out, unavailable, poor


def summary(directory, metrics=SUMMARY_METRICS, predictors=None):
    """Mean and standard deviation across runs per (delay, predictor), from the
    dataset in bounded memory: the table of
    :meth:`delaycomp.evaluate.Evaluation.summary` (equal to it to rounding:
    the moments are combined part by part, Chan, Golub and LeVeque 1979).

    Parameters
    ----------
    directory : path
    metrics : sequence of str
    predictors : sequence of str, optional
        Row order (default: as met).

    Returns
    -------
    pandas.DataFrame
    """
    return scan(directory, metrics, predictors)[0]
