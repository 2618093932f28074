#!/usr/bin/env python
"""Gain-scheduled against fixed state-space prediction in a JSBSim approach (speed and flap changes).

Issue 14 item 21. The aircraft (default the 737) is trimmed and linearised
(:func:`delaycomp.sim.scheduling.linearized_conditions`: ``JSBSimAircraft.linear_model('roll', 4)``,
``fcs/aileron-cmd-norm -> attitude/phi-rad``, 4th order) at the conditions of an approach
profile (speed decreasing, flaps going down); :func:`delaycomp.scheduled.scheduled_predictor` tabulates the reference-model
predictor over the dynamic pressure ``aero/qbar-psf`` of those trims. Then one run
flies the approach: speed held by pitch (elevator) on a decreasing target, flaps
extended at the profile's speeds, throttle reduced from its trim to 40 % of it; the roll axis tracks a
random multi-sine bank command through a proportional-derivative roll controller.
Every frame records ``phi``, its Euler rate and acceleration (as the simulation does),
the aileron command (relative to trim) and qbar.

Both predictors run over the record through the Rust core, causally, frame by frame:
* ``fixed``: ``state_space_coeff`` designed at one condition (``--fixed-condition``,
  default the first);
* ``scheduled``: ``state_space_scheduled`` with qbar as its fifth input.
The predicted ``phi(k + n)`` (n = t_d / T) is compared with the recorded future:
RMSE and the error index E of Eq. (5.1) (``sum (y_p(k) - y(k+n))^2``), over the whole
approach and per flap segment, beside the uncompensated error (``y(k)`` for
``y(k+n)``). The control u fed to both is the command applied since the last frame,
as in the simulation loop (``delaycomp.sim.loop``).

Usage: ``.venv/bin/python scripts/scheduled_approach.py [--aircraft 737] [--delay-ms 200]
[--duration-s 300] [--seed 1] [--json] [--plot docs/figures/scheduled/approach.png]``
(about a minute). Results: docs/scheduled.md.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

#: Approach profile of each aircraft: (calibrated airspeed kt, flap command 0..1), in order.
PROFILES = {
    "c172p": [(110.0, 0.0), (95.0, 0.0), (85.0, 1 / 3), (75.0, 2 / 3), (65.0, 1.0)],
    "737": [(220.0, 0.0), (190.0, 0.125), (170.0, 0.25), (150.0, 0.5), (140.0, 1.0)],
}
ALTITUDE_FT = {"c172p": 4000.0, "737": 4000.0}


def bank_command(t, rng):
    """A random sum of sines, +-0.35 rad peak, 0.05-0.5 Hz (a bank-tracking task)."""
    f = np.array([0.05, 0.11, 0.19, 0.31, 0.47])
    a = np.array([0.12, 0.09, 0.06, 0.04, 0.03]) * 1.4
    ph = rng.uniform(0, 2 * np.pi, f.size)
    return (a[None, :] * np.sin(2 * np.pi * f[None, :] * t[:, None] + ph[None, :])).sum(axis=1)


def speed_target(t, profile, duration_s):
    """Target airspeed: the first speed for 20 s, then a linear ramp to the last by duration - 30 s."""
    v0, v1 = profile[0][0], profile[-1][0]
    t0, t1 = 20.0, max(21.0, duration_s - 30.0)
    return np.where(t < t0, v0, np.where(t > t1, v1, v0 + (v1 - v0) * (t - t0) / (t1 - t0)))


def flaps_for(v, profile):
    """Flap command of the profile's condition nearest in speed."""
    speeds = np.array([p[0] for p in profile])
    return profile[int(np.argmin(np.abs(speeds - v)))][1]


