"""Benchmark: JSBSim's own stepping speed against the whole piloted loop, in the same run.

Measures, per 60 Hz frame (JSBSim at 120 Hz, 2 steps per frame), on the trimmed 737:

* ``jsbsim bare``: ``fdm.run()`` twice per frame and nothing else (the floor);
* ``loop, <compensator>``: :func:`delaycomp.sim.loop.fly` on roll tracking: observe
  (8 property reads, Euler rates), visual path (compensator + delay line), crossover
  pilot with remnant, pitch regulator, 2 property writes, the same 2 ``fdm.run()``,
  logging; y'' from Appendix F after the run (vectorized, included).

Aircraft loading and trim are excluded from both (timed separately). Times are the
process's CPU time (``time.process_time``: the machine is shared, and wall time counts other
processes' slices); each configuration is run ``--repeat`` times interleaved with the others
and the fastest repeat is reported. Goal: the loop adds no more than 25 % over bare JSBSim stepping.

Usage: ``.venv/bin/python bench/simulate.py [--quick] [--repeat N]``
"""

import argparse
import sys
import time



def bare(frames, substeps=2, frame_s=1 / 60):
    from delaycomp.sim.aircraft import JSBSimAircraft

    ac = JSBSimAircraft("737", frame_s=frame_s, substeps=substeps).start()
    run = ac.fdm.run
    t0 = time.process_time()
    for _ in range(frames):
        for _ in range(substeps):
            run()
    return time.process_time() - t0


def loop(prep, task, comp, frames):
    from delaycomp.sim.experiment import simulate

    # Time fly() from after start() (load + trim) to the end of history().
    timing = {}
    import delaycomp.sim.aircraft as A

    start = A.JSBSimAircraft.start

    def timed_start(self):
        r = start(self)
        timing["t0"] = time.process_time()
        return r

    A.JSBSimAircraft.start = timed_start
    try:
        r = simulate(prep, task, seed=1, delay_frames=12, compensator=comp)
    finally:
        A.JSBSimAircraft.start = start
    el = time.process_time() - timing["t0"]
    assert r.t.size == frames
    return el


def components(prep, n=20000):
    """Per-call CPU time (us) of the loop's parts, each in isolation."""
    from delaycomp.sim.aircraft import JSBSimAircraft
    from delaycomp.sim.experiment import make_compensator
    from delaycomp.sim.loop import VisualPath

    def t(f, *a):
        t0 = time.process_time()
        for _ in range(n):
            f(*a)
        return (time.process_time() - t0) / n * 1e6

    ac = JSBSimAircraft("737", track_lateral=False).start()
    out = {"fdm.run() (x2 per frame)": t(ac.fdm.run)}
    out["observe (8 reads, Eq. F.1)"] = t(ac.observe)
    out["pilot step with remnant"] = t(prep.pilot("roll", rng=1).step, 0.01)
    out["regulator step"] = t(prep.pilot("pitch-regulator", remnant=False).step, 0.01)
    for c in ("none", "mcfarland", "sa", "state-space"):
        v = VisualPath(12, make_compensator(c, 1 / 60, 12, reference_model=prep.reference_model("roll")),
                       frame_s=1 / 60)
        out[f"visual path, {c}"] = t(v.step, 0.1, 0.2, 0.3, 0.0)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="10 s runs, 3 repeats")
    ap.add_argument("--repeat", type=int, default=None)
    args = ap.parse_args(argv)
    from delaycomp.sim.experiment import SimSetup, prepare
    from delaycomp.sim.tasks import make_task

    dur = 10.0 if args.quick else 45.0
    reps = args.repeat or (3 if args.quick else 5)
    prep = prepare(SimSetup())
    task = make_task("roll-tracking", duration_s=dur)
    frames = int(round(dur * 60))
    t0 = time.process_time()
    from delaycomp.sim.aircraft import JSBSimAircraft

    JSBSimAircraft("737").start()
    t_load = time.process_time() - t0
    comps = ["none", "mcfarland", "mcfarland-sr", "sa", "state-space"]
    times = {"jsbsim bare": []}
    times.update({f"loop, {c}": [] for c in comps})
    for _ in range(reps):
        times["jsbsim bare"].append(bare(frames))
        for c in comps:
            times[f"loop, {c}"].append(loop(prep, task, c, frames))
    base = min(times["jsbsim bare"])
    print(f"737 roll tracking, {frames} frames of 1/60 s (JSBSim 120 Hz, 2 steps/frame), fastest of {reps}; "
          f"load + trim {t_load * 1e3:.1f} ms (excluded)")
    print(f"{'configuration':<26} {'us/frame':>9} {'x realtime':>10} {'overhead':>9}")
    for k, v in times.items():
        b = min(v)
        us = b / frames * 1e6
        over = "" if k == "jsbsim bare" else f"{(b / base - 1) * 100:+.0f} %"
        print(f"{k:<26} {us:9.2f} {(frames / 60) / b:10.0f} {over:>9}")
    print()
    print("parts of a frame, each timed alone (us per call):")
    parts = components(prep, 5000 if args.quick else 20000)
    for k, v in parts.items():
        print(f"  {k:<28} {v:7.2f}")
    own = sum(v for k, v in parts.items() if not k.startswith(("fdm", "visual")))
    own += max(v for k, v in parts.items() if k.startswith("visual"))
    print(f"  python per frame (observe + pilots + slowest visual path): {own:.2f} us = "
          f"{100 * own / (2 * parts['fdm.run() (x2 per frame)']):.0f} % of 2 fdm.run()")
    worst = max(min(v) for k, v in times.items() if k != "jsbsim bare")
    ok = worst / base - 1 <= 0.25
    print(f"goal (loop <= bare + 25 %): {'met' if ok else 'NOT met'} (worst {100 * (worst / base - 1):+.0f} %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
