"""Crafted files against the readers (issue 14, items 6-9): each case is built in a
temporary directory, read by ``delaycomp evaluate`` (and, for some, ``tune`` and
``identify``) in its own child process, and reported as a table of exit status,
first line of stderr and the child's peak RSS (``os.wait4``: the rusage of that
one child). A second table measures peak RSS against file size on valid files, for
the bound stated in docs/robustness.md.

Every child runs under an address-space limit (``RLIMIT_AS``, default 4 GiB) and a
timeout, so a regression cannot take the machine down with it: it shows as a
MemoryError or a timeout in the table.

    .venv/bin/python scripts/crafted_files.py              # both tables (markdown)
    .venv/bin/python scripts/crafted_files.py --quick      # evaluate only, no size table

Cases that need ``../shared/data`` (the real ArduCopter log) fall back to a synthetic
log when it is absent.
"""

import argparse
import json
import os
import resource
import signal
import struct
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data"
REAL_BIN = DATA / "arducopter-dataflash" / "pxf_copter_6-3-2014_6.BIN"
AS_LIMIT = 4 * 1024 ** 3


@dataclass(frozen=True)
class Case:
    """One crafted input: its name, the file, the format to read it with, and the
    text the error must contain (None: the read must succeed)."""

    name: str
    path: str
    format: str
    expect: str


# ---------------------------------------------------------------------------
# builders
# ---------------------------------------------------------------------------
def csv_rows(times, header="time,y,dy"):
    """A generic CSV with y = sin(t), dy = cos(t) at ``times``."""
    rows = [header] + [f"{float(t)!r},{float(np.sin(t % 1e3))!r},{float(np.cos(t % 1e3))!r}" for t in times]
    return "\n".join(rows) + "\n"


def delaycomp_csv(frame_json, n=200, frame=1 / 60):
    """A delaycomp-csv whose ``# frame_s:`` line (line 3) holds ``frame_json``."""
    lines = ["# delaycomp-csv: 1", '# name: "crafted"', f"# frame_s: {frame_json}", "time,y,dy"]
    lines += [f"{k * frame!r},{float(np.sin(k * frame))!r},{float(np.cos(k * frame))!r}" for k in range(n)]
    return "\n".join(lines) + "\n"


def _ulog_msg(kind, payload):
    return struct.pack("<HB", len(payload), ord(kind)) + payload


def ulog_bursts(n_bursts=3000, per_burst=3, period_us=10_000):
    """A ULog whose ``vehicle_attitude`` comes in bursts of ``per_burst`` messages
    1 us apart every ``period_us`` (median interval 1 us), with angular velocity."""
    out = b"ULog\x01\x12\x35\x01" + struct.pack("<Q", 0) + _ulog_msg("B", bytes(40))
    out += _ulog_msg("F", b"vehicle_attitude:uint64_t timestamp;float[4] q;")
    out += _ulog_msg("F", b"vehicle_angular_velocity:uint64_t timestamp;float[3] xyz;")
    out += _ulog_msg("A", struct.pack("<BH", 0, 1) + b"vehicle_attitude")
    out += _ulog_msg("A", struct.pack("<BH", 0, 2) + b"vehicle_angular_velocity")
    parts = [out]
    for k in range(n_bursts):
        t0 = k * period_us
        a = 0.2 * np.sin(2e-6 * t0)
        for j in range(per_burst):
            parts.append(_ulog_msg("D", struct.pack("<HQ4f", 1, t0 + j, np.cos(a / 2), np.sin(a / 2), 0.0, 0.0)))
        parts.append(_ulog_msg("D", struct.pack("<HQ3f", 2, t0 + 3000, 0.4 * np.cos(2e-6 * t0), 0.0, 0.0)))
    return b"".join(parts)


def _df_fmt(mtype, name, fmt, cols, length):
    body = struct.pack("<BB4s16s64s", mtype, length, name.encode(), fmt.encode(), cols.encode())
    return b"\xa3\x95\x80" + body


