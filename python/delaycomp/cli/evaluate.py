"""`delaycomp evaluate`: the offline test protocol of Chapter 5 on recorded runs."""

import math
import sys

from ._cluster import add_cluster_argument, cluster_arg
from ._common import UsageError, float_list, int_list, names_arg, print_json
from ._runs import read_cli_runs

__all__ = ["register"]

DEFAULT_DELAYS = "48,96,192,288"


def register(sub):
    """Add the `evaluate` subcommand."""
    from ._common import deprecated_alias

    from ..catalog import PREDICTORS

    p = sub.add_parser(
        "evaluate",
        help="evaluate predictors offline on recorded runs (Sec. 5: gain error index, effective prediction, spikes)",
        description=(
            "Run each predictor causally on each recorded run, delay its output by t_d and compare with the "
            "undelayed signal (Sec. 5.2). Metrics exclude a warm-up (default 2 t_d + 1 s, i.e. 2n + 60 frames "
            "at 60 Hz). Prints the tables of mean and std across runs (Tables 5.1-5.6) or, with --json, one "
            "record per file, predictor and delay. McFarland uses sinusoidal tuning with w0 = 6 pi rad/s; "
            "mcfarland-sr adds spike reduction with mu = 2.5; the state-space predictor uses the format's own "
            "plant as reference model (cphs2017-plant for cphs2017) unless --reference-model is given; "
            "'oracle' and 'oracle-state' are the least-squares optimal fixed-coefficient predictors of the "
            "velocity and state families fitted non-causally on each run (limits, not usable predictors)."
        ),
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="recorded runs")
    p.add_argument(
        "--format",
        default="cphs2017",
        help="file format: cphs2017, delaycomp-csv, csv, mat, parquet, ulog, dataflash, jsbsim, fgnetfdm-record or auto (default: cphs2017)",
    )
    p.add_argument("--axis", default="roll", choices=["roll", "pitch", "yaw"],
                   help="axis for ulog/dataflash/jsbsim/fgnetfdm-record (default: roll; yaw unwrapped)")
    p.add_argument("--time-unit", default="auto", choices=["auto", "s", "ms", "us", "ns"],
                   help="unit of the time column of csv/mat/parquet tables (default: detected, and said)")
    p.add_argument(
        "--map",
        action="append",
        default=[],
        metavar="SIGNAL=COLUMN",
        help="column mapping for csv/parquet/jsbsim, e.g. --map t=time --map y=roll --map dy=p (repeatable)",
    )
    p.add_argument(
        "--delays-ms",
        dest="delays",
        type=float_list,
        default=None,
        metavar="MS,...",
        help=f"delays in ms, each rounded to the nearest whole frame (default: {DEFAULT_DELAYS})",
    )
    p.add_argument(
        "--delays-frames",
        dest="delay_frames",
        type=int_list,
        default=None,
        metavar="N,...",
        help="delays in whole frames (overrides --delays-ms)",
    )
    p.add_argument(
        "--predictors",
        default=",".join(PREDICTORS),
        metavar="NAME,...",
        help=f"predictors to evaluate (default: all: {','.join(PREDICTORS)})",
    )
    p.add_argument(
        "--reference-model",
        default=None,
        metavar="identified|NAME|FILE",
        help="reference model of the state-space predictor (default: the format's plant, e.g. cphs2017-plant); "
        "'identified': identified from u -> y on held-out data (leave-one-run-out with several runs; with one "
        "run, a time split that scores every predictor on the last 30 %% only)",
    )
    p.add_argument("--option", action="append", default=[], metavar="PREDICTOR.KEY=VALUE",
                   help="an option of one predictor, e.g. --option mcfarland.w0_rad_s=2 --option "
                        "rls-forgetting.lambda=0.995 --option rls-forgetting.taps=4 --option mcfarland-sr.mu=1.5 "
                        "(repeatable; the adaptive predictors take the keys of docs/adaptive.md)")
    p.add_argument("--config", default=None, metavar="FILE.json",
                   help="predictor options as JSON: {\"predictors\": {\"mcfarland\": {\"w0_rad_s\": 2}}, "
                        "\"reference_model\": ...}; --option entries override it")
    p.add_argument("--design", action="append", default=[], metavar="FILE",
                   help="a saved design (delaycomp tune -o, delaycomp design --json) scored beside the predictors "
                        "as design:<file stem>, at its own delay and frame (repeatable)")
    p.add_argument("--warmup-s", dest="warmup", type=float, default=None, metavar="S", help="warm-up excluded from the metrics in s (default: 2 t_d + 1 s)")
    p.add_argument("--mu", type=float, default=2.5, help="spike threshold mu of Eq. (4.1) for the spike count (default: 2.5)")
    p.add_argument("--jobs", type=int, default=2, metavar="N", help="worker processes (default: 2)")
    add_cluster_argument(p)
    p.add_argument("--records-parquet", default=None, metavar="DIR",
                   help="write each run's records to DIR/part-<i>.parquet as soon as it is done (a new directory); "
                        "without --json, -o or --csv the records are not kept in memory and the tables are read "
                        "back from DIR (docs/distributed.md)")
    p.add_argument("--json", action="store_true", help="print the records as one JSON list")
    p.add_argument("-o", "--output", default=None, metavar="REPORT.html", help="write a self-contained HTML report")
    p.add_argument("--csv", default=None, metavar="FILE", help="write the tidy table as CSV")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--horizons-ms", type=float_list, default=None, metavar="MS,...",
                   help="--format pose: prediction horizons in ms (default: 20,50,100); see docs/pose.md")
    for old, new in (("--delays", "--delays-ms"), ("--delay-frames", "--delays-frames"), ("--warmup", "--warmup-s")):
        deprecated_alias(p, old, new)
    p.set_defaults(func=_run)


