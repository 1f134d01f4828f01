#!/usr/bin/env bash
# Set everything up, then run every test tier: C++ (ctest), Python (pytest), Blender (blender_tests).
# Ends with one summary line "tests: N passed, N failed"; exits non-zero if any tier failed or ran no test.
set -uo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SNOWBUILD_BUILD_DIR:-$repo/build}"
"$repo/scripts/setup.sh" || { echo "test.sh: set-up failed"; exit 1; }
logs="$(mktemp -d)"
trap 'rm -rf "$logs"' EXIT

passed=0 failed=0 status=""
count() {  # log file, word ("passed"/"failed"): the number before the word on the tier's summary line
  grep -oE "[0-9]+ ${2}" "$1" | tail -n 1 | grep -oE "^[0-9]+" || echo 0
}
run_tier() {  # name, command...
  local name=$1; shift
  echo "=== $name ==="
  "$@" 2>&1 | tee "$logs/$name.log"
  local rc=${PIPESTATUS[0]}
  local p f
  if [ "$name" = cpp ]; then
    total=$(grep -oE "out of [0-9]+" "$logs/$name.log" | tail -n 1 | grep -oE "[0-9]+" || echo 0)
    f=$(grep -oE "[0-9]+ tests failed" "$logs/$name.log" | tail -n 1 | grep -oE "^[0-9]+" || echo 0)
    p=$((total - f))
  else
    p=$(count "$logs/$name.log" passed); f=$(count "$logs/$name.log" failed)
  fi
  passed=$((passed + p)); failed=$((failed + f))
  # A tier that ran nothing (pytest exit 5, ctest --no-tests=error) or exited non-zero has failed.
  if [ "$rc" -ne 0 ] || [ "$p" -eq 0 ]; then status+=" $name:FAILED(exit $rc)"; [ "$f" -gt 0 ] || failed=$((failed + 1))
  else status+=" $name:ok"; fi
}

run_tier cpp ctest --test-dir "$build" --output-on-failure --no-tests=error -j2
export PYTHONPATH="$build/python${PYTHONPATH:+:$PYTHONPATH}"
run_tier python /usr/bin/python3 -m pytest -q -p no:cacheprovider "$repo/tests"
run_tier blender /usr/bin/python3 "$repo/blender_tests/run.py" --build-python "$build/python"

echo "tiers:$status"
echo "tests: $passed passed, $failed failed"
[ "$failed" -eq 0 ]
