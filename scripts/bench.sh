#!/usr/bin/env bash
# Set everything up, then time the paper's four scenes stage by stage (see native/snowbuild/bench.py).
# Writes out/bench/bench.md, bench.json and a depth picture per scene. Extra arguments go to the harness,
# e.g. scripts/bench.sh --scenes fig9,fig12 --frames 10 --no-speedup
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SNOWBUILD_BUILD_DIR:-$repo/build}"
"$repo/scripts/setup.sh"
cd "$repo"
PYTHONPATH="$build/python${PYTHONPATH:+:$PYTHONPATH}" exec /usr/bin/python3 -m snowbuild.bench --out "$repo/out/bench" "$@"
