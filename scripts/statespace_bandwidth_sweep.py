"""Fig. 4.16's story: the reference-model predictor with model B's bandwidth scaled down.

Prints the sweep as a table and writes the figure (not committed) to the given path.
Run: .venv/bin/python scripts/statespace_bandwidth_sweep.py [out.png] [--seconds S]
"""

import argparse

import numpy as np

from delaycomp import refmodels, statespace as ss


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("out", nargs="?", default="statespace_bandwidth_sweep.png")
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--delay", type=float, default=0.192)
    args = ap.parse_args(argv)
    plant = refmodels.get("model-ii")
    scales = np.geomspace(1.0, 0.01, 13)
    sweep = ss.bandwidth_sweep(*ss.MODEL_B_3RD, scales=scales, delay_s=args.delay,
                               plant=(plant.num, plant.den), seconds=args.seconds)
    print(f"{'bandwidth rad/s':>16s} {'c0':>8s} {'c1':>8s} {'c2':>9s} {'c3':>9s} {'c4':>9s} {'rel. error':>10s}")
    for s in sweep:
        c = s["c"]
        print(f"{s['bandwidth_rad_s']:16.4f} {c[0]:8.4f} {c[1]:8.4f} {c[2]:9.2e} {c[3]:9.2e} {c[4]:9.2e} "
              f"{s['error']:10.3f}")
    fig = ss.plot_bandwidth_sweep(sweep)
    fig.savefig(args.out, dpi=120)
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
