"""`delaycomp delay`: asynchronous transfer delay (Eqs. (2.13)-(2.14)) and a
simulator's delay budget (Sec. 2.2)."""

from ._common import positive_float, print_json

__all__ = ["register"]


def register(sub):
    """Add `delay async`, `delay budget` and `delay measure`."""
    from ._common import deprecated_alias

    p = sub.add_parser("delay", help="delay models: asynchronous transfer delay, delay budget")
    dsub = p.add_subparsers(dest="delay_command", metavar="MODEL")
    dsub.required = True

    a = dsub.add_parser(
        "async",
        help="periodic asynchronous delay between host and visual computers, Eqs. (2.13)-(2.14)",
        description="One period of the asynchronous transfer delay t_d(m) = T (m M/N - floor(m M/N)), "
        "M/N = T'/T in lowest terms, and its mean (Eq. (2.14)).",
    )
    a.add_argument("--host-period-s", dest="host_period", type=positive_float, required=True, metavar="S",
                   help="host period T in seconds")
    a.add_argument("--visual-period-s", dest="visual_period", type=positive_float, required=True, metavar="S",
                   help="visual period T' in seconds")
    deprecated_alias(a, "--host-period", "--host-period-s")
    deprecated_alias(a, "--visual-period", "--visual-period-s")
    a.add_argument("--json", action="store_true", help="print one JSON object (keys delays, mean, min, max, ratio)")
    a.set_defaults(func=_run_async)

    b = dsub.add_parser(
        "budget",
        help="transport-delay budget of the visual channel from frame times (Sec. 2.2)",
        description="Sum the delay of sampling (0..1 host frame), processing (--processing-frames), "
        "transfer (--transfer phase: 0..1 host frame; async: Eq. (2.13) pattern; sync: none), the "
        "visual pipeline (3 visual frames serial, 2 parallel) and the display (0..1 visual frame, 1/2 "
        "mean). Defaults reproduce Sec. 2.2.5: 5.5 frames mean, 4 to 7.",
    )
    b.add_argument("--host-frame-s", dest="host_frame", type=positive_float, required=True, metavar="S",
                   help="host frame time in seconds")
    b.add_argument("--visual-frame-s", dest="visual_frame", type=positive_float, metavar="S",
                   help="visual frame time in seconds (default: host's)")
    deprecated_alias(b, "--host-frame", "--host-frame-s")
    deprecated_alias(b, "--visual-frame", "--visual-frame-s")
    b.add_argument("--pipeline", choices=["serial", "parallel"], default="serial")
    b.add_argument("--processing-frames", type=float, default=1.0, help="host frames of dynamics (default 1)")
    b.add_argument("--transfer", choices=["phase", "async", "sync"], default="phase")
    b.add_argument("--json", action="store_true", help="print one JSON object (components, mean_s, min_s, max_s)")
    b.set_defaults(func=_run_budget)

    from .delay_measure import add_parser as _add_measure

    _add_measure(dsub)


def _run_async(args):
    from ..delay import async_delay

    d = async_delay(args.host_period, args.visual_period)
    if args.json:
        print_json(
            {
                "delays": list(d.delays_s),
                "mean": d.mean_s,
                "min": d.min_s,
                "max": d.max_s,
                "ratio": list(d.ratio),
                "host_period": d.host_period_s,
                "visual_period": d.visual_period_s,
            }
        )
    else:
        ms = ", ".join(f"{x * 1000:g}" for x in d.delays_s)
        print(f"T'/T = {d.ratio[0]}/{d.ratio[1]}; t_d(m) = {ms} ms; mean {d.mean_s * 1000:g} ms")
    return 0


def _run_budget(args):
    from ..delay import delay_budget

    d = delay_budget(
        args.host_frame,
        args.visual_frame,
        pipeline=args.pipeline,
        processing_frames=args.processing_frames,
        transfer=args.transfer,
    )
    if args.json:
        print_json(d.to_dict())
    else:
        print(f"{'component':<28}{'mean ms':>10}{'min ms':>10}{'max ms':>10}")
        for c in d.components:
            print(f"{c.name:<28}{c.mean_s * 1e3:>10.2f}{c.min_s * 1e3:>10.2f}{c.max_s * 1e3:>10.2f}")
        print(f"{'total':<28}{d.mean_s * 1e3:>10.2f}{d.min_s * 1e3:>10.2f}{d.max_s * 1e3:>10.2f}")
    return 0
