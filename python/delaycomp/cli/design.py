"""`delaycomp design KIND ...`: design a compensator and print it (``--json``
prints a design that ``delaycomp.load_filter`` and C's ``dc_filter_new`` load)."""

import importlib

__all__ = ["register"]

#: Modules ``design_<name>`` each with ``register(design_subparsers)``.
DESIGNERS = ["mcfarland", "leadlag", "statespace"]


def register(sub):
    """Add the `design` subcommand and its designers."""
    p = sub.add_parser("design", help="design a compensator (McFarland, lead/lag, state-space, ...)")
    dsub = p.add_subparsers(dest="designer", metavar="KIND")
    dsub.required = True
    for name in DESIGNERS:
        importlib.import_module(f"{__package__}.design_{name}").register(dsub)
