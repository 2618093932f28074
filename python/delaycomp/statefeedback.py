"""State-space compensation in closed loops (Appendices B and C): state feedback K, feed-forward G, observers, prediction before the delay."""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from ._validate import nonnegative, positive
from .errors import DesignError
from .stm import transition_expm

__all__ = [
    "acker",
    "place_poles",
    "prediction_matrices",
    "state_predictor",
    "pade_state_space",
    "delayed_system",
    "sobiski_poles",
    "StateFeedbackDesign",
    "pole_placement_gain",
    "five_point_gain",
    "least_squares_gain",
    "feedback_closed_loop",
    "equivalent_closed_loop",
    "compensated_open_loop",
    "observer_gain",
    "observer_closed_loop",
    "equivalent_observer_closed_loop",
    "prediction_before_delay",
]


def _mats(A, B, C=None):
    A = np.atleast_2d(np.asarray(A, dtype=float))
    n = A.shape[0]
    if A.shape != (n, n) or not np.all(np.isfinite(A)):
        raise DesignError(f"A must be a finite square matrix, got shape {A.shape}")
    B = np.asarray(B, dtype=float).reshape(n, -1)
    if B.shape[1] != 1:
        raise DesignError(f"B must be one column (single input), got shape {B.shape}")
    if C is None:
        return A, B
    C = np.asarray(C, dtype=float).reshape(-1, n)
    if C.shape[0] != 1:
        raise DesignError(f"C must be one row (single output), got shape {C.shape}")
    return A, B, C


def _poles(poles, n):
    """``poles`` as a complex array of the n poles of an order-n design."""
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.size != n:
        raise DesignError(f"poles must have {n} elements (the order of A), got {p.size}")
    return p


def acker(A, B, poles):
    """State feedback K with eig(A - B K) = poles, by Ackermann's formula (repeated poles allowed).

    K = [0 ... 0 1] W_c^{-1} phi(A), with W_c = [B, AB, ..., A^{n-1} B] and
    phi the desired characteristic polynomial. Unlike a Schur-based
    ``place`` (MATLAB's, or ``control.place``), it accepts repeated poles,
    which the report needed for the repeated real parts of the Pade poles
    (App. B.1). Ill-conditioned for large n (W_c); the five-point and
    least-squares designs avoid pole placement altogether.

    Parameters
    ----------
    A : array (n, n)
    B : array (n, 1)
    poles : sequence of n complex
        Closed under conjugation.

    Returns
    -------
    ndarray (1, n)
    """
    A, B = _mats(A, B)
    n = A.shape[0]
    p = _poles(poles, n)
    coeffs = np.poly(p)
    if np.max(np.abs(coeffs.imag)) > 1e-9 * max(1.0, np.max(np.abs(coeffs))):
        raise DesignError("poles must be closed under complex conjugation")
    coeffs = coeffs.real
    Wc = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(n)])
    # Rank test on unit-norm columns: the Krylov columns' norms grow like |A|^k.
    sv = np.linalg.svd(Wc / np.linalg.norm(Wc, axis=0), compute_uv=False)
    if sv[-1] < 1e-13 * sv[0]:
        raise DesignError("(A, B) is not controllable (to working precision): the poles cannot be placed")
    # phi(A) by Horner's rule.
    phiA = np.zeros((n, n))
    for c in coeffs:
        phiA = phiA @ A + c * np.eye(n)
    en = np.zeros((1, n))
    en[0, -1] = 1.0
    return en @ np.linalg.solve(Wc, phiA)


def _group_poles(p, tol=1e-8):
    """[(pole, multiplicity)] with one representative of each conjugate pair (Im > 0)."""
    groups = []
    for x in p:
        for g in groups:
            if abs(g[0] - x) <= tol * max(1.0, abs(x)):
                g[1] += 1
                break
        else:
            groups.append([x, 1])
    out = []
    for x, m in groups:
        if x.imag < -tol * max(1.0, abs(x)):
            if not any(abs(y - np.conj(x)) <= tol * max(1.0, abs(x)) and k == m for y, k in groups):
                raise DesignError("poles must be closed under complex conjugation")
            continue
        out.append((complex(x.real, 0.0) if abs(x.imag) <= tol * max(1.0, abs(x)) else x, m))
    return out


