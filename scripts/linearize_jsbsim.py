#!/usr/bin/env python
"""Linearise JSBSim's 737 at cruise_init and write the reference-model package data.

Writes ``python/delaycomp/data/refmodels.json`` (read by :mod:`delaycomp.refmodels`):

* ``linear_models["737"]``: the 12-state A, B, C, D of ``jsbsim.FGLinearization`` with the
  state, input and output names and units, the trim point x0, u0 and the trim procedure;
* ``models``: SISO reference models taken from it,
  ``737-roll-full`` / ``737-pitch-full`` (DaCmd -> Phi, DeCmd -> Theta, the navigation modes
  split off and the numerically uncontrollable or unobservable modes removed), and
  ``737-roll`` / ``737-pitch`` (4th order in the form of Eq. (4.31), numerator of degree 2:
  roll by square-root balanced truncation, pitch by modal truncation with a least-squares
  numerator, where balanced truncation fails; every candidate's error is in ``reductions``).

Trim procedure (docs/refmodels.md): load the 737, ``disable_input()`` (no sockets),
``load_ic("cruise_init")``, dt = 1/120 s,
``run_ic()``, ``propulsion/engine[i]/set-running = 1``, one ``run()``, then
``simulation/do_simple_trim = 1`` (full trim). Takes about a second.

Usage: ``.venv/bin/python scripts/linearize_jsbsim.py [-o PATH] [--check]``; ``--check``
compares a fresh linearisation with the existing file and exits 1 if they differ.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "python" / "delaycomp" / "data" / "refmodels.json"

DT_S = 1.0 / 120.0
#: Eigenvalues below this magnitude are navigation modes (lat, lon, altitude, heading drift).
W_SLOW_RAD_S = 1e-4
#: Relative Hankel singular value below which a mode counts as uncontrollable/unobservable.
HSV_REL_TOL = 1e-7
#: Plain balanced truncation is kept if its relative error over the band is below this.
BT_ACCEPT_REL = 1e-3
#: Band of the frequency-response checks.
BAND_RAD_S = (0.1, 10.0)

CHANNELS = {
    "roll": ("DaCmd", "Phi", "fcs/aileron-cmd-norm", "attitude/phi-rad"),
    "pitch": ("DeCmd", "Theta", "fcs/elevator-cmd-norm", "attitude/theta-rad"),
}


def trim_737(dt_s=DT_S):
    """Trimmed FGFDMExec of the 737 at cruise_init (engines running, full trim)."""
    import jsbsim

    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.load_model("737")
    # The 737 definition declares a telnet input on TCP port 5137 (all interfaces) and a
    # UDP input on 5139, opened by run_ic(); nothing here needs them.
    fdm.disable_input()
    fdm.load_ic("cruise_init", True)
    fdm.set_dt(dt_s)
    fdm.run_ic()
    fdm["propulsion/engine[0]/set-running"] = 1
    fdm["propulsion/engine[1]/set-running"] = 1
    fdm.run()
    fdm["simulation/do_simple_trim"] = 1
    return fdm


def freq_resp(A, B, C, D, w):
    """SISO C (jwI - A)^-1 B + D at the frequencies w (direct solves, no polynomials)."""
    n = A.shape[0]
    out = np.empty(len(w), complex)
    for i, wi in enumerate(w):
        out[i] = (C @ np.linalg.solve(1j * wi * np.eye(n) - A, B)).item() + D.item()
    return out


def refit_numerator(den, w, h, num_degree):
    """Least-squares numerator of degree num_degree for fixed poles den, relative error:
    minimise sum_k |N(jw_k) / (D(jw_k) h_k) - 1|^2 (linear in the coefficients of N)."""
    s = 1j * w
    basis = np.stack([s**k for k in range(num_degree, -1, -1)], axis=1)
    m = basis / (np.polyval(den, s) * h)[:, None]
    lhs = np.vstack([m.real, m.imag])
    rhs = np.concatenate([np.ones(len(w)), np.zeros(len(w))])
    coef, *_ = np.linalg.lstsq(lhs, rhs, rcond=None)
    return coef


def modal_units(A):
    """Eigenvalues of A grouped as real modes and complex pairs: list of (size, [lambda])."""
    lam = np.linalg.eigvals(A)
    units, used = [], np.zeros(len(lam), bool)
    for i, x in enumerate(lam):
        if used[i]:
            continue
        used[i] = True
        if abs(x.imag) <= 1e-10 * max(1.0, abs(x)):
            units.append((1, [x.real]))
        else:
            j = [k for k in range(len(lam)) if not used[k]]
            k = min(j, key=lambda k: abs(lam[k] - np.conj(x)))
            used[k] = True
            units.append((2, [x, np.conj(x)]))
    return units


def _band_errors(num, den, w, h_ref):
    h = np.polyval(num, 1j * w) / np.polyval(den, 1j * w)
    return (float(np.max(np.abs(h - h_ref) / np.abs(h_ref))),
            float(np.max(np.abs(np.angle(h / h_ref, deg=True)))))


def reduce_channel(A, B, C, order=4):
    """Reference models of one SISO channel: the minimal fast part, and a reduction to
    ``order`` with relative degree 2 (numerator degree order - 2, Eq. (4.31) form).

    Candidates for the reduction, the one with the smallest relative error over
    BAND_RAD_S is kept (all are recorded):
    ``balanced-truncation``: square-root BT, the s^(order-1) numerator term C_r B_r set to 0;
    ``balanced-truncation+ls``: the BT poles, numerator refitted by least squares over the band;
    ``modal-truncation+ls``: drop whole modes (real or complex pairs) of the minimal model,
    the set that leaves the smallest band error, numerator refitted by least squares.
    """
    import itertools

    import control
    from scipy.signal import ss2tf

    from delaycomp.refmodels import balanced_truncation, split_slow_modes

    (af, bf, cf), (as_, bs, cs) = split_slow_modes(A, B, C, W_SLOW_RAD_S)
    w = np.logspace(math.log10(BAND_RAD_S[0]), math.log10(BAND_RAD_S[1]), 200)
    zero = np.zeros((1, 1))
    h_full = freq_resp(A, B, C, zero, w)
    h_slow = freq_resp(as_, bs, cs, zero, w) if as_.size else np.zeros_like(h_full)
    fast = control.ss(af, bf, cf, 0)
    _, hsv = balanced_truncation(fast, 1)
    n_min = int(np.sum(hsv > HSV_REL_TOL * hsv[0]))

    def tf_of(sys_):
        num, den = ss2tf(sys_.A, sys_.B, sys_.C, sys_.D)
        num = np.atleast_1d(np.squeeze(num)).astype(float)
        n = len(den) - 1
        return np.concatenate([np.zeros(n + 1 - num.size), num]), np.asarray(den, float) / den[0]

    def clean(num):
        num = np.where(np.abs(num) < 1e-13 * np.max(np.abs(num)), 0.0, num)
        return np.trim_zeros(num, "f")

    minimal, _ = balanced_truncation(fast, n_min)
    num_min, den_min = tf_of(minimal)
    # The first Markov parameter C B is zero for an attitude output in the 12-state model;
    # the fast part's is minus the slow part's (-9e-6 for roll: the heading drift mode).
    # Zeroing it keeps relative degree 2 and moves the fast part toward the 12-state model.
    num_min[:2] = 0.0
    num_min = clean(num_min)
    candidates = {}
    red, _ = balanced_truncation(fast, order)
    num_bt, den_bt = tf_of(red)
    dropped = float(num_bt[1])
    num_bt[:2] = 0.0
    candidates["balanced-truncation"] = (clean(num_bt), den_bt, {"dropped_s3_coef": dropped})
    candidates["balanced-truncation+ls"] = (
        refit_numerator(den_bt, w, h_full, order - 2), den_bt, {})
    units = modal_units(minimal.A)
    best = None
    for k in range(1, len(units) + 1):
        for drop in itertools.combinations(range(len(units)), k):
            if sum(units[i][0] for i in drop) != n_min - order:
                continue
            lam = [x for i, u in enumerate(units) if i not in drop for x in u[1]]
            den = np.real(np.poly(lam))
            num = refit_numerator(den, w, h_full, order - 2)
            err = _band_errors(num, den, w, h_full)[0]
            if best is None or err < best[0]:
                best = (err, num, den, [complex(x).__repr__() for i in drop for x in units[i][1]])
    if best is not None:
        candidates["modal-truncation+ls"] = (best[1], best[2], {"dropped_modes": best[3]})
    report = {}
    for name, (num, den, extra) in candidates.items():
        e, ph = _band_errors(num, den, w, h_full)
        report[name] = {"max_rel_error_band": e, "max_phase_error_deg_band": ph, **extra}
    # Plain balanced truncation where it is good enough (the roll axis), else the candidate
    # with the smallest band error (the pitch axis: its fifth Hankel singular value, of the
    # height mode, is not small against |G| in the band, and BT's error there is ~100%).
    if report["balanced-truncation"]["max_rel_error_band"] <= BT_ACCEPT_REL:
        chosen = "balanced-truncation"
    else:
        chosen = min(report, key=lambda k: report[k]["max_rel_error_band"])
    num_r, den_r, _ = candidates[chosen]
    e_min, ph_min = _band_errors(num_min, den_min, w, h_full)
    models = {
        "full": {"num": num_min.tolist(), "den": den_min.tolist(), "order": n_min,
                 "max_rel_error_band": e_min, "max_phase_error_deg_band": ph_min},
        "reduced": {"num": np.asarray(num_r, float).tolist(), "den": den_r.tolist(),
                    "order": order, "method": chosen, **report[chosen]},
    }
    info = {
        "n_slow_modes": int(as_.shape[0]),
        "slow_eigenvalues": [complex(x).__repr__() for x in np.linalg.eigvals(as_)] if as_.size else [],
        "slow_part_max_rel_band": float(np.max(np.abs(h_slow) / np.abs(h_full))),
        "hankel_singular_values": hsv.tolist(),
        "minimal_order": n_min,
        "bt_error_bound_order4": float(2 * np.sum(hsv[order:n_min])),
        "candidates": report,
        "chosen": chosen,
    }
    return models, info


def build(dt_s=DT_S):
    import jsbsim

    fdm = trim_737(dt_s)
    trim_props = {
        p: float(fdm[p])
        for p in (
            "attitude/phi-rad", "attitude/theta-rad", "attitude/psi-rad",
            "velocities/vt-fps", "velocities/vc-kts", "position/h-sl-ft", "aero/alpha-rad",
            "fcs/throttle-cmd-norm", "fcs/elevator-cmd-norm", "fcs/pitch-trim-cmd-norm",
            "fcs/aileron-cmd-norm", "fcs/rudder-cmd-norm",
            "accelerations/udot-ft_sec2", "accelerations/wdot-ft_sec2",
            "accelerations/qdot-rad_sec2",
        )
    }
    lin = jsbsim.FGLinearization(fdm)
    A, B, C, D = (np.asarray(m, float) for m in lin.state_space)
    x_names, u_names, y_names = list(lin.x_names), list(lin.u_names), list(lin.y_names)
    models = {}
    reductions = {}
    for axis, (u_name, y_name, u_prop, y_prop) in CHANNELS.items():
        j, i = u_names.index(u_name), y_names.index(y_name)
        ms, info = reduce_channel(A, B[:, [j]], C[[i], :])
        reductions[f"737-{axis}"] = info
        base = (
            f"JSBSim {jsbsim.__version__} 737 trimmed at cruise_init (30,000 ft, 750 ft/s, "
            f"full trim), jsbsim.FGLinearization 12-state model, input {u_name} "
            f"({u_prop}), output {y_name} ({y_prop}); {info['n_slow_modes']} navigation "
            f"modes (|lambda| < {W_SLOW_RAD_S:g} rad/s) split off"
        )
        full, red = ms["full"], ms["reduced"]
        models[f"737-{axis}-full"] = {
            "num": full["num"], "den": full["den"],
            "description": f"737 {axis}: {u_prop} -> {y_prop} (per unit norm command), cruise",
            "source": base + f"; minimal part, order {full['order']} (Hankel singular values "
            f"> {HSV_REL_TOL:g} of the largest), by balanced truncation; max relative error "
            f"vs the 12-state model over {BAND_RAD_S[0]}-{BAND_RAD_S[1]} rad/s: "
            f"{full['max_rel_error_band']:.2e}",
        }
        models[f"737-{axis}"] = {
            "num": red["num"], "den": red["den"],
            "description": f"737 {axis}: {u_prop} -> {y_prop} (per unit norm command), cruise, "
            f"4th order",
            "source": base + f"; reduced to order 4 by {red['method']} (numerator of "
            f"degree 2, the Eq. (4.31) form; see docs/refmodels.md); max relative error vs "
            f"the 12-state model over {BAND_RAD_S[0]}-{BAND_RAD_S[1]} rad/s: "
            f"{red['max_rel_error_band']:.2e}",
        }
        info["models"] = ms
    return {
        "generator": "scripts/linearize_jsbsim.py",
        "jsbsim_version": jsbsim.__version__,
        "models": models,
        "reductions": reductions,
        "linear_models": {
            "737": {
                "A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "D": D.tolist(),
                "state_names": x_names, "input_names": u_names, "output_names": y_names,
                "state_units": list(lin.x_units), "input_units": list(lin.u_units),
                "output_units": list(lin.y_units),
                "x0": np.asarray(lin.x0, float).tolist(), "u0": np.asarray(lin.u0, float).tolist(),
                "trim": {
                    "aircraft": "737", "initial_condition": "cruise_init", "dt_s": dt_s,
                    "procedure": "load_model('737'); disable_input(); load_ic('cruise_init', True); "
                    "set_dt(dt); "
                    "run_ic(); propulsion/engine[0..1]/set-running = 1; run(); "
                    "simulation/do_simple_trim = 1 (full trim)",
                    "properties": trim_props,
                },
            }
        },
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", type=Path, default=DEFAULT_OUT)
    ap.add_argument("--check", action="store_true",
                    help="compare with the existing file instead of writing it")
    # FGFDMExec prints a banner to stdout; keep it off the summary when piped.
    args = ap.parse_args(argv)
    data = build()
    if args.check:
        old = json.loads(args.output.read_text())
        a_new = np.array(data["linear_models"]["737"]["A"])
        a_old = np.array(old["linear_models"]["737"]["A"])
        diff = float(np.max(np.abs(a_new - a_old)))
        print(f"max |A_new - A_file| = {diff:.3g}")
        return 0 if diff <= 1e-9 * max(1.0, float(np.max(np.abs(a_old)))) else 1
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(data, indent=1) + "\n")
    for name, m in data["models"].items():
        print(f"{name}: order {len(m['den']) - 1}\n  num {m['num']}\n  den {m['den']}")
    for name, r in data["reductions"].items():
        print(f"{name}: HSV {np.array2string(np.array(r['hankel_singular_values']), precision=3)}")
        print(f"  slow part max rel (band) {r['slow_part_max_rel_band']:.2e}, "
              f"BT bound (order 4) {r['bt_error_bound_order4']:.2e}, chosen {r['chosen']}")
        for label, c in r["candidates"].items():
            print(f"  {label}: max rel err {c['max_rel_error_band']:.2e}, "
                  f"phase {c['max_phase_error_deg_band']:.2e} deg")
        full = r["models"]["full"]
        print(f"  minimal order {full['order']}: max rel err {full['max_rel_error_band']:.2e}")
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
