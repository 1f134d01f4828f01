"""The peer benchmark's Blender side (scripts/peer_real_snow.py) on the slab-on-legs scene: Blender's bundled
Real Snow add-on runs and covers the sheltered ground under the slab like open ground, while ours leaves it
(almost) bare; both are measured by the script's own vertical-line method. No timings are checked."""

import importlib.util
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402,F401

from _support import check  # noqa: E402

SCRIPT = os.path.join(_support.REPO, "scripts", "peer_real_snow.py")
TMP = tempfile.mkdtemp(prefix="snow_peer_")
state = {}


def _peer():
    spec = importlib.util.spec_from_file_location("peer_real_snow", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_both_tools_run_on_the_slab_scene():
    # The unit test's scene and settings (5 frames at 0.025 m); a coarse measuring grid keeps it quick.
    record = _peer().run_peer("slab", TMP, spacing=0.04)
    state["record"] = record
    for key in ("real_snow", "ours"):
        check(key in record, f"no {key} record: {sorted(record)}")
        tool = record[key]
        print(f"     {key}: {tool['seconds']:.1f} s; under slab {tool['under_slab_depth_m']:.4f} m "
              f"(middle {tool['under_slab_middle_depth_m']:.4f} m), on top {tool['on_top_depth_m']:.4f} m, "
              f"open ground {tool['open_ground_depth_m']:.4f} m")
        check(tool["open_ground_depth_m"] > 0.05, f"{key}: only {tool['open_ground_depth_m']:.4f} m on open ground")
        check(tool["on_top_depth_m"] > 0.05, f"{key}: only {tool['on_top_depth_m']:.4f} m on the slab")
    check(record["real_snow"]["metaballs"] > 0 and record["real_snow"]["snow_faces"] > 0, "Real Snow made no mesh")


def test_real_snow_covers_the_sheltered_ground_ours_does_not():
    real, ours = state["record"]["real_snow"], state["record"]["ours"]
    # Real Snow keeps only faces pointing down out of the snow: the ground under the slab is snowed on as
    # if open.
    check(real["under_slab_relative"] > 0.8, f"Real Snow: under / open ground {real['under_slab_relative']:.2f}")
    check(real["under_slab_covered"] > 0.9, f"Real Snow: {real['under_slab_covered']:.0%} of the footprint covered")
    # Ours: snow hopping in from the edges reaches ~10 r under it, the middle stays bare.
    check(ours["under_slab_relative"] < 0.25, f"ours: under / open ground {ours['under_slab_relative']:.2f}")
    check(ours["under_slab_middle_depth_m"] < 0.005, f"ours: {ours['under_slab_middle_depth_m']:.4f} m mid-slab")
    check(ours["levelset"]["under_slab_middle_depth_m"] < 0.005, f"ours (level sets): {ours['levelset']}")


try:
    _support.run(test_both_tools_run_on_the_slab_scene, test_real_snow_covers_the_sheltered_ground_ours_does_not)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
