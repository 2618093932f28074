"""`delaycomp identify`: a continuous-time reference model u -> y from recorded runs."""

import sys
import warnings

from ._runs import mapping_arg
from ._common import UsageError, print_json

__all__ = ["register", "POOR_FIT_PERCENT"]

#: Below this validation fit (percent) the command warns that the model is not to be trusted.
POOR_FIT_PERCENT = 50.0


def register(sub):
    """Add the `identify` subcommand."""
    p = sub.add_parser(
        "identify",
        help="identify the state-space predictor's reference model u -> y from recorded runs",
        description=(
            "Identify a continuous-time model b(s)/a(s) from the input u to the output y of recorded runs: "
            "ARX and Steiglitz-McBride starts refined by output-error minimisation (variable projection), "
            "the order chosen on held-out data (leave-one-run-out with several runs, grouped 6-fold with "
            "more than 6; a time split with one run), and the validation fit (NRMSE, 100 = perfect) reported on data not used "
            "for fitting. The saved JSON loads with `design state-space --reference-model FILE`, "
            "`evaluate --reference-model FILE` and python-control (control.tf(d['num'], d['den']))."
        ),
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="recorded runs (one frame for all)")
    p.add_argument("--format", default="auto",
                   help="file format: cphs2017, delaycomp-csv, csv, mat, parquet, ulog, dataflash, jsbsim or auto "
                   "(default: auto)")
    p.add_argument("--map", action="append", default=[], metavar="SIGNAL=COLUMN",
                   help="column (or MAT variable) of a signal for csv/mat/parquet/jsbsim, e.g. --map t=time "
                   "--map y=roll --map u=stick (repeatable; signals t, y, dy, ddy, u)")
    p.add_argument("--axis", default="roll", help="axis for ulog/dataflash/jsbsim: roll, pitch or yaw; for csv/mat "
                   "'yaw' or 'heading' unwraps y (default: roll)")
    p.add_argument("--time-unit", default="auto", choices=["auto", "s", "ms", "us", "ns"],
                   help="unit of the time column of csv/mat/parquet (default: auto, said on stderr)")
    p.add_argument("--order", default="auto", help="model order 1, 2, 3, 4 or auto (default: auto)")
    p.add_argument("--method", default="oe", choices=["oe", "arx"],
                   help="oe: ARX then output error (default); arx: the ARX poles only")
    p.add_argument("--holdout", default="auto", choices=["auto", "runs", "time"],
                   help="held-out data for the order and the fit: runs, time (split) or auto (default)")
    p.add_argument("--split", type=float, default=0.7, metavar="F",
                   help="fraction of each run fitted in a time split (default 0.7)")
    p.add_argument("--json", action="store_true", help="print one JSON object (num, den, order, fit_percent, ...)")
    p.add_argument("-o", "--output", default=None, metavar="MODEL.json", help="write the model as JSON")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(func=_run)


def _order(text):
    t = str(text).strip().lower()
    if t == "auto":
        return "auto"
    if t in ("1", "2", "3", "4"):
        return int(t)
    raise UsageError(f"--order must be 1, 2, 3, 4 or auto, got {text!r}")


def _run(args):
    from ..identify import identify
    from ..readers import read_run

    order = _order(args.order)
    if not 0 < args.split < 1:
        raise UsageError(f"--split must be in (0, 1), got {args.split}")
    from ._common import check_output_file

    check_output_file(args.output, "-o")
    mapping = mapping_arg(args.map)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        runs = [read_run(f, format=args.format, mapping=mapping, axis=args.axis, time_unit=args.time_unit)
                for f in args.files]
        for r in runs:
            if r.u is None:
                raise UsageError(f"{r.source}: no input u to identify from; name its column with --map u=COLUMN")
        bar = _progress(not args.no_progress and not args.json and sys.stderr.isatty())
        with bar as update:
            ident = identify(runs, order, method=args.method, holdout=args.holdout, split=args.split,
                             progress=update)
    for m in caught:
        print(f"delaycomp identify: warning: {m.message}", file=sys.stderr)
    for r in runs:
        tu = (r.meta or {}).get("time_unit")
        if tu and tu.get("unit") == "s" and "as given" not in tu.get("how", ""):
            print(f"delaycomp identify: {r.source}: {tu['how']}", file=sys.stderr)
    if not ident.fit_percent >= POOR_FIT_PERCENT:
        print(f"delaycomp identify: warning: the model explains little of y on held-out data (validation fit "
              f"{ident.fit_percent:.3g} % < {POOR_FIT_PERCENT:g} %): u may not drive y here (a controller's "
              "reaction to y, the vehicle on the ground, too little excitation); do not trust it as a "
              "reference model without checking", file=sys.stderr)
    if args.output:
        ident.save(args.output)
        print(f"delaycomp identify: wrote {args.output}", file=sys.stderr)
    if args.json:
        print_json(ident.to_dict())
    else:
        print(f"{len(runs)} run(s), frame {ident.frame_s * 1e3:.6g} ms, {ident.n_samples} samples")
        print(ident.summary())
    return 0


class _progress:
    """A rich progress bar over the fits, or nothing."""

    def __init__(self, enabled):
        self.enabled = enabled
        self._p = None

    def __enter__(self):
        if not self.enabled:
            return None
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

        self._p = Progress(TextColumn("identifying"), BarColumn(), MofNCompleteColumn(), TextColumn("fits"),
                           TimeElapsedColumn(), console=Console(stderr=True), transient=True)
        self._p.__enter__()
        task = self._p.add_task("", total=None)

        def update(done, total):
            self._p.update(task, completed=done, total=total)

        return update

    def __exit__(self, *exc):
        if self._p is not None:
            self._p.__exit__(*exc)
        return False
