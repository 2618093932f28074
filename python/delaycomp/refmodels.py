"""Reference models for the state-space predictor (Sec. 4.5, Table 4.7): a named library.

Each entry is a SISO transfer function ``num(s)/den(s)`` (coefficients highest power
first, denominator normalised to be monic, the form of Eq. (4.31)) with a description,
how it was obtained, and its bandwidth (Table 4.7 layout). Built-in entries:

``model-ii``
    Model II of the report, Eq. (2.11): roll angle per stick deflection of a fixed-wing jet
    at 30,000 ft and 430 kt. Type 1 (pure integrator).
``cphs2017-plant``
    The plant of the CPHS2017 tracking experiment in ``../shared/data``: q'' = u - q',
    i.e. 1/(s(s+1)). Type 1.
``737-roll``, ``737-pitch``
    Aileron -> phi and elevator -> theta of JSBSim's 737 trimmed at its ``cruise_init``,
    reduced to 4th order with numerator of degree 2 (the form of Eq. (4.31)): roll by
    square-root balanced truncation, pitch by modal truncation of the height mode with the
    numerator refitted over 0.1-10 rad/s (balanced truncation fails there; see
    ``docs/refmodels.md``).
``737-roll-full``, ``737-pitch-full``
    The minimal parts of the same channels of the 12-state ``jsbsim.FGLinearization`` model
    (orders 7 and 5), the navigation modes split off.

The JSBSim entries come from the package data file ``data/refmodels.json``, written by
``scripts/linearize_jsbsim.py``; they are present only if that file exists.

Bandwidth: see :func:`bandwidth`.
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import control
import numpy as np
from scipy.optimize import brentq

from .errors import DataError, DesignError

__all__ = [
    "RefModel",
    "names",
    "get",
    "load",
    "bandwidth",
    "bandwidth_kind",
    "jsbsim_linear_model",
    "balanced_truncation",
    "hankel_singular_values",
    "split_slow_modes",
    "DATA_FILE",
]

#: Name of the package data file written by ``scripts/linearize_jsbsim.py``.
DATA_FILE = "refmodels.json"


def _normalise(num, den, where="model"):
    """Return (num, den) as tuples of floats, leading zeros stripped, den monic."""
    num = np.atleast_1d(np.asarray(num, dtype=float))
    den = np.atleast_1d(np.asarray(den, dtype=float))
    if num.ndim != 1 or den.ndim != 1:
        raise DesignError(f"{where}: num and den must be 1-D coefficient lists")
    if not (np.all(np.isfinite(num)) and np.all(np.isfinite(den))):
        raise DesignError(f"{where}: num and den must be finite, got {num.tolist()}, {den.tolist()}")
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    if den.size == 0:
        raise DesignError(f"{where}: den must have a nonzero coefficient")
    if num.size == 0:
        raise DesignError(f"{where}: num must have a nonzero coefficient")
    if num.size > den.size:
        raise DesignError(
            f"{where}: the model must be proper (deg num <= deg den), got deg num = "
            f"{num.size - 1} > deg den = {den.size - 1}"
        )
    lead = den[0]
    return tuple(float(x) for x in num / lead), tuple(float(x) for x in den / lead)


def _as_tf(sys):
    if isinstance(sys, RefModel):
        return sys.tf()
    if isinstance(sys, control.StateSpace):
        sys = control.ss2tf(sys)
    if not isinstance(sys, control.TransferFunction):
        raise DesignError(
            f"sys must be a RefModel, control.TransferFunction or control.StateSpace, "
            f"got {type(sys).__name__}"
        )
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise DesignError(f"sys must be SISO, got {sys.noutputs}x{sys.ninputs}")
    if not sys.isctime():
        raise DesignError("sys must be a continuous-time model")
    return sys


def _num_den(tf):
    return np.atleast_1d(np.squeeze(tf.num[0][0])), np.atleast_1d(np.squeeze(tf.den[0][0]))


def _has_integrator(num, den, tol=1e-12):
    """True if the DC gain is infinite: the constant term of den vanishes (relative to den)."""
    scale = np.max(np.abs(den))
    return abs(den[-1]) <= tol * scale and abs(num[-1]) > tol * np.max(np.abs(num))


def _first_drop(num, den, gain_ref, dbdrop, w_max=1e6):
    """First frequency where |num/den (jw)| falls below gain_ref * 10**(dbdrop/20)."""
    target = gain_ref * 10.0 ** (dbdrop / 20.0)

    def f(w):
        s = 1j * w
        return np.abs(np.polyval(num, s) / np.polyval(den, s)) - target

    # A log grid dense enough (about 570 points a decade) to catch a crossing between
    # resonances, then refined by Brent's method.
    grid = np.logspace(-6, math.log10(w_max), 6000)
    below = np.nonzero(f(grid) < 0)[0]
    if below.size == 0:
        return math.inf
    i = below[0]
    if i == 0:
        return float(grid[0])
    return float(brentq(lambda w: float(f(w)), grid[i - 1], grid[i], xtol=1e-14, rtol=1e-12))


def _prepared(sys):
    """num, den of a SISO model, leading zeros trimmed and common factors s cancelled."""
    num, den = _num_den(_as_tf(sys))
    num = np.trim_zeros(num, "f")
    den = np.trim_zeros(den, "f")
    # a non-minimal realisation may carry common factors s
    while num.size > 1 and den.size > 1 and num[-1] == 0 and den[-1] == 0:
        num, den = num[:-1], den[:-1]
    if num.size == 0:
        raise DesignError("bandwidth of a zero model is not defined")
    return num, den


def bandwidth_kind(sys) -> str:
    """Which bandwidth :func:`bandwidth` with ``kind="auto"`` gives: "open-loop" for a model
    with finite DC gain, "closed-loop" for one with an integrator (type >= 1)."""
    num, den = _prepared(sys)
    return "closed-loop" if _has_integrator(num, den) else "open-loop"


def bandwidth(sys, kind: str = "auto", dbdrop: float = -3.0) -> float:
    """Bandwidth of a reference model, rad/s.

    Parameters
    ----------
    sys : RefModel, control.TransferFunction or control.StateSpace
        Continuous-time SISO model.
    kind : {"auto", "open-loop", "closed-loop"}
        ``"open-loop"``: the first frequency at which the model's own gain is ``dbdrop`` dB
        below its DC gain. This is the definition behind Table 4.7 (MATLAB's ``bandwidth``):
        the report gives "NA" for Model II because its DC gain is infinite (pure
        integrator). Here that case raises DesignError.
        ``"closed-loop"``: the same of the unity-feedback closed loop ``G/(1+G)``, which
        exists for a type-1 model (for 1/(s(s+1)) it is 1.2712 rad/s), with G's sign
        chosen so that its high-frequency gain is positive (negative feedback for a
        negative-gain model such as elevator to pitch); raises DesignError if that closed
        loop is unstable.
        ``"auto"`` (default): open-loop if the DC gain is finite, else closed-loop; the
        choice for a model is reported by :func:`bandwidth_kind`.
    dbdrop : float
        Drop in dB (negative), default -3.

    Returns
    -------
    float
        Bandwidth in rad/s; ``inf`` if the gain never drops by ``dbdrop``.

    Examples
    --------
    >>> import control
    >>> round(bandwidth(control.tf([1], [1, 1, 0])), 4)
    1.2712
    >>> round(bandwidth(control.tf([1], [1, 1])), 4)  # -3 dB, not exactly half power
    0.9976
    """
    if kind not in ("auto", "open-loop", "closed-loop"):
        raise DesignError(f"kind must be 'auto', 'open-loop' or 'closed-loop', got {kind!r}")
    dbdrop = float(dbdrop)
    if not (math.isfinite(dbdrop) and dbdrop < 0):
        raise DesignError(f"dbdrop must be a negative number of dB, got {dbdrop!r}")
    num, den = _prepared(sys)
    integ = _has_integrator(num, den)
    if kind == "auto":
        kind = "closed-loop" if integ else "open-loop"
    if kind == "open-loop":
        if integ:
            raise DesignError(
                "open-loop bandwidth is not defined for a model with an integrator "
                "(infinite DC gain; Table 4.7 gives 'NA' for Model II): use kind='closed-loop'"
            )
        if num[-1] == 0:
            raise DesignError("open-loop bandwidth is not defined for a zero DC gain (a zero at s = 0)")
        return _first_drop(num, den, abs(num[-1] / den[-1]), dbdrop)
    # closed loop G/(1+G) = num/(den+num), with the sign of G's high-frequency gain made
    # positive (the sign a pilot closes the loop with; 737-pitch has a negative gain).
    num = num * np.sign(num[np.nonzero(num)[0][0]]) * np.sign(den[0])
    dcl = np.polyadd(den, num)
    poles = np.roots(dcl)
    if poles.size and np.max(poles.real) >= 0:
        raise DesignError(
            f"closed-loop bandwidth needs a stable unity-feedback loop; poles {poles}"
        )
    if abs(dcl[-1]) == 0:
        raise DesignError("closed loop has a pole at s = 0")
    return _first_drop(num, dcl, abs(num[-1] / dcl[-1]), dbdrop)


@dataclass(frozen=True)
class RefModel:
    """A reference model ``num(s)/den(s)`` of the library (Table 4.7 layout).

    Attributes
    ----------
    name : str
    num, den : tuple of float
        Coefficients, highest power first; den is normalised to be monic.
    description : str
        What the model is (input, output, flight condition).
    source : str
        How it was obtained (equation of the report, linearisation, reduction).
    bandwidth_rad_s : float
        Computed by :func:`bandwidth` (``kind="auto"``) unless given.
    bandwidth_kind : str
        "open-loop" or "closed-loop": the definition used for ``bandwidth_rad_s``.
    """

    name: str
    num: tuple
    den: tuple
    description: str = ""
    source: str = ""
    bandwidth_rad_s: float | None = None
    bandwidth_kind: str = field(default="")

    def __post_init__(self):
        num, den = _normalise(self.num, self.den, where=f"reference model {self.name!r}")
        object.__setattr__(self, "num", num)
        object.__setattr__(self, "den", den)
        if self.bandwidth_kind and self.bandwidth_rad_s is not None:
            return
        g = self.tf()
        if not self.bandwidth_kind:
            object.__setattr__(self, "bandwidth_kind", bandwidth_kind(g))
        if self.bandwidth_rad_s is None:
            try:
                bw = bandwidth(g, kind=self.bandwidth_kind)
            except DesignError:
                bw = math.nan
            object.__setattr__(self, "bandwidth_rad_s", float(bw))

    @property
    def order(self) -> int:
        """Order of the model: the degree of its denominator."""
        return len(self.den) - 1

    def tf(self) -> control.TransferFunction:
        """The model as a continuous-time ``control.TransferFunction``."""
        return control.tf(list(self.num), list(self.den))

    def to_dict(self) -> dict:
        """JSON-ready dict (the format :func:`load` reads)."""
        return {
            "name": self.name,
            "num": list(self.num),
            "den": list(self.den),
            "description": self.description,
            "source": self.source,
            "bandwidth_rad_s": self.bandwidth_rad_s,
            "bandwidth_kind": self.bandwidth_kind,
        }


def _builtin():
    # Eq. (2.11) as printed: 3.46 = 1.86**2 and 0.48/1.86 = 2*0.24/1.86 (zeta = 0.24,
    # w = 1.86 rad/s); denominator zeta = 0.8929/(2*1.8788) = 0.2376 (Table 2.1).
    num_ii = 5.57 * np.array([1 / 3.46, 0.48 / 1.86, 1.0])
    den_ii = np.polymul([1.0, 0.0], np.polymul([0.16, 1.0], [1.0, 0.8929, 1.8788**2]))
    return {
        "model-ii": RefModel(
            "model-ii",
            tuple(num_ii),
            tuple(den_ii),
            description="roll angle per stick deflection, fixed-wing jet, 30,000 ft, 430 kt",
            source="Eq. (2.11) as printed (Model II of Sec. 4.5.3), denominator made monic",
        ),
        "cphs2017-plant": RefModel(
            "cphs2017-plant",
            (1.0,),
            (1.0, 1.0, 0.0),
            description="plant of the CPHS2017 tracking task: q'' = u - q', u -> q",
            source="Yamagami et al. 2019 (IFAC-PapersOnLine 51(34)); ../shared/data README",
        ),
    }


def _package_data():
    """The parsed package data file, or None if it was not generated."""
    try:
        ref = resources.files("delaycomp").joinpath("data", DATA_FILE)
        if not ref.is_file():
            return None
        text = ref.read_text(encoding="utf-8")
    except (FileNotFoundError, ModuleNotFoundError):
        return None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise DataError(f"package data delaycomp/data/{DATA_FILE}: line {e.lineno}: {e.msg}") from None


@functools.lru_cache(maxsize=1)
def _library_items():
    # Cached: the entries are immutable and the package data does not change at run time;
    # parsing and computing bandwidths on every call would cost ~10 ms.
    return tuple(_build_library().items())


def _library():
    return dict(_library_items())


def _build_library():
    lib = _builtin()
    data = _package_data()
    if data:
        where = f"package data delaycomp/data/{DATA_FILE}"
        for name, entry in data.get("models", {}).items():
            lib[name] = _model_from_dict(entry, where, default_name=name)
    return lib


def names() -> list:
    """Names of the library's reference models."""
    return list(_library())


def get(name: str) -> RefModel:
    """The library's reference model called ``name``.

    Raises
    ------
    DesignError
        For an unknown name; the message lists the known names.
    """
    lib = _library()
    try:
        return lib[name]
    except (KeyError, TypeError):
        raise DesignError(
            f"unknown reference model {name!r}; known: {', '.join(lib)}"
        ) from None


def _model_from_dict(d, where, default_name):
    if not isinstance(d, dict):
        raise DataError(f"{where}: expected a JSON object with keys 'num' and 'den'")
    for key in ("num", "den"):
        if key not in d:
            raise DataError(f"{where}: missing key {key!r}")
        v = d[key]
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            v = [v]
        if not isinstance(v, list) or not v or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) for x in v
        ):
            raise DataError(f"{where}: key {key!r} must be a non-empty list of numbers, got {d[key]!r}")
    for key in ("name", "description", "source"):
        if key in d and not isinstance(d[key], str):
            raise DataError(f"{where}: key {key!r} must be a string, got {d[key]!r}")
    try:
        return RefModel(
            d.get("name", default_name),
            tuple(np.atleast_1d(d["num"]).tolist()),
            tuple(np.atleast_1d(d["den"]).tolist()),
            description=d.get("description", ""),
            source=d.get("source", where),
        )
    except DesignError as e:
        raise DataError(f"{where}: keys 'num'/'den': {e}") from None


