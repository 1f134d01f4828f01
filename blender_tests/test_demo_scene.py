"""The demo's steps at a tiny size: scripts/demo_scene.py saves a ready scene, the headless bake saves the
snow into a .blend that moves with its cache, and a Cycles render of it shows snow the bare scene lacks."""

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
OUT = os.path.join(TMP, "out")
FRAMES = 2
TINY = ("--voxel-size", "0.06", "--radius", "0.08", "--snowfall", "0.06", "--frames", str(FRAMES),
        "--resolution", "64x48", "--samples", "16")


def _env(**more):
    return dict(os.environ, PYTHONPATH=os.pathsep.join([_support.build_python_dir(), _support.ADDON_DIR]), **more)


def _blender(*args, env=None):
    command = [bpy.app.binary_path, "--background", "--factory-startup", *args]
    return subprocess.run(command, capture_output=True, text=True, timeout=60, env=env or _env())


def _ok(run, what):
    check(run.returncode == 0 and "Traceback" not in run.stdout + run.stderr,
          f"{what}: exit {run.returncode}:\n{run.stdout[-2000:]}\n{run.stderr[-2000:]}")


def _brightness(path):
    """Per-pixel brightness (mean of R, G, B as stored) of a PNG, rows x columns."""
    image = bpy.data.images.load(path)
    pixels = np.array(image.pixels[:]).reshape(image.size[1], image.size[0], 4)[:, :, :3]
    bpy.data.images.remove(image)
    return pixels.mean(axis=2)


def test_demo_scene_is_ready_to_bake():
    run = _blender("--python", DEMO, "--", "--out", OUT, *TINY, env=_env())
    _ok(run, "demo_scene.py")
    for line in run.stdout.splitlines():
        if line.startswith("demo_scene:"):
            print(f"     {line}")
    check(os.listdir(OUT) == ["scene.blend"], f"files {os.listdir(OUT)}")
    bpy.ops.wm.open_mainfile(filepath=os.path.join(OUT, "scene.blend"))
    scene = bpy.context.scene
    names = {"Ground", "Sphere", "Small Sphere", "Box", "Camera", "Sun"}
    check(names <= set(bpy.data.objects.keys()), f"objects {sorted(bpy.data.objects.keys())}")
    selected = sorted(ob.name for ob in scene.objects if ob.select_get())
    check(selected == ["Box", "Ground", "Small Sphere", "Sphere"], f"selected {selected}")
    render = scene.render
    check((render.engine, scene.cycles.device, scene.cycles.samples, render.resolution_x, render.resolution_y)
          == ("CYCLES", "CPU", 16, 64, 48), "render settings")


def test_bake_save_move_and_render():
    bare = os.path.join(TMP, "bare_####")
    _ok(_blender(os.path.join(OUT, "scene.blend"), "--render-output", bare, "--render-format", "PNG",
                 "--render-frame", str(FRAMES)), "bare render")
    bake = _blender(os.path.join(OUT, "scene.blend"), "--python-expr", "import snow_buildup.cli as c; c.main()",
                    "--", "--save", os.path.join(OUT, "snow.blend"))
    _ok(bake, "headless bake")
    check(native.submodule("bake").cached_frames(os.path.join(OUT, "snow_cache")) == FRAMES, "frames")
    moved = os.path.join(TMP, "moved")
    shutil.move(OUT, moved)  # the .blend refers to //snow_cache/: the folder can move
    snowy = os.path.join(TMP, "snowy_####")
    _ok(_blender(os.path.join(moved, "snow.blend"), "--render-output", snowy, "--render-format", "PNG",
                 "--render-frame", str(FRAMES)), "snow render")
    before = _brightness(bare.replace("####", f"{FRAMES:04d}.png"))
    after = _brightness(snowy.replace("####", f"{FRAMES:04d}.png"))
    # Snow turns the dark ground white; the sky stays. (Few samples make single pixels noisy, not regions.)
    whiter = float(((after - before) > 0.15).mean())
    print(f"     {after.shape[1]}x{after.shape[0]} Cycles renders of the moved .blend: mean brightness "
          f"{before.mean():.2f} bare, {after.mean():.2f} with snow; {100 * whiter:.0f} % of the pixels whiter")
    check(whiter > 0.15 and after.mean() > before.mean() + 0.03, "the render shows no snow")


def test_demo_failures_exit_non_zero():
    bad_args = _blender("--python", DEMO, "--", "--out", os.path.join(TMP, "bad"), "--voxel-size", "-1")
    check(bad_args.returncode != 0, f"bad --voxel-size exited {bad_args.returncode}")
    env = dict(os.environ, SNOWBUILD_PYTHONPATH=os.path.join(TMP, "no_engine_here"), PYTHONPATH="")
    no_engine = _blender("--python", DEMO, "--", "--out", os.path.join(TMP, "no_engine"), env=env)
    check(no_engine.returncode == 1 and "cannot load its engine" in no_engine.stdout + no_engine.stderr,
          f"without an engine: exit {no_engine.returncode}\n{no_engine.stderr[-2000:]}")


try:
    _support.run(test_demo_scene_is_ready_to_bake, test_bake_save_move_and_render, test_demo_failures_exit_non_zero)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
