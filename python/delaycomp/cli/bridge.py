"""`delaycomp bridge`: compensate a running simulator's FGNetFDM stream between
the flight model (JSBSim) and the image generator (FlightGear)."""

import json
import os
import signal
import sys
import threading
import time

from ._common import UsageError, positive_float, print_json

__all__ = ["register", "run_bridge"]


def register(sub):
    """Add the `bridge` subcommand."""
    from ._common import deprecated_alias

    p = sub.add_parser(
        "bridge",
        help="live: predict each FGNetFDM packet t_d ahead between JSBSim and FlightGear",
        description="Receive FlightGear native-FDM packets (FGNetFDM version 24, as JSBSim's FLIGHTGEAR output "
        "sends them), predict the attitude and position t_d ahead, and forward them to the image generator; "
        "every other field passes through bit for bit. The per-packet path runs in the Rust core. Runs until "
        "--duration-s, SIGINT or SIGTERM, then prints the statistics. See docs/bridge.md.",
    )
    p.add_argument("--listen", default="127.0.0.1:5550", metavar="HOST:PORT",
                   help="receive on (default 127.0.0.1:5550; a non-loopback address needs --allow-remote)")
    p.add_argument("--forward", default="127.0.0.1:5551", metavar="HOST:PORT",
                   help="the image generator's native-fdm input (default 127.0.0.1:5551)")
    g = p.add_mutually_exclusive_group(required=True)
    g.add_argument("--design", metavar="FILE", help="a runtime JSON design, or a per-field map (docs/bridge.md)")
    g.add_argument("--predictor", metavar="NAME",
                   help="a predictor built for the measured packet rate: extrapolator, mcfarland, mcfarland-sr, "
                   "rls, rls-forgetting, kaczmarz, sa, sa-forgetting, lms, none")
    p.add_argument("--delay-ms", type=positive_float, required=True, help="the delay to compensate, ms")
    p.add_argument("--frame-ms", type=positive_float, default=None,
                   help="the packet period, ms (default: measured over the first 30 packets, which pass unchanged)")
    p.add_argument("--stats-json", metavar="FILE", help="write the statistics here every second and at exit")
    p.add_argument("--record", metavar="FILE", help="record every accepted packet with receive and send times "
                   "(read by `delaycomp evaluate --format fgnetfdm-record`)")
    p.add_argument("--duration-s", dest="duration", type=positive_float, default=None, metavar="S",
                   help="stop after S seconds")
    p.add_argument("--time-source", choices=("auto", "cur_time", "receive"), default="auto",
                   help="what orders the packets: cur_time (JSBSim with <time type=\"simulation\">), receive "
                   "order, or auto (cur_time unless it is JSBSim's constant); default auto")
    p.add_argument("--cur-time-resolution-s", dest="cur_time_resolution", type=positive_float, default=None, metavar="S",
                   help="seconds per cur_time tick (JSBSim's resolution attribute, e.g. 1e-6), for the record")
    p.add_argument("--realtime", type=int, default=None, metavar="PRIORITY",
                   help="run the packet loop under SCHED_FIFO at this priority (1-99; Linux, needs the privilege)")
    p.add_argument("--allow-remote", action="store_true", help="allow a listen address that is not loopback")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print the final statistics as one JSON object")
    deprecated_alias(p, "--duration", "--duration-s")
    deprecated_alias(p, "--cur-time-resolution", "--cur-time-resolution-s")
    p.set_defaults(func=_run)


def _load_design(path):
    from ..errors import DesignError

    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except FileNotFoundError:
        raise UsageError(f"--design {path}: no such file") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as e:
        raise DesignError(f"{path}: line {e.lineno}, column {e.colno}: {e.msg}") from None


def _write_json(path, obj):
    from ._common import write_json

    tmp = f"{path}.tmp"
    write_json(tmp, obj)
    os.replace(tmp, path)