def fly(name, profile, altitude_ft, frame_s, duration_s, seed):
    """The approach: returns dict of per-frame arrays (t, phi, dphi, ddphi, u, qbar, vc, flaps, h)."""
    from delaycomp.sim.aircraft import JSBSimAircraft

    rng = np.random.default_rng(seed)
    n = int(round(duration_s / frame_s))
    t = np.arange(n) * frame_s
    phi_cmd = bank_command(t, rng)
    v_ref = speed_target(t, profile, duration_s)
    speed0, flaps0 = profile[0]
    ac = JSBSimAircraft(name, frame_s=frame_s, altitude_ft=altitude_ft, speed_kts=speed0, flaps=flaps0,
                        track_lateral=False).start()
    fdm = ac.fdm
    theta0 = ac.trim["theta_rad"]
    engines = [p for p in ("fcs/throttle-cmd-norm[0]", "fcs/throttle-cmd-norm[1]") if fdm.get_property_manager().hasNode(p)]
    thr0 = [float(fdm[p]) for p in engines]
    v0, v1 = profile[0][0], profile[-1][0]
    qbar, vc, flaps, h, u_roll = (np.empty(n) for _ in range(5))
    flap_now = flaps0
    theta_i = 0.0
    for k in range(n):
        phi, dphi, theta, dtheta = ac.observe()
        qbar[k], vc[k], h[k] = fdm["aero/qbar-psf"], fdm["velocities/vc-kts"], fdm["position/h-sl-ft"]
        want = flaps_for(v_ref[k], profile)
        if want != flap_now:
            fdm["fcs/flap-cmd-norm"] = want
            flap_now = want
        flaps[k] = flap_now
        # Power back to 40 % of its trim as the target speed falls: the aircraft descends.
        for p, t0 in zip(engines, thr0):
            fdm[p] = t0 * (1.0 - 0.6 * (v0 - v_ref[k]) / (v0 - v1))
        # Speed by pitch: too fast -> nose up (0.6 deg per kt, limited), PI on theta.
        theta_cmd = theta0 + math.radians(float(np.clip(0.6 * (vc[k] - v_ref[k]), -8.0, 12.0)))
        e_th = theta_cmd - theta
        theta_i = float(np.clip(theta_i + e_th * frame_s, -0.5, 0.5))
        u_pitch = 1.5 * e_th + 0.6 * theta_i - 0.4 * dtheta
        # Bank tracking: PD on phi.
        u_r = 0.6 * (phi_cmd[k] - phi) - 0.25 * dphi
        applied_roll, _ = ac.act(float(np.clip(u_r, -0.6, 0.6)), float(np.clip(u_pitch, -0.8, 0.8)))
        u_roll[k] = applied_roll
    phi, dphi, ddphi = ac.history()["roll"]
    return {"t": t, "phi": phi, "dphi": dphi, "ddphi": ddphi, "u": u_roll, "qbar": qbar, "vc": vc,
            "flaps": flaps, "h": h, "phi_cmd": phi_cmd}


def errors(y_p, y, n, start):
    """RMSE and E of y_p(k) against y(k + n), k >= start."""
    e = y_p[start:-n] - y[start + n:]
    return {"rmse_rad": float(np.sqrt(np.mean(e**2))), "E": float(np.dot(e, e)), "frames": int(e.size)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--aircraft", default="737", choices=sorted(PROFILES))
    ap.add_argument("--delay-ms", type=float, default=200.0)
    ap.add_argument("--duration-s", type=float, default=300.0)
    ap.add_argument("--frame-s", type=float, default=1 / 60)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--integral-leak-s", type=float, default=None,
                    help="leak both predictors' integrals with this time constant (default none)")
    ap.add_argument("--fixed-condition", type=int, default=0,
                    help="index of the profile condition the fixed predictor is designed at (default 0, the first)")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--plot", type=Path, default=None, help="write a figure (PNG) of the run and the errors")
    args = ap.parse_args(argv)

    from delaycomp.sim.scheduling import linearized_conditions, scheduled_design
    from delaycomp.statespace import reference_model_predictor
    from delaycomp import filters

    profile = PROFILES[args.aircraft]
    alt = ALTITUDE_FT[args.aircraft]
    T = args.frame_s
    td = args.delay_ms / 1e3
    n = int(round(td / T))
    conds = linearized_conditions(args.aircraft, profile, alt, "roll", 4, "aero/qbar-psf", T)
    points = [(c.schedule_value, c.num, c.den, {"speed_kts": c.speed_kts, "flaps": c.flaps, "qbar_psf": c.schedule_value})
              for c in conds]
    sched = scheduled_design(conds, td, T, "aero/qbar-psf")
    if not 0 <= args.fixed_condition < len(points):
        ap.error(f"--fixed-condition must be in 0..{len(points) - 1}")
    fp = points[args.fixed_condition]
    fixed_design = reference_model_predictor((fp[1], fp[2]), td, T).design("coeff")
    if args.integral_leak_s:
        fixed_design["integral_leak_s"] = args.integral_leak_s
    fixed = filters.StateSpaceCoefficients._from_design(fixed_design)
    scheduled = sched.to_filter(integral_leak_s=args.integral_leak_s)

    run = fly(args.aircraft, profile, alt, T, args.duration_s, args.seed)
    y, dy, ddy = run["phi"], run["dphi"], run["ddphi"]
    u_prev = np.concatenate([[0.0], run["u"][:-1]])
    yp_fixed = fixed.process(y, dy, ddy, u_prev)
    yp_sched = scheduled.process(y, dy, ddy, u_prev, run["qbar"])
    start = int(round(5.0 / T))
    results = {
        "aircraft": args.aircraft,
        "delay_ms": args.delay_ms,
        "frames_ahead": n,
        "duration_s": args.duration_s,
        "seed": args.seed,
        "integral_leak_s": args.integral_leak_s,
        "fixed_condition": fp[3],
        "conditions": [p[3] for p in points],
        "qbar_range_psf": [float(run["qbar"].min()), float(run["qbar"].max())],
        "airspeed_range_kts": [float(run["vc"].min()), float(run["vc"].max())],
        "altitude_range_ft": [float(run["h"].min()), float(run["h"].max())],
        "whole": {
            "none": errors(y, y, n, start),
            "fixed": errors(yp_fixed, y, n, start),
            "scheduled": errors(yp_sched, y, n, start),
        },
        "segments": [],
    }
    # Per flap segment (the conditions the run passes through).
    edges = np.flatnonzero(np.diff(run["flaps"])) + 1
    bounds = [start, *[int(e) for e in edges if e > start], y.size - n]
    for a, b in zip(bounds[:-1], bounds[1:]):
        if b - a < n + 60:
            continue
        seg = slice(a, b)
        results["segments"].append({
            "flaps": float(run["flaps"][a]),
            "t_s": [float(run["t"][a]), float(run["t"][b - 1])],
            "vc_kts": [float(run["vc"][seg].min()), float(run["vc"][seg].max())],
            "qbar_psf": [float(run["qbar"][seg].min()), float(run["qbar"][seg].max())],
            "none": _seg(y, y, n, a, b),
            "fixed": _seg(yp_fixed, y, n, a, b),
            "scheduled": _seg(yp_sched, y, n, a, b),
        })
    if args.plot:
        _plot(args.plot, run, yp_fixed, yp_sched, n, results)
        results["figure"] = str(args.plot)
    if args.json:
        print(json.dumps(results, indent=1))
        return 0
    print(f"{args.aircraft}: approach {args.duration_s:g} s, t_d = {args.delay_ms:g} ms ({n} frames), seed {args.seed}")
    print("design conditions (speed kt, flaps, qbar psf): "
          + "; ".join(f"{c['speed_kts']:g}, {c['flaps']:.2f}, {c['qbar_psf']:.1f}" for c in results["conditions"]))
    print(f"run: airspeed {results['airspeed_range_kts'][0]:.1f}-{results['airspeed_range_kts'][1]:.1f} kt, "
          f"qbar {results['qbar_range_psf'][0]:.1f}-{results['qbar_range_psf'][1]:.1f} psf, "
          f"altitude {results['altitude_range_ft'][0]:.0f}-{results['altitude_range_ft'][1]:.0f} ft")
    fc = results["fixed_condition"]
    print(f"fixed predictor designed at {fc['speed_kts']:g} kt, flaps {fc['flaps']:.2f} (qbar {fc['qbar_psf']:.1f} psf); "
          "scheduled over qbar, clamped outside the table")
    w = results["whole"]
    print(f"{'segment':28s} {'none RMSE':>10s} {'fixed RMSE':>11s} {'sched RMSE':>11s} {'fixed E':>10s} {'sched E':>10s}")
    print(f"{'whole approach':28s} {w['none']['rmse_rad']:10.3e} {w['fixed']['rmse_rad']:11.3e} "
          f"{w['scheduled']['rmse_rad']:11.3e} {w['fixed']['E']:10.3e} {w['scheduled']['E']:10.3e}")
    for s in results["segments"]:
        label = f"flaps {s['flaps']:.2f}, {s['vc_kts'][1]:.0f}-{s['vc_kts'][0]:.0f} kt"
        print(f"{label:28s} {s['none']['rmse_rad']:10.3e} {s['fixed']['rmse_rad']:11.3e} "
              f"{s['scheduled']['rmse_rad']:11.3e} {s['fixed']['E']:10.3e} {s['scheduled']['E']:10.3e}")
    print("RMSE in rad of the predicted phi(k+n) against the recorded one; E = sum of squares (Eq. (5.1)).")
    return 0


