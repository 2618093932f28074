"""Linear aircraft models (e.g. Eq. (2.11)) usable in the piloted loop in place of JSBSim."""

from __future__ import annotations

import math

import control
import numpy as np
from scipy.linalg import expm

from ..errors import DesignError

__all__ = ["LTIAircraft", "eq_2_11"]


class LTIAircraft:
    """A single-axis linear aircraft ``y/u = G(s)``, sampled exactly with a zero-order hold.

    Parameters
    ----------
    model : control.TransferFunction or control.StateSpace or (num, den)
        Continuous-time, strictly proper, from the stick to the axis angle.
    frame_s : float
        Frame T in seconds.
    axis : {'roll', 'pitch'}
        The axis this model drives; the other axis reads 0.
    output_scale : float
        Factor from the model's output unit to rad (``pi/180`` for a model in degrees).
    name : str
    speed_fps : float
        Airspeed for the lateral kinematics of the offset approach (roll axis only):
        ``psi' = g tan(phi) / V``, ``y_lat' = V sin(psi)``, integrated per frame.

    Notes
    -----
    State x(k) = x(kT); ``x(k+1) = e^{AT} x(k) + (int_0^T e^{As} ds) B u(k)`` (exact ZOH,
    one matrix exponential of the augmented matrix). y, y' and y'' at the frame are exact:
    ``y = C x``, ``y' = C A x + C B u``, ``y'' = C A^2 x + C A B u`` with u the command
    held from that frame on (right-hand derivatives; for a relative degree of 2 or more
    ``C B = 0`` and y' is continuous).
    """

    axes = ("roll", "pitch")

    def __init__(self, model, frame_s, axis="roll", output_scale=1.0, name="lti", speed_fps=400.0):
        if isinstance(model, tuple) and len(model) == 2:
            model = control.tf(*model)
        if isinstance(model, control.TransferFunction):
            if not model.isctime(strict=True):
                raise DesignError("model must be continuous-time")
            ss = control.tf2ss(model)
        elif isinstance(model, control.StateSpace):
            ss = model
        else:
            raise DesignError(f"model must be a control.TransferFunction, StateSpace or (num, den), got {type(model).__name__}")
        if ss.ninputs != 1 or ss.noutputs != 1:
            raise DesignError("model must be SISO")
        if np.any(np.asarray(ss.D) != 0):
            raise DesignError("model must be strictly proper (D = 0)")
        if axis not in ("roll", "pitch"):
            raise DesignError(f"axis must be 'roll' or 'pitch', got {axis!r}")
        if not (frame_s > 0 and math.isfinite(frame_s)):
            raise DesignError(f"frame_s must be > 0, got {frame_s!r}")
        self.model = model
        self.frame_s = float(frame_s)
        self.axis = axis
        self.output_scale = float(output_scale)
        self.name = name
        A, B, C = (np.asarray(m, dtype=float) for m in (ss.A, ss.B, ss.C))
        n = A.shape[0]
        M = np.zeros((n + 1, n + 1))
        M[:n, :n] = A
        M[:n, n:] = B
        E = expm(M * self.frame_s)
        self._Ad, self._Bd = E[:n, :n], E[:n, n]
        self._A, self._B, self._C = A, B[:, 0], C[0]
        self._CA = C[0] @ A
        self._CA2 = self._CA @ A
        # Lists of floats keep the per-frame update in plain Python (no numpy call overhead).
        self._ad = self._Ad.tolist()
        self._bd = self._Bd.tolist()
        self._c = self._C.tolist()
        self._ca = self._CA.tolist()
        self._cb = float(self._C @ self._B)
        self._n = n
        self.speed_fps = float(speed_fps)
        self.trim = {}

    def start(self):
        """Reset to rest (x = 0); returns ``self``."""
        self._x = [0.0] * self._n
        self._xlog = []
        self._ulog = []
        self._lat = [0.0, 0.0, 0.0]  # psi, cross position, cross rate
        self._phi = 0.0
        return self

    def describe(self):
        """JSON-able description for run metadata."""
        tf = control.ss2tf(control.ss(self._A, self._B[:, None], self._C[None, :], 0))
        return {
            "aircraft": self.name,
            "axis": self.axis,
            "frame_s": self.frame_s,
            "num": np.asarray(tf.num[0][0], dtype=float).tolist(),
            "den": np.asarray(tf.den[0][0], dtype=float).tolist(),
            "output_scale": self.output_scale,
        }

    def observe(self):
        """``(phi, phi', theta, theta')`` now (rad, rad/s); the other axis is 0."""
        x = self._x
        self._xlog.append(list(x))
        s = self.output_scale
        y = s * sum(c * xi for c, xi in zip(self._c, x))
        self._phi = y
        # C B u is added in history(); with relative degree >= 2 it is 0.
        dy = s * sum(c * xi for c, xi in zip(self._ca, x))
        if self._cb and self._ulog:
            dy += s * self._cb * self._ulog[-1]
        return (y, dy, 0.0, 0.0) if self.axis == "roll" else (0.0, 0.0, y, dy)

    def ddy_now(self, axis):
        """y'' at the last observed frame, with the control held from the previous frame."""
        if axis != self.axis:
            return 0.0
        x = np.asarray(self._xlog[-1])
        u = self._ulog[-1] if self._ulog else 0.0
        return self.output_scale * float(x @ self._CA2 + (self._CA @ self._B) * u)

    def lateral(self):
        """``(cross_ft, cross_rate_fps)`` from the coordinated-turn kinematics (roll axis)."""
        return self._lat[1], self._lat[2]

    def act(self, u_roll, u_pitch):
        """Hold the command on this model's axis for one frame and advance; returns the
        applied ``(roll, pitch)`` commands (no saturation in a linear model)."""
        u = u_roll if self.axis == "roll" else u_pitch
        self._ulog.append(u)
        if self.axis == "roll":
            lat = self._lat
            lat[0] += 32.174 * math.tan(self._phi) / self.speed_fps * self.frame_s
            lat[2] = self.speed_fps * math.sin(lat[0])
            lat[1] += lat[2] * self.frame_s
        x = self._x
        self._x = [sum(a * xj for a, xj in zip(row, x)) + b * u for row, b in zip(self._ad, self._bd)]
        return u_roll, u_pitch

    def history(self):
        """Dict axis -> (y, dy, ddy) arrays over the logged frames (rad, rad/s, rad/s^2)."""
        X = np.array(self._xlog, dtype=float).reshape(-1, self._n)
        u = np.zeros(X.shape[0])
        m = min(len(self._ulog), X.shape[0])
        u[:m] = self._ulog[:m]
        s = self.output_scale
        y = s * (X @ self._C)
        dy = s * (X @ self._CA + self._cb * u)
        ddy = s * (X @ self._CA2 + float(self._CA @ self._B) * u)
        z = np.zeros_like(y)
        out = {"roll": (z, z, z), "pitch": (z, z, z)}
        out[self.axis] = (y, dy, ddy)
        return out


def eq_2_11(frame_s, natural_frequency_rad_s=1.8788):
    """The report's roll model, Eq. (2.11), as an :class:`LTIAircraft` (output in rad).

    ``phi/delta = 5.57 (s^2/3.46 + 0.48 s/1.86 + 1) / (s (0.16 s + 1)(s^2 + 0.8929 s + w^2))``
    with w = 1.8788 rad/s (System I of Table 2.1; 1.95 rad/s for System II), roll angle in
    degrees per unit stick (converted to rad here). 3.46 = 1.86^2 (see
    ``../shared/report/NOTES.md``).
    """
    w = float(natural_frequency_rad_s)
    num = 5.57 * np.array([1 / 3.46, 0.48 / 1.86, 1.0])
    den = np.polymul([1.0, 0.0], np.polymul([0.16, 1.0], [1.0, 0.8929, w * w]))
    return LTIAircraft(control.tf(num, den), frame_s, axis="roll", output_scale=math.pi / 180.0,
                       name=f"eq-2.11(w={w:g})")
