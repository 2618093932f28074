"""The ``--cluster`` option of the sweep commands (evaluate, tune, experiment):
where the runs go (:mod:`delaycomp.backends`, docs/distributed.md)."""

from ._common import UsageError

__all__ = ["CLUSTER_HELP", "add_cluster_argument", "cluster_arg"]

CLUSTER_HELP = ("run on Dask: 'local:N' starts a LocalCluster of N single-threaded worker processes, "
                "'tcp://HOST:PORT' uses a running scheduler (dask scheduler / dask worker, dask-jobqueue); "
                "results are the same bit for bit as without (default: a process pool of --jobs workers; "
                "needs pip install 'delaycomp[dask]')")


def add_cluster_argument(p):
    """Add ``--cluster local:N|tcp://HOST:PORT`` to parser ``p``.

    Parameters
    ----------
    p : argparse.ArgumentParser
    """
    p.add_argument("--cluster", default=None, metavar="local:N|tcp://HOST:PORT", help=CLUSTER_HELP)


def cluster_arg(args):
    """``args.cluster`` checked (UsageError in CLI words), or None.

    Parameters
    ----------
    args : argparse.Namespace

    Returns
    -------
    str or None
    """
    from ..backends import parse_cluster
    from ..errors import DesignError

    text = getattr(args, "cluster", None)
    if text is None:
        return None
    try:
        parse_cluster(text)
    except DesignError as e:
        raise UsageError(f"--cluster: {e}") from None
    return text
