"""`delaycomp loop`: Table 2.1 of the pilot-aircraft loop, and `delaycomp loop compare`: the comparison figures."""

import math
import sys
from pathlib import Path

from ._common import UsageError, float_list, print_json

__all__ = ["register"]

_EPILOG = """\
forms:
  delaycomp loop [--system-ii] [--json]
      Table 2.1 quantities of System I (Eqs. (2.10)-(2.11)) or System II
      (w_n = 1.95 rad/s): crossover, phase margin, closed-loop bandwidth
      (with 0, 150 and 300 ms added delay) and the maximum tolerable delay,
      with exact delays and, under "pade2", with 2nd-order Pade models,
      beside the report's values.
  delaycomp loop compare --compensator leadlag|mcfarland|sobiski|all|fdls
                         [--delays-s 0.2,0.4,0.8] -o DIR [--json]
      Writes the comparison figures (Bode diagram and step responses) as
      PNG and SVG into DIR: leadlag = Figs. 3.4-3.5, mcfarland = Figs.
      3.6-3.7, sobiski = Figs. 3.13-3.14, all = Fig. 3.15, fdls = Figs.
      4.3-4.4. One figure per delay.
  delaycomp loop compare --compensator delay|systems [--delay 0,0.2,0.4] -o DIR
      The uncompensated loop: delay = Figs. 2.4-2.5 (System I, default 0, 0.2,
      0.4 s), systems = Fig. 2.6 (Systems I and II, default 0, 0.15, 0.3 s).
      One figure with every delay; prints each delay's phase and gain margins
      (python-control stability_margins) and step metrics.
  In --json output, null stands for an infinite or undefined value (e.g. the
  tracking error of an unstable loop).
"""

_KEYS = [
    "crossover_rad_s",
    "phase_margin_deg",
    "closed_loop_bandwidth_rad_s",
    "closed_loop_bandwidth_150ms_rad_s",
    "closed_loop_bandwidth_300ms_rad_s",
    "max_tolerable_delay_s",
]

_DEFAULT_DELAYS = {"leadlag": [0.2, 0.4, 0.8], "sobiski": [0.2, 0.4, 0.8], "mcfarland": [0.2], "all": [0.2], "fdls": [0.2],
                   "delay": [0.0, 0.2, 0.4], "systems": [0.0, 0.15, 0.3]}

#: Added delays of the margins table of `delaycomp loop` (Figs. 2.4-2.5).
_MARGIN_DELAYS_S = (0.0, 0.2, 0.4)


