"""Benchmark: JSBSim's own stepping speed against the whole piloted loop, in the same run.

Measures, per 60 Hz frame (JSBSim at 120 Hz, 2 steps per frame), on the trimmed 737 (the
same aircraft object construction, trim, seed, substeps and number of frames everywhere):

* ``jsbsim bare``: ``fdm.run()`` twice per frame and nothing else, from the trim (the
  floor, and the base of the overhead column);
* ``jsbsim replay``: the two ``fdm.run()`` plus the two control writes per frame, replaying
  the controls the ``none`` loop applied (JSBSim flying the loop's own trajectory; shows
  that the manoeuvre itself costs JSBSim nothing extra);
* ``loop, <compensator>``: :func:`delaycomp.sim.experiment.simulate` on roll tracking with
  12 frames of visual delay, timed from the end of ``start()`` (load + trim excluded) to
  the end of the result: per frame observe (8 property reads, Eq. (F.1)), visual path
  (compensator + delay line), crossover pilot with remnant, pitch regulator, 2 property
  writes, the same 2 ``fdm.run()``, logging; after the run y'' from Appendix F
  (vectorized) and the result's assembly. This is the default path, the core's
  (``native=None``: ``delaycomp._core.PilotedLoop`` calls the property nodes and
  ``fdm.run()`` from Rust, :mod:`delaycomp.sim.native_loop`);
* ``python loop, <compensator>``: the same with ``native=False``, the Python loop of
  :func:`delaycomp.sim.loop.fly` (the old path; the same numbers to the bit), for the
  old-against-new ratio in the same run.

Times are the process's CPU time (``time.process_time``, all threads: the machine is
shared, and wall time counts other processes' slices; a helper thread's CPU, such as an
OpenBLAS worker spinning after a scipy call, is counted against the configuration whose
run it overlaps, and the CPU of threads other than the main one is printed). The
configurations are run interleaved, ``--repeat`` rounds after one warm-up round that is
not counted, in an order rotated from round to round; the table gives the median (and the
fastest) round, and the overhead as the median (and the min) over rounds of the ratio to
the same round's bare run. Goal (issue 13): the loop adds no more than 25 % over bare
JSBSim stepping, for every compensator (judged on the default path).

The parts of a frame are then timed alone, and their sum (the slowest observe and visual
path, both pilots, the writes, ``fly()``'s own lines and ``history()`` per frame) is set
beside the measured overhead per frame of the Python loop; for the core's path, its
frame without ``fdm.run()`` (the 8 reads, the core's step, the 2 writes, called from
Rust, with a no-op in place of ``fdm.run``) beside its measured overhead. Last, both
paths' whole :func:`simulate` with ``fdm.run`` a no-op after the trim (the work each adds
to JSBSim per frame, per-run work included; the figure of the two paths least moved by
other processes' use of the caches). ``fly()``'s own lines are timed by flying the
same task with stand-ins for the aircraft, pilots and visual path that return constants
(so the figure includes those trivial calls: an upper bound); ``history()`` on a real
run's log, divided by its frames. No verdict from ``--quick`` (10-s runs).

Usage: ``.venv/bin/python bench/simulate.py [--quick] [--repeat N]``
"""

import argparse
import statistics
import sys
import time

from _common import load_line, verdict

SEED = 1
DELAY_FRAMES = 12
COMPENSATORS = ["none", "mcfarland", "mcfarland-sr", "sa", "state-space"]


def _aircraft(prep):
    """The aircraft exactly as :func:`simulate` builds it for roll tracking (no offset:
    no cross-track integration)."""
    ac = prep.setup.aircraft_model(seed=SEED)
    ac.track_lateral = False
    return ac.start()


def bare(prep, frames):
    """CPU seconds of ``frames`` frames of bare stepping (after load + trim)."""
    ac = _aircraft(prep)
    run = ac.fdm.run
    substeps = ac.substeps
    t0 = time.process_time()
    for _ in range(frames):
        for _ in range(substeps):
            run()
    return time.process_time() - t0