def place_poles(A, B, poles):
    """State feedback K with eig(A - B K) = poles, repeated poles allowed (resolvent conditions).

    det(lambda I - A + B K) = det(lambda I - A) (1 + K (lambda I - A)^{-1} B),
    so a desired pole lambda (not an eigenvalue of A) of multiplicity m
    requires K (lambda I - A)^{-1} B = -1 and K (lambda I - A)^{-(j+1)} B = 0
    for j = 1..m-1 (the derivatives of the same condition). Complex poles
    give a real and an imaginary equation. These n linear equations avoid
    the Krylov matrix of Ackermann's formula, whose conditioning grows like
    (|A| spread)^n (for the report's 10th-order loop it is singular to
    working precision while this system is not).
    """
    A, B = _mats(A, B)
    n = A.shape[0]
    p = _poles(poles, n)
    eigA = np.linalg.eigvals(A)
    rows, rhs = [], []
    eye = np.eye(n)
    for lam, m in _group_poles(p):
        if np.min(np.abs(eigA - lam)) < 1e-9 * max(1.0, abs(lam)):
            raise DesignError(f"desired pole {lam} is an eigenvalue of A; the resolvent method needs it moved")
        M = lam * eye - A
        r = np.linalg.solve(M, B)
        for j in range(m):
            target = -1.0 if j == 0 else 0.0
            if lam.imag == 0:
                rows.append(r.real.ravel())
                rhs.append(target)
            else:
                rows.extend([r.real.ravel(), r.imag.ravel()])
                rhs.extend([target, 0.0])
            r = np.linalg.solve(M, r)
    if len(rows) != n:
        raise DesignError("poles must be closed under complex conjugation")
    return np.linalg.solve(np.array(rows), np.array(rhs)).reshape(1, n)


def prediction_matrices(A, B, delay_s):
    """(Phi, Psi B) of Eqs. (3.20)-(3.21): Phi = e^{A t_d}, Psi = int_0^{t_d} e^{A s} ds."""
    A, B = _mats(A, B)
    # Scaling and squaring is accurate here; the a-priori bound is pessimistic for stiff A.
    tr = transition_expm(A, nonnegative("delay_s", delay_s), B, rtol=1e-6)
    return tr.phi, tr.psi_b


def state_predictor(sys, delay_s):
    """Sobiski/Cardullo prediction of the output, Eq. (3.23) and Eq. (C.3), as an LTI from u.

    y_p = C Phi x + C Psi B u, with x' = A x + B u: the state-space model
    ``ss(A, B, C Phi, C Psi B)``. Place it in a loop with
    ``Loop(..., compensator=state_predictor(...), placement='sobiski')``
    (Fig. 3.12: the prediction is made before the added delay).

    Examples
    --------
    >>> import control
    >>> p = state_predictor(control.ss([[0, 1], [0, 0]], [[0], [1]], [[1, 0]], [[0]]), 0.5)
    >>> p.C.tolist(), p.D.tolist()   # y + t_d y' + t_d^2/2 u for a double integrator
    ([[1.0, 0.5]], [[0.125]])
    """
    ss = control.ss(sys)
    A, B, C = _mats(ss.A, ss.B, ss.C)
    if not np.allclose(ss.D, 0):
        raise DesignError("state_predictor needs D = 0 (Eq. (3.23) assumes it)")
    phi, psib = prediction_matrices(A, B, delay_s)
    return control.ss(A, B, C @ phi, C @ psib)


