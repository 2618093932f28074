"""Gain-scheduled state-space predictor: Appendix D's time-variant form, tabulated over a flight condition.

Eq. (D.6) predicts ``x(t + t_d) = e^{A(t) t_d} x(t) + Psi(t) B(t) u(t)`` with the model
of the current instant. A simulator knows its flight condition (dynamic pressure,
airspeed, flap setting), not A(t); so :func:`scheduled_predictor` linearised models
at breakpoints of a scheduling variable ``s`` (e.g. ``aero/qbar-psf``) each get the
reference-model predictor of Sec. 4.5 (:func:`delaycomp.statespace.reference_model_predictor`:
Phi, Psi B and the state map reduced to the weights c0..c4 of ``[y, y', y'', u, I]``
and the integral weights ``(w_u, w_y)``), and the runtime kind
``state_space_scheduled`` (``core/src/scheduled.rs``) interpolates the rows linearly
in ``s`` every frame, clamped at the table's ends. With ``s`` fixed at a breakpoint it
is the fixed-coefficient predictor of that condition, exactly.

The interpolation is of the predictor's coefficients, not of A(t): between breakpoints
it approximates the predictor of the intermediate condition (exact at the breakpoints);
``scripts/scheduled_approach.py`` measures it in a JSBSim approach (docs/scheduled.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validate import positive
from .errors import DesignError
from .statespace import reference_model_predictor

__all__ = ["ScheduledPredictor", "scheduled_predictor", "MAX_POINTS"]

#: Largest table the runtime kind takes (``core/src/scheduled.rs``).
MAX_POINTS = 32


@dataclass(frozen=True)
class ScheduledPredictor:
    """Result of :func:`scheduled_predictor`.

    Attributes
    ----------
    schedule : ndarray (N,)
        Breakpoints of the scheduling variable, increasing.
    c : ndarray (N, 5)
        Runtime weights of ``[y, y', y'', u, I]`` at each breakpoint.
    integral_u_weight, integral_y_weight : ndarray (N,)
        ``I = integral(w_u u + w_y y)`` at each breakpoint.
    delay_s, frame_s : float
    schedule_variable : str or None
        Name and unit of ``s`` (informational, e.g. ``'aero/qbar-psf'``).
    designs : tuple of ReferenceModelPredictor
        The predictor of each breakpoint.
    """

    schedule: np.ndarray
    c: np.ndarray
    integral_u_weight: np.ndarray
    integral_y_weight: np.ndarray
    delay_s: float
    frame_s: float
    schedule_variable: str | None
    designs: tuple

    def coefficients(self, s):
        """Interpolated ``(c, w_u, w_y)`` at scheduling values ``s`` (numpy, as the runtime).

        Parameters
        ----------
        s : float or array_like
            Scheduling values; clamped to the table.

        Returns
        -------
        c : ndarray (..., 5)
        w_u, w_y : ndarray
        """
        s = np.asarray(s, dtype=float)
        c = np.stack([np.interp(s, self.schedule, self.c[:, q]) for q in range(5)], axis=-1)
        return c, np.interp(s, self.schedule, self.integral_u_weight), np.interp(s, self.schedule, self.integral_y_weight)

    def design(self):
        """The JSON-able runtime design of kind ``state_space_scheduled``."""
        d = {
            "kind": "state_space_scheduled",
            "schedule": [float(x) for x in self.schedule],
            "c": [[float(x) for x in row] for row in self.c],
            "frame_s": float(self.frame_s),
            "integral_u_weight": [float(x) for x in self.integral_u_weight],
            "integral_y_weight": [float(x) for x in self.integral_y_weight],
            "integral_init": 0.0,
            "delay_s": float(self.delay_s),
        }
        if self.schedule_variable:
            d["schedule_variable"] = self.schedule_variable
        return d

    def to_filter(self, channels=1, integral_leak_s=None):
        """The runtime filter (:class:`delaycomp.filters.ScheduledStateSpace`).

        Parameters
        ----------
        channels : int, optional
        integral_leak_s : float, optional
            Leak the integral with this time constant (forgets any history; it
            changes the predictor, so off by default).
        """
        from .filters import ScheduledStateSpace

        d = self.design()
        if integral_leak_s is not None:
            d["integral_leak_s"] = positive("integral_leak_s", integral_leak_s)
        return ScheduledStateSpace._from_design(d, channels)

    def fixed(self, s):
        """The fixed-coefficient design (kind ``state_space_coeff``) of the breakpoint nearest to ``s``.

        Parameters
        ----------
        s : float
            A scheduling value.
        """
        i = int(np.argmin(np.abs(self.schedule - float(s))))
        return self.designs[i].design("coeff")


def scheduled_predictor(models, schedule, delay_s, frame_s=0.016, schedule_variable=None, x4="exact", method="expm"):
    """Tabulate the reference-model predictor over a scheduling variable.

    Each model (the vehicle linearised at one flight condition, reduced to order
    1-4 in the form of Eq. (4.31)) gets :func:`delaycomp.statespace.reference_model_predictor`
    at ``delay_s``; its runtime weights c (Eqs. (4.41)-(4.43)) and integral weights
    become the row of its breakpoint. Rows are sorted by ``schedule``.

    Parameters
    ----------
    models : sequence
        One reference model per breakpoint, anything
        :func:`~delaycomp.statespace.reference_model_predictor` takes
        (``(num, den)``, a python-control LTI, a model name).
    schedule : sequence of float
        The scheduling variable at each model's condition (distinct, finite).
    delay_s : float
        Prediction time t_d, s.
    frame_s : float, optional
        Runtime frame time (the integral's step), s.
    schedule_variable : str, optional
        Name and unit of the scheduling variable, kept in the design.
    x4, method : str, optional
        As in :func:`~delaycomp.statespace.reference_model_predictor`.

    Returns
    -------
    ScheduledPredictor

    Examples
    --------
    >>> p = scheduled_predictor([([4.0], [1, 3, 2, 0]), ([9.0], [1, 4, 5, 0])], [50.0, 100.0], 0.1)
    >>> p.c.shape
    (2, 5)
    """
    models = list(models)
    s = np.asarray(schedule, dtype=float).reshape(-1)
    if len(models) != s.size:
        raise DesignError(f"schedule needs one value per model ({len(models)}), got {s.size}")
    if not 2 <= s.size <= MAX_POINTS:
        raise DesignError(f"schedule needs 2..{MAX_POINTS} breakpoints, got {s.size}")
    if not np.all(np.isfinite(s)):
        raise DesignError(f"schedule must be finite, got {s.tolist()}")
    order = np.argsort(s, kind="stable")
    s = s[order]
    if np.any(np.diff(s) <= 0):
        raise DesignError(f"schedule values must be distinct, got {sorted(s.tolist())}")
    designs = []
    for i in order:
        try:
            designs.append(reference_model_predictor(models[i], delay_s, frame_s, x4=x4, method=method))
        except DesignError as e:
            raise DesignError(f"models[{i}] (schedule {float(np.asarray(schedule, float).reshape(-1)[i]):g}): {e}") from None
    c = np.array([d.c for d in designs], dtype=float)
    return ScheduledPredictor(
        schedule=s,
        c=c,
        integral_u_weight=np.array([d.integral_u_weight for d in designs]),
        integral_y_weight=np.array([d.integral_y_weight for d in designs]),
        delay_s=float(delay_s),
        frame_s=float(frame_s),
        schedule_variable=schedule_variable,
        designs=tuple(designs),
    )
