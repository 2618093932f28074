"""The CLI's name lists (delaycomp.catalog) against the registries they name."""

import subprocess
import sys

from delaycomp import catalog, handling
from delaycomp import predictors as P
from delaycomp.pose import deadreckoning, predictors as pose_predictors
from delaycomp.sim import aircraft, experiment


def test_predictor_names_are_the_registry():
    assert catalog.PREDICTORS == tuple(P.names())


def test_aircraft_names_are_the_registry():
    assert catalog.AIRCRAFT == tuple(aircraft.AIRCRAFT)


def test_handling_categories_are_the_boundaries():
    assert catalog.HANDLING_CATEGORIES == tuple(sorted(handling.BANDWIDTH_BOUNDARIES))


def test_owners_reexport_the_catalog():
    assert experiment.COMPENSATORS is catalog.SIM_COMPENSATORS
    assert handling.HANDLING_COMPENSATORS is catalog.HANDLING_COMPENSATORS
    assert pose_predictors.DIS_MODELS is catalog.DIS_MODELS
    assert deadreckoning.DEFAULT_THRESHOLDS is catalog.DEAD_RECKONING_THRESHOLDS
    assert deadreckoning.DEFAULT_RATES_HZ is catalog.DEAD_RECKONING_RATES_HZ
    assert set(catalog.SIM_COMPENSATORS) <= set(catalog.PREDICTORS)


def test_help_lists_every_name_without_numpy():
    code = ("import sys\nfrom delaycomp.cli import build_parser\nbuild_parser()\n"
            "print(sorted(m for m in ('numpy', 'scipy') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"



def test_evaluate_defaults_to_every_registered_predictor():
    import argparse

    from delaycomp.cli import build_parser

    subs = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert subs.choices["evaluate"].get_default("predictors") == ",".join(P.names())
