"""Run every benchmark script of bench/ in turn: `make bench` (add --quick)."""

import subprocess
import sys
from pathlib import Path

here = Path(__file__).resolve().parent
extra = sys.argv[1:]
failed = []
for script in sorted(here.glob("*.py")):
    if script.name == "run_all.py" or script.name.startswith("_"):
        continue
    print(f"\n=== bench/{script.name} ===", flush=True)
    if subprocess.run([sys.executable, str(script), *extra]).returncode:
        failed.append(script.name)
if failed:
    print(f"\nfailed: {', '.join(failed)}", file=sys.stderr)
    sys.exit(1)
