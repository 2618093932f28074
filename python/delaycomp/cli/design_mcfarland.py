"""`delaycomp design mcfarland`: not implemented yet."""

from ._common import UsageError


def register(dsub):
    """Add `design mcfarland`."""
    p = dsub.add_parser("mcfarland", help="(not implemented yet)")
    p.set_defaults(func=_run)


def _run(args):
    raise UsageError("'design mcfarland' is not implemented yet")
