"""`delaycomp tune`: which compensator to deploy on these recordings, tuned how, and
how much better than nothing it is (cross-validated; :mod:`delaycomp.tune`)."""

import math
import os
import sys

from ._cluster import add_cluster_argument, cluster_arg
from ._common import UsageError, float_list, print_json
from ._runs import add_run_arguments, read_cli_runs

__all__ = ["register", "format_candidates"]

#: Formats whose reader takes an axis (roll, pitch); the others hold one signal.
AXIS_FORMATS = ("ulog", "dataflash", "jsbsim", "fgnetfdm-record")


def register(sub):
    """Add the `tune` subcommand."""
    from ._common import deprecated_alias

    p = sub.add_parser(
        "tune",
        help="search every causal predictor and its tuning on recorded runs; recommend one per axis",
        description=(
            "Score every causal predictor and its hyperparameters (McFarland w0, time-domain least squares, "
            "spike-reduction mu, lead/lag, the adaptive algorithms with their taps, forgetting factors and "
            "gains, the state-space predictor with a model identified on training data) by cross-validation "
            "that never scores a candidate on data it was fitted on: groups of whole runs (leave one run out "
            "up to 10 runs), or with one run a time split (fitted on the first half, scored on the second). "
            "The score is validation E / validation E of no compensation (Eq. (5.1)); the bound is the "
            "fixed-coefficient oracle fitted non-causally on the validation data. Prints a verdict per axis; "
            "-o writes the recommended design as runtime JSON (several axes: one 'bank' design, one channel "
            "per axis) for the C ABI, load_filter and the bridge."
        ),
    )
    add_run_arguments(p, multi_axis=True)
    p.add_argument("--delays-ms", dest="delay_ms", type=float_list, required=True, metavar="D[,D...]",
                   help="delay(s) to compensate in ms, each snapped to the nearest whole frame")
    p.add_argument("--reference-model", action="append", default=[], metavar="NAME|FILE",
                   help="a state-space reference model to try (repeatable); a model identified on the training "
                        "data is always tried where the runs have u, and the format's plant for cphs2017")
    p.add_argument("--no-identify", action="store_true",
                   help="do not try the state-space predictor with an identified model")
    p.add_argument("--quick", action="store_true", help="a reduced grid (a smoke test)")
    p.add_argument("--mu", type=float, default=2.5, help="spike threshold mu of Eq. (4.1) for the spike counts (default 2.5)")
    p.add_argument("--top", type=int, default=10, help="candidates listed per axis (default 10)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object (one delay: recommended, design, candidates, "
                        "bound_gain_error_normalized, axes; several delays: {'results': [...]})")
    p.add_argument("-o", "--output", default=None, metavar="DESIGN.json",
                   help="write the recommended design (several delays: DESIGN-<ms>ms.json each)")
    p.add_argument("--report", default=None, metavar="TUNE.html", help="write a self-contained HTML report")
    p.add_argument("--jobs", type=int, default=2, metavar="N",
                   help="worker processes over the (axis, delay) searches (default 2)")
    add_cluster_argument(p)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    deprecated_alias(p, "--delay-ms", "--delays-ms")
    p.set_defaults(func=_run)


def _axes(args):
    fmt = str(args.format).lower()
    if args.axis is None:
        return ["roll"] if fmt in AXIS_FORMATS else [None]
    axes = [a.strip() for a in args.axis.split(",") if a.strip()]
    if not axes:
        raise UsageError("--axis: give at least one axis")
    if fmt not in AXIS_FORMATS and len(axes) > 1:
        raise UsageError(f"--axis: format {args.format} holds one signal; give one --axis label, or run tune per file set")
    for a in axes:
        if fmt in AXIS_FORMATS and a not in ("roll", "pitch", "yaw"):
            raise UsageError(f"--axis: unknown axis {a!r} for {args.format}; known: roll, pitch, yaw")
    return axes


def _check_output(path, option):
    from ._common import check_output_file

    check_output_file(path, option)


def _design_path(base, delay_ms, several):
    if not several:
        return base
    stem, ext = os.path.splitext(base)
    return f"{stem}-{delay_ms:g}ms{ext or '.json'}"


