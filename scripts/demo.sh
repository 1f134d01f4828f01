#!/usr/bin/env bash
# Set everything up and run the product's main job headless; prints where the results are.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="${1:-$repo/out/demo}"
"$repo/scripts/setup.sh"
mkdir -p "$out"
log="$out/blender.log"
if ! blender --background --factory-startup --python "$repo/scripts/demo_scene.py" -- --out "$out" 2>&1 | tee "$log"; then
  echo "demo.sh: Blender failed; see $log"; exit 1
fi
if grep -q "Traceback" "$log"; then echo "demo.sh: the demo raised; see $log"; exit 1; fi
echo "demo.sh: results in $out"