def pade_state_space(delay_s, order=2):
    """State-space Pade delay; order 2 is Eq. (C.1) (A_t, B_t, C_t, D_t = 1).

    Eq. (C.1) corrected: A_t = [[-6/t_d, 1], [-12/t_d^2, 0]] (the report
    prints +12/t_d^2, an unstable realization), B_t = [-12/t_d, 0]^T,
    C_t = [1, 0], D_t = 1 (observable canonical form of Eq. (2.4)).
    """
    td = positive("delay_s", delay_s)
    if order == 2:
        # Eq. (C.1) prints A_t[1, 0] = +12/t_d^2, which puts a pole in the right half
        # plane (lambda^2 + 6/t_d lambda - 12/t_d^2); the observable canonical form of
        # Eq. (2.4) has -12/t_d^2.
        return control.ss([[-6 / td, 1.0], [-12 / td**2, 0.0]], [[-12 / td], [0.0]], [[1.0, 0.0]], [[1.0]])
    num, den = control.pade(td, int(order))
    return control.ss(control.tf(num, den))


def delayed_system(sys, delay_s, order=2):
    """Plant followed by a Pade delay as one state-space model (App. B.1: the 10th-order model).

    States are [plant states; delay states] (Eq. (C.2)).
    """
    return control.ss(pade_state_space(delay_s, order)) * control.ss(sys)


def sobiski_poles(undelayed_closed_loop_poles, delay_s, pade_order=2):
    """Desired poles of App. B.1: the undelayed closed loop's poles and the real parts of the Pade poles.

    For Eq. (2.4) the Pade poles are (-3 +- j sqrt(3))/t_d; their real part
    -3/t_d appears twice (the repeated poles that defeat ``place``).
    """
    _, den = control.pade(positive("delay_s", delay_s), int(pade_order))
    pp = np.roots(den)
    return np.concatenate([np.asarray(undelayed_closed_loop_poles, dtype=complex), pp.real.astype(complex)])


@dataclass(frozen=True)
class StateFeedbackDesign:
    """State feedback of Fig. B.3: u = v - y_c, y_c = K Phi x + K Psi B u.

    Attributes
    ----------
    K : ndarray (1, n)
        Feedback matrix (in place of C in the compensated output).
    G : float
        Feed-forward gain G = (1 + K Psi B)^{-1}.
    K_fdbk : ndarray (1, n)
        Equivalent plain state feedback G K Phi (Fig. B.4).
    phi, psi_b : ndarray
        Phi and Psi B of the delay t_d.
    method : str
    """

    K: np.ndarray
    G: float
    K_fdbk: np.ndarray
    phi: np.ndarray
    psi_b: np.ndarray
    method: str
    delay_s: float

    def to_dict(self):
        return {"K": self.K.ravel().tolist(), "G": self.G, "K_fdbk": self.K_fdbk.ravel().tolist(),
                "method": self.method, "delay_s": self.delay_s}


def _design(K, phi, psib, method, td):
    K = np.asarray(K, dtype=float).reshape(1, -1)
    g = 1.0 + (K @ psib).item()
    if abs(g) < 1e-12:
        raise DesignError("1 + K Psi B = 0: the feed-forward gain G is infinite")
    G = 1.0 / g
    return StateFeedbackDesign(K=K, G=G, K_fdbk=G * K @ phi, phi=phi, psi_b=psib, method=method, delay_s=float(td))


def pole_placement_gain(A, B, delay_s, poles, method="resolvent"):
    """K by pole placement, App. B.1 (the missing Eq. (B.3)-(B.4) derived).

    First K_fdbk with eig(A - B K_fdbk) = poles (:func:`place_poles`, which
    takes the repeated poles; ``method='ackermann'`` uses :func:`acker`). The closed loop
    of Fig. B.3 is x' = (A - B G K Phi) x + B G v, so K_fdbk = G K Phi with
    G = (1 + K Psi B)^{-1}. Then K Phi = K_fdbk (1 + K Psi B), i.e.
    K (Phi - Psi B K_fdbk) = K_fdbk and

        K = K_fdbk (Phi - Psi B K_fdbk)^{-1}.
    """
    A, B = _mats(A, B)
    phi, psib = prediction_matrices(A, B, delay_s)
    if method == "resolvent":
        Kf = place_poles(A, B, poles)
    elif method == "ackermann":
        Kf = acker(A, B, poles)
    else:
        raise DesignError(f"method must be 'resolvent' or 'ackermann', got {method!r}")
    M = phi - psib @ Kf
    K = np.linalg.solve(M.T, Kf.T).T
    return _design(K, phi, psib, "pole-placement", delay_s)