def _option_value(text):
    import json

    try:
        return json.loads(text)
    except ValueError:
        return text


def predictor_options(config, items):
    """Options from ``--config FILE`` and ``--option PREDICTOR.KEY=VALUE`` entries:
    ``{'predictors': {name: {key: value}}, ...}`` (values parsed as JSON where
    they are, else kept as text)."""
    import json

    from ..predictors import REGISTRY

    options = {}
    if config:
        try:
            with open(config, encoding="utf-8") as fh:
                options = json.load(fh)
        except json.JSONDecodeError as e:
            raise UsageError(f"--config {config}: line {e.lineno}, column {e.colno}: {e.msg}") from None
        if not isinstance(options, dict):
            raise UsageError(f"--config {config}: must hold a JSON object")
    per = options.setdefault("predictors", {})
    if not isinstance(per, dict):
        raise UsageError(f"--config {config}: 'predictors' must map predictor names to options")
    for it in items:
        head, eq, value = it.partition("=")
        name, dot, key = head.rpartition(".")
        if not eq or not dot or not name or not key:
            raise UsageError(f"--option expects PREDICTOR.KEY=VALUE, got {it!r}")
        if name not in REGISTRY:
            raise UsageError(f"--option {it}: unknown predictor {name!r}; known: {', '.join(REGISTRY)}")
        per.setdefault(name, {})[key.strip()] = _option_value(value.strip())
    for name in per:
        if name not in REGISTRY:
            raise UsageError(f"--config {config}: unknown predictor {name!r}; known: {', '.join(REGISTRY)}")
    return options


