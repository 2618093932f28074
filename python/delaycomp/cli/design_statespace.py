"""`delaycomp design state-space`: the reference-model state-space predictor (Sec. 4.5).

Prints the five coefficients (Eq. (4.42) for a 4th-order model, Eq. (4.43) for a 3rd-order
one), the reference model and its bandwidth; ``--json`` prints a document that loads as a
runtime filter of kind ``state_space_coeff`` (``delaycomp.load_filter``, C ``dc_filter_new``).
"""

from ._common import UsageError, positive_float, print_json

__all__ = ["register"]


def register(dsub):
    """Add `design state-space`."""
    from ._common import deprecated_alias

    p = dsub.add_parser(
        "state-space",
        help="reference-model state-space predictor (Sec. 4.5): coefficients c0..c4",
        description="Design the reference-model state-space predictor of Sec. 4.5: "
        "y_p = c0 y + c1 y' + c2 y'' + c3 u + c4 I, I = integral of (w_u u + w_y y).",
    )
    p.add_argument("--reference-model", required=True, metavar="NAME|FILE",
                   help="a named reference model (model-ii, cphs2017-plant, 737-roll, 737-pitch, ...) "
                   "or a JSON file with num and den")
    p.add_argument("--delay-s", dest="delay", required=True, type=positive_float, metavar="S",
                   help="prediction time t_d, s")
    p.add_argument("--frame-s", dest="frame", type=positive_float, default=0.016, metavar="S",
                   help="frame period of the runtime's integral, s (default 0.016)")
    p.add_argument("--approx", choices=["taylor"], default=None,
                   help="use the t_d^4 Taylor coefficients of Tables 4.6/4.8 (corrected)")
    p.add_argument("--x4", choices=["exact", "report"], default="exact",
                   help="4th order: x4 = int(b0 u - a0 y) (exact, default) or b0 int(u) (Eq. (4.33))")
    p.add_argument("--form", choices=["coeff", "full"], default="coeff",
                   help="runtime kind: state_space_coeff (default) or the full n-state state_space")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    for old, new in (("--delay", "--delay-s"), ("--frame", "--frame-s")):
        deprecated_alias(p, old, new)
    p.set_defaults(func=_run)


def _run(args):
    from .. import refmodels, statespace
    from ..errors import DesignError

    try:
        model = refmodels.load(args.reference_model)
    except (DesignError, FileNotFoundError) as e:
        raise UsageError(f"--reference-model: {e}") from None
    pred = statespace.reference_model_predictor(model, args.delay, frame_s=args.frame, x4=args.x4,
                                                approx=args.approx)
    doc = pred.design(args.form if args.approx is None else "coeff")
    eq = "4.42" if pred.order == 4 else "4.43" if pred.order == 3 else "4.57" if pred.order == 2 else "-"
    doc.update({
        "reference_model": pred.name or args.reference_model,
        "order": pred.order,
        "num": [float(x) for x in pred.num],
        "den": [float(x) for x in pred.den],
        "bandwidth_rad_s": pred.bandwidth_rad_s,
        "delay_s": pred.delay_s,
        "x4": args.x4,
        "approx": args.approx,
        "equation": f"Eq. ({eq})",
        "c_eq": [float(x) for x in pred.c_eq],
        "c_exact": [float(x) for x in pred.c_exact],
        "c_taylor": [float(x) for x in pred.c_taylor],
    })
    # `c` is always the report's c0..c4 (Eq. (4.42) or (4.43)); a coefficient-form
    # design whose regressor weights differ carries them under `weights`.
    doc["c"] = [float(x) for x in pred.c_eq]
    if args.json:
        print_json(doc)
        return 0
    bw = "n/a" if pred.bandwidth_rad_s is None else f"{pred.bandwidth_rad_s:.4f} rad/s"
    print(f"state-space predictor, reference model {doc['reference_model']} (order {pred.order}, "
          f"bandwidth {bw}), t_d = {pred.delay_s:g} s")
    print(f"  num = {doc['num']}")
    print(f"  den = {doc['den']}")
    labels = (["y", "y'", "int y", "u", "int u"] if pred.order == 3 else ["y", "y'", "y''", "u", "I"])
    for i, (lab, v) in enumerate(zip(labels, pred.c_eq)):
        print(f"  c{i} ({lab:5s}) = {v: .6g}")
    print(f"  runtime c = {[round(float(x), 8) for x in pred.c]}, I = int({pred.integral_u_weight:g} u "
          f"+ {pred.integral_y_weight:g} y)")
    return 0
