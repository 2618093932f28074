"""The live bridge: prediction against independent computations, pass-through
bit for bit, robustness on the wire, causality, the frame estimate, sockets,
the record and the CLI. Loopback only; every loop is bounded."""

import json
import math
import os
import signal
import socket
import struct
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from delaycomp import _core
from delaycomp import fgnetfdm as F
from delaycomp.bridge import CHANNELS, Bridge, predictor_designs, resolve_designs
from delaycomp.errors import DesignError

FT = 0.3048
FRAME = 1 / 60


def _extrap(td):
    return [json.dumps({"kind": "extrapolator", "delay_s": td})] * 6


def _pk(k=0, **kw):
    base = dict(latitude=0.6457718, longitude=-1.3264502, altitude=914.4, agl=900.0, phi=0.1, theta=0.05, psi=1.0,
                cur_time=k * 16667, visibility=25000.0)
    base.update(kw)
    return F.make_packet(**base)


def _changed_offsets(a, b):
    return {i for i in range(len(a)) if a[i] != b[i]}


PREDICTED_BYTES = set(range(8, 48))  # longitude .. psi (agl included)


# -- prediction --------------------------------------------------------------
def test_extrapolated_attitude_and_untouched_bytes():
    e = _core.BridgeEngine(_extrap(0.1))
    b = _pk(1, phi=0.2, phidot=0.5, theta=0.1, thetadot=-0.2, psi=1.0, psidot=0.05, rpm=[2400, 1, 2, 3],
            elevator=0.25, alpha=0.07, vcas=100.0, eng_state=[2, 0, 0, 0], wow=[0, 1, 0])
    verdict, out = e.process(b, 0.0)
    assert verdict == "predicted"
    p = F.decode(out)
    assert p["phi"] == np.float32(np.float32(0.2) + 0.1 * np.float32(0.5))
    assert p["theta"] == np.float32(np.float32(0.1) - 0.1 * np.float32(0.2))
    assert p["psi"] == np.float32(1.0 + 0.1 * np.float32(0.05))
    # No velocity: position unchanged. Every byte outside the predicted fields as received.
    assert _changed_offsets(b, out) <= {36, 37, 38, 39, 40, 41, 42, 43, 44, 45, 46, 47}
    assert out[48:] == b[48:] and out[:36] == b[:36]


def test_position_prediction_matches_a_wgs84_geodesic():
    geod = pytest.importorskip("geographiclib.geodesic").Geodesic.WGS84
    td = 0.2
    e = _core.BridgeEngine(_extrap(td))
    lat, lon, alt = 0.6457718, -1.3264502, 914.4
    vn, ve, vd = 180.0, -95.0, 12.0  # ft/s
    out = F.decode(e.process(_pk(1, latitude=lat, longitude=lon, altitude=alt, v_north=vn, v_east=ve, v_down=vd,
                                 agl=900.0), 0.0)[1])
    vn32, ve32, vd32 = (float(np.float32(v)) * FT for v in (vn, ve, vd))
    az = math.degrees(math.atan2(ve32, vn32))
    s = math.hypot(vn32, ve32) * td
    # A geodesic on the ellipsoid at sea level, scaled to the altitude (radii + h).
    (_, _, _), scale = (0, 0, 0), 1.0
    d = geod.Direct(math.degrees(lat), math.degrees(lon), az, s * 6371000 / (6371000 + alt))
    assert abs(math.radians(d["lat2"]) - out["latitude"]) < 2e-10  # ~1 mm
    assert abs(math.radians(d["lon2"]) - out["longitude"]) < 2e-10
    assert abs(out["altitude"] - (alt - vd32 * td)) < 1e-9
    assert abs(out["agl"] - np.float32(900.0 - vd32 * td)) < 1e-3
    assert scale == 1.0


