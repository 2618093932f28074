"""The names the command line lists in its help and defaults, importable without numpy.

``delaycomp --help`` builds every subcommand's parser; importing the registries that own
these names (:mod:`delaycomp.predictors`, :mod:`delaycomp.sim.aircraft`,
:mod:`delaycomp.handling`, :mod:`delaycomp.pose`) would load numpy and scipy first and
triple the start-up (``bench/startup.py``). The plain constants are defined here and
re-exported by their owners (one definition); the names of the two registries built
from data (predictors, aircraft) are copied here, and ``tests/test_catalog.py`` checks
them against the registries, so that adding an entry without naming it here fails.
Commands validate their arguments against the registries themselves, at run time.
"""

__all__ = [
    "PREDICTORS", "SIM_COMPENSATORS", "HANDLING_COMPENSATORS", "HANDLING_CATEGORIES", "AIRCRAFT",
    "DIS_MODELS", "DEAD_RECKONING_THRESHOLDS", "DEAD_RECKONING_RATES_HZ",
]

#: ``delaycomp.predictors.names()``, in table order.
PREDICTORS = ("none", "extrapolator", "mcfarland", "mcfarland-sr", "rls", "rls-forgetting", "kaczmarz",
              "sa", "sa-forgetting", "lms", "robbins-monro", "rls-cusum", "state-space", "oracle",
              "oracle-state")

#: The compensators a piloted run can fly (``delaycomp.sim.experiment.COMPENSATORS``).
SIM_COMPENSATORS = ("none", "extrapolator", "mcfarland", "mcfarland-sr", "sa", "sa-forgetting", "rls",
                    "rls-forgetting", "kaczmarz", "lms", "state-space")

#: The compensators of the handling-qualities table (``delaycomp.handling``).
HANDLING_COMPENSATORS = ("none", "mcfarland", "extrapolator", "leadlag", "state-space")

#: The keys of ``delaycomp.handling.BANDWIDTH_BOUNDARIES`` (MIL-STD-1797A categories).
HANDLING_CATEGORIES = ("A", "C")

#: The JSBSim aircraft of ``delaycomp.sim.aircraft.AIRCRAFT``, in its order.
AIRCRAFT = ("737", "737-cruise", "b747", "md11", "a320", "f16", "c172p", "c172x")

#: The DIS dead-reckoning models (IEEE 1278.1 DRM names) of ``delaycomp.pose.predictors``.
DIS_MODELS = ("static", "fpw", "rpw", "rvw", "fvw", "fpb", "rpb", "rvb", "fvb")

#: (metres, degrees) send thresholds of the default dead-reckoning sweep.
DEAD_RECKONING_THRESHOLDS = ((0.1, 1.0), (0.25, 2.0), (0.5, 3.0), (1.0, 3.0), (2.0, 6.0))

#: Fixed send rates of the default dead-reckoning sweep, Hz.
DEAD_RECKONING_RATES_HZ = (5.0, 10.0, 30.0)
