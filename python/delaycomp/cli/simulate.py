"""`delaycomp simulate`: fly piloted runs on a JSBSim (or linear) aircraft and write the
recordings in the format the offline evaluation reads."""

import math
import os

from ._common import UsageError, print_json

__all__ = ["register", "add_setup_args", "setup_from_args", "progress_bar"]


def add_setup_args(p):
    """The aircraft/pilot options shared by ``simulate``, ``experiment`` and ``demo``."""
    from ._common import deprecated_alias

    from ..catalog import AIRCRAFT

    p.add_argument("--aircraft", default="737",
                   help=f"JSBSim aircraft ({', '.join(AIRCRAFT)}) or 'eq-2.11' (the report's linear roll "
                   "model); default 737 (flaps 0.5, 2000 ft, 150 kt)")
    p.add_argument("--frame-ms", type=float, default=1000 / 60,
                   help="frame T in ms (default 16.667, 60 Hz); JSBSim runs 2 steps per frame")
    p.add_argument("--pilot", choices=("crossover", "report", "ocm", "crossover-adaptive"), default="crossover",
                   help="McRuer crossover pilot adapted to the aircraft (default) or the report's Eq. (2.10); pilots "
                   "who adapt to each delay and compensator: 'crossover-adaptive' (McRuer's adjustment rules, "
                   "crossover regression) or 'ocm' (optimal-control model)")
    p.add_argument("--crossover-rad-s", dest="crossover", type=float, default=2.2, metavar="RAD_S",
                   help="crossover frequency of the task axis, rad/s (default 2.2)")
    p.add_argument("--pilot-delay-ms", type=float, default=200.0,
                   help="crossover pilot's effective delay tau_e, ms (default 200)")
    p.add_argument("--remnant", type=float, default=0.1,
                   help="remnant power as a fraction of control power (default 0.1)")
    deprecated_alias(p, "--crossover", "--crossover-rad-s")


def setup_from_args(args):
    """A :class:`delaycomp.sim.experiment.SimSetup` from the parsed options."""
    from ..errors import DesignError
    from ..sim.experiment import SimSetup

    for name, option in (("frame_ms", "--frame-ms"), ("crossover", "--crossover-rad-s"),
                         ("pilot_delay_ms", "--pilot-delay-ms"), ("remnant", "--remnant")):
        v = getattr(args, name)
        if not math.isfinite(v) or v < 0 or (v == 0 and name in ("frame_ms", "crossover")):
            raise UsageError(f"{option} must be a finite number > 0, got {v!r}")
    try:
        return SimSetup(aircraft=args.aircraft if args.aircraft == "eq-2.11" else args.aircraft.lower(),
                        frame_s=args.frame_ms / 1e3, pilot=args.pilot,
                        wc_rad_s=args.crossover, pilot_delay_s=args.pilot_delay_ms / 1e3,
                        remnant_ratio=args.remnant)
    except DesignError as e:
        raise UsageError(str(e)) from None


class progress_bar:
    """A rich progress bar on stderr; ``bar(done, total)`` updates it. Disabled when
    stderr is not a terminal and ``force`` is False."""

    def __init__(self, label, total, enabled=True):
        self.label, self.total, self.enabled = label, total, enabled
        self._p = None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            self._p = Progress(TextColumn(self.label), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                               console=Console(stderr=True), transient=True)
            self._p.__enter__()
            self._t = self._p.add_task("", total=self.total)
        return self

    def __call__(self, done, total):
        if self._p is not None:
            self._p.update(self._t, completed=done, total=total)

    def __exit__(self, *exc):
        if self._p is not None:
            self._p.__exit__(*exc)
        return False


