"""The command line's conventions (docs/cli.md): strict JSON from every --json, option
names with units and their deprecated spellings, output paths, delays a run cannot
score, tables when piped, a closed pipe, missing optional dependencies."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from delaycomp.cli import main
from delaycomp.cli._common import json_text
from delaycomp.runs import Run, write_run

T = 1 / 60


def _strict_loads(text):
    """json.loads that refuses NaN, Infinity and -Infinity (what RFC 8259 does)."""

    def refuse(name):
        raise ValueError(f"not JSON: bare {name}")

    return json.loads(text, parse_constant=refuse)


def _run_file(tmp_path, seconds=12.0, seed=0, name="run0.csv"):
    """A tracking-like recording of y'' = u - y' driven by sines, with u (delaycomp-csv)."""
    rng = np.random.default_rng(seed)
    n = int(seconds / T)
    t = np.arange(n) * T
    u = sum(a * np.sin(2 * np.pi * f * t + rng.uniform(0, 6)) for a, f in ((1, 0.1), (0.5, 0.3), (0.3, 0.7)))
    y, dy = np.zeros(n), np.zeros(n)
    for k in range(1, n):
        dy[k] = dy[k - 1] + T * (u[k - 1] - dy[k - 1])
        y[k] = y[k - 1] + T * dy[k - 1]
    p = tmp_path / name
    write_run(Run(t, y, dy, u - dy, u, frame_s=T, name=name[:-4]), p)
    return str(p)


def test_json_text_is_strict():
    doc = {"a": math.nan, "b": [math.inf, -math.inf, 1.5], "c": np.array([1.0, np.nan]), "d": np.float32(2.5),
           "e": np.int64(3), "f": np.bool_(True), "g": (np.float64(np.inf),), 4: "int key"}
    got = _strict_loads(json_text(doc))
    assert got == {"a": None, "b": [None, None, 1.5], "c": [1.0, None], "d": 2.5, "e": 3, "f": True, "g": [None],
                   "4": "int key"}
    # the strict parser does refuse what json.dumps writes by default
    with pytest.raises(ValueError, match="bare NaN"):
        _strict_loads(json.dumps({"a": math.nan}))


def test_no_cli_module_writes_json_itself():
    # one writer: every --json and JSON file of the CLI goes through _common.json_text
    import delaycomp.cli as cli

    here = os.path.dirname(cli.__file__)
    for name in sorted(os.listdir(here)):
        if name.endswith(".py") and name != "_common.py":
            text = open(os.path.join(here, name), encoding="utf-8").read()
            assert "json.dump(" not in text and "json.dumps(" not in text, name


def _commands(tmp_path):
    run = _run_file(tmp_path)
    meas = tmp_path / "screen.csv"
    t = np.arange(600) * 0.01
    meas.write_text("time,sent,seen\n" + "".join(f"{a:.3f},{np.sin(a):.6f},{np.sin(a - 0.05):.6f}\n" for a in t))
    return {
        "design mcfarland": (["design", "mcfarland", "--delay-s", "0.2", "--frame-s", "0.016", "--json"], dict),
        "design leadlag": (["design", "leadlag", "--delay-s", "0.4", "--wc-rad-s", "2", "--json"], dict),
        "design state-space": (["design", "state-space", "--reference-model", "model-ii", "--delay-s", "0.2",
                                "--json"], dict),
        "delay async": (["delay", "async", "--host-period-s", "0.04", "--visual-period-s", "0.03", "--json"], dict),
        "delay budget": (["delay", "budget", "--host-frame-s", "0.016", "--json"], dict),
        "delay measure": (["delay", "measure", str(meas), "--sent", "sent", "--seen", "seen", "--json"], dict),
        "loop": (["loop", "--json"], dict),
        "coefficients": (["coefficients", run, "--format", "delaycomp-csv", "--delay-frames", "6",
                          "--algorithms", "mcfarland,rls", "--json"], list),
        "evaluate": (["evaluate", run, "--format", "delaycomp-csv", "--delays-ms", "100", "--predictors",
                      "none,mcfarland", "--jobs", "1", "--json"], list),
        "identify": (["identify", run, "--format", "delaycomp-csv", "--order", "2", "--json", "--no-progress"], dict),
        "simulate": (["simulate", "--aircraft", "eq-2.11", "--duration-s", "4", "--jobs", "1", "-o",
                      str(tmp_path / "sim"), "--json"], dict),
        "handling": (["handling", "--delays-ms", "0,100", "--compensators", "none", "--json"], dict),
    }


