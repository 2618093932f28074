"""delaycomp: transport-delay compensation for human-in-the-loop simulators.

Implements the compensators, design methods, analyses and offline evaluation of
NASA/CR-2007-215095 (Guo, Cardullo and Kelly, 2007). Equation numbers in the
docstrings refer to that report.

The runtime filters live in a Rust core (``delaycomp._core``), shared with C/C++
hosts through ``core/include/delaycomp.h``; :mod:`delaycomp.filters` wraps them.
"""

from .errors import DelaycompError, DesignError, DataError

# The runtime wrappers (and the version, which lives in the Rust extension) are loaded
# on first use (PEP 562): the extension imports numpy, and the command line's start
# (`delaycomp --help`) must not pay for it.
_FROM_FILTERS = (
    "Filter",
    "DelayLine",
    "FractionalDelay",
    "PadeDelay",
    "LeadLag",
    "Extrapolator",
    "McFarland",
    "SpikeReduction",
    "load_filter",
    "AdaptivePredictor",
    "StateSpaceCoefficients",
    "StateSpaceFull",
)


def __getattr__(name):
    if name == "__version__":
        from ._core import __version__

        return __version__
    if name in _FROM_FILTERS:
        from . import filters

        return getattr(filters, name)
    raise AttributeError(f"module 'delaycomp' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))


__all__ = ["__version__", "DelaycompError", "DesignError", "DataError", *_FROM_FILTERS]
