#!/usr/bin/env bash
# Set everything up, then time the paper's four scenes stage by stage (see bench/bench.py, the benchmark tool
# outside the shipped package).
# Writes out/bench/bench.md, bench.json and a depth picture per scene. Extra arguments go to the harness,
# e.g. scripts/bench.sh --scenes fig9,fig12 --frames 10 --no-speedup
# Then the fidelity scenes (tests/fidelity.py) for the default deposit rule and the paper's: their table in
# out/bench/fidelity.md and a depth picture each in out/bench/fidelity/. With SNOWBUILD_BASELINE_PYTHON set
# to another build's python folder (say, an earlier commit's, built in a git worktree), the same for it,
# in out/bench/fidelity-baseline.md and out/bench/fidelity-baseline/: before and after, side by side.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SNOWBUILD_BUILD_DIR:-$repo/build}"
"$repo/scripts/setup.sh"
cd "$repo"
PYTHONPATH="$build/python${PYTHONPATH:+:$PYTHONPATH}" /usr/bin/python3 "$repo/bench/bench.py" --out "$repo/out/bench" "$@"
fidelity() {  # python folder, name
  PYTHONPATH="$1:$repo/tests" /usr/bin/python3 "$repo/tests/fidelity.py" --rule "<default>" --rule package_sphere \
    --pictures "$repo/out/bench/$2" > "$repo/out/bench/$2.md"
  echo "bench: $2 table in out/bench/$2.md, pictures in out/bench/$2/"
}
fidelity "$build/python" fidelity
if [ -n "${SNOWBUILD_BASELINE_PYTHON:-}" ]; then fidelity "$SNOWBUILD_BASELINE_PYTHON" fidelity-baseline; fi
