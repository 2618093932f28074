"""The ``delaycomp`` command line.

Each subcommand lives in its own module of this package with a
``register(subparsers)`` function that adds its parser and sets
``func=handler`` on it; a handler takes the parsed ``args`` and returns the
exit code (0) or raises :class:`delaycomp.cli._common.UsageError` /
:class:`delaycomp.errors.DelaycompError` for user errors (exit 2, one line on
stderr, no traceback).
"""

import argparse
import importlib
import sys

from ._common import Parser, run_handler

__all__ = ["main", "build_parser"]

#: Subcommand modules, in ``--help`` order.
COMMANDS = ["design", "delay", "coefficients", "identify", "evaluate", "tune", "loop", "simulate", "experiment", "demo",
            "handling", "deadreckon", "bridge"]


class _Version(argparse.Action):
    # the version lives in the Rust extension, whose import loads numpy: read it
    # only when asked, so that building the parser stays cheap
    def __call__(self, parser, namespace, values, option_string=None):
        from .. import __version__

        parser.exit(message=f"delaycomp {__version__}\n")


def build_parser():
    """The top-level argument parser with every subcommand registered."""
    parser = Parser(
        prog="delaycomp",
        description="Transport-delay compensation for human-in-the-loop simulators "
        "(NASA/CR-2007-215095). Exit status: 0 success, 1 failure, 2 usage or input error.",
    )
    parser.add_argument("--version", action=_Version, nargs=0, help="print the version and exit")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in COMMANDS:
        mod = importlib.import_module(f"{__name__}.{name}")
        mod.register(sub)
    return parser


def _single_threaded_blas():
    # The commands parallelize over processes and their linear algebra is on small
    # matrices, where a BLAS worker thread only spins: it cost a quarter of the demo's
    # CPU time. Limit the libraries already loaded, and children through the environment.
    import os

    if any(v in os.environ for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")):
        return  # the user's choice stands
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    import sys

    # A BLAS library reads these variables when it loads; only one loaded before us (an
    # embedding program's numpy) needs threadpoolctl, whose import costs 50 ms of start-up.
    if "numpy" not in sys.modules and "scipy" not in sys.modules:
        return
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # an optional speed-up, not a requirement
        return
    threadpool_limits(1)


def main(argv=None):
    """Entry point of the ``delaycomp`` script; returns the exit status."""
    from ._common import quiet_on_closed_pipe

    def run():
        _single_threaded_blas()
        parser = build_parser()
        args = parser.parse_args(argv)
        return run_handler(parser, args)

    return quiet_on_closed_pipe(run)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
