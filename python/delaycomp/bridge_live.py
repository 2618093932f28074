"""End to end on loopback: JSBSim -> bridge(s) -> a receiver that decodes the
forwarded packets as FlightGear does, scored against JSBSim's own attitude.

JSBSim flies in this process at real-time pace with one ``FLIGHTGEAR`` output
directive per bridge (``<time type="simulation" resolution="1e-6"/>``, so
``cur_time`` is the simulation time in microseconds and names the frame of
every packet). A roll-attitude hold with a sum-of-sines command (0.1-1.2 Hz,
a pilot's band) and a smaller pitch command keep the attitude moving. For each
bridge predicting ``n`` frames ahead, the forwarded attitude of frame ``k`` is
compared with JSBSim's attitude at frame ``k + n``, and so is the raw stream:

``E ratio = E(forwarded_k, truth_{k+n}) / E(raw_k, truth_{k+n})``

with ``E`` the gain error index of Eq. (5.1) (:func:`delaycomp.metrics.error_index`)
over the same frames (after a warm-up), per axis. Below 1 the bridge brings
the picture closer to the present state than the delayed raw stream does.
"""

import math
import os
import selectors
import socket
import tempfile
import warnings
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from . import fgnetfdm as F
from .bridge import Bridge
from .errors import DesignError
from .metrics import error_index

__all__ = ["LiveCase", "LiveRow", "LiveResult", "run_live", "output_directive", "jsbsim_sender", "format_live",
           "default_cases", "live_main"]


def output_directive(port, rate_hz, host="127.0.0.1"):
    """The XML of a JSBSim ``FLIGHTGEAR`` output directive with simulation time in ``cur_time``.

    Parameters
    ----------
    port : int
        UDP port of the bridge (or image generator).
    rate_hz : float
        Output rate, Hz.
    host : str
        Destination address (loopback by default).

    Returns
    -------
    str
    """
    return (f'<?xml version="1.0"?>\n<output name="{host}" type="FLIGHTGEAR" protocol="UDP" port="{int(port)}" '
            f'rate="{rate_hz:g}">\n  <time type="simulation" resolution="1e-6"/>\n</output>\n')


def jsbsim_sender(ports, frame_s=1 / 60, aircraft="c172x", host="127.0.0.1", heading_deg=359.0, turbulence=True,
                  seed=1):
    """A trimmed JSBSim ``FGFDMExec`` that sends FGNetFDM to every port in ``ports``.

    The directives are set before ``run_ic`` (JSBSim opens output sockets
    there). The heading starts just below 360 deg so that a turn crosses north.

    Parameters
    ----------
    ports : sequence of int
    frame_s : float
        JSBSim's dt, one packet per step.
    aircraft : {'c172x', '737'}
    host : str
    heading_deg : float
    turbulence : bool
        JSBSim's MIL-F-8785C turbulence at the simulation package's defaults
        (:class:`delaycomp.sim.aircraft.Turbulence`), so the attitude carries
        the unpredictable part a real flight has.
    seed : int
        ``simulation/randomseed``.

    Returns
    -------
    jsbsim.FGFDMExec
    """
    from .optional import require
    jsbsim = require("jsbsim", "the live JSBSim bridge")

    from .sim.aircraft import AIRCRAFT, Turbulence, _sanitized_root, silence_stdout

    if aircraft not in ("c172x", "737"):
        raise DesignError(f"aircraft must be 'c172x' or '737', got {aircraft!r}")
    model, cond = AIRCRAFT[aircraft]
    tmp = tempfile.mkdtemp(prefix="delaycomp-live-")
    with silence_stdout():
        fdm = jsbsim.FGFDMExec(_sanitized_root(model))
        fdm.set_debug_level(0)
        fdm.load_model(model)
        fdm.set_dt(frame_s)
        fdm["simulation/randomseed"] = int(seed)
        fdm["ic/h-sl-ft"] = cond["altitude_ft"]
        fdm["ic/vc-kts"] = cond["speed_kts"]
        fdm["ic/gamma-deg"] = 0.0
        fdm["ic/psi-true-deg"] = float(heading_deg)
        fdm["ic/lat-geod-deg"] = 37.0
        fdm["ic/long-gc-deg"] = -76.0
        if cond.get("flaps"):
            fdm["fcs/flap-cmd-norm"] = cond["flaps"]
        for i, port in enumerate(ports):
            path = os.path.join(tmp, f"fg{i}.xml")
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(output_directive(port, 1.0 / frame_s, host))
            if not fdm.set_output_directive(path):
                raise DesignError(f"JSBSim refused the output directive {path}")
        fdm.run_ic()
        fdm["propulsion/set-running"] = -1
        fdm["simulation/do_simple_trim"] = 1
        if turbulence:
            Turbulence().apply(fdm)
    for name in os.listdir(tmp):
        os.unlink(os.path.join(tmp, name))
    os.rmdir(tmp)
    return fdm