def test_heading_and_roll_wrap_across_the_branch_cut():
    e = _core.BridgeEngine(_extrap(0.5))
    # JSBSim sends psi in [0, 2 pi): 6.2 rad turning right at 0.4 rad/s -> 6.4 - 2 pi.
    out = F.decode(e.process(_pk(1, psi=6.2, psidot=0.4), 0.0)[1])
    assert abs(out["psi"] - (6.4 - 2 * math.pi)) < 1e-5
    # Across north over several packets: no jump of 2 pi in the prediction.
    e = _core.BridgeEngine(_extrap(0.1))
    psis = [(6.25 + 0.01 * k) % (2 * math.pi) for k in range(10)]
    outs = [F.decode(e.process(_pk(k + 1, psi=p, psidot=0.6), k * FRAME)[1])["psi"] for k, p in enumerate(psis)]
    err = (np.array(outs) - (np.array(psis) + 0.06) + math.pi) % (2 * math.pi) - math.pi
    assert np.all(np.abs(err) < 1e-5)
    assert np.all(np.abs(np.diff(np.unwrap(outs)) - 0.01) < 1e-5)
    assert all(0 <= o < 2 * math.pi for o in outs)
    # Inverted flight: roll near +-pi stays in [-pi, pi).
    e = _core.BridgeEngine(_extrap(0.1))
    out = F.decode(e.process(_pk(1, phi=-3.1, phidot=-0.5), 0.0)[1])
    assert abs(out["phi"] - (-3.15 + 2 * math.pi)) < 1e-5


def test_mcfarland_equals_the_python_runtime_filter():
    from delaycomp.mcfarland import sinusoidal_filter

    designs = predictor_designs("mcfarland", FRAME, 0.1)
    e = _core.BridgeEngine(designs)
    ref = sinusoidal_filter(0.1, FRAME)
    t = np.arange(60) * FRAME
    phi = 0.3 * np.sin(2 * t)
    dphi = 0.6 * np.cos(2 * t)
    phi32, dphi32 = phi.astype(np.float32).astype(float), dphi.astype(np.float32).astype(float)
    want = ref.process(phi32, dphi32)
    for k in range(t.size):
        out = F.decode(e.process(_pk(k + 1, phi=phi[k], phidot=dphi[k]), k * FRAME)[1])
        assert out["phi"] == np.float32(want[k])


def test_causality_output_at_k_uses_packets_up_to_k():
    rng = np.random.default_rng(3)
    designs = predictor_designs("rls-forgetting", FRAME, 0.1)
    a, b = _core.BridgeEngine(designs), _core.BridgeEngine(designs)
    n, k_change = 80, 50
    phi = np.cumsum(rng.normal(0, 0.01, n))
    phi2 = phi.copy()
    phi2[k_change:] += 0.3  # the future differs from frame k_change on
    oa, ob = [], []
    for k in range(n):
        oa.append(a.process(_pk(k + 1, phi=phi[k], phidot=phi[k] * 2), k * FRAME)[1])
        ob.append(b.process(_pk(k + 1, phi=phi2[k], phidot=phi2[k] * 2), k * FRAME)[1])
    assert oa[:k_change] == ob[:k_change]
    assert oa[k_change] != ob[k_change]


# -- robustness ----------------------------------------------------------------
def test_each_drop_reason_and_never_a_nan():
    e = _core.BridgeEngine(_extrap(0.1))
    good = _pk(1)
    assert e.process(good, 0.0)[0] == "predicted"
    assert e.process(good[:200], 0.01) == ("truncated", None)
    assert e.process(b"", 0.01) == ("truncated", None)
    v25 = struct.pack(">I", 25) + bytes(F.V25_BYTES - 4)
    assert e.process(v25, 0.02) == ("wrong_version", None)
    assert e.process(good + b"\0" * 8, 0.03) == ("wrong_size", None)
    nan = _pk(2, rpm=[0, float("nan"), 0, 0])
    assert e.process(nan, 0.04) == ("nonfinite", None)
    assert e.process(_pk(2, latitude=float("inf")), 0.05) == ("nonfinite", None)
    assert e.process(_pk(2), 0.06)[0] == "predicted"
    assert e.process(_pk(2), 0.07) == ("repeated", None)
    assert e.process(_pk(1), 0.08) == ("out_of_order", None)
    s = e.stats()
    assert s["dropped"] == {"truncated": 2, "wrong_version": 1, "wrong_size": 1, "nonfinite": 2, "repeated": 1,
                            "out_of_order": 1, "send_failed": 0}
    assert s["last_wrong_version"] == (25, 552)
    assert s["packets_in"] == 10 and s["predicted"] == 2


