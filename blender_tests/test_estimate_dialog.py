"""Accumulate Snow shows its estimate and asks before a large bake, and starts a small one at once; the scan
conversion's progress moves and Esc stops it within a second: interactive_estimate.py in a real window
(xvfb-run). Skipped, saying so, where xvfb-run is not installed."""

import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

DRIVER = os.path.join(_support.HERE, "interactive_estimate.py")
TMP = tempfile.mkdtemp(prefix="snow_estimate_")


def test_the_estimate_dialog_progress_and_esc_in_a_window():
    _support.run_driver_in_window(DRIVER, [TMP])


try:
    _support.run(test_the_estimate_dialog_progress_and_esc_in_a_window)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