def register(sub):
    """Add the `simulate` subcommand."""
    from ._common import deprecated_alias

    from ..sim.task_names import TASKS

    p = sub.add_parser(
        "simulate",
        help="fly piloted runs (JSBSim) and write recordings (delaycomp-csv)",
        description="Fly a task with a pilot model on a JSBSim aircraft and write one recording per run "
        "(time, y, y', y'' from Appendix F, u) in the delaycomp-csv format that `delaycomp evaluate` reads, "
        "with the linearized reference model (reference_model.json) beside them. Run i uses seed "
        "SEED+i for the remnant, the turbulence and the task's random parameters.",
    )
    p.add_argument("--task", choices=TASKS, default="roll-tracking", help="task (default roll-tracking)")
    p.add_argument("--runs", type=int, default=1, help="number of runs (default 1)")
    p.add_argument("--seed", type=int, default=1, help="seed of the first run (default 1)")
    p.add_argument("--delay-ms", type=float, default=0.0,
                   help="added visual delay in the loop, ms (rounded to whole frames; default 0)")
    p.add_argument("--compensator", default="none", help="compensator in the visual path (default none)")
    p.add_argument("--duration-s", dest="duration", type=float, default=None, metavar="S",
                   help="run length in s (default: the task's, 45-60 s)")
    p.add_argument("--change", action="append", default=[], metavar="KIND@TIME=VALUE",
                   help="a mid-run change, repeatable: control-gain@25=2 (control effectiveness x2 at 25 s), "
                   "turbulence@20=30 (ft/s), flaps@25=1, gear@25=1 (JSBSim); the time goes into the "
                   "recording's metadata (change_time_s)")
    p.add_argument("-o", "--output", default="out/sim", metavar="DIR", help="output directory (default out/sim)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--json", action="store_true", help="print one JSON document (list of runs)")
    p.add_argument("--image-generator", metavar="HOST:PORT", help="instead of the runs: fly --aircraft (c172x or "
                   "737) in real time for --duration-s (default 20 s) through the bridge with --compensator at "
                   "--delay-ms and send the compensated FGNetFDM stream to this image generator")
    add_setup_args(p)
    deprecated_alias(p, "--duration", "--duration-s")
    p.set_defaults(func=_run)


def _events(args, setup):
    from ..errors import DesignError
    from ..sim.events import parse_event

    try:
        events = [parse_event(c) for c in args.change]
    except DesignError as e:
        raise UsageError(f"--change: {e}") from None
    if setup.is_lti and any(e.kind != "control-gain" for e in events):
        raise UsageError("--change: the linear aircraft eq-2.11 takes only control-gain changes")
    if events:
        from ..sim.tasks import make_task

        dur = make_task(args.task, duration_s=args.duration).duration_s
        late = [e for e in events if e.time_s >= dur]
        if late:
            raise UsageError(f"--change: {late[0].kind}@{late[0].time_s:g} is at or after the end of the "
                             f"{dur:g}-s run (see --duration-s)")
    return events


def _run(args):
    from ..sim.experiment import COMPENSATORS, prepare, record_runs

    if args.image_generator:
        from ..bridge_live import LiveCase, live_main

        if args.delay_ms <= 0 or args.aircraft not in ("c172x", "737"):
            raise UsageError("--image-generator needs --delay-ms > 0 and --aircraft c172x or 737")
        case = LiveCase(args.compensator, args.delay_ms, predictor=args.compensator)
        return live_main([case], args.duration or 20.0, args.aircraft, args.image_generator, args.json)
    if args.runs < 1:
        raise UsageError(f"--runs must be >= 1, got {args.runs}")
    if args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    if not math.isfinite(args.delay_ms) or args.delay_ms < 0:
        raise UsageError(f"--delay-ms must be a finite number >= 0, got {args.delay_ms!r}")
    if args.compensator not in COMPENSATORS:
        raise UsageError(f"--compensator must be one of {', '.join(COMPENSATORS)}; got {args.compensator!r}")
    if args.aircraft == "eq-2.11" and args.task == "pitch-tracking":
        raise UsageError("--aircraft eq-2.11 has only the roll axis; use a roll task")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration-s must be a finite number > 0, got {args.duration!r}")
    setup = setup_from_args(args)
    events = _events(args, setup)
    from ._common import check_output_dir

    check_output_dir(args.output, "-o")
    n = int(round(args.delay_ms / 1e3 / setup.frame_s))
    from ..sim.tasks import make_task
    from ._delays import check_loop_delay

    check_loop_delay(n, setup.frame_s, make_task(args.task, duration_s=args.duration).duration_s)
    prepared = prepare(setup)
    seeds = [args.seed + i for i in range(args.runs)]
    with progress_bar("simulating", len(seeds), enabled=not args.json) as bar:
        rows = record_runs(prepared, args.task, seeds, args.output, delay_frames=n, compensator=args.compensator,
                           jobs=args.jobs, progress=bar, duration_s=args.duration, events=events)
    if args.json:
        print_json({"aircraft": setup.aircraft, "task": args.task, "delay_frames": n,
                    "delay_ms": n * setup.frame_s * 1e3, "output": args.output, "runs": rows})
        return 0
    print(f"{len(rows)} run(s) of {args.task} on {setup.aircraft}, added delay {n} frames "
          f"({n * setup.frame_s * 1e3:.4g} ms), written to {args.output}/")
    print(f"{'file':<44} {'seed':>4} {'RMSE deg':>9} {'stick rms':>9} {'w_c rad/s':>9} {'PM deg':>7}")
    for r in rows:
        print(f"{os.path.basename(r['file']):<44} {r['seed']:>4} {r['rmse_deg']:>9.3f} {r['stick_rms']:>9.3f} "
              f"{r['crossover_rad_s']:>9.3f} {r['phase_margin_deg']:>7.1f}")
    return 0
