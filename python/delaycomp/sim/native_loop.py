"""The piloted loop's native per-frame path: a tracking run's observation, visual path,
pilots and logging in the core (``delaycomp._core.PilotedLoop``), which also calls
JSBSim's property nodes and ``fdm.run()`` itself, frame after frame.

:func:`delaycomp.sim.loop.fly` takes this path when it applies (:func:`unsupported`
says when not) and gives the same numbers to the bit as its Python loop: the core
transcribes the Python arithmetic operation for operation (``core/src/piloted_loop.rs``;
``tests/test_sim_native_loop.py`` compares the two frame by frame).
"""

from __future__ import annotations

from array import array

__all__ = ["unsupported", "run"]

_INPUTS = ("y", "dy", "ddy", "u")


def unsupported(aircraft, task, pilot, regulator, visual):
    """Why the native path cannot fly this run (a sentence), or None when it can.

    It flies tracking tasks (no offset approach, no scripted events) on a
    :class:`~delaycomp.sim.aircraft.JSBSimAircraft`, with :class:`~delaycomp.sim.pilot.LinearPilot`
    pilots (the regulator may be None) and a :class:`~delaycomp.sim.loop.VisualPath` whose
    compensator is None or a single-channel core filter on inputs among ``y, dy, ddy, u``.

    Parameters
    ----------
    aircraft, task, pilot, regulator, visual
        As for :func:`delaycomp.sim.loop.fly`.

    Returns
    -------
    str or None
    """
    from .aircraft import JSBSimAircraft
    from .loop import VisualPath
    from .pilot import LinearPilot

    if type(aircraft) is not JSBSimAircraft:
        return f"the aircraft is a {type(aircraft).__name__}, not a JSBSimAircraft"
    if getattr(aircraft, "_fdm", None) is None:
        return "the aircraft is not started"
    if getattr(task, "offset", None) is not None or aircraft.track_lateral:
        return "the offset approach integrates the cross-track position per frame"
    if getattr(task, "events", ()):
        return "the task has scripted events"
    if type(pilot) is not LinearPilot:
        return f"the pilot is a {type(pilot).__name__}, not a LinearPilot"
    if regulator is not None and type(regulator) is not LinearPilot:
        return f"the regulator is a {type(regulator).__name__}, not a LinearPilot"
    if type(visual) is not VisualPath:
        return f"the visual path is a {type(visual).__name__}, not a VisualPath"
    comp = visual.compensator
    if comp is not None:
        from .. import _core

        core = getattr(comp, "_core", None)
        if not isinstance(core, _core.Filter):
            return f"the compensator ({type(comp).__name__}) is not a core filter"
        if core.channels != 1 or core.n_outputs != 1:
            return "the compensator is not a single-channel filter with one output"
        names = tuple(core.inputs)
        if not names or any(n not in _INPUTS for n in names):
            return f"the compensator takes inputs {names}, not among y, dy, ddy, u"
    return None


def _pilot_args(p, frames):
    """The core's arguments for the :class:`LinearPilot` ``p`` (just reset), drawing the
    remnant of ``frames`` frames from its generator as its own step would: chunk after
    chunk (its ``_refill``), one per started chunk of frames."""
    from .pilot import _REMNANT_CHUNK

    noise = []
    if p.remnant_ratio:
        for _ in range(-(-frames // _REMNANT_CHUNK)):
            noise.extend(p._refill())
    return (list(p._b), list(p._a), float(p.error_scale), int(p._nd), float(p._frac),
            float(p.remnant_ratio), float(p._alpha), noise)


def run(aircraft, axis, commands, pilot, regulator, visual, y0_other):
    """Fly ``commands`` (the task axis's command per frame, rad, absolute) natively.

    ``aircraft``, ``pilot``, ``regulator`` and ``visual`` must be started and reset (as
    :func:`delaycomp.sim.loop.fly` leaves them before its loop) and pass
    :func:`unsupported`; ``y0_other`` is the regulated axis's trim angle.

    Returns
    -------
    (y_visual, u, u_applied, u_other) : ndarrays, one value per frame
        As :func:`delaycomp.sim.loop.fly` logs them. The aircraft's frame log (for its
        ``history()``) holds the run's property reads, as after the Python loop.

    Notes
    -----
    The pilots' and the visual path's Python step functions are not advanced (their
    state is that of the reset); the compensator filter is, as by the Python loop; the
    pilot's remnant generator has drawn the same chunks as the Python loop draws.
    """
    n = len(commands)
    comp = visual.compensator
    core = comp._core if comp is not None else None
    inputs = [_INPUTS.index(x) for x in core.inputs] if core is not None else None
    from .. import _core

    lp = _core.PilotedLoop(
        commands, _pilot_args(pilot, n), None if regulator is None else _pilot_args(regulator, n),
        axis == "roll", bool(visual.needs_dy), bool(visual.needs_ddy), float(aircraft._half_dt),
        int(visual.delay_frames), [float(f) for f in visual._frac], core, inputs, float(y0_other),
        float(aircraft.trim["aileron"]), float(aircraft.trim["elevator"]))
    lp.run(list(aircraft._get), aircraft._set_ail, aircraft._set_elev, aircraft.fdm.run, int(aircraft.substeps))
    raw, yv, u, ua, ur = lp.logs()
    log = array("d")
    log.frombytes(memoryview(raw).cast("B"))
    aircraft._log = log
    return yv, u, ua, ur