def _seg(y_p, y, n, a, b):
    e = y_p[a:b] - y[a + n:b + n]
    return {"rmse_rad": float(np.sqrt(np.mean(e**2))), "E": float(np.dot(e, e)), "frames": int(e.size)}


def _plot(path, run, yp_fixed, yp_sched, n, results):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    t, y = run["t"], run["phi"]
    fig = Figure(figsize=(10, 8), constrained_layout=True)
    ax = fig.subplots(3, 1, sharex=True)
    ax[0].plot(t, run["vc"], label="airspeed (kt)")
    ax[0].plot(t, run["qbar"], label="qbar (psf)")
    ax[0].plot(t, 100 * run["flaps"], label="flaps (%)")
    ax[0].legend(fontsize=8)
    ax[0].set_title(f"{results['aircraft']} approach: flight condition")
    ax[1].plot(t, np.degrees(y), label="phi")
    ax[1].set_ylabel("phi (deg)")
    ax[1].set_title("bank angle")
    ef = np.full(t.size, np.nan)
    es = np.full(t.size, np.nan)
    ef[n:] = yp_fixed[:-n] - y[n:]
    es[n:] = yp_sched[:-n] - y[n:]
    fc = results["fixed_condition"]
    ax[2].plot(t, np.degrees(ef), lw=0.8, label=f"fixed (designed at {fc['speed_kts']:g} kt, flaps {fc['flaps']:.2f})")
    ax[2].plot(t, np.degrees(es), lw=0.8, label="scheduled (qbar)")
    ax[2].set_ylabel("prediction error (deg)")
    ax[2].set_xlabel("time (s)")
    ax[2].legend(fontsize=8)
    ax[2].set_title(f"error of the predicted phi(t + {results['delay_ms']:g} ms)")
    for a in ax:
        a.grid(True, alpha=0.3)
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    sys.exit(main())