def _finite(obj):
    """Replace inf/NaN by None so that --json prints strict JSON (null = infinite or undefined)."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    try:
        import numpy as np

        if isinstance(obj, (float, np.floating)) and not math.isfinite(float(obj)):
            return None
    except ImportError:  # pragma: no cover
        pass
    return obj


def register(sub):
    """Add the `loop` subcommand (with its optional `compare` action)."""
    from ._common import deprecated_alias

    import argparse

    p = sub.add_parser(
        "loop",
        help="pilot-aircraft loop analysis (Table 2.1) and compensator comparison figures",
        description="Man-in-the-loop analysis of Chs. 2-3: margins, bandwidth and tolerable delay of the "
        "loop of Fig. 2.3 (no action), or comparison figures of compensated loops (action 'compare').",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("action", nargs="?", choices=["compare"], help="'compare': write comparison figures")
    p.add_argument("--system-ii", action="store_true", help="System II of Table 2.1 (w_n = 1.95 rad/s)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--compensator", choices=["leadlag", "mcfarland", "sobiski", "all", "fdls", "delay", "systems"],
                   help="compare: which comparison")
    p.add_argument("--delays-s", dest="delay", type=float_list, metavar="S[,S...]",
                   help="compare: added delays in seconds (default 0.2,0.4,0.8 for leadlag/sobiski, else 0.2)")
    p.add_argument("--frame-s", dest="frame", type=float, default=0.016, metavar="S",
                   help="compare: frame time of the sampled loops (mcfarland, all, fdls), default 0.016 s")
    p.add_argument("-o", "--output-dir", metavar="DIR", help="compare: directory for the PNG and SVG files")
    deprecated_alias(p, "--delay", "--delays-s")
    deprecated_alias(p, "--frame", "--frame-s")
    p.set_defaults(func=_run)


def _run(args):
    if args.action == "compare":
        return _compare(args)
    if args.compensator or args.delay or args.output_dir:
        raise UsageError("--compensator, --delays-s and -o belong to 'delaycomp loop compare'")
    return _table(args)


def _table(args):
    from ..loop import REPORT_TABLE_2_1, table21

    system = "II" if args.system_ii else "I"
    exact = table21(system, "exact")
    pade = table21(system, "pade", 2)
    report = REPORT_TABLE_2_1[system]
    from ..delayeffect import delay_margins

    margins = [delay_margins(d, system) for d in _MARGIN_DELAYS_S]
    if args.json:
        doc = {k: exact[k] for k in _KEYS}
        doc["max_tolerable_delay_method"] = "phase margin / crossover frequency (Eq. 2.12), delays exact"
        doc["max_tolerable_delay_direct_s"] = exact["max_tolerable_delay_direct_s"]
        doc["max_tolerable_delay_direct_method"] = "closed-loop poles, high-order Pade of the total loop delay (bisection)"
        doc["gain_margin_db"] = exact["gain_margin_db"]
        doc["system"] = system
        doc["natural_frequency_rad_s"] = report["natural_frequency_rad_s"]
        doc["damping_ratio"] = report["damping_ratio"]
        doc["pade2"] = {k: pade[k] for k in _KEYS + ["max_tolerable_delay_direct_s", "gain_margin_db"]}
        doc["pade2"]["max_tolerable_delay_method"] = pade["max_tolerable_delay_method"]
        doc["report"] = {k: report[k] for k in _KEYS}
        doc["margins_by_delay"] = [m.to_dict() for m in margins]
        print_json(_finite(doc))
        return 0
    print(f"System {system}: pilot Eq. (2.10), aircraft Eq. (2.11), w_n = {report['natural_frequency_rad_s']} rad/s, "
          f"zeta = {report['damping_ratio']}")
    rows = _KEYS + ["max_tolerable_delay_direct_s", "gain_margin_db"]
    print(f"{'quantity':38s} {'exact':>10s} {'pade2':>10s} {'report':>10s}")
    for k in rows:
        r = f"{report[k]:10.4f}" if k in report else f"{'-':>10s}"
        print(f"{k:38s} {exact[k]:10.4f} {pade[k]:10.4f} {r}")
    print("max tolerable delay = PM/w_c; direct = added delay at which the closed loop loses stability.")
    print("The printed model does not reproduce the report's crossover and margin (see docs/loop.md).")
    print()
    for line in _margin_lines(margins):
        print(line)
    return 0


def _margin_lines(margins):
    """The margins-by-delay table of `delaycomp loop` as lines of text."""
    lines = ["Margins with added delay (python-control stability_margins on the exact frequency response):",
             f"{'added delay (ms)':>16s} {'w_c (rad/s)':>12s} {'PM (deg)':>9s} {'w_180 (rad/s)':>14s} {'GM (dB)':>8s} {'stable':>7s}"]
    for m in margins:
        lines.append(f"{m.delay_s * 1e3:16.0f} {m.crossover_rad_s:12.4f} {m.phase_margin_deg:9.2f} "
                     f"{m.phase_crossover_rad_s:14.4f} {m.gain_margin_db:8.2f} {'yes' if m.stable else 'NO':>7s}")
    return lines


def _save_figure(comp, out):
    """A comparison's figure as ``out/<name>.png`` and ``.svg``; returns the paths written."""
    fig = comp.plot()
    files = []
    for ext in ("png", "svg"):
        path = out / f"{comp.name}.{ext}"
        fig.savefig(path, dpi=110)
        files.append(str(path))
    return files


