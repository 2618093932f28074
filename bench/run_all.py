"""Run every benchmark script of bench/ in turn: `make bench` (add --quick).

Each script prints the goal it checks, its same-run baseline, interleaved rounds and the
load; at the end the verdict lines of every script are gathered into one summary, with the
load average before and after (a ``--quick`` run gives no verdict: its figures are for a
look, not for the goals). Scripts may be named: ``run_all.py evaluate startup --quick``.
"""

import subprocess
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import load_line  # noqa: E402

here = Path(__file__).resolve().parent
names = [a for a in sys.argv[1:] if not a.startswith("-")]
extra = [a for a in sys.argv[1:] if a.startswith("-")]
failed = []
summary = []
print(load_line() + " (before the benches)", flush=True)
for script in sorted(here.glob("*.py")):
    if script.name == "run_all.py" or script.name.startswith("_"):
        continue
    if names and script.stem not in names:
        continue
    print(f"\n=== bench/{script.name} ===", flush=True)
    proc = subprocess.Popen([sys.executable, str(script), *extra], stdout=subprocess.PIPE, text=True, bufsize=1)
    for line in proc.stdout:
        print(line, end="", flush=True)
        low = line.lower()
        if low.startswith("goal") and ("met" in low or "judged" in low):
            summary.append(f"{script.name}: {line.strip()}")
    if proc.wait():
        failed.append(script.name)
print("\n=== verdicts ===")
for line in summary:
    print(line)
print(load_line() + " (after the benches)")
if failed:
    print(f"\nfailed: {', '.join(failed)}", file=sys.stderr)
    sys.exit(1)
