"""Files that must not exhaust memory (issue 14, items 6-9): the crafted cases of
scripts/crafted_files.py, each refused with a DataError naming the file (and the line,
key or offset), a memory ceiling (RLIMIT_AS) on the ones that used to ask for
gigabytes, the limits overridable from the API, pymavlink silenced and its corrupt
bytes counted."""

import importlib.util
import json
import os
import re
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from delaycomp.errors import DataError, DesignError, naming, with_source
from delaycomp.flightlogs import scan_dataflash
from delaycomp.readers import ReadLimits, read_run
from delaycomp.readlimits import as_limits, check_grid, quiet_library

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
REAL_BIN = DATA / "arducopter-dataflash" / "pxf_copter_6-3-2014_6.BIN"

_spec = importlib.util.spec_from_file_location("crafted_files", ROOT / "scripts" / "crafted_files.py")
crafted = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(crafted)


@pytest.fixture(scope="module")
def cases(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("crafted")
    return {c.name: c for c in crafted.build_cases(tmp, real_bin=None)}


def _read(case, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return read_run(case.path, format=case.format, **kw)


def test_every_crafted_case_is_a_data_error_naming_the_file(cases):
    from delaycomp.evaluate import evaluate_run

    for case in cases.values():
        with pytest.raises(DataError) as e:
            run = _read(case)
            # the too-short file reads; the evaluation's fit refuses it, naming the file
            evaluate_run(run, ["extrapolator"], (3,))
        msg = str(e.value)
        assert msg.startswith(case.path + ":"), (case.name, msg)
        assert case.expect in msg, (case.name, msg)


def test_gap_and_jump_name_line_and_limit(cases):
    with pytest.raises(DataError, match=r"last1e9\.csv: line 5: time jumps by 1e\+09 s \(6e\+10 frames of 16\.67 ms\)"
                                        r".*limit max_gap_frames = 10000"):
        _read(cases["4-row CSV, last time 1e9 s"])
    with pytest.raises(DataError, match=r"jump1e300\.csv: line 5: time jumps by 1e\+300 s"):
        _read(cases["time jump to 1e300 s"])
    # raised from the API, the same file reads (and the resampled length is then the limit)
    with pytest.raises(DataError, match=r"gap1e6\.csv: resampling the run .* would make 60,000,001 samples, "
                                        r".*limit max_resample_ratio = 10"):
        _read(cases["50-row CSV, gap to 1e6 s"], limits={"max_gap_frames": 1e9})
    with pytest.raises(DataError, match=r"more than a run may have \(limit max_samples = 1,000,000"):
        _read(cases["50-row CSV, gap to 1e6 s"], limits=ReadLimits(max_gap_frames=1e9, max_resample_ratio=1e9,
                                                                    max_samples=1_000_000))


def test_limits_are_exact(tmp_path):
    # 100 samples at 10 ms and one gap of exactly 20 frames: refused with max_gap_frames 19, read with 20
    t = list(np.arange(100) * 0.01) + [0.99 + 0.2]
    p = tmp_path / "g.csv"
    p.write_text(crafted.csv_rows(t))
    with pytest.raises(DataError, match=r"g\.csv: line 102: time jumps by 0\.2 s \(20 frames of 10 ms\)"):
        _read(crafted.Case("g", str(p), "csv", ""), limits={"max_gap_frames": 19.5})
    r = _read(crafted.Case("g", str(p), "csv", ""), limits={"max_gap_frames": 20.5})
    assert r.n == 120 and r.meta["resampled"]["to_samples"] == 120
    # the grid length is computed the way the resampler makes it
    assert check_grid("x", 0.0, 1.19, 0.01, 101) == 120
    with pytest.raises(DataError, match=r"would make 120 samples, 1\.2 per sample read"):
        check_grid("x", 0.0, 1.19, 0.01, 100, {"max_resample_ratio": 1.1})


def test_read_limits_validated():
    with pytest.raises(DataError, match=r"ReadLimits\.max_gap_frames must be > 0, got -1"):
        ReadLimits(max_gap_frames=-1)
    with pytest.raises(DataError, match=r"ReadLimits\.max_samples must be a number, got '1'"):
        ReadLimits(max_samples="1")
    with pytest.raises(DataError, match=r"limits: unknown key 'max_gap'"):
        as_limits({"max_gap": 3})
    assert as_limits(None) == ReadLimits()


def test_ulog_bursts_refused_and_read_with_a_frame(cases):
    case = cases["ULog, 1 us attitude bursts"]
    with pytest.raises(DataError, match=r"bursts\.ulg: resampling the ULog streams \(9,000 samples over 29\.987 s\) at "
                                        r"a 0\.001 ms frame would make 29,987,002 samples, 3,332 per sample read"):
        _read(case)
    r = _read(case, frame_s=0.01)  # the frame given: read, 100 Hz
    assert r.n == 2999 and r.frame_s == 0.01


@pytest.mark.parametrize("fmt", ["cphs2017", "delaycomp-csv", "csv", "jsbsim", "mat", "parquet", "ulog", "dataflash",
                                 "fgnetfdm-record", "auto"])
def test_non_regular_files_refused_by_every_reader(tmp_path, fmt):
    fifo = tmp_path / "f.ulg"
    os.mkfifo(fifo)  # an open() for reading would block: refused before
    with pytest.raises(DataError, match=r"f\.ulg: is a FIFO \(named pipe\), not a regular file"):
        read_run(fifo, format=fmt)
    with pytest.raises(DataError, match=r"/dev/zero: is a character device, not a regular file"):
        read_run("/dev/zero", format=fmt)
    with pytest.raises(DataError, match=r"logdir: is a directory, not a file"):
        (tmp_path / "logdir").mkdir()
        read_run(tmp_path / "logdir", format=fmt)


def test_pose_and_record_readers_refuse_non_regular_files(tmp_path):
    from delaycomp.fgnetfdm import read_record
    from delaycomp.pose.runs import read_pose

    fifo = tmp_path / "p.txt"
    os.mkfifo(fifo)
    for read in (read_pose, read_record):
        with pytest.raises(DataError, match=r"p\.txt: is a FIFO"):
            read(fifo)
        with pytest.raises(DataError, match=r"/dev/zero: is a character device"):
            read("/dev/zero")


def test_file_size_limit(tmp_path):
    p = tmp_path / "a.csv"
    p.write_text(crafted.csv_rows(np.arange(100) * 0.01))
    size = p.stat().st_size
    with pytest.raises(DataError, match=rf"a\.csv: {size:,} bytes, larger than a reader accepts \(limit "
                                        rf"max_file_bytes = 1,000;"):
        read_run(p, format="csv", limits={"max_file_bytes": 1000})
    assert read_run(p, format="csv", limits={"max_file_bytes": size}).n == 100


def test_pose_gap_refused(tmp_path):
    from delaycomp.pose.runs import read_pose

    t = list(np.arange(100) * 0.01) + [1e6]
    p = tmp_path / "pose.txt"
    p.write_text("t qw qx qy qz\n" + "".join(f"{float(x)!r} 1 0 0 0\n" for x in t))
    with pytest.raises(DataError, match=r"pose\.txt: line 102: time jumps by 999999 s \(1e\+08 frames of 10 ms\)"):
        read_pose(p)


@pytest.mark.parametrize("value, message", [
    ('"abc"', "frame_s must be a number of seconds, got 'abc'"),
    ("[1]", r"frame_s must be a number of seconds, got \[1\]"),
    ("true", "frame_s must be a number of seconds, got True"),
    ("1e-12", r"frame_s = 1e-12 s disagrees with the time column, whose median interval is 0\.0166667 s"),
    ("1000", r"frame_s = 1000 s disagrees"),
    ("-0.01", r"frame_s must be a finite number of seconds > 0, got -0\.01"),
    ("0", r"frame_s must be a finite number of seconds > 0, got 0\.0"),
    ("Infinity", "frame_s must be a finite number of seconds > 0, got inf"),
    ("NaN", "frame_s must be a finite number of seconds > 0, got nan"),
])
def test_delaycomp_csv_frame_s_validated(tmp_path, value, message):
    p = tmp_path / "h.csv"
    p.write_text(crafted.delaycomp_csv(value))
    with pytest.raises(DataError, match=rf"h\.csv: line 3: {message}"):
        read_run(p, format="delaycomp-csv")


def test_delaycomp_csv_frame_s_within_a_factor_2_reads(tmp_path):
    p = tmp_path / "h.csv"
    p.write_text(crafted.delaycomp_csv("0.02"))  # rows 1/60 s apart: resampled to 20 ms, with a warning
    with pytest.warns(UserWarning, match="resampled 200 samples to 166"):
        r = read_run(p, format="delaycomp-csv")
    assert r.frame_s == 0.02


def test_dataflash_scan_counts_what_pymavlink_skips(tmp_path):
    raw = bytearray(crafted.dataflash_bytes(n=2000))
    clean = scan_dataflash(bytes(raw))
    assert clean == {"messages": 4 + 2000 * 2 + 400, "stretches": 0, "corrupt_bytes": 0, "first_offset": None}
    start = 20_000
    raw[start:start + 4096] = bytes(4096)
    scan = scan_dataflash(bytes(raw))
    # pymavlink's own count of the same corruption, from the lines it prints
    from pymavlink import DFReader

    p = tmp_path / "z.BIN"
    p.write_bytes(bytes(raw))
    with quiet_library() as cap:
        log = DFReader.DFReader_binary(str(p), zero_time_base=True)
        while log.recv_msg() is not None:
            pass
    found = re.findall(r"Skipped (\d+) bad bytes in log at offset (\d+)", cap.text)
    skipped = sorted({(int(n), int(o)) for n, o in found})  # printed once per pass
    assert scan["stretches"] == len(skipped) == 1
    assert scan["corrupt_bytes"] == skipped[0][0] and scan["first_offset"] == skipped[0][1]
    # the zeroed bytes and the rest of the message they cut: less than one message more
    assert 4096 <= scan["corrupt_bytes"] < 4096 + 19


def test_dataflash_corruption_warned_in_one_line_or_refused(tmp_path, capfd):
    raw = bytearray(crafted.dataflash_bytes(n=3000))
    raw[30_000:30_200] = bytes(200)  # 0.17 % of the file
    p = tmp_path / "few.BIN"
    p.write_bytes(bytes(raw))
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        r = read_run(p, format="dataflash")
    corrupt = [str(m.message) for m in w if "corrupt stretch" in str(m.message)]
    assert len(corrupt) == 1 and re.search(r"few\.BIN: 1 corrupt stretch\(es\), 2\d\d of [\d,]+ bytes \(0\.1\d% of the "
                                           r"file\), the first at byte offset 30,005 skipped", corrupt[0]), corrupt
    assert r.n > 2900
    out, err = capfd.readouterr()
    assert out == "" and err == ""  # pymavlink said nothing
    with pytest.raises(DataError, match=r"few\.BIN: byte offset 30,005: corrupted dataflash log: 1 corrupt "
                                        r"stretch.* \(limit max_corrupt_fraction = 0\.001;"):
        read_run(p, format="dataflash", limits={"max_corrupt_fraction": 0.001})
    out, err = capfd.readouterr()
    assert out == "" and err == ""


@pytest.mark.skipif(not REAL_BIN.exists(), reason=f"{REAL_BIN} not found (../shared/data)")
def test_real_dataflash_clean_and_zeroed(tmp_path):
    raw = REAL_BIN.read_bytes()
    assert scan_dataflash(raw)["stretches"] == 0
    z = bytearray(raw)
    z[len(z) // 3:len(z) // 3 + 65536] = bytes(65536)
    p = tmp_path / "zeroed.BIN"
    p.write_bytes(bytes(z))
    with pytest.raises(DataError, match=r"zeroed\.BIN: byte offset 487,077: corrupted dataflash log: 1 corrupt "
                                        r"stretch\(es\), 65,550 of 1,461,223 bytes \(4\.49% of the file\)"):
        read_run(p, format="dataflash")


def test_quiet_library_captures_python_and_fd_output(capfd):
    import ctypes

    libc = ctypes.CDLL(None)
    with quiet_library() as cap:
        print("from python")
        print("to stderr", file=sys.stderr)
        libc.write(2, b"from C\n", 7)
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert cap.lines == ["from python", "to stderr", "from C"] or sorted(cap.lines) == sorted(
        ["from python", "to stderr", "from C"])


def test_errors_of_derived_computations_name_the_file(tmp_path):
    from delaycomp.evaluate import evaluate_run

    p = tmp_path / "short.csv"
    p.write_text(crafted.csv_rows(np.arange(30) / 60))
    run = read_run(p, format="csv")
    with pytest.raises(DataError, match=rf"^{re.escape(str(p))}: fit_smooth needs at least 62 finite samples, got 30$"):
        evaluate_run(run, ["extrapolator"], (3,))
    # a message that names the file already is left alone; the type is kept
    e = DesignError(f"{p}: bad")
    assert with_source(e, str(p)) is e
    with pytest.raises(DesignError, match=r"^f\.csv: x$"):
        with naming("f.csv"):
            raise DesignError("x")


def test_memory_ceiling_of_the_crafted_cases(cases):
    """The cases that used to ask for 447 GiB, 8.4 GB, 9.1 GB or /dev/zero's endless
    bytes, read in one child under a 1 GiB address-space limit: each is a DataError,
    none a MemoryError."""
    names = ["4-row CSV, last time 1e9 s", "50-row CSV, gap to 1e6 s", "time jump to 1e300 s",
             "ULog, 1 us attitude bursts", "/dev/zero", "frame_s 1e-12"]
    todo = [(cases[n].path, cases[n].format) for n in names]
    code = textwrap.dedent(f"""
        import json, resource, warnings
        resource.setrlimit(resource.RLIMIT_AS, (1 << 30, 1 << 30))
        warnings.simplefilter("ignore")
        from delaycomp.readers import read_run
        from delaycomp.errors import DataError
        out = []
        for path, fmt in {todo!r}:
            try:
                read_run(path, format=fmt)
                out.append("read")
            except DataError as e:
                out.append("DataError")
            except MemoryError:
                out.append("MemoryError")
        print(json.dumps(out))
    """)
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout.strip().splitlines()[-1]) == ["DataError"] * len(names)


def test_cli_garbage_dataflash_one_line(cases):
    """The garbage .BIN through the command line: exit 2, one line on stderr (pymavlink
    printed one line per bad byte before)."""
    c = cases["garbage .BIN (64 KiB random)"]
    status, err, rss_mib, _ = crafted.run_child(crafted._delaycomp() + crafted.COMMANDS["evaluate"](c),
                                                as_limit=2 << 30)
    assert status == 2
    assert err.count("\n") == 1 and "garbage.BIN: byte offset 0: corrupted dataflash log" in err
    assert rss_mib < 400
