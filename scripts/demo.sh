#!/usr/bin/env bash
# The product's main job, end to end and headless: set up, build a small scene in Blender, accumulate snow
# on it (the add-on's headless run), save the .blend with the snow, render a PNG with Cycles on the CPU.
#
#   scripts/demo.sh [OUT_DIR]          (default: <repo>/out/demo; FRAMES=16 to change the frame count)
#
# Prints where everything is. Exits non-zero if any step fails.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
out="$(mkdir -p "${1:-$repo/out/demo}" && cd "${1:-$repo/out/demo}" && pwd)"
frames="${FRAMES:-16}"
start=$SECONDS

"$repo/scripts/setup.sh"

# The checkout's add-on and the engine just built (an installed add-on zip would work the same way).
export PYTHONPATH="$repo/build/python:$repo/addon${PYTHONPATH:+:$PYTHONPATH}"
log="$out/demo.log"
: >"$log"
step() {  # name, command...: run it with its output on the terminal and in the log
  local name=$1; shift
  echo "demo.sh: $name"
  if ! "$@" 2>&1 | tee -a "$log"; then echo "demo.sh: $name failed; see $log"; exit 1; fi
  if grep -q "Traceback" "$log"; then echo "demo.sh: $name raised; see $log"; exit 1; fi
}

# A fresh run: the previous demo's frames would otherwise be resumed (or refused, if the settings changed).
rm -rf "$out/snow_cache" "$out"/scene.blend "$out"/snow.blend "$out"/snow_*.png

step "building the scene" \
  blender --background --factory-startup --python "$repo/scripts/demo_scene.py" -- --out "$out" --frames "$frames"
step "accumulating snow (headless)" \
  blender --background --factory-startup "$out/scene.blend" \
    --python-expr "import snow_buildup.cli as c; c.main()" -- --frames "1-$frames" --save "$out/snow.blend"
step "rendering frame $frames with Cycles (CPU)" \
  blender --background --factory-startup "$out/snow.blend" --render-output "$out/snow_####" \
    --render-format PNG --render-frame "$frames"

png="$(printf '%s/snow_%04d.png' "$out" "$frames")"
[ -s "$png" ] || { echo "demo.sh: no image at $png; see $log"; exit 1; }
echo
echo "demo.sh: done in $((SECONDS - start)) s"
echo "  scene:  $out/scene.blend (the objects before snow)"
echo "  cache:  $out/snow_cache/ (snow_0000.vdb .. $(printf 'snow_%04d.vdb' "$frames"), grids surface, solid, snow)"
echo "  snow:   $out/snow.blend (open it and scrub the timeline: frame N shows file N)"
echo "  render: $png"
echo "  log:    $log"
