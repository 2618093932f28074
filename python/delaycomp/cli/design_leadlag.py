"""`delaycomp design leadlag`: not implemented yet."""

from ._common import UsageError


def register(dsub):
    """Add `design leadlag`."""
    p = dsub.add_parser("leadlag", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'design leadlag' is not implemented yet")
