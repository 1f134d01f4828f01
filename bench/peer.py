"""The peer benchmark: Blender's bundled "Real Snow" add-on beside Snow Buildup, scene by scene.

    python3 bench/peer.py --out out/peer [--scenes bunny,slab] [--blender blender] [SCRIPT OPTIONS]

(other options, e.g. ``--margin 0.15`` or ``--spacing 0.01``, are handed to the Blender script.)

Each scene runs in its own headless Blender (``blender --background --factory-startup --python
scripts/peer_real_snow.py -- --out DIR --scene NAME``, with PYTHONPATH holding the build's python
directory so that ``snowbuild`` imports there). That script builds the scene from Python geometry, runs
both tools on the very same objects in the one process (Real Snow's ``snow.create`` operator and our
``snow_buildup.accumulate``), times each by wall clock and measures the snow each leaves under a slab on
legs, on top of it and on open ground by the same vertical-line method (see the script's docstring for
the settings and the method). Real Snow keeps snow only off faces that point down, so it cannot know the
ground under the slab is sheltered; ours should leave (almost) nothing there.

Writes peer.md (the table) and peer.json (the records) into DIR, beside each scene's peer_<scene>.json.
Pure Python: no bpy, no numpy, no engine needed here (it starts Blender). Timings live here, never in
pass/fail tests.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import time

SCENES = ("bunny", "slab")
# This file lives in <repo>/bench, so the Blender side is found beside it in the source tree.
REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SCRIPT = os.path.join(REPO, "scripts", "peer_real_snow.py")


def _python_dir() -> str:
    """The directory holding the built snowbuild package (with its compiled _core): the one this Python
    would import (found without importing it, as PYTHONPATH gives it), else $SNOWBUILD_BUILD_DIR/python or
    <repo>/build/python."""
    spec = importlib.util.find_spec("snowbuild")
    if spec is not None and spec.origin:
        package = os.path.dirname(spec.origin)
        if any(name.startswith("_core.") and name.endswith((".so", ".pyd")) for name in os.listdir(package)):
            return os.path.dirname(package)
    build = os.environ.get("SNOWBUILD_BUILD_DIR") or os.path.join(REPO, "build")
    return os.path.join(build, "python")


def _tail(text: str, lines: int = 40) -> str:
    return "\n".join(text.rstrip().splitlines()[-lines:])


def run_scene(out_dir: str, scene: str, blender: str = "blender", python_dir: str | None = None,
              script: str | None = None, extra_args: tuple[str, ...] = (), timeout: float | None = None) -> dict:
    """Run one scene in a new Blender and return its record (peer_<scene>.json plus the Blender run's
    own wall time as ``blender_seconds``). RuntimeError with Blender's output tail when it fails."""
    script = script or SCRIPT
    python_dir = python_dir or _python_dir()
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    result_path = os.path.join(out_dir, f"peer_{scene}.json")
    if os.path.exists(result_path):
        os.remove(result_path)  # a stale record must not pass for this run's
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([python_dir] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    command = [blender, "--background", "--factory-startup", "--python-exit-code", "1", "--python", script,
               "--", "--out", out_dir, "--scene", scene, "--cache", os.path.join(out_dir, "meshes"), *extra_args]
    start = time.perf_counter()
    try:
        proc = subprocess.run(command, capture_output=True, text=True, env=env, timeout=timeout)
    except FileNotFoundError as error:
        raise RuntimeError(f"peer {scene}: cannot start Blender ({blender!r}): {error}") from None
    except subprocess.TimeoutExpired as error:
        output = (error.stdout or b"").decode() if isinstance(error.stdout, bytes) else (error.stdout or "")
        raise RuntimeError(f"peer {scene}: Blender timed out after {timeout:g} s:\n{_tail(output)}") from None
    seconds = time.perf_counter() - start
    failed = proc.returncode != 0 or "Traceback" in proc.stdout + proc.stderr or not os.path.exists(result_path)
    if failed:
        raise RuntimeError(f"peer {scene}: Blender exited {proc.returncode} (command: {' '.join(command)})\n"
                           f"--- stderr ---\n{_tail(proc.stderr)}\n--- stdout ---\n{_tail(proc.stdout, 20)}")
    with open(result_path, encoding="utf-8") as f:
        record = json.load(f)
    record["blender_seconds"] = seconds
    return record


def run(out_dir: str, scenes=SCENES, blender: str = "blender", python_dir: str | None = None,
        script: str | None = None, extra_args: tuple[str, ...] = (), timeout: float | None = None) -> list[dict]:
    """Run the peer benchmark on every scene (each in its own Blender) and return their records."""
    records = []
    for scene in scenes:
        if scene not in SCENES:
            raise ValueError(f"unknown peer scene {scene!r}; scenes: {', '.join(SCENES)}")
        records.append(run_scene(out_dir, scene, blender, python_dir, script, extra_args, timeout))
    return records


def _m(value) -> str:
    return "–" if value is None else f"{value * 100:.1f} cm"


def _vol(value) -> str:
    return "–" if value is None else f"{value:.3f}"


def _pair(record: dict, key: str) -> str:
    real, ours = record.get("real_snow") or {}, record.get("ours") or {}
    return f"{_m(real.get(key))} / {_m(ours.get(key))}"


def table(records: list[dict]) -> str:
    """A Markdown table of the records: times side by side and the snow depths (Real Snow / ours)."""
    head = ("| scene | Real Snow (s) | ours (s) | ours / Real Snow | under slab: Real Snow | under slab: ours "
            "| under / open ground | on top | open ground | snow volume (m³) | below ground top (m³) |")
    rows = [head, "|" + "---|" * (head.count("|") - 1)]
    for r in records:
        real, ours = r.get("real_snow") or {}, r.get("ours") or {}

        def seconds(tool):
            return f"{tool['seconds']:.2f}" if tool.get("seconds") is not None else "–"

        ratio = (f"{ours['seconds'] / real['seconds']:.2f}×" if real.get("seconds") and ours.get("seconds")
                 else "–")

        def under(tool):
            if tool.get("under_slab_depth_m") is None:
                return "–"
            return (f"{_m(tool['under_slab_depth_m'])} ({tool['under_slab_covered'] * 100:.0f} % covered; "
                    f"middle {_m(tool.get('under_slab_middle_depth_m'))})")

        def relative(tool):
            v = tool.get("under_slab_relative")
            return "–" if v is None else f"{v:.2f}"

        rows.append(f"| {r['scene']} | {seconds(real)} | {seconds(ours)} | {ratio} | {under(real)} | {under(ours)} "
                    f"| {relative(real)} / {relative(ours)} | {_pair(r, 'on_top_depth_m')} "
                    f"| {_pair(r, 'open_ground_depth_m')} | {_vol(real.get('total_volume_m3'))} / "
                    f"{_vol(ours.get('total_volume_m3'))} | {_vol(real.get('below_ground_top_m3'))} / "
                    f"{_vol(ours.get('below_ground_top_m3'))} |")
    notes = ("\nDepths are mean column depths of snow outside the objects (Real Snow / ours where paired). Under "
             "slab: the slab's footprint less 0.1 m from its edges, below its underside, legs left out ('covered': "
             "columns with more than 1 cm; middle: the central 0.7 x 0.7 m the unit test checks); "
             "under / open ground: 1 = no shelter. On top: the slab (slab) or the bunny (bunny). Snow volume: "
             "all snow outside the objects; below ground top: the part of it under z = 0 (hanging under the "
             "ground slab or plate, or off its sides). Wall times "
             "include each tool's mesh evaluation; ours also its cache writes, on all cores; Real Snow runs "
             "on one.\n")
    return "\n".join(rows) + "\n" + notes


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="bench/peer.py", description=__doc__.split("\n")[0])
    p.add_argument("--out", default="out/peer")
    p.add_argument("--scenes", default=",".join(SCENES))
    p.add_argument("--blender", default=os.environ.get("BLENDER", "blender"))
    p.add_argument("--python-dir", help="directory holding the built snowbuild package (default: found)")
    args, extra = p.parse_known_args(argv)
    out = os.path.abspath(args.out)
    try:
        records = run(out, [s for s in args.scenes.split(",") if s], args.blender, args.python_dir,
                      extra_args=tuple(extra))
    except (RuntimeError, ValueError) as error:
        print(f"peer: error: {error}", file=sys.stderr)
        return 1
    text = table(records)
    with open(os.path.join(out, "peer.md"), "w", encoding="utf-8") as f:
        f.write("# Peer benchmark: Real Snow (Blender's bundled add-on) and Snow Buildup\n\n" + text)
    with open(os.path.join(out, "peer.json"), "w", encoding="utf-8") as f:
        json.dump(records, f, indent=1)
    for r in records:
        print(f"{r['scene']}: Blender run {r['blender_seconds']:.1f} s", flush=True)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
