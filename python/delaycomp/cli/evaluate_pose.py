"""`delaycomp evaluate --format pose`: pose predictors on orientation (+ position)
traces, angular error on SO(3) per horizon (delaycomp.pose)."""

import math
import sys
import warnings

from ._common import UsageError, names_arg, print_json

__all__ = ["run_pose"]

DEFAULT_HORIZONS_MS = (20.0, 50.0, 100.0)


def run_pose(args):
    """Handle ``delaycomp evaluate FILES --format pose`` (options of `evaluate`)."""
    from ..catalog import PREDICTORS as SCALAR_PREDICTORS
    from ..pose.evaluate import evaluate_pose
    from ..pose.predictors import DEFAULT_NAMES, REGISTRY
    from ..pose.runs import read_pose

    # The scalar predictor list is the option's default: for pose traces the pose default applies.
    if args.predictors == ",".join(SCALAR_PREDICTORS):
        preds = list(DEFAULT_NAMES)
    else:
        preds = names_arg(args.predictors, list(REGISTRY), "--predictors", "pose predictor")
    horizons = tuple(args.horizons_ms) if args.horizons_ms else DEFAULT_HORIZONS_MS
    if any(not (h > 0) for h in horizons):
        raise UsageError(f"--horizons-ms must be > 0, got {list(horizons)}")
    if args.warmup is not None and not (args.warmup >= 0 and math.isfinite(args.warmup)):
        raise UsageError(f"--warmup-s must be >= 0, got {args.warmup}")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        runs = [read_pose(f, mapping=args.map) for f in args.files]
    for m in caught:
        print(f"delaycomp evaluate: warning: {m.message}", file=sys.stderr)
    for r in runs:
        how = ("from its wx, wy, wz columns (gyro)" if r.omega is not None else
               "estimated causally by backward differences on SO(3) (the core's pose kinds)")
        print(f"delaycomp evaluate: {r.name}: angular velocity {how}", file=sys.stderr)
    ev = evaluate_pose(runs, preds, horizons, warmup_s=args.warmup)
    if args.csv:
        ev.to_pandas().to_csv(args.csv, index=False)
    if args.output:
        from ..pose.report import write_pose_report

        write_pose_report(ev, runs, args.output)
        print(f"delaycomp evaluate: wrote {args.output}", file=sys.stderr)
    if args.json:
        print_json(ev.to_records())
    else:
        _print_tables(ev, any(r.has_position for r in runs))
    return 0


def _print_tables(ev, with_position):
    from rich.table import Table

    from ._common import print_table

    for h in ev.horizons_ms:
        t = Table(title=f"Angular error at {h:g} ms, best first (mean over files)", title_justify="left")
        for c in ("predictor", "MAE (deg)", "RMS (deg)", "p99 (deg)") + (("pos MAE (mm)",) if with_position else ()):
            t.add_column(c, justify="left" if c == "predictor" else "right")
        pos = {}
        if with_position:
            for r in ev.records:
                if r["horizon_ms"] == h and r["position_mae_mm"] is not None:
                    pos.setdefault(r["predictor"], []).append(r["position_mae_mm"])
        for name, mae, rms, p99 in ev.ranking(h):
            row = [name, f"{mae:.3f}", f"{rms:.3f}", f"{p99:.2f}"]
            if with_position:
                v = pos.get(name)
                row.append(f"{sum(v) / len(v):.2f}" if v else "n/a")
            t.add_row(*row)
        print_table(t)
