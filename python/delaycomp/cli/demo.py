"""`delaycomp demo`: the main job, end to end on a fresh machine: piloted approaches on the
737, every predictor offline at the report's delays, the closed-loop comparison, and one
HTML report."""

import math
import os
import sys
import time

from ._common import UsageError, print_json, seeds_arg
from .simulate import progress_bar

__all__ = ["register", "format_table_5_5", "format_table_5_6", "format_gain_table"]

#: The report's delays of Tables 5.1-5.5 (ms) and the range of Table 5.6 (48-288 ms in 16 ms frames).
OFFLINE_DELAYS_MS = (48, 96, 192, 288)
SENSITIVITY_DELAYS_MS = tuple(range(48, 289, 16))
#: The predictors of Tables 5.5 and 5.6, in the report's column order.
TABLE_5_5 = (("mcfarland", "McFarland"), ("sa", "Adaptive (SA)"), ("state-space", "State space"))
#: The closed-loop conditions of the demo.
LOOP_COMPENSATORS = ("none", "mcfarland", "mcfarland-sr", "sa", "state-space")
LOOP_DELAYS_MS = (0, 100, 200, 300)


def register(sub):
    """Add the `demo` subcommand."""
    p = sub.add_parser(
        "demo",
        help="the main job: piloted 737 approaches, offline evaluation of every predictor, closed loop, report",
        description="Simulate 16 piloted offset approaches on JSBSim's 737 (16 ms frames, as the report's data; "
        "crossover pilot with remnant, light turbulence), evaluate every predictor offline at 48, 96, 192 and "
        "288 ms and McFarland, SA and state-space from 48 to 288 ms (Tables 5.5 and 5.6 layout), run the "
        "closed-loop comparison (roll tracking at 60 Hz, added delays 0-300 ms) and write one HTML report. "
        "Needs no data files. About a minute on 2 cores.",
    )
    p.add_argument("-o", "--output", default="demo-out", metavar="DIR", help="output directory (default demo-out)")
    p.add_argument("--runs", type=int, default=16, help="number of approaches (default 16)")
    p.add_argument("--seeds", default="1,2", help="closed-loop seeds (default 1,2)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--quick", action="store_true", help="4 approaches, 1 closed-loop seed (a smoke test)")
    p.add_argument("--json", action="store_true", help="print one JSON document instead of the tables")
    p.add_argument("--live", action="store_true", help="instead: JSBSim -> bridge -> receiver on loopback for about "
                   "20 s, printing E ratios and added latency (docs/bridge.md)")
    p.add_argument("--image-generator", metavar="HOST:PORT", help="with --live: also send the first compensated "
                   "stream (McFarland, 50 ms) to an image generator (FlightGear --native-fdm=socket,in,60,,PORT,udp)")
    p.set_defaults(func=_run)


def _cell(s, pred, d, metric):
    r = s[(s.predictor == pred) & (s.delay_ms_req == d)]
    if r.empty:
        return math.nan
    return float(r.iloc[0][metric])


def _summary_by_request(ev, frame_s):
    s = ev.summary()
    s["delay_ms_req"] = s["delay_ms"]
    return s


def format_table_5_5(ev, delays_ms, frame_s, preds=TABLE_5_5, title="Table 5.5 layout"):
    """Rows t_d; per predictor the mean effective prediction (ms, report's fit method) and
    the mean gain error index E (Eq. (5.1)) across runs."""
    s = ev.summary()
    avail = [(p, lab) for p, lab in preds if p in set(s.predictor)]
    w = 19
    head = f"{'t_d (ms)':>13} | " + " | ".join(f"{lab:^{w}}" for _, lab in avail)
    sub = f"{'asked actual':>13} | " + " | ".join(f"{'pred (ms)     E':^{w}}" for _ in avail)
    lines = [title + ": mean prediction (LEFT, ms) and gain error index E (RIGHT), mean over runs", head, sub,
             "-" * len(head)]
    for d in delays_ms:
        n = int(round(d / 1e3 / frame_s))
        cells = []
        for p, _ in avail:
            r = s[(s.predictor == p) & (s.delay_frames == n)]
            if r.empty:
                cells.append(" " * w)
                continue
            r = r.iloc[0]
            cells.append(f"{r.effective_prediction_ms_mean:7.1f} {r.gain_error_index_mean:11.4g}".rjust(w))
        lines.append(f"{d:6.0f} {n * frame_s * 1e3:6.0f} | " + " | ".join(cells))
    return "\n".join(lines)


def format_table_5_6(ev, delays_ms, frame_s, preds=TABLE_5_5):
    """Table 5.6 layout: the same columns over 48-288 ms in one-frame steps."""
    return format_table_5_5(ev, delays_ms, frame_s, preds, title="Table 5.6 layout")


