"""Start-up time of the command line against a bare interpreter, in the same run.

Goal (issue 13): ``delaycomp --help`` and ``delaycomp design mcfarland ...`` start in
<= 0.3 s. Each round runs, in turn, fresh processes of: ``python -c pass`` (the
baseline: the interpreter alone), ``python -c "import numpy"`` (the floor of any command
that computes), ``delaycomp --help`` and ``delaycomp design mcfarland --delay 0.1 --frame
0.0166667 --json``, each as ``python -m delaycomp`` of this interpreter. Wall time per
process (it includes the interpreter's own start); interleaved rounds, min and median,
and each command's ratio to the same round's baseline. The verdict reads the median
round's absolute time, and is not given from a ``--quick`` run. The package is
byte-compiled first, as an installed package is.

Run: .venv/bin/python bench/startup.py [--rounds N] [--quick]
"""

import argparse
import compileall
import subprocess
import sys
from pathlib import Path

from _common import interleaved, load_line, stats, verdict

GOAL_S = 0.3


def command(args):
    def run():
        subprocess.run([sys.executable, *args], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, check=True)
    return run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=None, help="counted rounds (default 15, --quick 3)")
    ap.add_argument("--quick", action="store_true", help="3 rounds")
    args = ap.parse_args(argv)
    rounds = args.rounds or (3 if args.quick else 15)
    configs = {
        "python -c pass (baseline)": command(["-c", "pass"]),
        "python -c 'import numpy'": command(["-c", "import numpy"]),
        "delaycomp --help": command(["-m", "delaycomp", "--help"]),
        "delaycomp design mcfarland": command(["-m", "delaycomp", "design", "mcfarland", "--delay", "0.1",
                                               "--frame", "0.0166667", "--json"]),
    }
    # Byte-compile the package first, as pip does on install: with PYTHONDONTWRITEBYTECODE
    # set (or a read-only tree) every start would otherwise compile the sources again.
    import delaycomp

    compileall.compile_dir(str(Path(delaycomp.__file__).parent), quiet=1)
    print(f"goal: `delaycomp --help` and `delaycomp design mcfarland ...` start in <= {GOAL_S} s")
    print(f"{load_line()} (before)")
    times = interleaved(configs, rounds, warmup=1)
    base = times["python -c pass (baseline)"]
    print(f"{rounds} interleaved rounds (1 warm-up not counted), wall seconds per fresh process")
    print(f"{'command':<32}{'min':>8}{'median':>8}{'x baseline (median)':>21}")
    worst = 0.0
    for name, t in times.items():
        s = stats(t, base)
        print(f"{name:<32}{s['min']:8.3f}{s['median']:8.3f}{s['ratio_median']:21.2f}")
        if name.startswith("delaycomp"):
            worst = max(worst, s["median"])
    print(f"{load_line()} (after)")
    print(f"goal (<= {GOAL_S} s, median): {verdict(worst <= GOAL_S, quick=args.quick)} (slowest command, median "
          f"{worst:.3f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
