"""McFarland's velocity predictor and its sinusoidal tuning (Sec. 3.2,
Eqs. (3.10)-(3.16) of NASA/CR-2007-215095)."""

import math
from dataclasses import dataclass

from ._validate import positive
from .errors import DesignError

__all__ = ["McFarlandDesign", "sinusoidal_tuning", "sinusoidal_filter", "solve_boundary_conditions"]


@dataclass(frozen=True)
class McFarlandDesign:
    """Coefficients of ``y_p(k) = y(k) + b0 v(k) + b1 v(k-1) + b2 v(k-2)``, Eq. (3.11).

    Attributes
    ----------
    b : tuple of float
        (b0, b1, b2) in seconds.
    delay_s, frame_s, w0_rad_s : float
        The design's prediction time, frame time and pass-band edge.
    """

    b: tuple
    delay_s: float
    frame_s: float
    w0_rad_s: float

    def tf_velocity(self):
        """The velocity FIR ``b0 + b1 z^-1 + b2 z^-2`` (``Y_p - Y`` over ``V``)
        as a discrete ``control.TransferFunction`` with ``dt = frame_s``."""
        import control  # python-control is slow to import; only this method needs it

        return control.tf(list(self.b), [1.0, 0.0, 0.0], self.frame_s)

    def to_filter(self, channels=1):
        """The runtime :class:`delaycomp.filters.McFarland` of this design."""
        from .filters import McFarland

        return McFarland(self.b, channels=channels, delay_s=self.delay_s, frame_s=self.frame_s, w0=self.w0_rad_s)

    def to_dict(self):
        """The JSON design (kind ``mcfarland``), loadable by the core."""
        return {
            "kind": "mcfarland",
            "b": list(self.b),
            "delay_s": self.delay_s,
            "frame_s": self.frame_s,
            "w0": self.w0_rad_s,
        }


def _check(delay_s, frame_s, w0_rad_s):
    td = positive("delay_s", delay_s)
    T = positive("frame_s", frame_s)
    w0 = positive("w0", w0_rad_s)
    if w0 * T >= math.pi:
        raise DesignError(f"w0 * frame_s must be < pi (pass band below Nyquist), got {w0 * T!r}")
    return td, T, w0


def sinusoidal_tuning(delay_s, frame_s, w0_rad_s=6 * math.pi):
    """McFarland's sinusoidal tuning, the closed forms Eqs. (3.14)-(3.16).

    The three coefficients satisfy three boundary conditions on the pass band
    ``[0, w0]``: unit DC prediction ``b0 + b1 + b2 = t_d`` (3.12), and at ``w0``
    the magnitude and phase of Eq. (3.13) equal those of ideal integration
    ``1/(j w0)``. With ``theta0 = w0 T`` and ``psi0 = w0 t_d``:

    - (3.14) ``b0 = {[psi0 + sin psi0 (1 - 2 cos theta0)] sin theta0
      + [theta0 sin theta0 / 2 - cos psi0 (1 - cos theta0)] (1 + 2 cos theta0)}
      / (2 w0 sin theta0 (1 - cos theta0))``
    - (3.15) ``b1 = [2 sin(theta0 + psi0) - 2 psi0 cos theta0 - theta0 (1 + cos theta0)]
      / (2 w0 (1 - cos theta0))``
    - (3.16) ``b2 = {[psi0 - sin psi0 + theta0/2] sin theta0 - cos psi0 (1 - cos theta0)}
      / (2 w0 sin theta0 (1 - cos theta0))``

    Verified against :func:`solve_boundary_conditions` (a direct solve of the
    three conditions). Note: the text before Eq. (3.13) writes trapezoidal
    integration as ``T/2 (1 - z^-1)/(1 + z^-1)``; it is ``T/2 (1 + z^-1)/(1 - z^-1)``,
    as in Eq. (3.13) itself.

    Parameters
    ----------
    delay_s : float
        Prediction time t_d in seconds (> 0).
    frame_s : float
        Frame time T in seconds (> 0).
    w0_rad_s : float, optional
        Pass-band edge in rad/s, ``w0 T < pi``. Default 6*pi (3 Hz), the value
        that reproduces the report's coefficients.

    Returns
    -------
    McFarlandDesign

    Examples
    --------
    >>> d = sinusoidal_tuning(0.200, 0.016)
    >>> [round(x, 4) for x in d.b]
    [2.9979, -5.5197, 2.7219]
    """
    td, T, w0 = _check(delay_s, frame_s, w0_rad_s)
    th, ps = w0 * T, w0 * td
    s, c = math.sin(th), math.cos(th)
    den = 2 * w0 * s * (1 - c)
    b0 = ((ps + math.sin(ps) * (1 - 2 * c)) * s + (0.5 * th * s - math.cos(ps) * (1 - c)) * (1 + 2 * c)) / den
    b1 = (2 * math.sin(th + ps) - 2 * ps * c - th * (1 + c)) / (2 * w0 * (1 - c))
    b2 = ((ps - math.sin(ps) + 0.5 * th) * s - math.cos(ps) * (1 - c)) / den
    return McFarlandDesign(b=(float(b0), float(b1), float(b2)), delay_s=td, frame_s=T, w0_rad_s=w0)


def sinusoidal_filter(delay_s, frame_s, w0_rad_s=6 * math.pi, channels=1):
    """The runtime McFarland predictor (:class:`delaycomp.filters.McFarland`)
    tuned by :func:`sinusoidal_tuning`, Eqs. (3.14)-(3.16).

    Parameters
    ----------
    delay_s : float
        Prediction time t_d, s.
    frame_s : float
        Frame time T, s.
    w0_rad_s : float, optional
        Pass-band edge (default 6 pi rad/s, 3 Hz).
    channels : int, optional

    Returns
    -------
    delaycomp.filters.McFarland
    """
    return sinusoidal_tuning(delay_s, frame_s, w0_rad_s).to_filter(channels=channels)


def solve_boundary_conditions(delay_s, frame_s, w0_rad_s=6 * math.pi):
    """Solve McFarland's three boundary conditions directly (a 3x3 linear solve).

    At ``z = e^{j theta0}``, Eq. (3.13) set equal to ``1/(j w0)`` gives
    ``B(e^{-j theta0}) = e^{j psi0}/(j w0) - (T/2)(1 + e^{-j theta0})/(1 - e^{-j theta0})``,
    whose real and imaginary parts, with Eq. (3.12), fix (b0, b1, b2). An
    independent check of the closed forms of :func:`sinusoidal_tuning`.

    Returns
    -------
    numpy.ndarray
        (b0, b1, b2) in seconds.
    """
    td, T, w0 = _check(delay_s, frame_s, w0_rad_s)
    th = w0 * T
    import numpy as np  # only this solve needs numpy; the tuning above starts fast

    zinv = np.exp(-1j * th * np.arange(3))  # z^0, z^-1, z^-2 at the band edge
    rhs = np.exp(1j * w0 * td) / (1j * w0) - (T / 2) * (1 + np.exp(-1j * th)) / (1 - np.exp(-1j * th))
    A = np.vstack([np.ones(3), zinv.real, zinv.imag])
    return np.linalg.solve(A, np.array([td, rhs.real, rhs.imag]))
