"""`delaycomp design mcfarland`: McFarland's sinusoidal tuning, Eqs. (3.14)-(3.16)."""

import math

from ._common import positive_float, print_json

__all__ = ["register"]


def register(dsub):
    """Add `design mcfarland`."""
    from ._common import deprecated_alias

    p = dsub.add_parser(
        "mcfarland",
        help="McFarland predictor by sinusoidal tuning, Eqs. (3.14)-(3.16)",
        description="Design y_p(k) = y(k) + b0 v(k) + b1 v(k-1) + b2 v(k-2) (Eq. (3.11)) by "
        "McFarland's sinusoidal tuning. --json prints a design that delaycomp.load_filter and "
        "C's dc_filter_new load (kind 'mcfarland', key 'b').",
    )
    p.add_argument("--delay-s", dest="delay", type=positive_float, required=True, metavar="S",
                   help="prediction time t_d in seconds")
    p.add_argument("--frame-s", dest="frame", type=positive_float, required=True, metavar="S",
                   help="frame time T in seconds")
    p.add_argument(
        "--w0-rad-s", dest="w0", metavar="RAD_S",
        type=positive_float,
        default=6 * math.pi,
        help="pass-band edge in rad/s, w0*T < pi; '6*pi' is accepted (default 6*pi = 18.84956, the "
        "value that reproduces the report's coefficients)",
    )
    p.add_argument("--json", action="store_true", help="print the design as one JSON object")
    for old, new in (("--delay", "--delay-s"), ("--frame", "--frame-s"), ("--w0", "--w0-rad-s")):
        deprecated_alias(p, old, new)
    p.set_defaults(func=_run)


def _run(args):
    from ..mcfarland import sinusoidal_tuning

    d = sinusoidal_tuning(args.delay, args.frame, args.w0)
    design = d.to_dict()
    design["format_version"] = 1
    if args.json:
        print_json(design)
    else:
        print(f"McFarland, t_d = {d.delay_s} s, T = {d.frame_s} s, w0 = {d.w0_rad_s:.4f} rad/s")
        for i, b in enumerate(d.b):
            print(f"  b{i} = {b: .6f} s")
        print(f"  sum = {sum(d.b):.6f} s (= t_d, Eq. (3.12))")
    return 0
