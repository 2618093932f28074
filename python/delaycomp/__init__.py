"""delaycomp: transport-delay compensation for human-in-the-loop simulators.

Implements the compensators, design methods, analyses and offline evaluation of
NASA/CR-2007-215095 (Guo, Cardullo and Kelly, 2007). Equation numbers in the
docstrings refer to that report.

The runtime filters live in a Rust core (``delaycomp._core``), shared with C/C++
hosts through ``core/include/delaycomp.h``; :mod:`delaycomp.filters` wraps them.
"""

from ._core import __version__
from .errors import DelaycompError, DesignError, DataError
from .filters import (
    Filter,
    DelayLine,
    FractionalDelay,
    PadeDelay,
    LeadLag,
    Extrapolator,
    McFarland,
    SpikeReduction,
    load_filter,
    AdaptivePredictor,
    StateSpaceCoefficients,
    StateSpaceFull,
)

__all__ = [
    "__version__",
    "DelaycompError",
    "DesignError",
    "DataError",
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
]
