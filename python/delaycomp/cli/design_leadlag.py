"""`delaycomp design leadlag`: lead/lag by Crane, modified Crane, Ricard or the
crossover design (Sec. 3.1)."""

from ._common import UsageError, positive_float, print_json

__all__ = ["register"]


def register(dsub):
    """Add `design leadlag`."""
    from ._common import deprecated_alias

    p = dsub.add_parser(
        "leadlag",
        help="lead/lag k(tau_n s+1)/(tau_d s+1) by Crane, modified Crane, Ricard or crossover design",
        description="Design a lead/lag filter (Sec. 3.1). Methods: 'crane' (Eq. (3.6); it has no "
        "phase-lead solution, which is reported), 'crane-modified' (Eq. (3.7) with --eta), 'ricard' "
        "(--tau-d-s given), 'crossover' (Eqs. (3.3)-(3.5), k for unity gain at w_c). With --frame-s the "
        "JSON also carries the discrete filter of Eq. (3.8) and loads as kind 'leadlag'.",
    )
    p.add_argument(
        "--method", choices=["crane", "crane-modified", "ricard", "crossover"], default="crane-modified"
    )
    p.add_argument("--delay-s", dest="delay", type=positive_float, required=True, metavar="S",
                   help="delay t_d in seconds (tau_n = t_d)")
    p.add_argument("--wc-rad-s", dest="wc", type=positive_float, metavar="RAD_S",
                   help="estimated crossover frequency in rad/s (not for ricard)")
    p.add_argument("--eta", type=float, default=0.5, help="modified Crane's coefficient in (0, 1), default 0.5")
    p.add_argument("--tau-d-s", dest="tau_d", type=positive_float, metavar="S",
                   help="Ricard's denominator time constant in seconds")
    p.add_argument("--unity-at-wc", action="store_true", help="choose k for unity magnitude at w_c (default k = 1)")
    p.add_argument(
        "--frame-s", dest="frame", type=positive_float, default=1 / 60, metavar="S", help="frame time in seconds for the discrete filter (default 1/60)"
    )
    p.add_argument("--discretization", choices=["tustin", "matched"], default="tustin")
    p.add_argument("--json", action="store_true", help="print the design as one JSON object")
    for old, new in (("--delay", "--delay-s"), ("--wc", "--wc-rad-s"), ("--tau-d", "--tau-d-s"), ("--frame", "--frame-s")):
        deprecated_alias(p, old, new)
    p.set_defaults(func=_run)


def _run(args):
    from .. import leadlag

    gain = "wc" if args.unity_at_wc else "unity"
    if args.method in ("crane", "crane-modified", "crossover") and args.wc is None:
        raise UsageError(f"--method {args.method} needs --wc-rad-s")
    if args.method == "ricard":
        if args.tau_d is None:
            raise UsageError("--method ricard needs --tau-d-s")
        d = leadlag.ricard(args.delay, args.tau_d)
    elif args.method == "crane":
        d = leadlag.crane(args.delay, args.wc, gain=gain)
    elif args.method == "crane-modified":
        d = leadlag.crane_modified(args.delay, args.wc, args.eta, gain=gain)
    else:
        d = leadlag.crossover_design(args.delay, args.wc)
    b, a = leadlag.discretize_leadlag(d.tau_n, d.tau_d, args.frame, k=d.k, method=args.discretization)
    out = {
        "kind": "leadlag",
        "format_version": 1,
        "method": d.method,
        "tau_n": d.tau_n,
        "tau_d": d.tau_d,
        "k": d.k,
        "w_m": d.w_m,
        "phi_m_deg": d.phi_m_deg,
        "delay_s": d.delay_s,
        "wc_rad_s": d.wc_rad_s,
        "eta": d.eta,
        "frame_s": args.frame,
        "discretization": args.discretization,
        "b": b.tolist(),
        "a": a.tolist(),
    }
    if args.json:
        print_json(out)
    else:
        print(f"lead/lag ({d.method}), t_d = {d.delay_s} s")
        print(f"  tau_n = {d.tau_n:.4f} s, tau_d = {d.tau_d:.4f} s, k = {d.k:.4f}")
        print(f"  w_m = {d.w_m:.4f} rad/s, phi_m = {d.phi_m_deg:.2f} deg")
        print(f"  discrete ({args.discretization}, T = {args.frame:.5f} s): b = {b.tolist()}, a = {a.tolist()}")
    return 0
