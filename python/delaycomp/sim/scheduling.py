"""Linearised models of a JSBSim aircraft at several flight conditions, for a gain-scheduled predictor.

:func:`linearized_conditions` trims the aircraft at each condition (altitude, calibrated
airspeed, flaps), reads the scheduling variable there (default ``aero/qbar-psf``) and
linearises one axis (:meth:`delaycomp.sim.aircraft.JSBSimAircraft.linear_model`, reduced to
the Eq. (4.31) form); :func:`scheduled_design` passes them to
:func:`delaycomp.scheduled.scheduled_predictor`. See docs/scheduled.md.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import DesignError

__all__ = ["Condition", "linearized_conditions", "scheduled_design"]


@dataclass(frozen=True)
class Condition:
    """One trimmed and linearised flight condition.

    Attributes
    ----------
    speed_kts, flaps, altitude_ft : float
        The trim condition (calibrated airspeed, flap command 0..1).
    schedule_value : float
        The scheduling variable at the trim.
    num, den : tuple of float
        The reduced linear model of the axis (highest power first, den monic).
    """

    speed_kts: float
    flaps: float
    altitude_ft: float
    schedule_value: float
    num: tuple
    den: tuple


def linearized_conditions(aircraft, conditions, altitude_ft, axis="roll", order=4, variable="aero/qbar-psf",
                          frame_s=1 / 60):
    """Trim and linearise ``aircraft`` at each ``(speed_kts, flaps)`` of ``conditions``.

    Parameters
    ----------
    aircraft : str
        A JSBSim model name (:class:`delaycomp.sim.aircraft.JSBSimAircraft`).
    conditions : sequence of (float, float)
        Calibrated airspeed (kt) and flap command (0..1) of each condition.
    altitude_ft : float
        Trim altitude.
    axis : {'roll', 'pitch'}, optional
    order : int, optional
        Order of the reduced model (1..4, default 4).
    variable : str, optional
        JSBSim property read at each trim as the scheduling variable.
    frame_s : float, optional
        Frame time of the aircraft object (the trim does not depend on it).

    Returns
    -------
    list of Condition
    """
    from .aircraft import JSBSimAircraft

    conditions = list(conditions)
    if len(conditions) < 2:
        raise DesignError(f"conditions needs at least two (speed_kts, flaps) pairs, got {len(conditions)}")
    out = []
    for speed, flaps in conditions:
        ac = JSBSimAircraft(aircraft, frame_s=frame_s, altitude_ft=altitude_ft, speed_kts=speed, flaps=flaps).start()
        try:
            value = float(ac.fdm[variable])
        except Exception as e:  # JSBSim raises a KeyError-like error for unknown properties
            raise DesignError(f"variable: JSBSim has no property {variable!r}: {e}") from None
        num, den = ac.linear_model(axis, order=order)
        out.append(Condition(float(speed), float(flaps), float(altitude_ft), value, tuple(num), tuple(den)))
    return out


def scheduled_design(conditions, delay_s, frame_s=1 / 60, variable="aero/qbar-psf"):
    """The scheduled predictor over ``conditions`` (from :func:`linearized_conditions`).

    Parameters
    ----------
    conditions : sequence of Condition
    delay_s : float
        Prediction time, s.
    frame_s : float, optional
        Runtime frame time, s.
    variable : str, optional
        Name of the scheduling variable, kept in the design.

    Returns
    -------
    delaycomp.scheduled.ScheduledPredictor
    """
    from ..scheduled import scheduled_predictor

    return scheduled_predictor([(c.num, c.den) for c in conditions], [c.schedule_value for c in conditions],
                               delay_s, frame_s, variable)
