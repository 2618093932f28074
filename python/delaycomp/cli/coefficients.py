"""`delaycomp coefficients`: not implemented yet."""

from ._common import UsageError


def register(sub):
    """Add the `coefficients` subcommand."""
    p = sub.add_parser("coefficients", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'coefficients' is not implemented yet")
