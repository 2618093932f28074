"""`delaycomp delay`: not implemented yet."""

from ._common import UsageError


def register(sub):
    """Add the `delay` subcommand."""
    p = sub.add_parser("delay", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'delay' is not implemented yet")