class _Notes:
    """Turns counter changes into one-line notes on stderr (restart, version 25, ...)."""

    def __init__(self, enabled):
        self.enabled = enabled
        self.seen_restarts = 0
        self.seen_version = False
        self.seen_warnings = 0
        self.seen_time = True

    def __call__(self, stats, warnings):
        out = []
        if stats.restarts > self.seen_restarts:
            out.append(f"sender restart: cur_time back to {stats.extra.get('last_restart_cur_time')}; "
                       f"predictors reset ({stats.restarts} so far)")
            self.seen_restarts = stats.restarts
        if stats.dropped.get("wrong_version") and not self.seen_version:
            v, n = stats.extra.get("last_wrong_version", (0, 0))
            what = " (the withdrawn version 25)" if v == 25 else ""
            out.append(f"dropping FGNetFDM version {v} packets{what}, {n} bytes: this bridge reads version 24 "
                       "(408 bytes, what JSBSim sends); FlightGear ignores other versions too")
            self.seen_version = True
        if self.seen_time and not stats.timed and stats.packets_in:
            out.append("cur_time carries no time (JSBSim sends a constant unless its output directive has "
                       "<time type=\"simulation\">): packets taken in receive order")
            self.seen_time = False
        for w in warnings[self.seen_warnings:]:
            out.append(w)
        self.seen_warnings = len(warnings)
        if self.enabled:
            for line in out:
                print(f"delaycomp bridge: {line}", file=sys.stderr)
        return out


def run_bridge(bridge, duration_s=None, stats_json=None, notes=None, stop_event=None, progress=None):
    """Run a started :class:`delaycomp.bridge.Bridge` until ``duration_s``,
    ``stop_event`` or a signal; returns the final stats.

    Parameters
    ----------
    bridge : delaycomp.bridge.Bridge
        Started.
    duration_s : float, optional
    stats_json : str, optional
        Written every second and at the end.
    notes : callable, optional
        ``notes(stats, warnings)`` after each poll.
    stop_event : threading.Event, optional
    progress : callable, optional
        ``progress(stats)`` every 5 s.
    """
    stop = stop_event or threading.Event()
    t0 = time.monotonic()
    last_json = last_progress = t0
    while not stop.wait(0.1):
        now = time.monotonic()
        s = bridge.stats()
        if notes:
            notes(s, bridge.warnings)
        if stats_json and now - last_json >= 1.0:
            _write_json(stats_json, s.to_dict())
            last_json = now
        if progress and now - last_progress >= 5.0:
            progress(s)
            last_progress = now
        if duration_s is not None and now - t0 >= duration_s:
            break
        if not bridge.running:
            break
    final = bridge.stop()
    if notes:
        notes(final, bridge.warnings)
    if stats_json:
        _write_json(stats_json, final.to_dict())
    return final


def _format(s):
    lat = s.added_latency_us
    fmt = lambda v: "-" if v is None else f"{v:.0f}"  # noqa: E731
    drops = ", ".join(f"{k} {v}" for k, v in s.dropped.items() if v) or "none"
    return (f"packets in {s.packets_in}, out {s.packets_out} ({s.predicted} predicted, {s.passthrough} unchanged); "
            f"dropped: {drops}; added latency p50 {fmt(lat.get('p50'))} us, p99 {fmt(lat.get('p99'))} us, "
            f"max {fmt(lat.get('max'))} us; frame {s.frame_s_estimate * 1e3:.2f} ms; restarts {s.restarts}, "
            f"gaps {s.gaps}, bursts {s.bursts}")


def _run(args):
    from ..bridge import Bridge

    design = _load_design(args.design) if args.design else None
    if args.predictor:
        from .. import predictors as P

        if args.predictor not in P.names():
            raise UsageError(f"--predictor: unknown predictor {args.predictor!r}; known: {', '.join(P.names())}")
    from ._common import check_output_file

    check_output_file(args.stats_json, "--stats-json")
    check_output_file(args.record, "--record")
    try:
        bridge = Bridge(args.listen, args.forward, delay_ms=args.delay_ms, design=design, predictor=args.predictor,
                        frame_s=None if args.frame_ms is None else args.frame_ms / 1e3, record=args.record,
                        time_source=args.time_source, cur_time_resolution_s=args.cur_time_resolution,
                        allow_remote=args.allow_remote, realtime=args.realtime)
    except OSError as e:
        raise UsageError(str(e)) from None
    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    old = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        bridge.start()
        if not args.quiet and not args.json:
            what = args.predictor or args.design
            print(f"delaycomp bridge: {bridge.listen_addr} -> {args.forward}, {what}, {args.delay_ms:g} ms "
                  f"(Ctrl-C stops)", file=sys.stderr)
        progress = None if args.quiet else (lambda s: print(f"delaycomp bridge: {_format(s)}", file=sys.stderr))
        final = run_bridge(bridge, args.duration, args.stats_json, _Notes(not args.quiet), stop, progress)
    finally:
        bridge.stop()
        for sig, h in old.items():
            signal.signal(sig, h)
    err = final.extra.get("error")
    if args.json:
        print_json(final.to_dict())
    else:
        print(_format(final))
    if err:
        print(f"delaycomp bridge: error: {err}", file=sys.stderr)
        return 1
    return 0