def _compare_delays(args, delays):
    """Figs. 2.4-2.5 (``delay``) or 2.6 (``systems``): one figure with every delay."""
    for d in delays:
        if not (d >= 0 and math.isfinite(d)):
            raise UsageError(f"--delay values must be >= 0, got {d!r}")
    if args.system_ii:
        raise UsageError("--system-ii applies to the table form only")
    out = Path(args.output_dir)
    out.mkdir(parents=True, exist_ok=True)
    import matplotlib

    matplotlib.use("Agg")
    from ..delayeffect import delay_comparison, systems_comparison

    comp = delay_comparison(delays) if args.compensator == "delay" else systems_comparison(delays)
    files = _save_figure(comp, out)
    if args.json:
        print_json(_finite({"compensator": args.compensator, "comparisons": [{**comp.to_dict(), "files": files}],
                            "skipped": [], "files": files}))
    else:
        print(files[0])
        for note in comp.notes:
            print(f"  {note}")
    return 0


def _progress():
    try:
        from rich.console import Console

        console = Console(stderr=True)
        return console if console.is_terminal else None
    except ImportError:  # pragma: no cover
        return None


def _compare(args):
    if not args.compensator:
        raise UsageError("compare needs --compensator leadlag|mcfarland|sobiski|all|fdls|delay|systems")
    if not args.output_dir:
        raise UsageError("compare needs -o DIR")
    if args.system_ii:
        raise UsageError("--system-ii applies to the table form only")
    delays = args.delay or _DEFAULT_DELAYS[args.compensator]
    if args.compensator in ("delay", "systems"):
        return _compare_delays(args, delays)
    for d in delays:
        if not (d > 0 and math.isfinite(d)):
            raise UsageError(f"--delays-s values must be > 0, got {d!r}")
    if not (args.frame > 0 and math.isfinite(args.frame)):
        raise UsageError(f"--frame-s must be > 0, got {args.frame!r}")
    from ._common import check_output_dir

    check_output_dir(args.output_dir, "-o")
    out = Path(args.output_dir)
    out.mkdir(exist_ok=True)

    import matplotlib

    matplotlib.use("Agg")
    from ..compare import COMPARISONS, ComparisonUnavailable

    build = COMPARISONS[args.compensator]
    console = _progress()
    written, skipped, results = [], [], []
    for d in delays:
        if console:
            console.print(f"[dim]{args.compensator} {d * 1e3:.0f} ms ...[/dim]")
        kwargs = {}
        if args.compensator in ("mcfarland", "all", "fdls"):
            kwargs["frame_s"] = args.frame
        try:
            comp = build(d, **kwargs)
        except ComparisonUnavailable as e:
            print(f"delaycomp loop compare: skipped {args.compensator} at {d} s: {e}", file=sys.stderr)
            skipped.append({"delay_s": d, "reason": str(e)})
            continue
        files = _save_figure(comp, out)
        written.extend(files)
        results.append({**comp.to_dict(), "files": files, "delay_s": d})
    if args.json:
        print_json(_finite({"compensator": args.compensator, "comparisons": results, "skipped": skipped, "files": written}))
    else:
        for r in results:
            errs = ", ".join(f"{k}: {v:.4f}" for k, v in r["tracking_rms"].items())
            print(f"{r['files'][0]}  (RMS step error vs undelayed: {errs})")
            for c in r["curves"]:
                a = c["analysis"]
                if a is not None:
                    print(f"  {c['label']}: PM {a['phase_margin_deg']:.1f} deg at {a['crossover_rad_s']:.3f} rad/s, "
                          f"GM {a['gain_margin_db']:.2f} dB at {a['phase_crossover_rad_s']:.3f} rad/s"
                          f"{'' if c['stable'] else ' (unstable)'}")
    return 0 if written else 1
