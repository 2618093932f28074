"""Piloted simulation: pilot models, tasks, JSBSim and linear aircraft, the closed loop
with visual delay and compensation, and closed-loop experiments (docs/simulation.md).

The names below are re-exported from the modules ``pilot``, ``tasks``, ``aircraft``,
``lti_aircraft``, ``loop`` and ``experiment`` when first used; JSBSim is imported only when a
JSBSim aircraft is started.
"""

import importlib

#: Where each re-exported name lives (imported on first use, PEP 562: the command line
#: reads ``AIRCRAFT`` or ``TASKS`` without loading python-control through
#: ``lti_aircraft`` and ``pilot``).
_SOURCES = {
    "aircraft": ("AIRCRAFT", "JSBSimAircraft", "Turbulence", "aircraft_names"),
    "experiment": ("COMPENSATORS", "ExperimentResult", "LoopMetrics", "Prepared", "SimSetup", "loop_metrics",
                   "make_compensator", "open_loop_response", "prepare", "record_runs", "run_experiment",
                   "simulate"),
    "loop": ("SimResult", "VisualPath", "fly", "identify_axis"),
    "lti_aircraft": ("LTIAircraft", "eq_2_11"),
    "pilot": ("LinearPilot", "crossover_pilot", "report_pilot", "tune_crossover"),
    "tasks": ("TASKS", "SumOfSines", "Task", "make_task", "standard_forcing"),
}
_WHERE = {name: mod for mod, names in _SOURCES.items() for name in names}


def __getattr__(name):
    mod = _WHERE.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__():
    return sorted(set(globals()) | set(_WHERE))


__all__ = [
    "AIRCRAFT", "JSBSimAircraft", "Turbulence", "aircraft_names",
    "COMPENSATORS", "ExperimentResult", "LoopMetrics", "Prepared", "SimSetup", "loop_metrics",
    "make_compensator", "open_loop_response", "prepare", "record_runs", "run_experiment", "simulate",
    "SimResult", "VisualPath", "fly", "identify_axis",
    "LTIAircraft", "eq_2_11",
    "LinearPilot", "crossover_pilot", "report_pilot", "tune_crossover",
    "TASKS", "SumOfSines", "Task", "make_task", "standard_forcing",
]
