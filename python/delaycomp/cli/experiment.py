"""`delaycomp experiment`: the closed-loop comparison of compensators at added visual
delays, with a table and an HTML report."""

import math
import os

from ._cluster import add_cluster_argument, cluster_arg
from ._common import UsageError, names_arg, print_json, seeds_arg
from .simulate import add_setup_args, progress_bar, setup_from_args

__all__ = ["register", "parse_delays", "format_summary"]


def parse_delays(text):
    """Comma-separated delays in ms (>= 0)."""
    out = []
    for t in text.split(","):
        t = t.strip()
        if not t:
            continue
        try:
            v = float(t)
        except ValueError:
            raise UsageError(f"--delays-ms: not a number: {t!r}") from None
        if not math.isfinite(v) or v < 0:
            raise UsageError(f"--delays-ms: must be finite and >= 0, got {t!r}")
        out.append(v)
    if not out:
        raise UsageError("--delays-ms: give at least one delay")
    return out


def format_summary(result):
    """The closed-loop table as text: one row per delay, per compensator RMSE (deg) and
    its ratio to the undelayed run, phase margin from data."""
    s = result.summary()
    comps = list(dict.fromkeys(s.compensator))
    delays = sorted(set(s.delay_ms))
    w = 17
    lines = [f"{'delay':>7} | " + " | ".join(f"{c:^{w}}" for c in comps),
             f"{'(ms)':>7} | " + " | ".join(f"{'RMSE  ratio   PM':^{w}}" for _ in comps),
             "-" * (10 + (w + 3) * len(comps))]
    for d in delays:
        cells = []
        for c in comps:
            r = s[(s.compensator == c) & (s.delay_ms == d)]
            if r.empty:
                cells.append(" " * w)
                continue
            r = r.iloc[0]
            pm = "  nan" if not math.isfinite(r.phase_margin_deg) else f"{r.phase_margin_deg:5.0f}"
            cells.append(f"{r.rmse_deg:5.2f} {r.rmse_ratio:5.2f} {pm}".rjust(w))
        lines.append(f"{d:7.0f} | " + " | ".join(cells))
    return "\n".join(lines)


def register(sub):
    """Add the `experiment` subcommand."""
    from ._common import deprecated_alias

    from ..catalog import SIM_COMPENSATORS as COMPENSATORS
    from ..sim.task_names import TASKS

    p = sub.add_parser(
        "experiment",
        help="closed-loop comparison of compensators at added visual delays (JSBSim + pilot model)",
        description="Fly the task with each compensator in the visual path at each added delay (ms, rounded "
        "to whole frames), for each seed (the same seeds for every condition), and report tracking RMSE "
        "(deg), its ratio to the undelayed uncompensated run, stick PSD in a band, the PSD's peak, and "
        "crossover frequency and phase margin estimated from the data (open-loop describing function at "
        "the forcing frequencies). Writes DIR/experiment.csv (tidy) and DIR/experiment.html.",
    )
    p.add_argument("--task", choices=TASKS, default="roll-tracking", help="task (default roll-tracking)")
    p.add_argument("--delays-ms", dest="delays", default="0,100,200,300", metavar="MS,...", help="added delays in ms (default 0,100,200,300)")
    p.add_argument("--compensators", default="none,mcfarland,mcfarland-sr,sa,state-space",
                   help=f"comma-separated, of: {', '.join(COMPENSATORS)} (default none,mcfarland,mcfarland-sr,sa,"
                   "state-space)")
    p.add_argument("--seeds", default="1,2", help="comma-separated seeds (default 1,2)")
    p.add_argument("--visual-hz", type=float, default=None, metavar="HZ",
                   help="visual computer rate: adds the asynchronous delay of Eqs. (2.13)-(2.14) between "
                   "the host frame and this rate (default: synchronous)")
    p.add_argument("--band-hz", dest="band", default="0.17,0.4", metavar="LOW,HIGH", help="stick PSD band in Hz (default 0.17,0.4)")
    p.add_argument("-o", "--output", default="out/experiment", metavar="DIR",
                   help="output directory (default out/experiment)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    add_cluster_argument(p)
    p.add_argument("--json", action="store_true", help="print one JSON document (summary and tidy records)")
    add_setup_args(p)
    deprecated_alias(p, "--delays", "--delays-ms")
    deprecated_alias(p, "--band", "--band-hz")
    p.set_defaults(func=_run)


def _run(args):
    from ..sim.experiment import COMPENSATORS, run_experiment
    from ..sim.report import experiment_section, write_html

    delays = parse_delays(args.delays)
    comps = names_arg(args.compensators, COMPENSATORS, "--compensators", "compensator")
    seeds = seeds_arg(args.seeds)
    try:
        band = tuple(float(t) for t in args.band.split(","))
    except ValueError:
        raise UsageError(f"--band-hz: not two numbers: {args.band!r}") from None
    if len(band) != 2 or not (0 <= band[0] < band[1]):
        raise UsageError(f"--band-hz: need LOW,HIGH with 0 <= LOW < HIGH, got {args.band!r}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    cluster = cluster_arg(args)
    if args.aircraft == "eq-2.11" and args.task == "pitch-tracking":
        raise UsageError("--aircraft eq-2.11 has only the roll axis; use a roll task")
    setup = setup_from_args(args)
    from ._common import check_output_dir

    check_output_dir(args.output, "-o")
    pat = ()
    if args.visual_hz is not None:
        if not (math.isfinite(args.visual_hz) and args.visual_hz > 0):
            raise UsageError(f"--visual-hz must be a finite number > 0, got {args.visual_hz!r}")
        from ..delay import async_delay

        pat = async_delay(setup.frame_s, 1.0 / args.visual_hz).delays_s
    n_jobs = len(seeds) * (1 + (len([d for d in delays if round(d / 1e3 / setup.frame_s) > 0])) * len(comps))
    with progress_bar("closed loop", n_jobs, enabled=not args.json) as bar:
        res = run_experiment(setup, args.task, delays, comps, seeds, band_hz=band, jobs=args.jobs, progress=bar,
                             async_delays_s=pat, cluster=cluster)
    os.makedirs(args.output, exist_ok=True)
    csv = os.path.join(args.output, "experiment.csv")
    res.table.to_csv(csv, index=False)
    page = os.path.join(args.output, "experiment.html")
    write_html(page, f"delaycomp experiment: {setup.aircraft}, {args.task}", [experiment_section(res)])
    restored = res.restored(200.0)
    from ..sim.closed_loop_handling import closed_loop_handling, format_closed_loop_handling, records

    hq = closed_loop_handling(res)
    if args.json:
        print_json({"aircraft": setup.aircraft, "task": args.task, "seeds": seeds, "table": csv, "report": page,
                    "restored_within_20pct_at_200ms": restored, "pilot": setup.pilot,
                    "handling": records(hq),
                    "summary": res.summary().to_dict(orient="records"), "records": res.to_records()})
        return 0
    print(f"closed loop: {setup.aircraft}, {args.task}, seeds {seeds}; RMSE in deg, ratio to 0 ms, "
          "phase margin (deg) from data")
    print(format_summary(res))
    print("within 20 % of the undelayed RMSE at 200 ms: " + (", ".join(f"{k} ({v:.2f})" for k, v in restored.items())
                                                          or "none"))
    print("pilot lead (deg at crossover), handling of the stick-to-display response (docs/handling.md):")
    print(format_closed_loop_handling(hq))
    print(f"wrote {csv} and {page}")
    return 0
