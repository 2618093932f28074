"""`delaycomp experiment`: not implemented yet."""

from ._common import UsageError


def register(sub):
    """Add the `experiment` subcommand."""
    p = sub.add_parser("experiment", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'experiment' is not implemented yet")