def dataflash_bytes(n=3000, frame_ms=20):
    """A synthetic ArduPilot dataflash log: ATT (Roll, Pitch, Yaw in deg), IMU
    (GyrX... rad/s) every ``frame_ms``, RCIN every 5 frames; roll = 10 sin(t) deg."""
    att = struct.Struct("<Ifff")
    imu = struct.Struct("<Ifff")
    rc = struct.Struct("<IHHHH")
    out = [_df_fmt(0x80, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns", 89),
           _df_fmt(0x81, "ATT", "Ifff", "TimeMS,Roll,Pitch,Yaw", 3 + att.size),
           _df_fmt(0x82, "IMU", "Ifff", "TimeMS,GyrX,GyrY,GyrZ", 3 + imu.size),
           _df_fmt(0x83, "RCIN", "IHHHH", "TimeMS,C1,C2,C3,C4", 3 + rc.size)]
    for k in range(n):
        t_ms = 1000 + k * frame_ms
        t = t_ms * 1e-3
        out.append(b"\xa3\x95\x81" + att.pack(t_ms, 10 * np.sin(t), 0.0, 90.0))
        out.append(b"\xa3\x95\x82" + imu.pack(t_ms + 3, np.deg2rad(10) * np.cos(t), 0.0, 0.0))
        if k % 5 == 0:
            out.append(b"\xa3\x95\x83" + rc.pack(t_ms, int(1500 + 400 * np.sin(t)), 1500, 1500, 1500))
    return b"".join(out)


def build_cases(tmp, real_bin=None):
    """Build every crafted case under ``tmp``; returns a list of :class:`Case`.

    ``real_bin`` is the ArduCopter log to zero 64 KiB of (else a synthetic log)."""
    tmp = Path(tmp)
    cases = []

    def add(name, filename, content, fmt, expect):
        p = tmp / filename
        if isinstance(content, bytes):
            p.write_bytes(content)
        elif content is not None:
            p.write_text(content)
        cases.append(Case(name, str(p), fmt, expect))

    frame = 1 / 60
    add("4-row CSV, last time 1e9 s", "last1e9.csv", csv_rows([0, frame, 2 * frame, 1e9]), "csv", "time jumps by")
    t50 = [k * frame for k in range(50)] + [1e6]
    add("50-row CSV, gap to 1e6 s", "gap1e6.csv", csv_rows(t50), "csv", "line 52: time jumps by")
    add("time jump to 1e300 s", "jump1e300.csv", csv_rows([0, frame, 2 * frame, 1e300]), "csv",
        "line 5: time jumps by")
    add("ULog, 1 us attitude bursts", "bursts.ulg", ulog_bursts(), "ulog", "per sample read")
    cases.append(Case("/dev/zero", "/dev/zero", "csv", "character device"))
    fifo = tmp / "fifo.csv"
    os.mkfifo(fifo)
    cases.append(Case("a FIFO", str(fifo), "csv", "FIFO"))
    for label, value, expect in (("abc", '"abc"', "frame_s must be a number"), ("[1]", "[1]", "frame_s must be a number"),
                                 ("1e-12", "1e-12", "frame_s = 1e-12 s disagrees"),
                                 ("-0.01", "-0.01", "frame_s must be a finite number of seconds > 0"),
                                 ("Infinity", "Infinity", "frame_s must be a finite"),
                                 ("NaN", "NaN", "frame_s must be a finite"), ("true", "true", "frame_s must be a number")):
        add(f"frame_s {label}", f"frame_{len(cases)}.csv", delaycomp_csv(value), "delaycomp-csv", f"line 3: {expect}")
    rng = np.random.default_rng(0)
    add("garbage .BIN (64 KiB random)", "garbage.BIN", rng.integers(0, 256, 65536, dtype=np.uint8).tobytes(),
        "dataflash", "corrupted dataflash log")
    base = Path(real_bin).read_bytes() if real_bin and Path(real_bin).exists() else dataflash_bytes()
    zeroed = bytearray(base)
    start = len(zeroed) // 3
    zeroed[start:start + 65536] = bytes(65536)
    add(f".BIN with 64 KiB zeroed ({'real' if len(base) != len(dataflash_bytes()) else 'synthetic'} log)",
        "zeroed.BIN", bytes(zeroed), "dataflash", "corrupted dataflash log")
    d = tmp / "logdir.BIN"
    d.mkdir()
    cases.append(Case("a directory as dataflash input", str(d), "dataflash", "is a directory"))
    add("too-short file (30 rows)", "short.csv", csv_rows([k * frame for k in range(30)]), "csv", "short.csv: ")
    add("empty file", "empty.csv", "", "csv", "empty file")
    return cases


# ---------------------------------------------------------------------------
# running a child
# ---------------------------------------------------------------------------
def _limit_as(limit):
    def f():
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    return f


def run_child(argv, timeout_s=120.0, as_limit=AS_LIMIT):
    """Run ``argv``; returns (exit status, stderr text, peak RSS in MiB, seconds).

    The peak RSS is that child's own (``os.wait4``). A child past ``timeout_s`` is
    killed and reported with status 'timeout'."""
    env = dict(os.environ, PYTHONWARNINGS="ignore", OPENBLAS_NUM_THREADS="1", COLUMNS="200")
    t0 = time.monotonic()
    with tempfile.TemporaryFile() as err:
        p = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=err, stdin=subprocess.DEVNULL,
                             preexec_fn=_limit_as(as_limit), env=env, cwd=ROOT)
        status = None
        while True:
            pid, st, ru = os.wait4(p.pid, os.WNOHANG)
            if pid:
                status = os.waitstatus_to_exitcode(st)
                break
            if time.monotonic() - t0 > timeout_s:
                p.send_signal(signal.SIGKILL)
                pid, st, ru = os.wait4(p.pid, 0)
                status = "timeout"
                break
            time.sleep(0.02)
        p.returncode = status if isinstance(status, int) else -9
        err.seek(0)
        text = err.read().decode("utf-8", "replace")
    return status, text, ru.ru_maxrss / 1024.0, time.monotonic() - t0


