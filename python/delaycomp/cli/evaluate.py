"""`delaycomp evaluate`: not implemented yet."""

from ._common import UsageError


def register(sub):
    """Add the `evaluate` subcommand."""
    p = sub.add_parser("evaluate", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'evaluate' is not implemented yet")
