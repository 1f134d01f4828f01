"""The UI stays live while the modal bake runs on the demo scene (scripts/demo_scene.py, 2 cm voxels), in a
real window: xvfb-run runs interactive_stall.py, which times the main loop's stalls and the add-on's own
part of them, and how soon Esc stops a bake (during the scan conversion, and between frames). Skipped,
saying so, where xvfb-run is not installed."""

import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
from _support import check  # noqa: E402

import bpy  # noqa: E402

DRIVER = os.path.join(_support.HERE, "interactive_stall.py")
DEMO = os.path.join(_support.REPO, "scripts", "demo_scene.py")
TMP = tempfile.mkdtemp(prefix="snow_stall_")
FRAMES = 6


def test_ui_stalls_during_a_bake_of_the_demo_scene():
    if shutil.which("xvfb-run") is None:
        print("     skipped: no xvfb-run (Debian package xvfb)")
        return
    env = dict(os.environ, SNOWBUILD_PYTHONPATH=_support.build_python_dir())
    scene = subprocess.run([bpy.app.binary_path, "--background", "--factory-startup", "--python", DEMO, "--",
                            "--out", TMP, "--frames", str(FRAMES)], capture_output=True, text=True, timeout=60,
                           env=env)
    check(scene.returncode == 0, f"demo_scene.py: {scene.stdout[-2000:]}{scene.stderr[-2000:]}")
    _support.run_driver_in_window(DRIVER, [os.path.join(TMP, "cache")], blend=os.path.join(TMP, "scene.blend"),
                                  env=env)

try:
    _support.run(test_ui_stalls_during_a_bake_of_the_demo_scene)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
