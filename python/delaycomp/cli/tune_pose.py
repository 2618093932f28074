"""`delaycomp tune FILES --format pose`: which head-pose (or entity-pose) predictor to
deploy at a horizon, tuned on the first part of each trace and scored on the rest."""

import sys
import warnings


from ._common import print_json

__all__ = ["run_pose_tune", "TUNE_FRACTION"]

#: Fraction of each trace the hyperparameters are tuned on; the rest scores them.
TUNE_FRACTION = 0.4


def _median_params(per_run):
    """One parameter set from per-run optima: the median (geometric for the
    Kalman process noises, which are searched on a log grid)."""
    import numpy as np

    out = {}
    for key in per_run[0]:
        vals = np.array([p[key] for p in per_run], dtype=float)
        out[key] = float(np.exp(np.median(np.log(vals)))) if "_q_" in key else float(np.median(vals))
    return out


def run_pose_tune(args):
    """Handle ``delaycomp tune FILES --format pose --delays-ms D[,D...]``."""
    import numpy as np

    from ..pose.evaluate import evaluate_pose_run
    from ..pose.predictors import DEFAULT_NAMES, design
    from ..pose.runs import read_pose
    from ..pose.tune import tune_pose

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        runs = [read_pose(f, mapping=args.map) for f in args.files]
    for m in caught:
        print(f"delaycomp tune: warning: {m.message}", file=sys.stderr)
    results = []
    for d in args.delay_ms:
        horizons = (float(d),)
        tuned = [tune_pose(r.slice(0.0, TUNE_FRACTION), horizons).params for r in runs]
        params = _median_params(tuned)
        rows = {}
        for r in runs:
            for rec in evaluate_pose_run(r.slice(TUNE_FRACTION, 1.0), DEFAULT_NAMES, horizons, params=params):
                rows.setdefault(rec["predictor"], []).append(rec)
        cands = []
        for name, recs in rows.items():
            mae = float(np.mean([x["angular_mae_deg"] for x in recs]))
            cands.append({"predictor": name, "params": {k: v for k, v in params.items() if name.split("-")[0] in k},
                          "angular_mae_deg": mae,
                          "angular_rmse_deg": float(np.mean([x["angular_rmse_deg"] for x in recs])),
                          "angular_p99_deg": float(np.mean([x["angular_p99_deg"] for x in recs]))})
        cands.sort(key=lambda c: c["angular_mae_deg"])
        none = next(c for c in cands if c["predictor"] == "none")
        for c in cands:
            c["error_normalized"] = c["angular_mae_deg"] / none["angular_mae_deg"] if none["angular_mae_deg"] > 0 else None
        best = cands[0]
        dz = design(best["predictor"], runs[0].frame_s, float(d) * 1e-3, params)
        verdict = (f"pose at {d:g} ms: use {best['predictor']}: mean angular error {best['angular_mae_deg']:.3g} deg "
                   f"(p99 {best['angular_p99_deg']:.3g}) against {none['angular_mae_deg']:.3g} deg without prediction "
                   f"({best['error_normalized']:.2g} of it); tuned on the first {TUNE_FRACTION:.0%} of each trace, "
                   f"scored on the rest")
        results.append({"delay_ms": float(d), "recommended": best["predictor"], "design": dz, "verdict": verdict,
                        "params": params, "candidates": cands})
        if args.output:
            path = args.output if len(args.delay_ms) == 1 else args.output.replace(".json", "") + f"-{d:g}ms.json"
            from ._common import write_json

            write_json(path, dz)
            print(f"delaycomp tune: wrote {path}", file=sys.stderr)
    if args.json:
        print_json(results[0] if len(results) == 1 else {"results": results})
        return 0
    for res in results:
        print(res["verdict"])
        for c in res["candidates"][: args.top]:
            print(f"  {c['predictor']:<20} MAE {c['angular_mae_deg']:7.3f}  RMS {c['angular_rmse_deg']:7.3f}  "
                  f"p99 {c['angular_p99_deg']:7.3f} deg  ({c['error_normalized']:.3g} of none)")
        print()
    return 0