def _run(args):
    if str(args.format).lower() == "pose":  # orientation + position traces: delaycomp.pose
        from .evaluate_pose import run_pose

        return run_pose(args)
    from ..evaluate import DEFAULT_DELAYS_MS, delay_frames_from_ms, evaluate
    from ..predictors import REGISTRY

    preds = names_arg(args.predictors, list(REGISTRY), "--predictors", "predictor")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    if args.warmup is not None and not (args.warmup >= 0 and math.isfinite(args.warmup)):
        raise UsageError(f"--warmup-s must be >= 0, got {args.warmup}")
    if args.delay_frames is not None and any(n < 1 for n in args.delay_frames):
        raise UsageError(f"--delays-frames must be >= 1, got {args.delay_frames}")
    if args.delays is not None and any(d <= 0 for d in args.delays):
        raise UsageError(f"--delays-ms must be > 0, got {args.delays}")
    from ._common import check_output_file

    check_output_file(args.output, "-o")
    check_output_file(args.csv, "--csv")
    cluster = cluster_arg(args)
    keep = not args.records_parquet or bool(args.json or args.output or args.csv)
    # records streamed and not kept: the workers read the files, the client keeps their descriptions only
    flat = not keep and args.reference_model != "identified"
    runs = read_cli_runs(args, command="evaluate", sources=flat)
    delays_ms = tuple(args.delays) if args.delays else DEFAULT_DELAYS_MS
    from ._delays import check_delays

    if args.delay_frames is not None:
        check_delays(runs, args.delay_frames, in_frames=True, warmup_s=args.warmup, option="--delays-frames")
    else:
        check_delays(runs, delays_ms, warmup_s=args.warmup, option="--delays-ms")
    options = predictor_options(args.config, args.option)
    if args.reference_model:
        options["reference_model"] = args.reference_model
    if args.delay_frames is None:
        # the rounding to whole frames, shown for the first run's frame
        T = runs[0].frame_s
        frames = [delay_frames_from_ms(d, T) for d in delays_ms]
        shown = ", ".join(f"{d:g} ms -> {n} frames = {n * T * 1e3:.4g} ms" for d, n in zip(delays_ms, frames))
        print(f"delaycomp evaluate: delays at {1 / T:.4g} Hz: {shown}", file=sys.stderr)
    ev = evaluate(
        runs,
        predictors=preds,
        delays_frames=args.delay_frames,
        delays_ms=None if args.delay_frames else delays_ms,
        warmup_s=args.warmup,
        options=options,
        spike_mu=args.mu,
        jobs=args.jobs,
        progress=not args.no_progress and not args.json and sys.stderr.isatty(),
        designs=args.design,
        cluster=cluster,
        records_parquet=args.records_parquet,
        keep_records=keep,
    )
    summary = None
    unavailable, poor = ev.unavailable(), ev.poor_fits()
    if not keep:
        from ..recordstore import scan

        summary, unavailable, poor = scan(args.records_parquet, predictors=ev.predictors)
    if args.records_parquet:
        print(f"delaycomp evaluate: wrote the records to {args.records_parquet}", file=sys.stderr)
    for name, why in unavailable.items():
        print(f"delaycomp evaluate: warning: {name}: {why}", file=sys.stderr)
    if poor:
        # said once for all the runs it concerns, not once per file
        lo, hi = 100 * min(poor.values()), 100 * max(poor.values())
        which = (f"{next(iter(poor))}: " if len(poor) == 1 else
                 f"{len(poor)} of {len(runs)} runs ({', '.join(list(poor)[:3])}{', ...' if len(poor) > 3 else ''}): ")
        share = f"{lo:.0f} %" if len(poor) == 1 or round(lo) == round(hi) else f"{lo:.0f}-{hi:.0f} %"
        print(f"delaycomp evaluate: warning: {which}the smooth fit (4th-order polynomial + 13 sinusoids) explains "
              f"only {share} of y; effective_prediction_ms (the report's fit method) is unreliable there, "
              f"read effective_prediction_align_ms", file=sys.stderr)
    if args.csv:
        ev.to_pandas().to_csv(args.csv, index=False)
    if args.output:
        from ..report import write_report

        write_report(ev, runs, args.output, options=options)
        print(f"delaycomp evaluate: wrote {args.output}", file=sys.stderr)
    if args.json:
        print_json(ev.to_records())
    else:
        _print_tables(ev, summary)
    return 0


def _print_tables(ev, summary=None):
    from rich.table import Table

    from ._common import print_table

    s = ev.summary() if summary is None else summary
    delays = sorted(s["delay_ms"].unique())
    # one run has no spread: its tables show the values alone, not "(std)" of 0 or nan
    one_run = bool(len(s)) and int(s["runs"].max()) <= 1
    for title, metric, fmt in (
        ("Effective prediction (ms), report's fit method: mean (std) across runs (Table 5.1 layout)",
         "effective_prediction_ms", "{:.1f} ({:.1f})"),
        ("Effective prediction (ms), least-squares alignment: mean (std)", "effective_prediction_align_ms", "{:.1f} ({:.1f})"),
        ("Gain error index E, Eq. (5.1): mean (std) across runs (Table 5.2 layout)", "gain_error_index", "{:.4g} ({:.2g})"),
        ("E / E uncompensated: mean (std)", "gain_error_normalized", "{:.3g} ({:.2g})"),
        ("Spike frames per run (Eq. (4.1), r_d >= mu): mean (std)", "spike_count", "{:.1f} ({:.1f})"),
        ("Largest spike ratio r_d: mean (std)", "max_spike_ratio", "{:.2f} ({:.2f})"),
    ):
        if one_run:
            title = title.replace(": mean (std) across runs", ", one run").replace(": mean (std)", ", one run")
            fmt = fmt.split(" (")[0]
        t = Table(title=title, title_justify="left")
        t.add_column("predictor")
        for d in delays:
            t.add_column(f"{d:.4g} ms", justify="right")
        by = {(r.predictor, r.delay_ms): r for r in s.itertuples()}
        for p in ev.predictors:
            row = [p]
            for d in delays:
                r = by.get((p, d))
                if r is None:
                    row.append("n/a")
                    continue
                sd = getattr(r, f"{metric}_std")
                row.append(fmt.format(getattr(r, f"{metric}_mean"), 0.0 if sd != sd else sd))
            t.add_row(*row)
        print_table(t)
