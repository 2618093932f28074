"""`delaycomp simulate`: not implemented yet."""

from ._common import UsageError


def register(sub):
    """Add the `simulate` subcommand."""
    p = sub.add_parser("simulate", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'simulate' is not implemented yet")
