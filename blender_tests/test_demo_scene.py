"""scripts/demo_scene.py writes a VDB and a .blend that reopens (after moving) and meshes the scene."""

import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402

from _support import check  # noqa: E402
from snow_buildup import native  # noqa: E402

DEMO = os.path.join(_support.REPO, "scripts", "demo_scene.py")
TMP = tempfile.mkdtemp(prefix="snow_demo_")
DX = 0.05


def _demo(*args, env=None):
    command = [bpy.app.binary_path, "--background", "--factory-startup", "--python", DEMO, "--", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=60, env=env)


def test_demo_writes_files():
    out = os.path.join(TMP, "out")
    run = _demo("--out", out)
    check(run.returncode == 0 and "Traceback" not in run.stdout + run.stderr,
          f"demo exit {run.returncode}:\n{run.stdout}\n{run.stderr}")
    for line in run.stdout.splitlines():
        if line.startswith("demo_scene:"):
            print(f"     {line}")
    check(os.path.join(out, "scene_levelsets.vdb") in run.stdout, "the demo does not say where the VDB is")
    check(sorted(os.listdir(out)) == ["demo.blend", "scene_levelsets.vdb"], f"files {os.listdir(out)}")
    grids, metadata = native.load().read_vdb(os.path.join(out, "scene_levelsets.vdb"))
    check(sorted(grids) == ["snow", "solid", "surface"], f"grids {sorted(grids)}")
    check(metadata["frame"] == 0 and metadata["voxel_size"] == DX and metadata["half_width"] == 3.0, f"{metadata}")
    check(metadata["snowbuild_version"] == native.load().__version__, f"{metadata}")


def test_moved_blend_reopens_and_meshes():
    moved = os.path.join(TMP, "moved")
    shutil.move(os.path.join(TMP, "out"), moved)
    bpy.ops.wm.open_mainfile(filepath=os.path.join(moved, "demo.blend"))
    check({"Ground", "Sphere", "Box", "Snow Level Sets", "Snow Level Sets surface"} <= set(bpy.data.objects.keys()),
          f"objects {sorted(bpy.data.objects.keys())}")
    check(bpy.data.objects["Snow Level Sets"].data.filepath == "//scene_levelsets.vdb",
          bpy.data.objects["Snow Level Sets"].data.filepath)
    lo, hi = _support.world_bbox(bpy.data.objects["Snow Level Sets surface"])
    print(f"     surface mesh bbox {np.round(lo, 3)} .. {np.round(hi, 3)}")
    # The 6 m ground plane becomes a slab one voxel either side of it (its rim reaches past the edge by at
    # most a voxel); the sphere's top, 1.3 m less what the subdivision takes off, is the highest point.
    extent = np.concatenate([-lo[:2], hi[:2]])
    check(np.all((extent > 3) & (extent <= 3 + DX)), f"ground extent {extent}")
    check(abs(lo[2] + DX) < 0.01 * DX and 1.25 < hi[2] < 1.3 + DX, f"z range {lo[2]} .. {hi[2]}")
    grids, _ = native.load().read_vdb(os.path.join(moved, "scene_levelsets.vdb"))
    engine_points = grids["surface"].to_mesh()[0]
    gap = max(np.abs(engine_points.min(axis=0) - lo).max(), np.abs(engine_points.max(axis=0) - hi).max())
    print(f"     Blender mesh vs engine to_mesh bbox: {gap / DX:.2e} voxel")
    check(gap < 1e-3 * DX, f"Blender's surface mesh is {gap} m off the engine's")


def test_demo_failures_exit_non_zero():
    bad_args = _demo("--out", os.path.join(TMP, "bad"), "--voxel-size", "-1")
    check(bad_args.returncode != 0, f"bad --voxel-size exited {bad_args.returncode}")
    env = dict(os.environ, SNOWBUILD_PYTHONPATH=os.path.join(TMP, "no_engine_here"), PYTHONPATH="")
    no_engine = _demo("--out", os.path.join(TMP, "no_engine"), env=env)
    check(no_engine.returncode == 1 and "cannot load its engine" in no_engine.stdout + no_engine.stderr,
          f"without an engine: exit {no_engine.returncode}\n{no_engine.stderr[-2000:]}")


try:
    _support.run(test_demo_writes_files, test_moved_blend_reopens_and_meshes, test_demo_failures_exit_non_zero)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
