"""The names of the piloted tasks (:func:`delaycomp.sim.tasks.make_task` builds them).

Kept apart from :mod:`delaycomp.sim.tasks` so that the command line lists them without
importing numpy or JSBSim at start-up."""

TASKS = ("roll-tracking", "pitch-tracking", "bank-to-bank", "offset-approach", "disturbance")

__all__ = ["TASKS"]
