"""Reference-model predictors on the CPHS2017 tracking data (../shared/data): median relative
RMS prediction error (rms(y_p - y(t+t_d)) / rms(y(t) - y(t+t_d))) over the trials, for
several reference models and both x4 forms, beside the plain Taylor extrapolation
y + t_d y' + t_d^2/2 y''.

Run: .venv/bin/python scripts/statespace_cphs_eval.py [--trials N]
"""

import argparse
from pathlib import Path

import numpy as np

from delaycomp import statespace as ss

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "tracking-cphs2017" / "dp"
T = 1 / 60


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=30)
    args = ap.parse_args(argv)
    files = sorted(DATA.glob("*.csv"))[: args.trials]
    if not files:
        raise SystemExit(f"no data in {DATA}")
    models = [("cphs2017-plant", "cphs2017-plant"), ("model-ii", "model-ii"), ("737-roll", "737-roll"),
              ("737-pitch", "737-pitch"), ("model A (3rd)", ss.MODEL_A_3RD), ("model B (3rd)", ss.MODEL_B_3RD)]
    res = {}
    for f in files:
        d = np.loadtxt(f, delimiter=",", comments="#")
        q, dq = d[:, 5], d[:, 6]
        u = d[:, 3] + d[:, 4]
        ddq = u - dq  # the plant: q'' = inp + dis - q'
        for frames in (6, 12):
            td = frames * T
            base = np.sqrt(np.mean((q[:-frames] - q[frames:]) ** 2))
            for name, m in models:
                for x4 in ("exact", "report"):
                    p = ss.reference_model_predictor(m, td, frame_s=T, x4=x4)
                    yp = p.predict(q, dq, ddq, u)
                    e = np.sqrt(np.mean((yp[:-frames] - q[frames:]) ** 2)) / base
                    res.setdefault((frames, name, x4), []).append(e)
            tay = q + td * dq + td ** 2 / 2 * ddq
            res.setdefault((frames, "Taylor y + t y' + t^2/2 y''", "-"), []).append(
                np.sqrt(np.mean((tay[:-frames] - q[frames:]) ** 2)) / base)
    print(f"{len(files)} trials, 60 Hz")
    print(f"{'t_d ms':>6s}  {'reference model':28s} {'x4':6s} {'median rel. error':>17s}")
    for (frames, name, x4), v in res.items():
        print(f"{frames * T * 1000:6.0f}  {name:28s} {x4:6s} {np.median(v):17.4f}")


if __name__ == "__main__":
    main()