def _regressors(A, B, phi, psib, w):
    n = A.shape[0]
    eye = np.eye(n)
    # Column i: Phi (j w_i I - A)^{-1} B + Psi B; K times it is the compensated response.
    return np.hstack([phi @ np.linalg.solve(1j * wi * eye - A, B) + psib for wi in w])


def _h0_values(H0, w):
    if callable(H0) and not isinstance(H0, (control.TransferFunction, control.StateSpace)):
        return np.asarray(H0(np.asarray(w)), dtype=complex)
    return np.array([complex(np.squeeze(H0(1j * wi))) for wi in w])


def five_point_gain(A, B, delay_s, H0, w0_rad_s, n_points=None):
    """K by the five-point method, Eq. (B.5).

    K {Phi [j w_i I - A]^{-1} B + Psi B} = H0(j w_i) at points w_i = i w0/N
    (i = 1..N, evenly over the pass band (0, w0]; w = 0 is excluded because
    an integrator makes the resolvent singular there). Real and imaginary
    parts give 2N equations for the n elements of K; N = n/2 (five for the
    report's 10th-order model).

    Parameters
    ----------
    A, B : arrays
        The delayed model (plant and Pade delay).
    delay_s : float
        The delay to predict over, seconds.
    H0 : LTI or callable
        Undelayed open loop; a callable takes w (rad/s) and returns H0(jw).
    w0_rad_s : float
        Highest matching frequency, rad/s; the points are w0 i/N, i = 1..N.
    n_points : int, optional
        N, the number of frequency points (default n/2: two real equations each).
    """
    A, B = _mats(A, B)
    n = A.shape[0]
    N = n // 2 if n_points is None else int(n_points)
    if 2 * N != n:
        raise DesignError(f"the five-point method needs 2 * n_points = n = {n} equations, got n_points={N}")
    w = positive("w0_rad_s", w0_rad_s) * np.arange(1, N + 1) / N
    phi, psib = prediction_matrices(A, B, delay_s)
    X = _regressors(A, B, phi, psib, w)
    h = _h0_values(H0, w)
    M = np.vstack([X.real.T, X.imag.T])
    rhs = np.concatenate([h.real, h.imag])
    K = np.linalg.solve(M, rhs)
    return _design(K, phi, psib, "five-point", delay_s)


def least_squares_gain(A, B, delay_s, H0, w_rad_s):
    """K by least squares, Eq. (B.6).

    Minimizes S = sum_i |K g(w_i) - H0(j w_i)|^2, g(w) = Phi (jwI - A)^{-1} B
    + Psi B, over real K: the real and imaginary parts are stacked as rows
    and solved by ``numpy.linalg.lstsq`` (the same solution as the normal
    equations dS/dK = 0 of the report, better conditioned).
    """
    A, B = _mats(A, B)
    w = np.asarray(w_rad_s, dtype=float)
    if w.ndim != 1 or w.size * 2 < A.shape[0] or np.any(w <= 0):
        raise DesignError(f"w_rad_s must hold at least n/2 = {A.shape[0] / 2} positive frequencies")
    phi, psib = prediction_matrices(A, B, delay_s)
    X = _regressors(A, B, phi, psib, w)
    h = _h0_values(H0, w)
    M = np.vstack([X.real.T, X.imag.T])
    rhs = np.concatenate([h.real, h.imag])
    K, *_ = np.linalg.lstsq(M, rhs, rcond=None)
    return _design(K, phi, psib, "least-squares", delay_s)


