"""`delaycomp coefficients`: converged velocity-history coefficients of every algorithm on recorded runs (Table 4.1)."""

import os
import sys


from ._common import UsageError, names_arg, print_json

__all__ = ["register", "ALGORITHMS", "coefficient_records"]

#: CLI algorithm names, in Table 4.1 order, and the runtime algorithm behind each.
ALGORITHMS = {
    "mcfarland": None,
    "rls": "rls",
    "rls-forgetting": "rls_forgetting",
    "kaczmarz": "kaczmarz",
    "sa": "sa",
    "sa-forgetting": "sa_forgetting",
    "lms": "lms",
    "robbins-monro": "robbins_monro",
    "td-ls": None,
}

#: Algorithms printed when --algorithms is not given (the issue's list).
DEFAULT_ALGORITHMS = ["mcfarland", "rls", "rls-forgetting", "kaczmarz", "sa", "sa-forgetting", "lms", "td-ls"]


def register(sub):
    """Add the `coefficients` subcommand."""
    p = sub.add_parser(
        "coefficients",
        help="converged predictor coefficients of each algorithm on recorded runs (Table 4.1)",
        description="Run every adaptive algorithm (Sec. 4.4) over each recorded run and print its "
        "converged coefficients theta (seconds; theta[i] multiplies v(k-i)) and their sum, beside "
        "McFarland's sinusoidal tuning (Eqs. (3.14)-(3.16)) and the time-domain least squares "
        "(Eqs. (4.10)-(4.12)). The layout of Table 4.1.",
    )
    from ._runs import add_run_arguments

    add_run_arguments(p)
    p.add_argument("--delay-frames", type=int, default=12, help="prediction horizon n in frames (default 12)")
    p.add_argument("--taps", type=int, default=3, help="number of velocity taps m (default 3)")
    p.add_argument(
        "--algorithms",
        default=",".join(DEFAULT_ALGORITHMS),
        help=f"comma-separated subset of {','.join(ALGORITHMS)} (default: {','.join(DEFAULT_ALGORITHMS)})",
    )
    p.add_argument("--json", action="store_true", help="print one JSON document (a list of records)")
    p.set_defaults(func=_run)


def coefficient_records(run, delay_frames, algorithms=DEFAULT_ALGORITHMS, taps=3, file=None):
    """Converged coefficients of each algorithm on one run.

    Returns a list of dicts with keys ``file``, ``algorithm``, ``theta``, ``sum``.
    Adaptive algorithms use their defaults (``docs/adaptive.md``); ``theta`` is
    the value after the last frame. McFarland is sinusoidally tuned at
    ``t_d = delay_frames * frame_s`` with w0 = 6 pi rad/s (3 taps only).
    """
    import numpy as np

    from ..adaptive import td_least_squares
    from ..filters import AdaptivePredictor
    from ..mcfarland import sinusoidal_tuning

    out = []
    for name in algorithms:
        if name == "mcfarland":
            if taps != 3:
                continue
            theta = np.asarray(sinusoidal_tuning(delay_frames * run.frame_s, run.frame_s).b, dtype=float)
        elif name == "td-ls":
            theta = td_least_squares(run.y, run.dy, delay_frames, taps=taps).theta
        else:
            f = AdaptivePredictor(ALGORITHMS[name], delay_frames, taps=taps)
            f.process(run.y, run.dy)
            theta = f.theta
        out.append({"file": file if file is not None else run.name, "algorithm": name, "theta": [float(x) for x in theta], "sum": float(np.sum(theta))})
    return out


def _run(args):
    algs = names_arg(args.algorithms, ALGORITHMS, "--algorithms", "algorithm")
    if args.delay_frames < 1:
        raise UsageError(f"--delay-frames must be >= 1, got {args.delay_frames}")
    if not 1 <= args.taps <= 16:
        raise UsageError(f"--taps must be in 1..16, got {args.taps}")
    from ._delays import check_delays
    from ._runs import read_cli_runs

    records = []
    runs = read_cli_runs(args, command="coefficients")

    check_delays(runs, [args.delay_frames], in_frames=True, command="coefficients", option="--delay-frames")
    from rich.progress import Progress

    with Progress(transient=True, console=_stderr_console(), disable=not sys.stderr.isatty()) as progress:
        task = progress.add_task("runs", total=len(args.files))
        for path, run in zip(args.files, runs):
            records.extend(coefficient_records(run, args.delay_frames, algs, args.taps, file=str(path)))
            progress.advance(task)
    if args.json:
        print_json(records)
        return 0
    _print_table(records, args)
    return 0


def _stderr_console():
    from rich.console import Console

    return Console(file=sys.stderr)


def _theta_table(title, rows):
    """A rich table of (algorithm, theta) rows: one column per tap b_i, then the sum."""
    import numpy as np

    from rich.table import Table

    table = Table(title=title)
    table.add_column("Algorithm")
    for i in range(max(len(theta) for _, theta in rows)):
        table.add_column(f"b_{i}", justify="right")
    table.add_column("Sum", justify="right")
    for name, theta in rows:
        table.add_row(name, *[f"{x:.4f}" for x in theta], f"{np.sum(theta):.4f}")
    return table


def _print_table(records, args):
    import numpy as np

    from ._common import print_table

    files = list(dict.fromkeys(r["file"] for r in records))
    for f in files:
        rows = [(r["algorithm"], r["theta"]) for r in records if r["file"] == f]
        print_table(_theta_table(f"{os.path.basename(f)}  (n = {args.delay_frames} frames)", rows))
    if len(files) > 1:
        # Table 4.1 itself averages the converged coefficients over the runs.
        algs = list(dict.fromkeys(r["algorithm"] for r in records))
        rows = [(a, np.mean([r["theta"] for r in records if r["algorithm"] == a], axis=0)) for a in algs]
        print_table(_theta_table(f"mean over {len(files)} runs  (n = {args.delay_frames} frames)", rows))
