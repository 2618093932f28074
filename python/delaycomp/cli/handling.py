"""`delaycomp handling`: the handling-quality Level a simulator's visual delay implies, with
and without compensation (LOES equivalent delay, bandwidth and phase delay, PIO figures)."""

import os

from ._common import UsageError, names_arg, print_json

__all__ = ["register", "parse_delays_ms", "resolve_aircraft"]


def parse_delays_ms(text):
    """Comma-separated delays in ms (>= 0)."""
    from .experiment import parse_delays

    try:
        return parse_delays(text)
    except UsageError as e:
        raise UsageError(str(e)) from None


def resolve_aircraft(args):
    """``(name, num, den)`` of the aircraft axis the options select.

    ``--reference-model NAME|FILE`` (a :mod:`delaycomp.refmodels` entry or JSON file);
    ``--aircraft eq-2.11`` the report's Eq. (2.11) (Model II, deg per stick unit, the
    Chapter 2 loop); ``--aircraft NAME`` a JSBSim aircraft linearized at its trim
    (``--axis``). Default: Eq. (2.11).
    """
    from .. import refmodels

    if args.reference_model and args.aircraft:
        raise UsageError("give --aircraft or --reference-model, not both")
    if args.reference_model:
        m = refmodels.load(args.reference_model)
        return m.name, list(m.num), list(m.den)
    name = args.aircraft or "eq-2.11"
    if name == "eq-2.11":
        if args.axis != "roll":
            raise UsageError("--aircraft eq-2.11 has only the roll axis")
        m = refmodels.get("model-ii")
        return "eq-2.11 (model-ii)", list(m.num), list(m.den)
    from ..sim.aircraft import AIRCRAFT
    from ..sim.experiment import SimSetup, prepare

    if name.lower() not in AIRCRAFT:
        raise UsageError(f"--aircraft: unknown aircraft {name!r}; known: {', '.join(list(AIRCRAFT) + ['eq-2.11'])}")
    p = prepare(SimSetup(aircraft=name.lower()))
    num, den = p.plant[args.axis]
    return f"{name} {args.axis} (JSBSim linearization)", list(num), list(den)


def register(sub):
    """Add the `handling` subcommand."""
    from ..catalog import HANDLING_CATEGORIES, HANDLING_COMPENSATORS

    p = sub.add_parser(
        "handling",
        help="handling-quality Levels with visual delay and each compensator (LOES, bandwidth, PIO)",
        description="For the aircraft alone, with each visual delay, and with each compensator in front of the "
        "delay: the LOES fit over 0.1-10 rad/s (equivalent delay, frequency, damping, mismatch), the "
        "bandwidth (-135 deg phase / 6 dB gain margin) and phase delay tau_p, the Level by the equivalent-delay "
        "limits of MIL-F-8785C (0.10/0.20/0.25 s) and by the bandwidth criterion (MIL-STD-1797A, --category), "
        "and the Smith-Geddes and Gibson phase-rate PIO figures. Default aircraft: the report's Eq. (2.11) "
        "(the Chapter 2 loop's aircraft).",
    )
    p.add_argument("--aircraft", default=None,
                   help="'eq-2.11' (default) or a JSBSim aircraft (linearized at its trim; needs JSBSim)")
    p.add_argument("--reference-model", default=None, metavar="NAME|FILE",
                   help="a reference model by name (e.g. 737-roll) or JSON file, instead of --aircraft")
    p.add_argument("--axis", choices=("roll", "pitch"), default="roll", help="axis (LOES form); default roll")
    p.add_argument("--delays-ms", default="0,100,200,300", help="visual delays in ms (default 0,100,200,300)")
    p.add_argument("--compensators", default="none,mcfarland,state-space",
                   help=f"comma-separated, of: {', '.join(HANDLING_COMPENSATORS)} (default none,mcfarland,state-space)")
    p.add_argument("--category", choices=sorted(HANDLING_CATEGORIES), default="C",
                   help="bandwidth-criterion flight phase category: C (terminal: approach, landing; default) or A "
                   "(precision tracking)")
    p.add_argument("--frame-ms", type=float, default=1000 / 60, help="frame of the compensators, ms (default 16.667)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("-o", "--output", default=None, metavar="report.html", help="write an HTML report with figures")
    p.set_defaults(func=_run)


def _run(args):
    import math

    from ..handling import BANDWIDTH_BOUNDARIES, HANDLING_COMPENSATORS, handling_table

    delays = parse_delays_ms(args.delays_ms)
    comps = names_arg(args.compensators, HANDLING_COMPENSATORS, "--compensators", "compensator")
    if not (math.isfinite(args.frame_ms) and args.frame_ms > 0):
        raise UsageError(f"--frame-ms must be a finite number > 0, got {args.frame_ms!r}")
    from ._common import check_output_file

    check_output_file(args.output, "-o")
    name, num, den = resolve_aircraft(args)
    tab = handling_table((num, den), delays, comps, axis=args.axis, category=args.category,
                         frame_s=args.frame_ms / 1e3, name=name)
    b = BANDWIDTH_BOUNDARIES[args.category]
    if args.output:
        from ..handling_report import write_handling_report

        write_handling_report(tab, (num, den), args.output, frame_s=args.frame_ms / 1e3)
    if args.json:
        print_json({"aircraft": name, "axis": args.axis, "category": args.category,
                    "bandwidth_boundaries": {"level1_bandwidth_rad_s": b.level1_bandwidth_rad_s,
                                             "level1_phase_delay_s": b.level1_phase_delay_s,
                                             "level2_bandwidth_rad_s": b.level2_bandwidth_rad_s,
                                             "level2_phase_delay_s": b.level2_phase_delay_s, "source": b.source},
                    "leaves_level1_ms": {"equivalent_delay": tab.leaves_level1("equivalent_delay"),
                                         "bandwidth": tab.leaves_level1("bandwidth")},
                    "level1_delay_limit_ms": tab.level1_delay_limit_ms(),
                    "report": args.output, "records": tab.to_records()})
        return 0
    print(f"handling qualities: {name}, {args.axis} axis, bandwidth category {args.category} "
          f"(Level 1: w_BW >= {b.level1_bandwidth_rad_s} rad/s, tau_p <= {b.level1_phase_delay_s} s; "
          f"Level 2: >= {b.level2_bandwidth_rad_s}, <= {b.level2_phase_delay_s})")
    print("tau_e: LOES equivalent delay (M: mismatch), w_BW rad/s, L(tau_e) by 0.10/0.20/0.25 s, "
          "SG phase: Smith-Geddes phase (deg) at w_c = 6 + 0.24 S")
    print(tab.format())
    print("* LOES mismatch > 10: the equivalent system does not stand for the response (read tau_e with care)")
    lim = tab.level1_delay_limit_ms()
    if lim is not None:
        print(f"uncompensated: Level 1 (equivalent delay) up to {lim:.0f} ms of visual delay "
              "(0.10 s minus the aircraft's own LOES delay)")
    for crit in ("equivalent_delay", "bandwidth"):
        d = tab.leaves_level1(crit)
        print(f"uncompensated simulator leaves Level 1 ({crit.replace('_', ' ')}): "
              + ("not within the delays given" if d is None else f"at {d:.0f} ms"))
    if args.output:
        print(f"wrote {args.output}")
    return 0
