"""The interactive path in a real window: xvfb-run runs interactive_modal.py (invoke -> RUNNING_MODAL, timer
events advance frames and progress while the UI keeps running, a simulated Esc cancels and keeps the frames,
Resume finishes). Skipped, saying so, where xvfb-run is not installed."""

import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
from _support import check  # noqa: E402

import bpy  # noqa: E402

DRIVER = os.path.join(_support.HERE, "interactive_modal.py")
TMP = tempfile.mkdtemp(prefix="snow_modal_")


def test_modal_bake_in_a_window():
    xvfb = shutil.which("xvfb-run")
    if xvfb is None:
        print("     skipped: no xvfb-run (Debian package xvfb)")
        return
    command = [xvfb, "-a", bpy.app.binary_path, "--factory-startup", "--enable-event-simulate",
               # A small window: Xvfb draws in software, and a large one makes every redraw slow.
               "--window-geometry", "0", "0", "800", "600", "--python", DRIVER, "--", os.path.join(TMP, "cache")]
    env = dict(os.environ, SNOWBUILD_PYTHONPATH=_support.build_python_dir())
    run = subprocess.run(command, capture_output=True, text=True, timeout=85, env=env)
    output = run.stdout + run.stderr
    for line in run.stdout.splitlines():
        if line.startswith(("RESULT", "CHECK", "DRIVER")):
            print(f"     {line}")
    check("Traceback" not in output, f"the driver raised:\n{output[-3000:]}")
    check(run.returncode == 0 and "DRIVER OK" in run.stdout, f"exit {run.returncode}:\n{output[-3000:]}")


try:
    _support.run(test_modal_bake_in_a_window)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