def compensated_open_loop(A, B, design):
    """Compensated open loop u -> y_c = K Phi x + K Psi B u (Fig. B.1 with K for C)."""
    A, B = _mats(A, B)
    return control.ss(A, B, design.K @ design.phi, design.K @ design.psi_b)


def feedback_closed_loop(A, B, C, design):
    """Closed loop of Fig. B.3 (Eq. (B.2) with K for C): v -> (y, y_c).

    u = v - y_c, y_c = K Phi x + K Psi B u  =>  u = G (v - K Phi x),
    x' = (A - B G K Phi) x + B G v, y = C x, y_c = v - u.
    """
    A, B, C = _mats(A, B, C)
    G, KPhi = design.G, design.K @ design.phi
    Acl = A - G * B @ KPhi
    Ccl = np.vstack([C, G * KPhi])
    Dcl = np.array([[0.0], [1.0 - G]])
    return control.ss(Acl, G * B, Ccl, Dcl)


def equivalent_closed_loop(A, B, C, design, feedforward=True):
    """The equivalent system of Fig. B.4: plain state feedback K_fdbk = G K Phi, outputs (y, K_fdbk x).

    ``feedforward=True``: u = G v - K_fdbk x, the algebraic loop through
    K Psi B of Fig. B.3 solved into the scalar G; same state equation as
    Fig. B.3, hence the same closed-loop transfer function v -> y.
    ``feedforward=False``: u = v - K_fdbk x (no G on v); its states and y
    are those of Fig. B.3 divided by G, identical only when G = 1 -- the
    report's remark that the equivalent system changes the states unless
    G = 1 (the figure itself is lost in the text).
    """
    A, B, C = _mats(A, B, C)
    Kf = design.K_fdbk
    g = design.G if feedforward else 1.0
    return control.ss(A - B @ Kf, g * B, np.vstack([C, Kf]), np.zeros((2, 1)))


def observer_gain(A, C, poles):
    """Full-order observer gain L with eig(A - L C) = poles (Ackermann on the dual), Eq. (B.9)."""
    A = np.atleast_2d(np.asarray(A, dtype=float))
    C = np.asarray(C, dtype=float).reshape(1, -1)
    return acker(A.T, C.T, poles).T


def observer_closed_loop(A, B, C, design, L):
    """Fig. B.7, Eqs. (B.7)-(B.10) with K for C: states [x; x~], input v, outputs (y, y~).

    x' = A x + B u, x~' = (A - L C) x~ + B u + L y, u = G (v - K Phi x~),
    y~ = K Phi x~ + K Psi B u. The poles separate, Eq. (B.11): eig(A - B G K
    Phi) and eig(A - L C).
    """
    A, B, C = _mats(A, B, C)
    L = np.asarray(L, dtype=float).reshape(-1, 1)
    G, KPhi, KPsiB = design.G, design.K @ design.phi, (design.K @ design.psi_b).item()
    Ac = A - L @ C
    top = np.hstack([A, -G * B @ KPhi])
    bot = np.hstack([L @ C, Ac - G * B @ KPhi])
    Acl = np.vstack([top, bot])
    Bcl = np.vstack([G * B, G * B])
    n = A.shape[0]
    # y~ = K Phi x~ + K Psi B G (v - K Phi x~) = G K Phi x~ + (1 - G) v.
    Ccl = np.vstack([np.hstack([C, np.zeros((1, n))]), np.hstack([np.zeros((1, n)), (1 - KPsiB * G) * KPhi])])
    Dcl = np.array([[0.0], [KPsiB * G]])
    return control.ss(Acl, Bcl, Ccl, Dcl)


