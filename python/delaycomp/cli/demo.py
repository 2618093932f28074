"""`delaycomp demo`: not implemented yet."""

from ._common import UsageError


def register(sub):
    """Add the `demo` subcommand."""
    p = sub.add_parser("demo", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'demo' is not implemented yet")