def test_every_json_parses_strictly(tmp_path, capsys):
    for name, (argv, kind) in _commands(tmp_path).items():
        rc = main(argv)
        out = capsys.readouterr().out
        assert rc == 0, name
        doc = _strict_loads(out)
        # the documented shape: one object, or a list of records (evaluate, coefficients, deadreckon)
        assert isinstance(doc, kind), name


def test_simulate_json_writes_null_where_it_wrote_nan(tmp_path, capsys):
    # a 4-s run has too little data for the crossover and margin estimates: undefined -> null
    assert main(["simulate", "--aircraft", "eq-2.11", "--duration-s", "4", "--jobs", "1", "-o",
                 str(tmp_path / "sim"), "--json"]) == 0
    row = _strict_loads(capsys.readouterr().out)["runs"][0]
    assert row["phase_margin_deg"] is None and row["crossover_rad_s"] is None


@pytest.mark.parametrize("old, new", [
    (["design", "mcfarland", "--delay", "0.2", "--frame", "0.016", "--w0", "6*pi", "--json"],
     ["design", "mcfarland", "--delay-s", "0.2", "--frame-s", "0.016", "--w0-rad-s", "6*pi", "--json"]),
    (["delay", "budget", "--host-frame=0.016", "--json"], ["delay", "budget", "--host-frame-s=0.016", "--json"]),
])
def test_old_spellings_still_work_with_a_note(old, new, capsys):
    assert main(new) == 0
    want = capsys.readouterr()
    assert want.err == ""
    assert main(old) == 0
    got = capsys.readouterr()
    assert got.out == want.out
    notes = got.err.strip().splitlines()
    assert notes and all("deprecated" in n and " use --" in n for n in notes)


def test_old_spellings_are_not_in_help(capsys):
    with pytest.raises(SystemExit):
        main(["design", "mcfarland", "--help"])
    text = capsys.readouterr().out
    assert "--delay-s" in text and "--frame-s" in text and "--w0-rad-s" in text
    assert "--delay " not in text and "--frame " not in text


def test_every_option_with_a_unit_says_it():
    # no option of a unit-bearing quantity without its unit (the names of docs/cli.md)
    from delaycomp.cli import build_parser

    bare = {"--delay", "--delays", "--frame", "--duration", "--warmup", "--wc", "--w0", "--tau-d", "--crossover",
            "--band", "--rates", "--max-rate", "--host-period", "--visual-period", "--host-frame", "--visual-frame",
            "--cur-time-resolution"}
    seen = []

    def walk(p):
        for a in p._actions:
            seen.extend(a.option_strings)
            for sub in (getattr(a, "choices", None) or {}).values() if hasattr(a, "_name_parser_map") else ():
                walk(sub)

    walk(build_parser())
    assert len(seen) > 100
    assert not bare & set(seen)


def test_coefficients_takes_map_and_axis(tmp_path, capsys):
    p = tmp_path / "mine.csv"
    t = np.arange(900) * T
    p.write_text("time,roll,p\n" + "".join(f"{a:.6f},{np.sin(a):.9f},{np.cos(a):.9f}\n" for a in t))
    rc = main(["coefficients", str(p), "--format", "csv", "--map", "t=time", "--map", "y=roll", "--map", "dy=p",
               "--delay-frames", "6", "--algorithms", "mcfarland", "--json"])
    assert rc == 0
    rec = _strict_loads(capsys.readouterr().out)[0]
    assert rec["algorithm"] == "mcfarland" and rec["sum"] == pytest.approx(6 * T, abs=1e-5)