def _delaycomp():
    exe = Path(sys.executable).with_name("delaycomp")
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "delaycomp"]


COMMANDS = {
    "evaluate": lambda c: ["evaluate", c.path, "--format", c.format, "--predictors", "extrapolator"],
    "tune": lambda c: ["tune", c.path, "--format", c.format, "--delay-ms", "50", "--quick", "--no-progress"],
    "identify": lambda c: ["identify", c.path, "--format", c.format, "--no-progress"],
}


def first_line(text):
    """The first line of stderr that is not a warning (or the first line at all)."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    errs = [ln for ln in lines if ": error:" in ln or "Error" in ln]
    return (errs or lines or [""])[0]


def crafted_table(cases, commands=("evaluate",)):
    """Rows (case, command, status, stderr lines, first line, peak RSS MiB, s)."""
    rows = []
    for c in cases:
        for cmd in commands:
            status, text, rss, sec = run_child(_delaycomp() + COMMANDS[cmd](c))
            rows.append((c.name, cmd, status, len(text.splitlines()), first_line(text), rss, sec, c.expect))
    return rows


# ---------------------------------------------------------------------------
# peak RSS against file size on valid files
# ---------------------------------------------------------------------------
_READ_ONE = ("import sys, warnings; warnings.simplefilter('ignore'); "
             "from delaycomp.readers import read_run; r = read_run(sys.argv[1], format=sys.argv[2]); print(r.n)")


def size_table(tmp, real_dir=DATA):
    """Rows (file, format, size MiB, peak RSS MiB, baseline MiB, (peak - baseline) / size, exit).

    The baseline is the peak RSS of the same reader on a small file of the same format
    (the interpreter and the libraries that reader imports)."""
    tmp = Path(tmp)
    n_big = 400_000
    t = np.arange(n_big) / 60.0
    big = tmp / "big.csv"
    big.write_text(csv_rows(t))
    jit = t + np.random.default_rng(1).uniform(0, 0.3 / 60, n_big)  # jittered: resampled
    bigj = tmp / "big_jitter.csv"
    bigj.write_text(csv_rows(jit))
    dc = tmp / "big_dc.csv"
    dc.write_text("# delaycomp-csv: 1\n# frame_s: 0.016666666666666666\n" + csv_rows(t))
    syn = tmp / "big.BIN"
    syn.write_bytes(dataflash_bytes(n=60_000))
    ul = tmp / "big.ulg"
    ul.write_bytes(ulog_bursts(n_bursts=100_000, per_burst=1))
    small = {"csv": tmp / "small.csv", "delaycomp-csv": tmp / "small_dc.csv", "dataflash": tmp / "small.BIN",
             "ulog": tmp / "small.ulg"}
    small["csv"].write_text(csv_rows(t[:300]))
    small["delaycomp-csv"].write_text("# delaycomp-csv: 1\n# frame_s: 0.016666666666666666\n" + csv_rows(t[:300]))
    small["dataflash"].write_bytes(dataflash_bytes(n=300))
    small["ulog"].write_bytes(ulog_bursts(n_bursts=300, per_burst=1))
    files = [(big, "csv"), (bigj, "csv"), (dc, "delaycomp-csv"), (syn, "dataflash"), (ul, "ulog")]
    for p, fmt in ((real_dir / "px4-ulog" / "sample.ulg", "ulog"), (REAL_BIN, "dataflash")):
        if p.exists():
            files.append((p, fmt))
    base = {fmt: min(run_child([sys.executable, "-c", _READ_ONE, str(p), fmt])[2] for _ in range(2))
            for fmt, p in small.items()}
    rows = []
    for p, fmt in files:
        status, text, rss, _ = run_child([sys.executable, "-c", _READ_ONE, str(p), fmt])
        size = p.stat().st_size / 2 ** 20
        b = base[fmt]
        rows.append((p.name, fmt, size, rss, b, (rss - b) / size if status == 0 else float("nan"), status))
    return rows


def _md_cell(s):
    return str(s).replace("|", "\\|")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="evaluate only, no size table")
    ap.add_argument("--json", action="store_true", help="print the rows as JSON")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        cases = build_cases(tmp, REAL_BIN)
        rows = crafted_table(cases)
        if not args.quick:
            # the other commands that read runs, on the cases whose cost is in the reader
            other = [c for c in cases if c.name in ("4-row CSV, last time 1e9 s", "ULog, 1 us attitude bursts",
                                                     "/dev/zero", "a FIFO", "too-short file (30 rows)")]
            rows += crafted_table(other, commands=("tune", "identify"))
        sizes = [] if args.quick else size_table(tmp)
    if args.json:
        clean = lambda r: [None if isinstance(x, float) and x != x else x for x in r]  # noqa: E731 (valid JSON: no NaN)
        print(json.dumps({"crafted": [clean(r) for r in rows], "sizes": [clean(r) for r in sizes]}, indent=1))
        return 0
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}; children limited to "
          f"{AS_LIMIT / 2 ** 30:g} GiB of address space\n")
    print("| case | command | exit | stderr lines | first line of stderr | peak RSS (MiB) |")
    print("|---|---|---|---|---|---|")
    bad = 0
    for name, cmd, status, nlines, line, rss, sec, expect in rows:
        ok = status == 2 and expect in line
        bad += not ok
        line = line if len(line) <= 240 else line[:237] + "..."
        print(f"| {_md_cell(name)} | {cmd} | {status} | {nlines} | {_md_cell(line)}{'' if ok else ' **(unexpected)**'} "
              f"| {rss:.0f} |")
    if sizes:
        print("\n| file | format | size (MiB) | peak RSS (MiB) | baseline (MiB) | (peak - baseline) / size |")
        print("|---|---|---|---|---|---|")
        for name, fmt, size, rss, base, ratio, status in sizes:
            print(f"| {name} | {fmt} | {size:.1f} | {rss:.0f} | {base:.0f} | "
                  f"{ratio:.1f}{'' if status == 0 else f' (exit {status})'} |")
    print(f"\n{len(rows) - bad} of {len(rows)} crafted reads refused as expected (exit 2, message as expected)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