def load(name_or_path) -> RefModel:
    """A reference model by library name, or from a JSON file.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A name from :func:`names`, or a path to a JSON file holding an object with keys
        ``num`` and ``den`` (lists of numbers, highest power first) and optionally
        ``name``, ``description`` and ``source``.

    Raises
    ------
    DataError
        For an unreadable or malformed file; the message names the file (and line, for
        invalid JSON) and the key.
    DesignError
        For a string that is neither a known name nor an existing file.
    """
    if isinstance(name_or_path, str) and name_or_path in _library():
        return get(name_or_path)
    path = Path(name_or_path)
    if not path.is_file():
        raise DesignError(
            f"reference model {str(name_or_path)!r} is neither a known name "
            f"({', '.join(_library())}) nor an existing file"
        )
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise DataError(f"{path}: cannot read: {e.strerror}") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise DataError(f"{path}: line {e.lineno}: invalid JSON: {e.msg}") from None
    return _model_from_dict(d, str(path), default_name=path.stem)


def jsbsim_linear_model(aircraft: str = "737"):
    """The full linear model of a trimmed JSBSim aircraft, from the package data file.

    Returns
    -------
    (A, B, C, D, state_names, input_names, output_names)
        numpy arrays (12 states for the 737 from ``cruise_init``) and lists of names, as
        given by ``jsbsim.FGLinearization`` (see ``docs/refmodels.md`` for the trim).

    Raises
    ------
    DesignError
        If the aircraft is not in the data file, or the file was not generated.
    """
    data = _package_data() or {}
    lin = data.get("linear_models", {})
    if aircraft not in lin:
        raise DesignError(
            f"no linear model for aircraft {aircraft!r} in delaycomp/data/{DATA_FILE}; "
            f"known: {', '.join(lin) or 'none (run scripts/linearize_jsbsim.py)'}"
        )
    m = lin[aircraft]
    return (
        np.array(m["A"], dtype=float),
        np.array(m["B"], dtype=float),
        np.array(m["C"], dtype=float),
        np.array(m["D"], dtype=float),
        list(m["state_names"]),
        list(m["input_names"]),
        list(m["output_names"]),
    )