@pytest.mark.parametrize("argv", [
    ["evaluate", "RUN", "--format", "delaycomp-csv", "--predictors", "none", "-o", "/nonexistent-dc/dir/r.html"],
    ["evaluate", "RUN", "--format", "delaycomp-csv", "--predictors", "none", "--csv", "/nonexistent-dc/t.csv"],
    ["simulate", "--aircraft", "eq-2.11", "-o", "/nonexistent-dc/a/b"],
    ["loop", "compare", "--compensator", "leadlag", "-o", "/nonexistent-dc/figs"],
    ["tune", "RUN", "--format", "delaycomp-csv", "--delays-ms", "100", "-o", "/nonexistent-dc/d.json"],
])
def test_output_in_a_missing_directory_is_refused(argv, tmp_path, capsys):
    argv = [_run_file(tmp_path) if a == "RUN" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "/nonexistent-dc" in err[0] and "does not exist" in err[0]
    assert not os.path.exists("/nonexistent-dc")


def test_delay_past_the_run_length(tmp_path, capsys):
    run = _run_file(tmp_path, seconds=12.0)
    base = ["evaluate", run, "--format", "delaycomp-csv", "--predictors", "none", "--jobs", "1", "--json"]
    # 5 s on a 12-s run: the warm-up (2 t_d + 1 s) and the delay leave nothing to score
    assert main(base + ["--delays-ms", "5000"]) == 2
    err = capsys.readouterr().err
    assert "--delays-ms 5000" in err and "too short" in err and "Traceback" not in err
    # 1.5 s leaves 6.5 s, fewer than 10 delays: scored, with one warning
    assert main(base + ["--delays-ms", "1500"]) == 0
    cap = capsys.readouterr()
    assert len(_strict_loads(cap.out)) == 1
    warn = [ln for ln in cap.err.splitlines() if "warning" in ln]
    assert len(warn) == 1 and "--delays-ms 1500" in warn[0] and "unreliable" in warn[0]
    # 100 ms: no word
    assert main(base + ["--delays-ms", "100"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_tables_when_piped_are_plain_text_and_one_run_has_no_std(tmp_path, capsys):
    name = "a_recording_with_a_name_much_longer_than_eighty_columns_" + "x" * 40 + ".csv"
    run = _run_file(tmp_path, name=name)
    assert main(["evaluate", run, "--format", "delaycomp-csv", "--delays-ms", "100", "--predictors",
                 "none,mcfarland", "--jobs", "1"]) == 0
    out = capsys.readouterr().out
    assert not set(out) & set("│┃━─┏┗╇┡└┘┌┐")  # no box drawing
    assert "(0" not in out and "(nan" not in out and "one run" in out
    assert main(["coefficients", run, "--format", "delaycomp-csv", "--delay-frames", "6",
                 "--algorithms", "mcfarland"]) == 0
    out = capsys.readouterr().out
    assert name in out  # not cut at 80 columns
    assert not set(out) & set("│┃━─")


@pytest.mark.parametrize("argv", [
    ["delay", "async", "--host-period-s", "0.04", "--visual-period-s", "0.03", "--json"],
    ["coefficients", "RUN", "--format", "delaycomp-csv", "--delay-frames", "6", "--algorithms", "mcfarland"],
])
def test_closed_pipe_ends_quietly_with_0(argv, tmp_path):
    # the reader (`| head`) goes away before the command writes (rich's own handling
    # of a broken pipe exits with 1: tables must not meet it)
    argv = [_run_file(tmp_path) if a == "RUN" else a for a in argv]
    p = subprocess.Popen([sys.executable, "-m", "delaycomp.cli", *argv], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()
    err = p.stderr.read().decode()
    assert p.wait() == 0, err
    assert err == ""


def test_missing_optional_dependency_is_one_line_naming_the_extra(tmp_path, monkeypatch, capsys):
    log = tmp_path / "flight.ulg"
    log.write_bytes(b"ULog\x01\x12\x35\x01" + bytes(8))
    monkeypatch.setitem(sys.modules, "pyulog", None)  # as if not installed
    assert main(["evaluate", str(log), "--format", "ulog", "--json"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["delaycomp evaluate: error: reading PX4 ULog files needs pyulog (not installed): "
                   "pip install 'delaycomp[logs]'"]
    monkeypatch.setitem(sys.modules, "jsbsim", None)
    assert main(["simulate", "--aircraft", "737", "--duration-s", "2", "--jobs", "1", "-o",
                 str(tmp_path / "sim")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "needs jsbsim" in err[0] and "pip install 'delaycomp[sim]'" in err[0]


def test_optional_import_missed_by_require_still_gets_the_hint(monkeypatch, capsys):
    # a ModuleNotFoundError of an optional package raised anywhere in a command
    from delaycomp.cli import _common

    def handler(args):
        import pymavlink  # noqa: F401

    monkeypatch.setitem(sys.modules, "pymavlink", None)
    ns = type("A", (), {"func": staticmethod(handler), "command": "x"})()
    assert _common.run_handler(None, ns) == 2
    assert "pip install 'delaycomp[logs]'" in capsys.readouterr().err
    # any other missing module is a bug: its traceback is kept
    monkeypatch.setitem(sys.modules, "not_an_optional_dep", None)

    def other(args):
        import not_an_optional_dep  # noqa: F401

    ns.func = staticmethod(other)
    with pytest.raises(ModuleNotFoundError):
        _common.run_handler(None, ns)


def test_a_library_warning_is_one_cli_line_with_a_count(capsys):
    import warnings

    from delaycomp.cli import _common

    def handler(args):
        for _ in range(3):
            warnings.warn("the same thing, per file")
        return 0

    ns = type("A", (), {"func": staticmethod(handler), "command": "coefficients"})()
    assert _common.run_handler(None, ns) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["delaycomp coefficients: warning: the same thing, per file (3 times)"]
