"""`delaycomp design statespace`: not implemented yet."""

from ._common import UsageError


def register(dsub):
    """Add `design statespace`."""
    p = dsub.add_parser("statespace", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'design statespace' is not implemented yet")