def replay(prep, controls):
    """CPU seconds of stepping with the recorded ``(aileron, elevator)`` writes per frame."""
    ac = _aircraft(prep)
    run = ac.fdm.run
    substeps = ac.substeps
    set_ail, set_elev = ac._set_ail, ac._set_elev
    t0 = time.process_time()
    for a, e in controls:
        set_ail(a)
        set_elev(e)
        for _ in range(substeps):
            run()
    return time.process_time() - t0


class _StartTimer:
    """Patches :meth:`JSBSimAircraft.start` to note the CPU time when it returns."""

    def __enter__(self):
        import delaycomp.sim.aircraft as A

        self.cls, self.start, self.t0 = A.JSBSimAircraft, A.JSBSimAircraft.start, None
        start = self.start

        def timed_start(ac):
            r = start(ac)
            self.t0 = time.process_time()
            self.t0_thread = time.thread_time()
            return r

        self.cls.start = timed_start
        return self

    def __exit__(self, *exc):
        self.cls.start = self.start


def loop(prep, task, comp, frames, native=None):
    """CPU seconds of one :func:`simulate` from the end of the trim to the result, and
    the CPU seconds spent in that interval by threads other than the main one
    (``native``: :func:`delaycomp.sim.loop.fly`'s)."""
    from delaycomp.sim.experiment import simulate

    with _StartTimer() as tm:
        r = simulate(prep, task, seed=SEED, delay_frames=DELAY_FRAMES, compensator=comp, native=native)
        t1, t1_thread = time.process_time(), time.thread_time()
    assert r.t.size == frames
    el = t1 - tm.t0
    return el, el - (t1_thread - tm.t0_thread), r


