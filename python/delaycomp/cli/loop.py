"""`delaycomp loop`: not implemented yet."""

from ._common import UsageError


def register(sub):
    """Add the `loop` subcommand."""
    p = sub.add_parser("loop", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'loop' is not implemented yet")