# ------------------------------------------------------------------- model reduction


def _abcd(sys):
    if isinstance(sys, control.TransferFunction):
        sys = control.tf2ss(sys)
    if not isinstance(sys, control.StateSpace):
        raise DesignError(f"sys must be a control.StateSpace or TransferFunction, got {type(sys).__name__}")
    return (np.asarray(sys.A, float), np.asarray(sys.B, float), np.asarray(sys.C, float),
            np.asarray(sys.D, float))


def split_slow_modes(A, B, C, w_min_rad_s):
    """Split ``C (sI - A)^-1 B`` additively into a part with the eigenvalues of magnitude
    >= ``w_min_rad_s`` and a slow part with the rest.

    Ordered real Schur form (``scipy.linalg.schur``) puts the fast eigenvalues first,
    ``[[T11, T12], [0, T22]]``; the Sylvester equation ``T11 X - X T22 = -T12`` removes the
    coupling, so that the fast part is ``(T11, B1 - X B2, C1)`` and the slow part
    ``(T22, B2, C1 X + C2)``, with ``[B1; B2] = Z^T B`` and ``[C1, C2] = C Z``.

    Used to set apart the navigation modes of a linearised aircraft (latitude, longitude,
    altitude and heading drift, |lambda| ~ 1e-7 rad/s), which are marginally stable and
    have no place in balanced truncation.

    Returns
    -------
    (fast, slow) : tuples (A, B, C) each
    """
    from scipy.linalg import schur, solve_sylvester

    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    w = float(w_min_rad_s)
    T, Z, k = schur(A, output="real", sort=lambda re, im: math.hypot(re, im) >= w)
    t11, t12, t22 = T[:k, :k], T[:k, k:], T[k:, k:]
    bz, cz = Z.T @ B, C @ Z
    if k == 0 or k == A.shape[0]:
        return (t11, bz[:k], cz[:, :k]), (t22, bz[k:], cz[:, k:])
    x = solve_sylvester(t11, -t22, -t12)
    fast = (t11, bz[:k] - x @ bz[k:], cz[:, :k])
    slow = (t22, bz[k:], cz[:, :k] @ x + cz[:, k:])
    return fast, slow