def test_random_garbage_never_crashes_and_forwards_only_finite_packets():
    rng = np.random.default_rng(11)
    e = _core.BridgeEngine(predictor_designs("mcfarland", FRAME, 0.2))
    forwarded = 0
    for k in range(3000):
        kind = k % 4
        if kind == 0:
            d = rng.integers(0, 256, int(rng.integers(0, 700)), dtype=np.uint8).tobytes()
        elif kind == 1:
            d = struct.pack(">I", 24) + rng.integers(0, 256, 404, dtype=np.uint8).tobytes()
        elif kind == 2:
            d = _pk(k, phi=float(rng.normal()), phidot=float(rng.normal() * 1e30), v_north=float(rng.normal() * 1e30))
        else:
            d = _pk(k, phi=0.1)[: int(rng.integers(0, 408))]
        verdict, out = e.process(d, k * FRAME)
        if out is not None:
            forwarded += 1
            vals = struct.unpack(F.STRUCT_FORMAT, out)
            assert all(math.isfinite(v) for v in vals)
    s = e.stats()
    assert s["packets_in"] == 3000
    assert forwarded == s["predicted"] + s["passthrough"] > 400
    assert sum(s["dropped"].values()) + forwarded == 3000


def test_sender_restart_resets_and_is_counted():
    e = _core.BridgeEngine(_extrap(0.1))
    for k in range(1, 30):
        e.process(_pk(k, phi=0.1 + 0.01 * k, phidot=0.6), k * FRAME)
    verdict, out = e.process(_pk(0, phi=0.0, phidot=0.0), 30 * FRAME)
    assert verdict == "predicted"
    s = e.stats()
    assert s["restarts"] == 1 and s["last_restart_cur_time"] == 0
    assert F.decode(out)["phi"] == 0.0  # nothing carried over from before the restart
    assert e.process(_pk(1), 31 * FRAME)[0] == "predicted"
    assert e.stats()["dropped"]["out_of_order"] == 0


def test_constant_cur_time_falls_back_to_receive_order():
    e = _core.BridgeEngine(_extrap(0.1))
    for k in range(5):
        assert e.process(_pk(0, cur_time=F.JSBSIM_DUMMY_TIME, phi=0.01 * k), k * FRAME)[0] == "predicted"
    assert not e.stats()["timed"]
    # Another constant: 8 repeats, then taken in receive order.
    e = _core.BridgeEngine(_extrap(0.1))
    verdicts = [e.process(_pk(0, cur_time=77), k * FRAME)[0] for k in range(12)]
    assert verdicts[:9] == ["predicted"] + ["repeated"] * 7 + ["predicted"]
    assert verdicts[9:] == ["predicted"] * 3
    assert not e.stats()["timed"]


@pytest.mark.parametrize("rate_hz", [30, 60, 120])
def test_frame_estimate_follows_the_packet_rate_with_jitter(rate_hz):
    rng = np.random.default_rng(rate_hz)
    e = _core.BridgeEngine(_extrap(0.1), frame_s=1 / 60)
    t = 0.0
    for k in range(200):
        t += (1 / rate_hz) * (1 + rng.uniform(-0.3, 0.3))
        e.process(_pk(k + 1), t)
    s = e.stats()
    assert abs(s["frame_s_estimate"] * rate_hz - 1) < 0.05
    # A 1 s stall is a gap, not a new rate; a burst after it is counted.
    t += 1.0
    e.process(_pk(300), t)
    for k in range(3):
        e.process(_pk(301 + k), t + 1e-5 * (k + 1))
    s = e.stats()
    assert s["gaps"] == 1 and s["bursts"] >= 3
    assert abs(s["frame_s_estimate"] * rate_hz - 1) < 0.15