def format_gain_table(ev, delays_ms, frame_s, metric="gain_error_index", fmt="{:.4g}"):
    """Every predictor's mean ``metric`` at each delay (Table 5.2 layout, all predictors)."""
    s = ev.summary()
    preds = [p for p in ev.predictors if p in set(s.predictor)]
    w = max(9, max(len(p) for p in preds))
    lines = [f"{'t_d (ms)':>8} | " + " ".join(f"{p:>{w}}" for p in preds)]
    lines.append("-" * len(lines[0]))
    for d in delays_ms:
        n = int(round(d / 1e3 / frame_s))
        cells = []
        for p in preds:
            r = s[(s.predictor == p) & (s.delay_frames == n)]
            v = float(r.iloc[0][f"{metric}_mean"]) if not r.empty else math.nan
            cells.append(f"{'' if not math.isfinite(v) else fmt.format(v):>{w}}")
        lines.append(f"{d:8.0f} | " + " ".join(cells))
    return "\n".join(lines)


def demo_verdict(runs, delays_ms, out, reference_models, jobs=2, quick=False, show=True):
    """``delaycomp tune`` on the demo's recordings at each delay: the verdict lines,
    one design file per delay (``out/design-<ms>ms.json``), the tune report
    (``out/tune.html``), and an HTML section for the main report."""
    from .. import pages
    from ..tune import tune_delays
    from ..tune_report import write_tune_report

    axis = str((runs[0].meta or {}).get("axis") or "roll")
    with progress_bar("4/4 tuning", len(delays_ms), enabled=show) as bar:
        results = tune_delays({axis: runs}, delays_ms, jobs=jobs, quick=quick, reference_models=reference_models,
                              identify=False, progress=bar)
    os.makedirs(out, exist_ok=True)
    lines, items, files = [], [], []
    for d, res in zip(delays_ms, results):
        path = res.write_design(os.path.join(out, f"design-{d:g}ms.json"))
        files.append(path)
        a = res.axes[0]
        lines.append(f"{a.verdict} -> {path}")
        items.append(f"<div class='verdict'>{pages.esc(a.verdict)}: <code>{pages.esc(os.path.basename(path))}</code></div>")
    write_tune_report(results, {axis: runs}, os.path.join(out, "tune.html"),
                      title="delaycomp demo: which compensator to deploy (tune)")
    html = ("<h2>Which compensator to deploy (delaycomp tune)</h2>" + "".join(items)
            + "<p class='note'>Cross-validated over the recordings; details in <a href='tune.html'>tune.html</a>.</p>")
    return {"lines": lines, "html": html, "files": files, "json": [r.to_dict() for r in results]}


