#!/bin/bash
# From a clean clone: build the abi3 wheel, install it into a fresh venv with no Rust
# toolchain on PATH, and run `delaycomp demo` (docs/install.md). Prints each step's time.
#   scripts/wheel_install_check.sh [BRANCH] [WORKDIR]     (default: the current branch, /tmp/dc-wheel-check)
set -u
repo=$(cd "$(dirname "$0")/.." && pwd)
branch=${1:-$(git -C "$repo" rev-parse --abbrev-ref HEAD)}
work=${2:-/tmp/dc-wheel-check}
rm -rf "$work" && mkdir -p "$work"
git clone -q -b "$branch" "$repo" "$work/clone" && git -C "$work/clone" log --oneline -1
t0=$(date +%s)
(cd "$work/clone" && nice make wheel > "$work/wheel.log" 2>&1) || { tail "$work/wheel.log"; exit 1; }
echo "make wheel: $(( $(date +%s) - t0 )) s wall; $(grep -o 'Finished.*' "$work/wheel.log")"
whl=$(ls "$work"/clone/dist/delaycomp-*.whl)
echo "wheel: $(basename "$whl")"
export PATH=/usr/bin:/bin
if command -v cargo > /dev/null || command -v rustc > /dev/null; then echo "cargo or rustc still on PATH"; exit 1; fi
echo "no cargo, no rustc on PATH"
/usr/bin/time -f "venv: %e s" python3 -m venv "$work/venv"
export PATH="$work/venv/bin:/usr/bin:/bin"
/usr/bin/time -f "pip install: %e s wall, %U s user" pip install -q "$whl" || exit 1
cd "$work"
ulg="$repo/../shared/data/px4-ulog/sample.ulg"
if [ -f "$ulg" ]; then delaycomp evaluate "$ulg" --format ulog; echo "evaluate a ULog without [logs]: status $?"; fi
/usr/bin/time -f "delaycomp demo: %e s wall" nice delaycomp demo > "$work/demo.out" 2> "$work/demo.err"
echo "delaycomp demo: status $?"; tail -1 "$work/demo.out"