# -- designs -------------------------------------------------------------------
def test_design_maps_resolve_per_field():
    mc = {"kind": "mcfarland", "b": [0.1, 0.0, 0.0]}
    assert resolve_designs(mc) == [json.dumps(mc)] * 6
    d = resolve_designs({"fields": {"phi": mc, "heading": None}}, delay_s=0.1)
    assert d[0] == json.dumps(mc) and d[1] is None and d[2] is None
    assert [json.loads(x)["kind"] for x in d[3:]] == ["extrapolator"] * 3
    d = resolve_designs({"axes": {"roll": mc}, "default": None})
    assert d[1:] == [None] * 5
    with pytest.raises(DesignError, match="unknown field 'q'"):
        resolve_designs({"fields": {"q": mc}})
    with pytest.raises(ValueError, match="inputs"):
        _core.BridgeEngine([json.dumps({"kind": "state_space_coeff", "c": [1, 0, 0, 0, 0], "frame_s": 0.01})] * 6)
    with pytest.raises(DesignError, match="causal"):
        predictor_designs("oracle", FRAME, 0.1)
    assert CHANNELS == tuple(_core.BRIDGE_CHANNELS)


# -- sockets -------------------------------------------------------------------
def _receiver():
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    return rx


def test_bridge_over_loopback_with_record(tmp_path):
    rx = _receiver()
    rec = tmp_path / "r.fdmrec"
    b = Bridge("127.0.0.1:0", f"127.0.0.1:{rx.getsockname()[1]}", delay_ms=100, design=json.loads(_extrap(0.1)[0]),
               record=rec, cur_time_resolution_s=1e-6)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host, port = b.listen_addr.rsplit(":", 1)
    got = []
    with b:
        for k in range(1, 101):
            tx.sendto(_pk(k, phi=0.01 * k, phidot=0.6), (host, int(port)))
            if k == 50:
                tx.sendto(struct.pack(">I", 25) + bytes(548), (host, int(port)))
            got.append(rx.recv(2048))
            time.sleep(0.001)
    s = b.stats()
    tx.close()
    rx.close()
    assert s.packets_in == 101 and s.packets_out == 100 and s.dropped["wrong_version"] == 1
    assert s.added_latency_us["count"] == 100 and s.added_latency_us["p50"] <= s.added_latency_us["max"]
    assert all(abs(F.decode(g)["phi"] - np.float32(0.01 * k + 0.06)) < 1e-6 for k, g in enumerate(got, 1))
    r = F.read_record(rec)
    assert r.n == 100 and np.all(r.send_s > r.recv_s) and r.meta["delay_ms"] == 100
    assert np.allclose(r.fields["phi"], np.float32(0.01 * np.arange(1, 101)))
    from delaycomp.readers import read_run

    run = read_run(rec, format="fgnetfdm-record")
    assert run.n == 100 and abs(run.frame_s - 16667e-6) < 1e-9
    with pytest.raises(DesignError, match="loopback"):
        Bridge("192.0.2.1:5550", "127.0.0.1:5551", delay_ms=100, predictor="mcfarland")


def test_named_predictor_is_designed_after_warm_up():
    rx = _receiver()
    b = Bridge("127.0.0.1:0", f"127.0.0.1:{rx.getsockname()[1]}", delay_ms=100, predictor="extrapolator")
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    host, port = b.listen_addr.rsplit(":", 1)
    verdict = []
    with b:
        for k in range(1, 80):
            tx.sendto(_pk(k, phi=0.1, phidot=1.0), (host, int(port)))
            verdict.append(F.decode(rx.recv(2048))["phi"])
            time.sleep(1 / 240)
        time.sleep(0.1)
        s = b.stats()
    tx.close()
    rx.close()
    assert s.passthrough >= 30 and s.predicted >= 1
    assert verdict[0] == np.float32(0.1)  # warm-up: unchanged
    assert abs(verdict[-1] - 0.2) < 1e-6  # then y + t_d y'
    assert s.extra["design_frame_s"] is not None


