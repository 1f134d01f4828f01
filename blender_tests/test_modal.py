"""The interactive path in a real window: xvfb-run runs interactive_modal.py (invoke -> RUNNING_MODAL, timer
events advance frames and progress while the UI keeps running, a simulated Esc cancels and keeps the frames,
Resume finishes). Skipped, saying so, where xvfb-run is not installed."""

import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

DRIVER = os.path.join(_support.HERE, "interactive_modal.py")
TMP = tempfile.mkdtemp(prefix="snow_modal_")


def test_modal_bake_in_a_window():
    _support.run_driver_in_window(DRIVER, [os.path.join(TMP, "cache")])

try:
    _support.run(test_modal_bake_in_a_window)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