def _psd_factor(m):
    """A factor R with R R^T = m for a symmetric positive semidefinite m (eigh, clipped)."""
    m = 0.5 * (m + m.T)
    lam, v = np.linalg.eigh(m)
    lam = np.clip(lam, 0.0, None)
    return v * np.sqrt(lam)


def hankel_singular_values(A, B, C):
    """Hankel singular values of a stable ``(A, B, C)``, largest first:
    ``sqrt(eig(P Q))`` with the controllability and observability Gramians
    ``A P + P A^T + B B^T = 0`` and ``A^T Q + Q A + C^T C = 0``."""
    from scipy.linalg import solve_continuous_lyapunov

    A = np.asarray(A, float)
    if A.size and np.max(np.linalg.eigvals(A).real) >= 0:
        raise DesignError("Hankel singular values need a stable A (all Re(lambda) < 0)")
    P = solve_continuous_lyapunov(A, -np.asarray(B, float) @ np.asarray(B, float).T)
    Q = solve_continuous_lyapunov(A.T, -np.asarray(C, float).T @ np.asarray(C, float))
    lc, lo = _psd_factor(P), _psd_factor(Q)
    return np.linalg.svd(lo.T @ lc, compute_uv=False)


def balanced_truncation(sys, order):
    """Square-root balanced truncation of a stable continuous-time model.

    python-control's ``balred`` needs slycot; this is the square-root algorithm (Tombs and
    Postlethwaite 1987; Laub et al. 1987) on scipy: Gramians P, Q from the Lyapunov
    equations, factors ``P = Lc Lc^T``, ``Q = Lo Lo^T``, SVD ``Lo^T Lc = U S V^T``, and the
    projection ``T_r = Lc V_r S_r^-1/2``, ``T_l = S_r^-1/2 U_r^T Lo^T``:
    ``(A_r, B_r, C_r) = (T_l A T_r, T_l B, C T_r)``, D kept. The error bound is
    ``||G - G_r||_inf <= 2 sum_{k > order} s_k``.

    Parameters
    ----------
    sys : control.StateSpace or control.TransferFunction
        Stable model (for marginal modes, split them off first with :func:`split_slow_modes`).
    order : int
        Order of the reduced model, ``1 <= order <=`` number of states, and
        ``s_order > 0``.

    Returns
    -------
    (reduced, hsv) : (control.StateSpace, ndarray)
        The reduced model (balanced realisation) and all Hankel singular values.
    """
    from scipy.linalg import solve_continuous_lyapunov

    A, B, C, D = _abcd(sys)
    n = A.shape[0]
    order = int(order)
    if not 1 <= order <= n:
        raise DesignError(f"order must be in 1..{n}, got {order}")
    if np.max(np.linalg.eigvals(A).real) >= 0:
        raise DesignError("balanced truncation needs a stable model (all Re(lambda) < 0)")
    P = solve_continuous_lyapunov(A, -B @ B.T)
    Q = solve_continuous_lyapunov(A.T, -C.T @ C)
    lc, lo = _psd_factor(P), _psd_factor(Q)
    u, s, vt = np.linalg.svd(lo.T @ lc)
    if s[order - 1] <= 1e-14 * s[0]:
        raise DesignError(
            f"order {order} exceeds the numerical minimal order (Hankel singular values {s})"
        )
    si = 1.0 / np.sqrt(s[:order])
    tr = lc @ vt[:order].T * si
    tl = (u[:, :order] * si).T @ lo.T
    red = control.ss(tl @ A @ tr, tl @ B, C @ tr, D)
    return red, s