def components(prep, n=20000):
    """Per-call CPU time (us) of the loop's parts, each in isolation."""
    from delaycomp.sim.experiment import make_compensator
    from delaycomp.sim.loop import VisualPath

    def t(f, *a):
        t0 = time.process_time()
        for _ in range(n):
            f(*a)
        return (time.process_time() - t0) / n * 1e6

    ac = _aircraft(prep)
    out = {"fdm.run() (x2 per frame)": t(ac.fdm.run)}
    # The loop's own per-frame closures (JSBSimAircraft.frame_functions).
    out["observe, 8 reads + y' (F.1)"] = t(ac.frame_functions("roll")[0])
    ac = _aircraft(prep)
    out["observe, 8 reads + y', y''"] = t(ac.frame_functions("roll", accel=True)[0])
    ac = _aircraft(prep)
    out["observe, 8 reads only"] = t(ac.frame_functions("roll", rate=False)[0])
    ac = _aircraft(prep)
    set_ail, set_elev = ac._set_ail, ac._set_elev
    out["2 control writes"] = t(lambda: (set_ail(0.01), set_elev(-0.05)))
    out["pilot step with remnant"] = t(prep.pilot("roll", rng=1).step, 0.01)
    out["regulator step"] = t(prep.pilot("pitch-regulator", remnant=False).step, 0.01)
    for c in COMPENSATORS:
        v = VisualPath(DELAY_FRAMES, make_compensator(c, 1 / 60, DELAY_FRAMES,
                                                      reference_model=prep.reference_model("roll")),
                       frame_s=1 / 60)
        out[f"visual path, {c}"] = t(v.step, 0.1, 0.2, 0.3, 0.0)
    frames = max(n // 10, 600)
    out["fly() own lines (stand-ins)"] = fly_own(prep, frames)
    out["history(), per frame"] = history_cost(prep, frames)
    for c in COMPENSATORS:
        out[f"core frame, no run, {c}"] = native_frame(prep, c, n)
    return out


class _StubbedRun:
    """Patches :meth:`JSBSimAircraft.start` to swap JSBSim's ``fdm.run`` for a no-op builtin
    after the trim (the aircraft stays at its trim) and to note the CPU time then."""

    def __enter__(self):
        from types import SimpleNamespace

        import delaycomp.sim.aircraft as A

        self.cls, self.start, self.t0 = A.JSBSimAircraft, A.JSBSimAircraft.start, None
        start = self.start

        def stubbed_start(ac):
            r = start(ac)
            ac._fdm = SimpleNamespace(run=tuple)
            self.t0 = time.process_time()
            return r

        self.cls.start = stubbed_start
        return self

    def __exit__(self, *exc):
        self.cls.start = self.start


def loop_without_jsbsim(prep, task, comp, native, repeat=3):
    """CPU us per frame of :func:`simulate` with ``fdm.run`` a no-op (the loop's own work
    per frame plus its per-run work spread over the frames: what it adds to JSBSim), the
    fastest of ``repeat`` runs."""
    from delaycomp.sim.experiment import simulate

    best = float("inf")
    with _StubbedRun() as st:
        for _ in range(repeat):
            r = simulate(prep, task, seed=SEED, delay_frames=DELAY_FRAMES, compensator=comp, native=native)
            best = min(best, time.process_time() - st.t0)
    return best / r.t.size * 1e6


def native_frame(prep, comp, n):
    """CPU us per frame of the core's path without JSBSim stepping: ``PilotedLoop.run``
    with the aircraft's 8 property reads and 2 writes and a no-op builtin for
    ``fdm.run`` (the visual path, pilots and logs of ``simulate``)."""
    import numpy as np

    from delaycomp import _core
    from delaycomp.sim import native_loop
    from delaycomp.sim.experiment import make_compensator
    from delaycomp.sim.loop import VisualPath

    ac = _aircraft(prep)
    vis = VisualPath(DELAY_FRAMES, make_compensator(comp, 1 / 60, DELAY_FRAMES,
                                                    reference_model=prep.reference_model("roll")), frame_s=1 / 60)
    core = vis.compensator._core if vis.compensator is not None else None
    inputs = [("y", "dy", "ddy", "u").index(x) for x in core.inputs] if core is not None else None
    pilot = prep.pilot("roll", rng=1)
    reg = prep.pilot("pitch-regulator", remnant=False)
    lp = _core.PilotedLoop(np.zeros(n).tolist(), native_loop._pilot_args(pilot, n), native_loop._pilot_args(reg, n),
                           True, vis.needs_dy, vis.needs_ddy, ac._half_dt, DELAY_FRAMES, [], core, inputs, 0.0,
                           ac.trim["aileron"], ac.trim["elevator"])
    t0 = time.process_time()
    lp.run(list(ac._get), ac._set_ail, ac._set_elev, tuple, ac.substeps)
    return (time.process_time() - t0) / n * 1e6


class _StandIn:
    """An aircraft, pilot and visual path in one that return constants: flying it times
    fly()'s own lines (its loop, logging and result assembly)."""

    frame_s = 1 / 60
    trim = {"phi_rad": 0.0, "theta_rad": 0.0}
    needs_dy = True
    needs_ddy = True
    delay_frames = 0
    mean_delay_s = 0.0
    _frac = ()

    def __init__(self, frames):
        self.frames = frames

    def start(self):
        return self

    def reset(self):
        pass

    def describe(self):
        return {}

    def lateral(self):
        return 0.0, 0.0

    def ddy_now(self, axis):
        return 0.0

    def frame_functions(self, axis, rate=True, accel=False):
        o = (0.0, 0.0, 0.0, 0.0) if accel else (0.0, 0.0, 0.0)
        return (lambda: o), (lambda u, u_other: 0.0)

    def step(self, *args):
        return 0.0

    def history(self):
        import numpy as np

        z = np.zeros(self.frames)
        return {"roll": (z, z, z), "pitch": (z, z, z)}


def fly_own(prep, frames, repeat=5):
    """CPU us per frame of fly() with every callee a stand-in (see :class:`_StandIn`)."""
    from delaycomp.sim.loop import fly
    from delaycomp.sim.tasks import make_task

    task = make_task("roll-tracking", duration_s=frames / 60)
    s = _StandIn(int(round(task.duration_s * 60)))
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        fly(s, task, s, regulator=s, visual=s)
        best = min(best, time.process_time() - t0)
    return best / s.frames * 1e6


def history_cost(prep, frames, repeat=5):
    """CPU us per frame of JSBSimAircraft.history() on a log of ``frames`` frames."""
    ac = _aircraft(prep)
    observe, act = ac.frame_functions("roll", accel=True)
    for _ in range(frames):
        observe()
        act(0.0, 0.0)
    best = float("inf")
    for _ in range(repeat):
        t0 = time.process_time()
        ac.history()
        best = min(best, time.process_time() - t0)
    return best / frames * 1e6


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 s runs, 3 rounds")
    ap.add_argument("--repeat", type=int, default=None, help="timed rounds (default 7, --quick 3)")
    args = ap.parse_args(argv)
    import numpy as np

    from delaycomp.sim.experiment import SimSetup, prepare
    from delaycomp.sim.tasks import make_task

    print("goal: simulation loop overhead <= 25 % over bare JSBSim stepping, for every compensator; baseline: "
          "bare JSBSim, the same frames, interleaved")
    print(load_line() + " (at start)")
    dur = 10.0 if args.quick else 45.0
    reps = args.repeat or (3 if args.quick else 7)
    prep = prepare(SimSetup())
    task = make_task("roll-tracking", duration_s=dur)
    frames = int(round(dur / prep.setup.frame_s))
    t0 = time.process_time()
    ac = _aircraft(prep)
    t_load = time.process_time() - t0
    # The controls the `none` loop applies (absolute surface commands), for the replay.
    r = loop(prep, task, "none", frames)[2]
    ail = np.clip(ac.trim["aileron"] + r.u_applied, -1.0, 1.0)
    elev = np.clip(ac.trim["elevator"] - r.other["u"], -1.0, 1.0)
    controls = list(zip(ail.tolist(), elev.tolist()))
    configs = {"jsbsim bare": lambda: (bare(prep, frames), 0.0),
               "jsbsim replay": lambda: (replay(prep, controls), 0.0)}
    for c in COMPENSATORS:
        configs[f"loop, {c}"] = lambda c=c: loop(prep, task, c, frames)[:2]
    for c in COMPENSATORS:
        configs[f"python loop, {c}"] = lambda c=c: loop(prep, task, c, frames, native=False)[:2]
    names = list(configs)
    times = {k: [] for k in names}
    helper = {k: 0.0 for k in names}
    for i in range(reps + 1):
        # The order rotates from round to round, so no configuration always follows another.
        shift = i % len(names)
        res = {k: configs[k]() for k in names[shift:] + names[:shift]}
        if i == 0:
            continue  # warm-up round (first builds, caches), not counted
        for k, (el, other) in res.items():
            times[k].append(el)
            helper[k] += other
    base = statistics.median(times["jsbsim bare"])
    # Overhead: the median over rounds of each round's ratio to that round's bare run (the
    # runs of a round are close in time, so a change of load cancels in the ratio).
    ratios = {k: [x / b for x, b in zip(v, times["jsbsim bare"])] for k, v in times.items()}
    over = {k: statistics.median(v) - 1 for k, v in ratios.items()}
    over_min = {k: min(v) - 1 for k, v in ratios.items()}
    print(f"737 roll tracking, {frames} frames of 1/60 s (JSBSim 120 Hz, 2 steps/frame), visual delay "
          f"{DELAY_FRAMES} frames; process CPU time, median (and fastest) of {reps} interleaved rounds; "
          f"load + trim {t_load * 1e3:.1f} ms (excluded)")
    # "fastest/fastest": the fastest round against bare's fastest round, the figure least
    # moved by other processes on a loaded machine (beside the verdict's median ratio).
    bare_fast = min(times["jsbsim bare"])
    print(f"{'configuration':<26} {'us/frame':>9} {'fastest':>8} {'x realtime':>10} {'overhead':>9} "
          f"{'(min)':>7} {'fastest/fastest':>16} {'other threads':>14}")
    for k in names:
        med, fast = statistics.median(times[k]), min(times[k])
        ov = "" if k == "jsbsim bare" else f"{over[k] * 100:+.0f} %"
        ovm = "" if k == "jsbsim bare" else f"{over_min[k] * 100:+.0f} %"
        ovf = "" if k == "jsbsim bare" else f"{(fast / bare_fast - 1) * 100:+.1f} %"
        oth = f"{max(helper[k], 0.0) / reps * 1e3:.1f} ms" if "loop" in k else ""
        print(f"{k:<26} {med / frames * 1e6:9.2f} {fast / frames * 1e6:8.2f} {(frames * prep.setup.frame_s) / med:10.0f} "
              f"{ov:>9} {ovm:>7} {ovf:>16} {oth:>14}")
    print("old against new in the same rounds (CPU of the core's path / the Python loop's, per round):")
    for c in COMPENSATORS:
        r = [a / b for a, b in zip(times[f"loop, {c}"], times[f"python loop, {c}"])]
        print(f"  {c:<14} median {statistics.median(r):.3f}, min {min(r):.3f}, max {max(r):.3f}")
    print()
    print("parts of a frame, each timed alone (us per call):")
    parts = components(prep, 5000 if args.quick else 20000)
    for k, v in parts.items():
        print(f"  {k:<28} {v:7.2f}")
    own = parts["observe, 8 reads + y', y''"] + parts["2 control writes"] + parts["pilot step with remnant"]
    own += parts["regulator step"] + max(v for k, v in parts.items() if k.startswith("visual"))
    own += parts["fly() own lines (stand-ins)"] + parts["history(), per frame"]
    measured = max(statistics.median(v) for k, v in times.items() if k.startswith("python loop")) - base
    print(f"  Python loop: sum of parts (slowest observe and visual path, pilots, writes, fly() own lines, history()): "
          f"{own:.2f} us = {100 * own / (2 * parts['fdm.run() (x2 per frame)']):.0f} % of 2 fdm.run(); "
          f"measured overhead of its slowest loop {measured / frames * 1e6:.2f} us per frame")
    core_own = max(v for k, v in parts.items() if k.startswith("core frame")) + parts["history(), per frame"]
    measured = max(statistics.median(v) for k, v in times.items() if k.startswith("loop")) - base
    print(f"  core's path: slowest core frame without fdm.run() + history(): {core_own:.2f} us = "
          f"{100 * core_own / (2 * parts['fdm.run() (x2 per frame)']):.0f} % of 2 fdm.run(); "
          f"measured overhead of its slowest loop {measured / frames * 1e6:.2f} us per frame")
    print("simulate() with fdm.run() a no-op (us per frame, fastest of 3; the whole run's work beside JSBSim):")
    for c in COMPENSATORS:
        py = loop_without_jsbsim(prep, task, c, False)
        core = loop_without_jsbsim(prep, task, c, None)
        print(f"  {c:<14} Python loop {py:5.2f}   core's path {core:5.2f}   ratio {core / py:.2f}")
    old_worst = max(v for k, v in over.items() if k.startswith("python loop"))
    print(f"the Python loop (native=False), for comparison: worst {100 * old_worst:+.0f} %")
    worst = max(v for k, v in over.items() if k.startswith("loop"))
    worst_fast = max(min(v) for k, v in times.items() if k.startswith("loop")) / bare_fast - 1
    print(f"the default path's worst fastest round against bare's fastest: {100 * worst_fast:+.1f} %")
    print(load_line() + " (at end)")
    print(f"goal (every compensator's loop, the default path, <= bare + 25 %, median of the per-round ratios): "
          f"{verdict(worst <= 0.25, quick=args.quick)} (worst {100 * worst:+.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