def _run(args):
    from .. import evaluate as E
    from .. import predictors as P
    from ..readers import read_run
    from ..report import render_report
    from ..sim.experiment import SimSetup, prepare, record_runs, run_experiment
    from ..sim.report import experiment_section
    from .experiment import format_summary

    if args.live or args.image_generator:
        from ..bridge_live import default_cases, live_main, tuned_cases

        cases = default_cases()
        if not args.quick:
            # record a training session, tune on it, and run the tuned design live too
            if not args.json:
                print("recording a 20 s training session and tuning roll, pitch and yaw on it ...", file=sys.stderr)
            cases += tuned_cases()
        return live_main(cases, 18.0 if not args.quick else 6.0, image_generator=args.image_generator,
                         as_json=args.json)
    if args.runs < 1:
        raise UsageError(f"--runs must be >= 1, got {args.runs}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    seeds = seeds_arg(args.seeds)
    from ._common import check_output_dir

    check_output_dir(args.output, "-o")
    n_runs = 4 if args.quick else args.runs
    if args.quick:
        seeds = seeds[:1]
    show = not args.json
    t0 = time.perf_counter()
    timings = {}
    out = args.output
    runs_dir = os.path.join(out, "runs")

    # 1. Piloted approaches at the report's 16 ms frame (JSBSim at 8 ms, 2 steps per frame).
    approach = SimSetup(aircraft="737", frame_s=0.016)
    prep = prepare(approach)
    with progress_bar("1/4 flying approaches", n_runs, enabled=show) as bar:
        rows = record_runs(prep, "offset-approach", range(1, n_runs + 1), runs_dir, jobs=args.jobs, progress=bar)
    runs = [read_run(r["file"], format="delaycomp-csv") for r in rows]
    timings["simulate_s"] = time.perf_counter() - t0

    # 2. Offline evaluation (Chapter 5): every predictor at the report's four delays, and
    #    McFarland / SA / state-space over 48-288 ms (Table 5.6).
    t1 = time.perf_counter()
    refpath = os.path.join(runs_dir, "reference_model.json")
    options = {"reference_model": os.path.abspath(refpath)}
    preds = [p for p in P.names()]
    if show:
        print("evaluating offline (2/4) ...", file=sys.stderr)
    ev = E.evaluate(runs, predictors=preds, delays_ms=OFFLINE_DELAYS_MS, options=options, jobs=args.jobs,
                    progress=show)
    sens_delays = SENSITIVITY_DELAYS_MS if not args.quick else OFFLINE_DELAYS_MS
    ev6 = E.evaluate(runs, predictors=[p for p, _ in TABLE_5_5], delays_ms=sens_delays, options=options,
                     jobs=args.jobs, progress=show)
    timings["offline_s"] = time.perf_counter() - t1

    # 3. Closed loop: roll tracking at 60 Hz with the delay in the visual path.
    t2 = time.perf_counter()
    loop_setup = SimSetup(aircraft="737")
    n_loop = len(seeds) * (1 + 3 * len(LOOP_COMPENSATORS))
    with progress_bar("3/4 closed loop", n_loop, enabled=show) as bar:
        res = run_experiment(loop_setup, "roll-tracking", LOOP_DELAYS_MS, LOOP_COMPENSATORS, seeds,
                             jobs=args.jobs, progress=bar)
    timings["closed_loop_s"] = time.perf_counter() - t2

    # 4. Which compensator to deploy at each delay on these recordings (delaycomp tune).
    t3 = time.perf_counter()
    # the recordings carry their linearized model: no identification needed here (delaycomp tune does it)
    verdict = demo_verdict(runs, OFFLINE_DELAYS_MS, out, [os.path.abspath(refpath)], jobs=args.jobs,
                           quick=args.quick, show=show)
    timings["tune_s"] = time.perf_counter() - t3

    # Report.
    os.makedirs(out, exist_ok=True)
    page = os.path.join(out, "report.html")
    offline_html = render_report(ev, runs, options=options,
                                 title="delaycomp demo: 16 piloted 737 approaches (JSBSim), offline and closed loop")
    t56 = format_table_5_6(ev6, sens_delays, approach.frame_s)
    extra = ("<h2>Table 5.6 layout: McFarland, adaptive (SA) and state-space predictors, 48-288 ms</h2><pre>"
             + t56 + "</pre>" + experiment_section(res, "Closed-loop comparison (roll tracking, 737, 60 Hz)")
             + verdict["html"])
    text = offline_html.replace("</body></html>", extra + "</body></html>")
    with open(page, "w", encoding="utf-8") as fh:
        fh.write(text)
    ev.to_pandas().to_csv(os.path.join(out, "offline.csv"), index=False)
    ev6.to_pandas().to_csv(os.path.join(out, "offline_sensitivity.csv"), index=False)
    res.table.to_csv(os.path.join(out, "closed_loop.csv"), index=False)
    from ..sim.closed_loop_handling import closed_loop_handling, format_closed_loop_handling, records

    hq = closed_loop_handling(res)  # pilot lead, PIO figure and Level per condition (docs/handling.md)
    timings["total_s"] = time.perf_counter() - t0
    restored = res.restored(200.0)
    if args.json:
        print_json({"output": out, "report": page, "runs": [r["file"] for r in rows], "timings": timings,
                    "offline_table_5_5": ev.summary().to_dict(orient="records"),
                    "closed_loop": res.summary().to_dict(orient="records"),
                    "restored_within_20pct_at_200ms": restored, "closed_loop_handling": records(hq),
                    "unavailable": ev.unavailable(),
                    "tune": verdict["json"]})
        return 0
    print(f"delaycomp demo: {n_runs} piloted offset approaches on JSBSim's 737 (flaps 0.5, 2000 ft, 150 kt, light "
          f"turbulence; crossover pilot with remnant), 16 ms frames; recordings in {runs_dir}/")
    print()
    print(format_table_5_5(ev, OFFLINE_DELAYS_MS, approach.frame_s))
    print()
    print("Gain error index E (Eq. 5.1), every predictor, mean over runs (oracle = non-causal limit):")
    print(format_gain_table(ev, OFFLINE_DELAYS_MS, approach.frame_s))
    print()
    print(t56)
    for name, why in ev.unavailable().items():
        print(f"not evaluated: {name}: {why}")
    print()
    print("Closed loop (roll tracking, 60 Hz, delay in the visual path): RMSE (deg), ratio to 0 ms, phase margin (deg)")
    print(format_summary(res))
    print("within 20 % of the undelayed RMSE at 200 ms: " + (", ".join(f"{k} ({v:.2f})" for k, v in restored.items())
                                                          or "none"))
    print(format_closed_loop_handling(hq))
    print()
    print("Which compensator to deploy on these recordings (delaycomp tune, cross-validated over the runs):")
    for line in verdict["lines"]:
        print("  " + line)
    print()
    print(f"report: {page}   (simulate {timings['simulate_s']:.1f} s, offline {timings['offline_s']:.1f} s, "
          f"closed loop {timings['closed_loop_s']:.1f} s, tune {timings['tune_s']:.1f} s, "
          f"total {timings['total_s']:.1f} s)")
    return 0
