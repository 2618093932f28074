"""Piloted simulation: pilot models, tasks, JSBSim and linear aircraft, the closed loop
with visual delay and compensation, and closed-loop experiments (docs/simulation.md).

The names below are re-exported from the modules ``pilot``, ``tasks``, ``aircraft``,
``lti_aircraft``, ``loop`` and ``experiment``; JSBSim is imported only when a JSBSim
aircraft is started.
"""

from .aircraft import AIRCRAFT, JSBSimAircraft, Turbulence, aircraft_names
from .experiment import (
    COMPENSATORS,
    ExperimentResult,
    LoopMetrics,
    Prepared,
    SimSetup,
    loop_metrics,
    make_compensator,
    open_loop_response,
    prepare,
    record_runs,
    run_experiment,
    simulate,
)
from .loop import SimResult, VisualPath, fly, identify_axis
from .lti_aircraft import LTIAircraft, eq_2_11
from .pilot import LinearPilot, crossover_pilot, report_pilot, tune_crossover
from .tasks import TASKS, SumOfSines, Task, make_task, standard_forcing

__all__ = [
    "AIRCRAFT", "JSBSimAircraft", "Turbulence", "aircraft_names",
    "COMPENSATORS", "ExperimentResult", "LoopMetrics", "Prepared", "SimSetup", "loop_metrics",
    "make_compensator", "open_loop_response", "prepare", "record_runs", "run_experiment", "simulate",
    "SimResult", "VisualPath", "fly", "identify_axis",
    "LTIAircraft", "eq_2_11",
    "LinearPilot", "crossover_pilot", "report_pilot", "tune_crossover",
    "TASKS", "SumOfSines", "Task", "make_task", "standard_forcing",
]