# -- CLI -----------------------------------------------------------------------
def _cli(*args, **kw):
    return subprocess.Popen([sys.executable, "-m", "delaycomp", "bridge", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, **kw)


def _free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _wait_for_stats(path, done, timeout_s=60.0):
    """The bridge's --stats-json (rewritten every second, atomically) once ``done(stats)``
    holds, or None after ``timeout_s``: the test waits for what the bridge has done, not a
    fixed time (which a loaded machine overruns)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            s = json.loads(path.read_text())
        except (OSError, ValueError):
            s = None
        if s is not None and done(s):
            return s
        time.sleep(0.05)
    return None


def test_cli_sigterm_prints_final_stats_and_says_what_happened(tmp_path):
    rx = _receiver()
    listen = _free_port()
    stats = tmp_path / "stats.json"
    # --duration far beyond the test: the bridge must be stopped by the signal, not by itself
    p = _cli("--listen", f"127.0.0.1:{listen}", "--forward", f"127.0.0.1:{rx.getsockname()[1]}", "--predictor",
             "mcfarland", "--delay-ms", "100", "--frame-ms", "16.667", "--stats-json", str(stats), "--json",
             "--duration", "600")
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        n_got = 0
        deadline = time.monotonic() + 120  # start-up under load: generous, and asserted below
        k = 1
        while n_got < 20 and time.monotonic() < deadline and p.poll() is None:  # until up and forwarding
            tx.sendto(_pk(k), ("127.0.0.1", listen))
            k += 1
            try:
                rx.settimeout(0.05)
                rx.recv(2048)
                n_got += 1
            except socket.timeout:
                pass
        assert n_got == 20, f"the bridge forwarded {n_got} packets before the deadline (exit {p.poll()})"
        tx.sendto(struct.pack(">I", 25) + bytes(548), ("127.0.0.1", listen))
        tx.sendto(_pk(0), ("127.0.0.1", listen))  # restart
        # the stats file is written after the notes of the same poll: once it shows both events,
        # the bridge has printed them and installed its signal handler
        seen = _wait_for_stats(stats, lambda s: s["dropped"]["wrong_version"] >= 1 and s["restarts"] >= 1)
        assert seen is not None, "the bridge did not count the version-25 packet and the restart within 60 s"
        assert p.poll() is None, "the bridge stopped before the signal"
        p.send_signal(signal.SIGTERM)
        out, err = p.communicate(timeout=60)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
        tx.close()
        rx.close()
    assert p.returncode == 0, err
    final = json.loads(out)
    assert final["packets_out"] >= 20 and final["dropped"]["wrong_version"] == 1 and final["restarts"] == 1
    assert "version 25" in err and "sender restart" in err
    assert json.loads(stats.read_text())["packets_in"] == final["packets_in"]


def test_cli_usage_errors(capsys):
    from delaycomp.cli import main

    assert main(["bridge", "--predictor", "nope", "--delay-ms", "100"]) == 2
    err = capsys.readouterr().err
    assert "unknown predictor 'nope'" in err and "Traceback" not in err
    assert main(["bridge", "--listen", "10.1.2.3:5550", "--predictor", "mcfarland", "--delay-ms", "100"]) == 2
    assert "loopback" in capsys.readouterr().err
    with pytest.raises(SystemExit) as e:
        main(["bridge", "--delay-ms", "100"])
    assert e.value.code == 2


def test_cli_duration_stops_by_itself(tmp_path, capsys):
    from delaycomp.cli import main

    design = tmp_path / "d.json"
    design.write_text(json.dumps({"kind": "extrapolator", "delay_s": 0.05}))
    rc = main(["bridge", "--listen", f"127.0.0.1:{_free_port()}", "--forward", f"127.0.0.1:{_free_port()}",
               "--design", str(design), "--delay-ms", "50", "--duration", "0.3", "--quiet"])
    assert rc == 0
    assert "packets in 0" in capsys.readouterr().out
    design.write_text('{"kind": "extrapolator",\n "delay_s": }')
    assert main(["bridge", "--design", str(design), "--delay-ms", "50", "--duration", "0.1"]) == 2
    assert "line 2" in capsys.readouterr().err


def test_bank_design_from_tune_applies_per_field():
    roll = {"kind": "mcfarland", "b": [0.1, -0.05]}
    pitch = {"kind": "extrapolator", "delay_s": 0.1}
    designs = resolve_designs({"kind": "bank", "names": ["roll", "pitch"], "channels": [roll, pitch]}, delay_s=0.1)
    by = dict(zip(CHANNELS, designs))
    assert json.loads(by["roll"]) == roll and json.loads(by["pitch"]) == pitch
    assert by["yaw"] is None  # not named: passes through
    with pytest.raises(DesignError, match="names"):
        resolve_designs({"kind": "bank", "channels": [roll]})