@dataclass(frozen=True)
class LiveCase:
    """One bridge of a live run: a label, a predictor name or a design, a delay.

    Attributes
    ----------
    label : str
    delay_ms : float
    predictor : str or None
    design : dict or None
    record : str or None
        Record the received stream there (``delaycomp bridge --record``).
    """

    label: str
    delay_ms: float
    predictor: str | None = None
    design: dict | None = None
    record: str | None = None


@dataclass(frozen=True)
class LiveRow:
    """Scores of one bridge: E ratio per axis, latency, packet counts.

    Attributes
    ----------
    label : str
    delay_ms : float
    delay_frames : int
    e_ratio : dict
        Axis (roll, pitch, yaw) -> E(forwarded) / E(raw).
    latency_us : dict
        The bridge's added latency p50, p99, max.
    stats : dict
        The bridge's final statistics.
    frames_scored : int
    """

    label: str
    delay_ms: float
    delay_frames: int
    e_ratio: dict
    latency_us: dict
    stats: dict = field(repr=False)
    frames_scored: int = 0


@dataclass(frozen=True)
class LiveResult:
    """Every bridge's :class:`LiveRow`, and the run's settings.

    Attributes
    ----------
    rows : tuple of LiveRow
    frame_s : float
    duration_s : float
    aircraft : str
    frames_sent : int
        Packets JSBSim sent to each bridge (one per frame, and one at ``run_ic``).
    """

    rows: tuple
    frame_s: float
    duration_s: float
    aircraft: str
    frames_sent: int

    def to_dict(self):
        """JSON-safe dict."""
        def clean(v):
            return None if isinstance(v, float) and not math.isfinite(v) else v

        return {
            "aircraft": self.aircraft, "frame_s": self.frame_s, "duration_s": self.duration_s,
            "frames_sent": self.frames_sent,
            "rows": [{"label": r.label, "delay_ms": r.delay_ms, "delay_frames": r.delay_frames,
                      "e_ratio": {k: clean(v) for k, v in r.e_ratio.items()},
                      "added_latency_us": {k: clean(v) for k, v in r.latency_us.items()},
                      "frames_scored": r.frames_scored, "stats": r.stats} for r in self.rows],
        }


def _receiver(socks, stop, sink, tee=None):
    tee_sock = None
    if tee is not None:
        tee_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sel = selectors.DefaultSelector()
    for i, s in enumerate(socks):
        s.setblocking(False)
        sel.register(s, selectors.EVENT_READ, i)
    while not stop.is_set():
        for key, _ in sel.select(timeout=0.05):
            while True:
                try:
                    d = key.fileobj.recv(2048)
                except BlockingIOError:
                    break
                if tee_sock is not None and key.data == 0:
                    try:  # the first bridge's stream goes on to the image generator
                        tee_sock.sendto(d, tee)
                    except OSError:
                        pass
                try:
                    p = F.decode(d)  # the independent decoder, as FlightGear reads the packet
                except Exception:  # noqa: BLE001 - counted as a bad forward
                    sink[key.data].append(None)
                    continue
                sink[key.data].append((p["cur_time"], p["phi"], p["theta"], p["psi"]))
    sel.close()
    if tee_sock is not None:
        tee_sock.close()


def _wrap(x):
    return (x + math.pi) % (2 * math.pi) - math.pi


