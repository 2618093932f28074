"""Accelerations in the topodetic (north-east-up) frame from body-frame quantities (App. F).

The state-space predictor needs y'' of each visual channel (Sec. 4.5.1): the second
derivatives of the Euler angles, of the north/east/up position and of latitude and
longitude. The flight model gives body rates p, q, r, body velocities u, v, w and their
derivatives; this module turns them into those accelerations.

Every function comes in two forms: a batch form that takes numpy arrays (or scalars) and
broadcasts, and a per-sample form ``*_step`` that takes floats and uses :mod:`math` only
(no allocation beyond the returned tuple) for a simulation loop.

Angles in rad, angular rates in rad/s, angular accelerations in rad/s^2. Translational
quantities in any consistent length unit (ft for the report's Earth constants).

Corrections of the report (each derived with sympy, see ``tests/test_topodetic.py``):

* Eq. (F.4) is right when Q multiplies the vector of Euler rates ``P v = [phi', theta',
  psi']``: column j of Q (Eq. (F.5)) is the derivative of ``P v`` with respect to the j-th
  angle, so ``Q P v = (dP/dt) v``. The text that follows, Eq. (F.6) and Table F.1, call
  ``P Q`` what is in fact the matrix T of Table 4.2 (the translational term of Eq. (F.12));
  Table F.1 is not the product ``P Q``.
* Eq. (4.37): the third column of T holds alpha_13, alpha_23, alpha_33 (the text prints
  alpha_31, alpha_32). The elements of Table 4.2 themselves are right.
* Eq. (F.14): the east acceleration converts to a longitude acceleration by dividing by
  ``(N + h) cos(lat)``; the report multiplies by ``cos(lat)``. Eq. (F.13) is right: its
  radius ``a^2 b^2 / [b^2 + (a^2 - b^2) cos^2 lat]^(3/2)`` is the meridian radius M.
* Eqs. (F.13)-(F.14) divide an acceleration by a radius and so drop the terms from the
  change of the radius and of ``cos(lat)`` along the path; :func:`latlon_accelerations`
  adds them when the velocities are given (``exact``), and gives the report's form otherwise.

The "Q term" is the second term of Eq. (F.4), ``Q [phi', theta', psi']``, which the report
neglects in Eqs. (F.7)-(F.8) and (4.34) ("about one thousandth" of the first term).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import DesignError

__all__ = [
    "EARTH_A_FT",
    "EARTH_F",
    "EARTH_B_FT",
    "euler_rates",
    "euler_rates_step",
    "euler_accelerations",
    "euler_accelerations_step",
    "euler_q_term",
    "body_to_neu",
    "neu_velocities",
    "neu_velocities_step",
    "neu_accelerations",
    "neu_accelerations_step",
    "earth_radii",
    "latlon_accelerations",
    "latlon_accelerations_step",
    "transport_rate_term",
]

#: Earth equatorial radius of App. F, ft.
EARTH_A_FT = 2.092565e7
#: Earth flattening of App. F.
EARTH_F = 1.0 / 298.257
#: Earth polar radius b = a (1 - f), ft.
EARTH_B_FT = EARTH_A_FT * (1.0 - EARTH_F)


# ---------------------------------------------------------------- Euler angles, F.1


def euler_rates(phi, theta, p, q, r):
    """Euler-angle rates from body rates, Eq. (F.1).

    ``phi' = p + (q sin phi + r cos phi) tan theta``, ``theta' = q cos phi - r sin phi``,
    ``psi' = (q sin phi + r cos phi) / cos theta``.

    Parameters
    ----------
    phi, theta : array_like
        Roll and pitch angles, rad.
    p, q, r : array_like
        Body roll, pitch and yaw rates, rad/s.

    Returns
    -------
    (phidot, thetadot, psidot) : ndarrays, rad/s
    """
    phi, theta, p, q, r = (np.asarray(x, dtype=float) for x in (phi, theta, p, q, r))
    sp, cp = np.sin(phi), np.cos(phi)
    ct = np.cos(theta)
    a = q * sp + r * cp
    return p + a * np.tan(theta), q * cp - r * sp, a / ct


def euler_rates_step(phi, theta, p, q, r):
    """Per-sample :func:`euler_rates` (floats in, tuple of floats out)."""
    sp, cp = math.sin(phi), math.cos(phi)
    a = q * sp + r * cp
    return p + a * math.tan(theta), q * cp - r * sp, a / math.cos(theta)


def euler_q_term(phi, theta, p, q, r):
    """The second term of Eq. (F.4), ``Q P v = Q [phi', theta', psi']``, rad/s^2.

    With ``phi'`` and ``theta'`` from Eq. (F.1) and Q from Eq. (F.5)::

        Q_phi   = tan(theta) (q cos phi - r sin phi) phi' + sec^2(theta) (q sin phi + r cos phi) theta'
        Q_theta = -(q sin phi + r cos phi) phi'
        Q_psi   = (q cos phi - r sin phi)/cos(theta) phi'
                  + sin(theta)/cos^2(theta) (q sin phi + r cos phi) theta'

    This is the term the report neglects in Eq. (F.7)/(F.8)/(4.34).

    Returns
    -------
    (q_phi, q_theta, q_psi) : ndarrays, rad/s^2
    """
    phi, theta, p, q, r = (np.asarray(x, dtype=float) for x in (phi, theta, p, q, r))
    sp, cp = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    a = q * sp + r * cp  # = psi' cos(theta)
    b = q * cp - r * sp  # = theta'
    phid = p + a * st / ct
    thetad = b
    return (
        (st / ct) * b * phid + a / ct**2 * thetad,
        -a * phid,
        b / ct * phid + st / ct**2 * a * thetad,
    )


def euler_accelerations(phi, theta, p, q, r, pdot, qdot, rdot, include_q_term=True):
    """Euler-angle accelerations from body rates and accelerations, Eq. (F.4).

    ``[phi'', theta'', psi''] = P [p', q', r'] + Q P [p, q, r]`` with P of Eq. (F.2) and Q of
    Eq. (F.5) (see :func:`euler_q_term`); with ``include_q_term=False`` the report's
    approximation Eq. (F.8) = Eq. (4.34), ``P [p', q', r']``.

    Parameters
    ----------
    phi, theta : array_like
        Roll and pitch angles, rad.
    p, q, r : array_like
        Body rates, rad/s.
    pdot, qdot, rdot : array_like
        Body angular accelerations, rad/s^2.
    include_q_term : bool
        Keep the second term of Eq. (F.4) (exact; default) or drop it (report, Eq. (F.8)).

    Returns
    -------
    (phidd, thetadd, psidd) : ndarrays, rad/s^2

    Examples
    --------
    Steady coordinated turn (theta = 0, p = 0, constant q, r at bank phi): phi'' = 0.

    >>> import math
    >>> phi = 0.3; w = 0.1
    >>> q, r = w * math.sin(phi), w * math.cos(phi)
    >>> [round(float(x), 12) for x in euler_accelerations(phi, 0.0, 0.0, q, r, 0.0, 0.0, 0.0)]
    [0.0, 0.0, 0.0]
    """
    phi, theta, p, q, r, pdot, qdot, rdot = (
        np.asarray(x, dtype=float) for x in (phi, theta, p, q, r, pdot, qdot, rdot)
    )
    sp, cp = np.sin(phi), np.cos(phi)
    tt, ct = np.tan(theta), np.cos(theta)
    ad = qdot * sp + rdot * cp
    # Eq. (F.8): P times the body accelerations.
    phidd = pdot + ad * tt
    thetadd = qdot * cp - rdot * sp
    psidd = ad / ct
    if include_q_term:
        e1, e2, e3 = euler_q_term(phi, theta, p, q, r)
        phidd, thetadd, psidd = phidd + e1, thetadd + e2, psidd + e3
    return phidd, thetadd, psidd


def euler_accelerations_step(phi, theta, p, q, r, pdot, qdot, rdot, include_q_term=True):
    """Per-sample :func:`euler_accelerations` (floats in, tuple of floats out), Eq. (F.4)."""
    sp, cp = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    tt = st / ct
    ad = qdot * sp + rdot * cp
    phidd = pdot + ad * tt
    thetadd = qdot * cp - rdot * sp
    psidd = ad / ct
    if include_q_term:
        a = q * sp + r * cp
        b = q * cp - r * sp
        phid = p + a * tt
        phidd += tt * b * phid + a / (ct * ct) * b
        thetadd -= a * phid
        psidd += b / ct * phid + st / (ct * ct) * a * b
    return phidd, thetadd, psidd


# --------------------------------------------------------- translation, F.9 - F.12


def body_to_neu(phi, theta, psi):
    """The matrix P^T_B2E of Eq. (F.10): body velocities (u, v, w) to (north, east, up).

    Returns an array of shape ``broadcast(phi, theta, psi).shape + (3, 3)``. Its first two
    rows are those of the body-to-north-east-down direction cosine matrix; the third is the
    negated down row (up is positive).
    """
    phi, theta, psi = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (phi, theta, psi)))
    sf, cf = np.sin(phi), np.cos(phi)
    st, ct = np.sin(theta), np.cos(theta)
    ss, cs = np.sin(psi), np.cos(psi)
    m = np.empty(phi.shape + (3, 3))
    m[..., 0, 0] = ct * cs
    m[..., 0, 1] = sf * st * cs - cf * ss
    m[..., 0, 2] = cf * st * cs + sf * ss
    m[..., 1, 0] = ct * ss
    m[..., 1, 1] = sf * st * ss + cf * cs
    m[..., 1, 2] = cf * st * ss - sf * cs
    m[..., 2, 0] = st
    m[..., 2, 1] = -sf * ct
    m[..., 2, 2] = -cf * ct
    return m


def neu_velocities(phi, theta, psi, u, v, w):
    """North, east and up velocities from body velocities, Eq. (F.9).

    Returns
    -------
    (vn, ve, vu) : ndarrays, the unit of u, v, w (vu = h')
    """
    m = body_to_neu(phi, theta, psi)
    vb = np.stack(np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (u, v, w))), axis=-1)
    out = np.einsum("...ij,...j->...i", m, vb)
    return out[..., 0], out[..., 1], out[..., 2]


def neu_velocities_step(phi, theta, psi, u, v, w):
    """Per-sample :func:`neu_velocities`, Eq. (F.9)."""
    sf, cf = math.sin(phi), math.cos(phi)
    st, ct = math.sin(theta), math.cos(theta)
    ss, cs = math.sin(psi), math.cos(psi)
    vn = ct * cs * u + (sf * st * cs - cf * ss) * v + (cf * st * cs + sf * ss) * w
    ve = ct * ss * u + (sf * st * ss + cf * cs) * v + (cf * st * ss - sf * cs) * w
    vu = st * u - sf * ct * v - cf * ct * w
    return vn, ve, vu


def _t_matrix_times(lib, phi, theta, psi, u, v, w, phid, thetad, psid):
    """T [phi', theta', psi'] with T of Table 4.2 (column 3 = alpha_13, alpha_23, alpha_33).

    ``lib`` is :mod:`numpy` (arrays) or :mod:`math` (floats, the per-sample form).
    """
    sf, cf = lib.sin(phi), lib.cos(phi)
    st, ct = lib.sin(theta), lib.cos(theta)
    ss, cs = lib.sin(psi), lib.cos(psi)
    a11 = v * (cf * st * cs + sf * ss) + w * (cf * ss - sf * st * cs)
    a12 = -u * st * cs + v * sf * ct * cs + w * cf * ct * cs
    a13 = -u * ct * ss - v * (sf * st * ss + cf * cs) + w * (sf * cs - cf * st * ss)
    a21 = v * (cf * st * ss - sf * cs) - w * (cf * cs + sf * st * ss)
    a22 = -u * st * ss + v * sf * ct * ss + w * cf * ct * ss
    a23 = u * ct * cs + v * (sf * st * cs - cf * ss) + w * (sf * ss + cf * st * cs)
    a31 = -v * cf * ct + w * sf * ct
    a32 = u * ct + v * sf * st + w * cf * st
    return (
        a11 * phid + a12 * thetad + a13 * psid,
        a21 * phid + a22 * thetad + a23 * psid,
        a31 * phid + a32 * thetad,
    )


def neu_accelerations(phi, theta, psi, u, v, w, udot, vdot, wdot, phidot, thetadot, psidot):
    """North, east and up accelerations, Eq. (F.12): ``P^T [u', v', w'] + T [phi', theta', psi']``.

    P^T is Eq. (F.10) and T is Table 4.2 (with alpha_13, alpha_23, alpha_33 in its third
    column: the text of Eq. (4.37) misprints them). This is the exact time derivative of
    Eq. (F.9) in a flat (non-rotating) north-east-up frame.

    Parameters
    ----------
    phi, theta, psi : array_like
        Euler angles, rad.
    u, v, w : array_like
        Body velocities.
    udot, vdot, wdot : array_like
        Their time derivatives (body-axis components of d/dt of (u, v, w), not the inertial
        accelerations).
    phidot, thetadot, psidot : array_like
        Euler rates, rad/s (e.g. from :func:`euler_rates`).

    Returns
    -------
    (an, ae, au) : ndarrays; au = h''.
    """
    args = [np.asarray(x, dtype=float) for x in (phi, theta, psi, u, v, w, udot, vdot, wdot,
                                                  phidot, thetadot, psidot)]
    phi, theta, psi, u, v, w, udot, vdot, wdot, phid, thetad, psid = args
    an0, ae0, au0 = neu_velocities(phi, theta, psi, udot, vdot, wdot)
    t1, t2, t3 = _t_matrix_times(np, phi, theta, psi, u, v, w, phid, thetad, psid)
    return an0 + t1, ae0 + t2, au0 + t3


def neu_accelerations_step(phi, theta, psi, u, v, w, udot, vdot, wdot, phidot, thetadot, psidot):
    """Per-sample :func:`neu_accelerations`, Eq. (F.12)."""
    an0, ae0, au0 = neu_velocities_step(phi, theta, psi, udot, vdot, wdot)
    t1, t2, t3 = _t_matrix_times(math, phi, theta, psi, u, v, w, phidot, thetadot, psidot)
    return an0 + t1, ae0 + t2, au0 + t3


# ------------------------------------------------------ latitude, longitude, F.13-F.14


def earth_radii(lat_rad, a_ft=EARTH_A_FT, b_ft=EARTH_B_FT):
    """Meridian radius M and prime-vertical radius N of the ellipsoid at latitude lat.

    ``M = a^2 b^2 / [b^2 + (a^2 - b^2) cos^2 lat]^(3/2)`` (the radius of Eq. (F.13)) and
    ``N = a / sqrt(cos^2 lat + (b^2/a^2) sin^2 lat)`` (Eq. (F.14)), in the unit of a, b.
    """
    lat = np.asarray(lat_rad, dtype=float)
    c2 = np.cos(lat) ** 2
    m = a_ft**2 * b_ft**2 / np.sqrt((b_ft**2 + (a_ft**2 - b_ft**2) * c2) ** 3)
    n = a_ft / np.sqrt(c2 + (1.0 - c2) * b_ft**2 / a_ft**2)
    return m, n


def latlon_accelerations(an, ae, lat_rad, h_ft, vn=None, ve=None, vu=None,
                         a_ft=EARTH_A_FT, b_ft=EARTH_B_FT):
    """Latitude and longitude angular accelerations, Eqs. (F.13)-(F.14), rad/s^2.

    Report's form (velocities not given)::

        lat'' = an / (M + h)                        Eq. (F.13)
        lon'' = ae / ((N + h) cos lat)              Eq. (F.14), corrected

    The report's Eq. (F.14) has ``ae cos(lat) / (N + h)``: longitude rate is east velocity
    over the radius of the parallel, ``(N + h) cos lat``, so cos(lat) divides.

    Exact form (``vn``, ``ve``, ``vu`` given): the time derivatives of ``lat' = vn/(M + h)``
    and ``lon' = ve/((N + h) cos lat)``, including the change of h, M, N and cos(lat)::

        lat'' = [an - lat' (M_lat lat' + h')] / (M + h)
        lon'' = [ae - lon' ((N_lat lat' + h') cos lat - (N + h) sin lat lat')] / ((N + h) cos lat)

    with ``M_lat = dM/dlat``, ``N_lat = dN/dlat`` (computed in closed form).

    Parameters
    ----------
    an, ae : array_like
        North and east accelerations (ft/s^2 with the default constants), Eq. (F.12).
    lat_rad : array_like
        Geodetic latitude, rad.
    h_ft : array_like
        Altitude above the ellipsoid, ft.
    vn, ve, vu : array_like, optional
        North, east and up velocities (ft/s); all three or none.
    a_ft, b_ft : float
        Equatorial and polar radii; default the report's a = 2.092565e7 ft, b = a(1 - f),
        f = 1/298.257.

    Returns
    -------
    (lat_dd, lon_dd) : ndarrays, rad/s^2
    """
    an, ae, lat, h = (np.asarray(x, dtype=float) for x in (an, ae, lat_rad, h_ft))
    m, n = earth_radii(lat, a_ft, b_ft)
    cl = np.cos(lat)
    given = [x is not None for x in (vn, ve, vu)]
    if any(given) and not all(given):
        raise DesignError("vn, ve and vu must be given together (or none of them)")
    if not any(given):
        return an / (m + h), ae / ((n + h) * cl)
    vn, ve, vu = (np.asarray(x, dtype=float) for x in (vn, ve, vu))
    m_lat, n_lat = _radii_derivatives(lat, a_ft, b_ft)
    latd = vn / (m + h)
    lond = ve / ((n + h) * cl)
    latdd = (an - latd * (m_lat * latd + vu)) / (m + h)
    londd = (ae - lond * ((n_lat * latd + vu) * cl - (n + h) * np.sin(lat) * latd)) / ((n + h) * cl)
    return latdd, londd


def _radii_derivatives(lat, a, b):
    # With D = a^2 cos^2 + b^2 sin^2: M = a^2 b^2 D^-3/2, N = a^2 D^-1/2,
    # dD/dlat = (b^2 - a^2) sin(2 lat).
    d = a**2 * np.cos(lat) ** 2 + b**2 * np.sin(lat) ** 2
    dd = (b**2 - a**2) * np.sin(2.0 * lat)
    return -1.5 * a**2 * b**2 * d**-2.5 * dd, -0.5 * a**2 * d**-1.5 * dd


def latlon_accelerations_step(an, ae, lat_rad, h_ft, a_ft=EARTH_A_FT, b_ft=EARTH_B_FT):
    """Per-sample :func:`latlon_accelerations`, report's form, Eqs. (F.13)-(F.14) corrected."""
    cl = math.cos(lat_rad)
    c2 = cl * cl
    m = a_ft * a_ft * b_ft * b_ft / (b_ft * b_ft + (a_ft * a_ft - b_ft * b_ft) * c2) ** 1.5
    n = a_ft / math.sqrt(c2 + (1.0 - c2) * b_ft * b_ft / (a_ft * a_ft))
    return an / (m + h_ft), ae / ((n + h_ft) * cl)


def transport_rate_term(lat_rad, h_ft, vn, ve, vu, a_ft=EARTH_A_FT, b_ft=EARTH_B_FT):
    """The transport-rate term that Eq. (F.12) leaves out, north/east/up components.

    Eq. (F.12) differentiates Eq. (F.9) as if the north-east-up frame were fixed. It turns
    as the aircraft moves over the ellipsoid, at ``w = [lon' cos lat, -lat', -lon' sin lat]``
    (north, east, down) with ``lat' = vn/(M + h)``, ``lon' = ve/((N + h) cos lat)``. When the
    Euler rates come from body rates relative to the Earth (as JSBSim's
    ``velocities/p-rad_sec``), the rate of change of the north/east/up velocity components
    is ``Eq. (F.12) - w x v``; this function returns ``w x v`` in north, east, up
    components. Its size is about V^2/R (0.027 ft/s^2 at 750 ft/s).

    Returns
    -------
    (cn, ce, cu) : ndarrays, the unit of the velocities per second
    """
    lat, h, vn, ve, vu = (np.asarray(x, dtype=float) for x in (lat_rad, h_ft, vn, ve, vu))
    m, n = earth_radii(lat, a_ft, b_ft)
    latd = vn / (m + h)
    lond = ve / ((n + h) * np.cos(lat))
    wn, we, wd = lond * np.cos(lat), -latd, -lond * np.sin(lat)
    vd = -vu
    # w x v in NED, then the down component negated for up.
    cn = we * vd - wd * ve
    ce = wd * vn - wn * vd
    cd = wn * ve - we * vn
    return cn, ce, -cd