def format_candidates(axis_tune, top=10):
    """Plain-text table of the best ``top`` candidates and the defaults."""
    a = axis_tune
    shown = list(a.scores[:top])
    for s in a.scores[top:]:
        if (s.candidate.default or s.candidate.predictor == "state-space") and s not in shown:
            shown.append(s)
    w = max(24, max(len(s.candidate.label) for s in shown))
    lines = [f"  {'rank':>4}  {'candidate':<{w}}  {'E/E_none':>9}  {'pred ms':>7}  {'spikes/min':>10}  {'~ns':>4}"]
    rank = {id(s): i + 1 for i, s in enumerate(a.scores)}
    for s in shown:
        g = s.gain_error_normalized
        if g != g:
            lines.append(f"  {'-':>4}  {s.candidate.label:<{w}}  {'n/a':>9}  {s.error[:60]}")
            continue
        eff = "" if s.effective_prediction_ms != s.effective_prediction_ms else f"{s.effective_prediction_ms:.1f}"
        spm = "" if s.spikes_per_min != s.spikes_per_min else f"{s.spikes_per_min:.1f}"
        mark = "*" if s is a.recommended else (" d" if s.candidate.default else "")
        lines.append(f"  {rank[id(s)]:>4}  {s.candidate.label:<{w}}  {g:>9.3g}  {eff:>7}  {spm:>10}  "
                     f"{s.candidate.cost_ns:>4.0f} {mark}")
    b = a.bound_gain_error_normalized
    lines.append(f"  {'':>4}  {'BOUND: fixed-coefficient oracle (non-causal)':<{w}}  "
                 f"{'n/a' if b != b else format(b, '.3g'):>9}")
    if a.bound_state_gain_error_normalized is not None:
        lines.append(f"  {'':>4}  {'BOUND: state-family oracle (non-causal)':<{w}}  "
                     f"{a.bound_state_gain_error_normalized:>9.3g}")
    lines.append("  (* recommended, d = a predictor at its defaults; ~ns = approximate cost per sample)")
    return "\n".join(lines)


def _run(args):
    if any(not (d > 0 and math.isfinite(d)) for d in args.delay_ms) or not args.delay_ms:
        raise UsageError(f"--delays-ms must be > 0, got {args.delay_ms}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    cluster_arg(args)
    if args.top < 1:
        raise UsageError(f"--top must be >= 1, got {args.top}")
    if not (args.mu > 0):
        raise UsageError(f"--mu must be > 0, got {args.mu}")
    for path, opt in ((args.output, "-o"), (args.report, "--report")):
        if path:
            _check_output(path, opt)
    if str(args.format).lower() == "pose":
        from .tune_pose import run_pose_tune

        return run_pose_tune(args)
    axes = _axes(args)
    runs_by_axis = {}
    for axis in axes:
        runs = read_cli_runs(args, axis=axis, command="tune")
        runs_by_axis[axis or "y"] = runs
    from ._delays import check_delays

    check_delays(runs, args.delay_ms, command="tune", option="--delays-ms")
    refs = list(args.reference_model)
    fmt = str(args.format).lower()
    from ..predictors import FORMAT_REFERENCE_MODELS

    if fmt in FORMAT_REFERENCE_MODELS and FORMAT_REFERENCE_MODELS[fmt] not in refs:
        refs.append(FORMAT_REFERENCE_MODELS[fmt])
    show = not args.no_progress and not args.json and sys.stderr.isatty()
    several = len(args.delay_ms) > 1
    results = _tune_with_progress(runs_by_axis, args.delay_ms, refs, args, show)
    for d, res in zip(args.delay_ms, results):
        if args.output:
            path = res.write_design(_design_path(args.output, d, several))
            print(f"delaycomp tune: wrote {path}", file=sys.stderr)
    if args.report:
        from ..tune_report import write_tune_report

        write_tune_report(results, runs_by_axis, args.report)
        print(f"delaycomp tune: wrote {args.report}", file=sys.stderr)
    if args.json:
        print_json(results[0].to_dict() if not several else {"results": [r.to_dict() for r in results]})
        return 0
    for res in results:
        for a in res.axes:
            print(a.verdict)
            for w in a.warnings:
                print(f"  warning: {w}")
            print(f"  scored by {a.scheme} on {len(a.runs)} run(s); nested cross-validation of the choice: "
                  f"{a.nested_gain_error_normalized:.3g}; best default: {a.best_default.candidate.label} "
                  f"{a.best_default.gain_error_normalized:.3g}")
            print(format_candidates(a, args.top))
            print()
    return 0


def _tune_with_progress(runs_by_axis, delays_ms, refs, args, show):
    from ..tune import tune_delays

    kw = dict(reference_models=refs, identify=not args.no_identify, quick=args.quick, spike_mu=args.mu,
              jobs=args.jobs, cluster=cluster_arg(args))
    if not show:
        return tune_delays(runs_by_axis, delays_ms, **kw)
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("tuning"), BarColumn(), MofNCompleteColumn(), TextColumn("axis x delay searches"),
                  TimeElapsedColumn(), console=Console(stderr=True), transient=True) as prog:
        task = prog.add_task("", total=len(delays_ms) * len(runs_by_axis))

        def cb(done, total):
            prog.update(task, completed=done, total=total)

        return tune_delays(runs_by_axis, delays_ms, progress=cb, **kw)