def equivalent_observer_closed_loop(A, B, C, design, L):
    """Fig. B.8, Eqs. (B.12)-(B.13): states [x; x~], input v, outputs (y, y~).

    x' = A x + B u, x~' = A x~ + B G u + L C (x - x~), u = v - K Phi x~, so
    the error e = x - x~ obeys e' = (A - L C) e + B (1 - G) u, Eq. (B.14).
    """
    A, B, C = _mats(A, B, C)
    L = np.asarray(L, dtype=float).reshape(-1, 1)
    G, KPhi = design.G, design.K @ design.phi
    n = A.shape[0]
    top = np.hstack([A, -B @ KPhi])
    bot = np.hstack([L @ C, A - L @ C - G * B @ KPhi])
    Acl = np.vstack([top, bot])
    Bcl = np.vstack([B, G * B])
    Ccl = np.vstack([np.hstack([C, np.zeros((1, n))]), np.hstack([np.zeros((1, n)), KPhi])])
    return control.ss(Acl, Bcl, Ccl, np.zeros((2, 1)))


def prediction_before_delay(sys, delay_s, K=None, pade_order=2):
    """Output-feedback loop with the prediction before the delay, Eq. (C.5) (Fig. C.1).

    y_p = C_a Phi_a x_a + C_a Psi_a B_a u (Eq. (C.3)) is delayed by a Pade
    model (A_t, B_t, C_t, D_t = 1), Eq. (C.1), giving y_c (Eq. (C.4)); u =
    v - y_c. With D = C_a Psi_a B_a and G = (1 + D)^{-1}, solving the
    algebraic loop gives u = G (v - C_a Phi_a x_a - C_t x_t) and

        x_a' = (A_a - G B_a C_a Phi_a) x_a - G B_a C_t x_t + G B_a v
        x_t' = G B_t C_a Phi_a x_a + (A_t - G D B_t C_t) x_t + G D B_t v
        y_c  = G C_a Phi_a x_a + G C_t x_t + G D v.

    The printed Eq. (C.5) keeps G only on the output and writes
    (I - Psi_a B_a C_a) for G in the second row, i.e. the first-order
    expansion G = 1 - D; this function is exact (checked against
    ``control.feedback`` in the tests). ``K`` replaces C_a in the
    prediction (App. C, last paragraph), with G = (1 + K Psi_a B_a)^{-1}.

    Returns
    -------
    (control.StateSpace, float)
        The closed loop v -> (y_a, y_c) (y_a = C_a x_a, the undelayed plant
        output) and G.
    """
    ss = control.ss(sys)
    Aa, Ba, Ca = _mats(ss.A, ss.B, ss.C)
    phi, psib = prediction_matrices(Aa, Ba, delay_s)
    Kp = Ca if K is None else np.asarray(K, dtype=float).reshape(1, -1)
    t = pade_state_space(delay_s, pade_order)
    At, Bt, Ct, Dt = (np.asarray(m, dtype=float) for m in (t.A, t.B, t.C, t.D))
    dt = float(Dt[0, 0])
    D = (Kp @ psib).item()
    # y_c = C_t x_t + D_t y_p,  y_p = Kp Phi x_a + D u,  u = v - y_c.
    g = 1.0 + dt * D
    if abs(g) < 1e-12:
        raise DesignError("1 + K Psi B = 0: no closed loop")
    G = 1.0 / g
    KPhi = Kp @ phi
    nt = At.shape[0]
    # u = G (v - D_t KPhi x_a - C_t x_t)
    Ux = -G * dt * KPhi
    Ut = -G * Ct
    Uv = G
    A11 = Aa + Ba @ Ux
    A12 = Ba @ Ut
    A21 = Bt @ (KPhi + D * Ux)
    A22 = At + Bt @ (D * Ut)
    Acl = np.block([[A11, A12], [A21, A22]])
    Bcl = np.vstack([Ba * Uv, Bt * D * Uv])
    # y_c = v - u
    Cyc = np.hstack([-Ux, -Ut])
    Cya = np.hstack([Ca, np.zeros((1, nt))])
    return control.ss(Acl, Bcl, np.vstack([Cya, Cyc]), np.array([[0.0], [1.0 - Uv]])), G
