#!/usr/bin/env bash
# One idempotent set-up step shared by demo.sh and test.sh: install the exact Debian packages the project
# needs (only those missing), then configure and build in Release into build/.
set -euo pipefail
repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
build="${SNOWBUILD_BUILD_DIR:-$repo/build}"

packages=(
  blender                 # the host application (3.4.1 on Debian 12)
  cmake g++ make          # the build
  patchelf                # the add-on zip bundles the engine's libraries (addon/bundle_libs.py)
  libopenvdb-dev libboost-iostreams-dev libtbb-dev libblosc-dev
  pybind11-dev python3-dev
  python3-numpy python3-pytest python3-openvdb   # tests; python3-openvdb reads our files independently
  libgtest-dev libbenchmark-dev                  # C++ unit tests and micro-benchmarks
  xvfb xauth libgl1-mesa-dri                     # Blender in a real window for the interactive tests
  libcgal-demo                                   # real test meshes (Stanford bunny, armadillo)
)

missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  sudo_cmd=()
  [ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
  "${sudo_cmd[@]}" apt-get update -q
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -q --no-install-recommends "${missing[@]}"
fi

cmake -S "$repo" -B "$build" -DCMAKE_BUILD_TYPE=Release -DPython3_EXECUTABLE=/usr/bin/python3 >/dev/null
cmake --build "$build" -j"$(nproc)"
echo "setup: built $build (python package in $build/python, add-on zip in $build)"
