"""`delaycomp deadreckon`: IEEE 1278.1 dead reckoning of a 6-DoF vehicle from a
flight log, packets per second against error for each model and send policy."""

import sys
import warnings

from ._common import UsageError, float_list, names_arg, print_json

__all__ = ["register"]


def _thresholds(text):
    out = []
    for item in text.split(","):
        if not item.strip():
            continue
        try:
            m, d = item.split(":")
            out.append((float(m), float(d)))
        except ValueError:
            raise UsageError(f"--thresholds: expected M:DEG pairs like 0.5:3, got {item!r}") from None
    return out


def register(sub):
    """Add the `deadreckon` subcommand."""
    from ._common import deprecated_alias

    from ..catalog import DEAD_RECKONING_RATES_HZ as DEFAULT_RATES_HZ
    from ..catalog import DEAD_RECKONING_THRESHOLDS as DEFAULT_THRESHOLDS
    from ..catalog import DIS_MODELS

    p = sub.add_parser(
        "deadreckon",
        help="dead reckoning of a networked 6-DoF entity (IEEE 1278.1 DIS models) from a flight log",
        description=(
            "Simulate a DIS sender and receiver on a vehicle's track from a flight log (ArduPilot dataflash or "
            "PX4 ULog): the sender issues a new entity state when the receiver's dead-reckoned position or "
            "orientation error passes a threshold (or every 1/RATE s for a fixed rate); prints packets per "
            "second and the receiver's position and orientation error for every model and policy. The "
            "extrapolation is the core's dis_extrapolate (C: dc_dis_extrapolate). See docs/pose.md."
        ),
    )
    p.add_argument("file", metavar="FILE", nargs="?", help="flight log (.BIN dataflash or .ulg ULog)")
    p.add_argument("--jsbsim", default=None, metavar="AIRCRAFT",
                   help="instead of a log: fly JSBSim's AIRCRAFT (e.g. 737) through S-turns with light turbulence")
    p.add_argument("--duration-s", type=float, default=120.0, help="--jsbsim: flight time (default: 120 s)")
    p.add_argument("--format", default="auto", choices=["auto", "dataflash", "ulog"], help="log format (default: by extension)")
    p.add_argument("--models", default=",".join(DIS_MODELS), metavar="NAME,...", help="DIS models (default: all nine)")
    p.add_argument("--thresholds", default=",".join(f"{m:g}:{d:g}" for m, d in DEFAULT_THRESHOLDS), metavar="M:DEG,...",
                   help="position (m) : orientation (deg) send thresholds (default: %(default)s)")
    p.add_argument("--rates-hz", dest="rates", type=float_list, default=list(DEFAULT_RATES_HZ), metavar="HZ,...",
                   help="fixed send rates, Hz (default: 5,10,30)")
    p.add_argument("--frame-ms", type=float, default=None, help="resampling frame of the track (default: the log's median interval)")
    p.add_argument("--heartbeat-s", type=float, default=5.0, help="longest interval between states (default: 5 s, DIS)")
    p.add_argument("--max-rate-hz", dest="max_rate", type=float, default=30.0, metavar="HZ", help="highest threshold-policy rate (default: 30 Hz)")
    p.add_argument("--latency-ms", type=float, default=0.0, help="network delay sender -> receiver (default: 0)")
    p.add_argument("--json", action="store_true", help="print the results as one JSON list")
    deprecated_alias(p, "--rates", "--rates-hz")
    deprecated_alias(p, "--max-rate", "--max-rate-hz")
    p.set_defaults(func=_run)


def _run(args):
    from ..pose.deadreckoning import jsbsim_track, read_track, sweep
    from ..pose.predictors import DIS_MODELS

    models = names_arg(args.models, list(DIS_MODELS), "--models", "DIS model")
    thresholds = _thresholds(args.thresholds)
    if any(m <= 0 or d <= 0 for m, d in thresholds):
        raise UsageError(f"--thresholds must be > 0, got {args.thresholds}")
    if any(r <= 0 for r in args.rates):
        raise UsageError(f"--rates-hz must be > 0, got {args.rates}")
    for name, v in (("--heartbeat-s", args.heartbeat_s), ("--max-rate-hz", args.max_rate)):
        if not v > 0:
            raise UsageError(f"{name} must be > 0, got {v}")
    if args.latency_ms < 0:
        raise UsageError(f"--latency-ms must be >= 0, got {args.latency_ms}")
    frame_s = args.frame_ms * 1e-3 if args.frame_ms else None
    if frame_s is not None and not frame_s > 0:
        raise UsageError(f"--frame-ms must be > 0, got {args.frame_ms}")
    if (args.file is None) == (args.jsbsim is None):
        raise UsageError("give a flight log FILE or --jsbsim AIRCRAFT (one of them)")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        if args.jsbsim:
            from ..sim.aircraft import aircraft_names, silence_stdout

            if args.jsbsim.lower() not in aircraft_names():
                raise UsageError(f"--jsbsim: unknown aircraft {args.jsbsim!r}; known: {', '.join(aircraft_names())}")
            if not args.duration_s > 0:
                raise UsageError(f"--duration-s must be > 0, got {args.duration_s}")
            with silence_stdout():
                track = jsbsim_track(args.jsbsim, args.duration_s, frame_s or 1 / 30)
        else:
            track = read_track(args.file, args.format, frame_s)
    for m in caught:
        print(f"delaycomp deadreckon: warning: {m.message}", file=sys.stderr)
    res = sweep(track, models, thresholds, args.rates, heartbeat_s=args.heartbeat_s, max_rate_hz=args.max_rate,
                latency_s=args.latency_ms * 1e-3)
    if args.json:
        print_json([{"file": track.name, **r.to_dict()} for r in res])
        return 0
    from rich.table import Table

    from ._common import print_table

    t = Table(title=f"{track.name}: {track.t[-1] - track.t[0]:.0f} s at {1 / track.frame_s:.3g} Hz, latency "
                    f"{args.latency_ms:g} ms (receiver error over every frame)", title_justify="left")
    for c in ("model", "policy", "packets/s", "pos mean (m)", "pos p99 (m)", "angle mean (deg)", "angle p99 (deg)"):
        t.add_column(c, justify="left" if c in ("model", "policy") else "right")
    for r in res:
        t.add_row(r.model.upper(), r.policy, f"{r.packets_per_s:.2f}", f"{r.position_mean_m:.3f}",
                  f"{r.position_p99_m:.3f}", f"{r.angle_mean_deg:.2f}", f"{r.angle_p99_deg:.2f}")
    print_table(t)
    return 0