def run_live(cases, duration_s=12.0, frame_s=1 / 60, aircraft="c172x", warmup_s=2.0, seed=1, image_generator=None):
    """Fly JSBSim for ``duration_s`` at real-time pace into one bridge per case.

    Parameters
    ----------
    cases : sequence of LiveCase
    duration_s : float
        Simulated (and wall) seconds.
    frame_s : float
        JSBSim's dt and the packet period.
    aircraft : {'c172x', '737'}
    warmup_s : float
        Frames before this are not scored (bridge warm-up, adaptive start).
    seed : int
        Phases of the sum-of-sines command.
    image_generator : str, optional
        ``"host:port"`` (e.g. FlightGear's ``--native-fdm=socket,in,60,,5551,udp``):
        the first case's compensated stream is also sent there, as received.

    Returns
    -------
    LiveResult
    """
    tee = None
    if image_generator is not None:
        host, _, port = str(image_generator).rpartition(":")
        if not host or not port.isdigit():
            raise DesignError(f"image generator address must be host:port, got {image_generator!r}")
        tee = (socket.gethostbyname(host.strip("[]")), int(port))
    if not cases:
        raise DesignError("give at least one case")
    bridges, rx_socks = [], []
    try:
        for c in cases:
            rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            rx.bind(("127.0.0.1", 0))
            rx_socks.append(rx)
            b = Bridge("127.0.0.1:0", f"127.0.0.1:{rx.getsockname()[1]}", delay_ms=c.delay_ms, design=c.design,
                       predictor=c.predictor, record=c.record)
            bridges.append(b)
        ports = [int(b.listen_addr.rsplit(":", 1)[1]) for b in bridges]
        for b in bridges:
            b.start()
        fdm = jsbsim_sender(ports, frame_s=frame_s, aircraft=aircraft, seed=seed)
        sink = [[] for _ in cases]
        stop = threading.Event()
        th = threading.Thread(target=_receiver, args=(rx_socks, stop, sink, tee), daemon=True)
        th.start()
        rng = np.random.default_rng(seed)
        freqs = np.array([0.11, 0.23, 0.41, 0.67, 1.13])
        phases = rng.uniform(0, 2 * np.pi, (2, freqs.size))
        ail0, elev0 = fdm["fcs/aileron-cmd-norm"], fdm["fcs/elevator-cmd-norm"]
        n_frames = int(round(duration_s / frame_s))
        truth = np.empty((n_frames + 1, 4))
        t_start = time.perf_counter()
        for k in range(n_frames):
            t = k * frame_s
            phi_cmd = 0.35 * np.sum(np.sin(2 * np.pi * freqs * t + phases[0]) / (1 + freqs))
            ail = ail0 + 0.6 * (phi_cmd - fdm["attitude/phi-rad"]) - 0.15 * fdm["velocities/p-rad_sec"]
            elev = elev0 + 0.04 * np.sum(np.sin(2 * np.pi * freqs[:3] * t + phases[1][:3]))
            fdm["fcs/aileron-cmd-norm"] = float(np.clip(ail, -1, 1))
            fdm["fcs/elevator-cmd-norm"] = float(np.clip(elev, -1, 1))
            fdm.run()
            truth[k] = (round(fdm["simulation/sim-time-sec"] * 1e6), fdm["attitude/phi-rad"],
                        fdm["attitude/theta-rad"], fdm["attitude/psi-rad"])
            # Real-time pace: the bridges measure the packet rate.
            lag = t_start + (k + 1) * frame_s - time.perf_counter()
            if lag > 0:
                time.sleep(lag)
        time.sleep(0.1)
        stop.set()
        th.join()
        finals = [b.stop() for b in bridges]
    finally:
        for b in bridges:
            b.stop()
        for s in rx_socks:
            s.close()
    truth = truth[:n_frames]
    frame_of = {int(ct): i for i, ct in enumerate(truth[:, 0])}
    rows = []
    k0 = int(round(warmup_s / frame_s))
    for c, got, st in zip(cases, sink, finals):
        n = int(round(c.delay_ms / 1e3 / frame_s))
        fwd = np.full((n_frames, 3), np.nan)
        for item in got:
            if item is None:
                continue
            # cur_time is the truncated simulation time in us: match within 1 us.
            i = frame_of.get(item[0], frame_of.get(item[0] + 1, frame_of.get(item[0] - 1)))
            if i is not None:
                fwd[i] = item[1:]
        ks = np.arange(k0, n_frames - n)
        ks = ks[np.all(np.isfinite(fwd[ks]), axis=1)]
        ratios = {}
        for j, axis in enumerate(("roll", "pitch", "yaw")):
            target = truth[ks + n, 1 + j]
            raw = truth[ks, 1 + j]
            comp = fwd[ks, j]
            if axis == "yaw":  # heading: compare on the circle
                comp = target + np.array([_wrap(a - b) for a, b in zip(comp, target)])
                raw = target + np.array([_wrap(a - b) for a, b in zip(raw, target)])
            e_raw = error_index(raw, target)
            ratios[axis] = error_index(comp, target) / e_raw if e_raw > 0 else math.nan
        sd = st.to_dict()
        rows.append(LiveRow(c.label, c.delay_ms, n, ratios, dict(st.added_latency_us), sd, int(ks.size)))
    # JSBSim sends one packet more, at run_ic (simulation time 0).
    return LiveResult(tuple(rows), frame_s, duration_s, aircraft, n_frames + 1)


def format_live(result):
    """A table of the E ratios and latencies of a :class:`LiveResult`.

    Parameters
    ----------
    result : LiveResult

    Returns
    -------
    str
    """
    lines = [f"JSBSim {result.aircraft} -> bridge -> receiver on loopback, {result.duration_s:g} s at "
             f"{1 / result.frame_s:.0f} Hz; E ratio = E(forwarded_k, JSBSim_k+n) / E(raw_k, JSBSim_k+n), Eq. (5.1)",
             f"{'predictor':<24}{'t_d ms':>7}{'n':>4}{'E roll':>9}{'E pitch':>9}{'E yaw':>9}"
             f"{'p50 us':>8}{'p99 us':>8}{'max us':>8}{'in':>6}{'out':>6}"]
    fmt = lambda v: "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.0f}"  # noqa: E731
    for r in result.rows:
        e = r.e_ratio
        lat = r.latency_us
        lines.append(f"{r.label:<24}{r.delay_ms:>7.0f}{r.delay_frames:>4}{e['roll']:>9.3f}{e['pitch']:>9.3f}"
                     f"{e['yaw']:>9.3f}{fmt(lat.get('p50')):>8}{fmt(lat.get('p99')):>8}{fmt(lat.get('max')):>8}"
                     f"{r.stats['packets_in']:>6}{r.stats['packets_out']:>6}")
    return "\n".join(lines)


def default_cases(delays_ms=(50, 100, 200), frame_s=1 / 60):
    """McFarland, RLS with forgetting and a McFarland design file tuned for w0 = 2 pi rad/s, at each delay.

    Parameters
    ----------
    delays_ms : sequence of float
    frame_s : float
        Frame of the design-file entries.

    Returns
    -------
    list of LiveCase
    """
    from .mcfarland import sinusoidal_tuning

    cases = []
    for d in delays_ms:
        cases.append(LiveCase("mcfarland", d, predictor="mcfarland"))
        cases.append(LiveCase("rls-forgetting", d, predictor="rls-forgetting"))
        des = sinusoidal_tuning(d / 1e3, frame_s, w0_rad_s=2 * math.pi)
        design = {"kind": "mcfarland", "b": list(des.b), "delay_s": d / 1e3, "frame_s": frame_s}
        cases.append(LiveCase("design mcfarland w0=2pi", d,
                              design={"fields": {"roll": design, "pitch": design, "yaw": design}}))
    return cases


def tuned_cases(delays_ms=(50, 100, 200), train_s=20.0, seed=2, frame_s=1 / 60, quick=True):
    """The whole user path in one call: fly a training session (another seed of the
    command) through a pass-through bridge that records the stream, tune roll, pitch
    and yaw on that record at each delay (:func:`delaycomp.tune.tune_delays`), and
    return one case per delay that runs the tuned ``bank`` design.

    Parameters
    ----------
    delays_ms : sequence of float
    train_s : float
        Length of the training session, s.
    seed : int
        Seed of the training session's command (the scored run uses another).
    frame_s : float
    quick : bool
        The reduced candidate grid of :func:`delaycomp.tune.candidate_space`.

    Returns
    -------
    list of LiveCase
    """
    from .readers import read_run
    from .tune import tune_delays

    with tempfile.TemporaryDirectory() as tmp:
        rec = os.path.join(tmp, "training.fdmrec")
        run_live([LiveCase("record", delays_ms[0], predictor="none", record=rec)], duration_s=train_s,
                 frame_s=frame_s, seed=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            runs = {ax: [read_run(rec, format="fgnetfdm-record", axis=ax)] for ax in ("roll", "pitch", "yaw")}
        results = tune_delays(runs, delays_ms, jobs=1, quick=quick, identify=False)
    return [LiveCase("tuned (recorded session)", d, design=res.design)
            for d, res in zip(delays_ms, results)]


def live_main(cases, duration_s, aircraft="c172x", image_generator=None, as_json=False):
    """Run :func:`run_live` and print its table (or JSON); the body of `demo --live`
    and `simulate --image-generator`.

    Parameters
    ----------
    cases : sequence of LiveCase
    duration_s : float
    aircraft : {'c172x', '737'}
    image_generator : str, optional
    as_json : bool

    Returns
    -------
    int
        Exit status.
    """
    from .cli._common import print_json

    if not as_json:
        where = f", the first stream also to {image_generator}" if image_generator else ""
        print(f"flying JSBSim {aircraft} in real time for {duration_s:g} s into {len(cases)} bridge(s) on "
              f"loopback{where} ...", flush=True)
    res = run_live(cases, duration_s=duration_s, aircraft=aircraft, image_generator=image_generator,
                   warmup_s=min(2.0, duration_s / 4))
    if as_json:
        print_json(res.to_dict())
    else:
        print(format_live(res))
    return 0
