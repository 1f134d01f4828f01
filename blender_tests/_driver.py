"""What the interactive drivers (interactive_*.py, run in a real window by a test_*.py) share: results,
checks that collect failures, and timer callbacks that end the run on an exception.

A driver prints "RESULT name value" lines and ends with "DRIVER OK" or "DRIVER FAILED" (exit 0 only if
every check passed); _support.run_driver_in_window() runs it and checks that.
"""

import os
import traceback

import bpy

failures = []
log = {}


def result(name, value):
    log[name] = value
    print(f"RESULT {name} {value}", flush=True)


def expect(condition, message):
    if not condition:
        failures.append(message)
        print(f"CHECK FAILED: {message}", flush=True)


def finish():
    print("DRIVER OK" if not failures else f"DRIVER FAILED: {failures}", flush=True)
    os._exit(0 if not failures else 1)


def guarded(step):
    """A timer callback that ends the run on any exception (Blender would only print it)."""
    name = getattr(step, "__name__", type(step).__name__)

    def callback():
        try:
            return step()
        except Exception:  # noqa: BLE001
            traceback.print_exc()
            failures.append(f"{name} raised")
            finish()
    return callback


def _watchdog():
    failures.append("timed out")
    finish()


def start(first_step, delay, timeout=75.0):
    """Run ``first_step`` (guarded) after ``delay`` seconds, and end the run as failed after ``timeout``."""
    bpy.app.timers.register(guarded(first_step), first_interval=delay)
    bpy.app.timers.register(_watchdog, first_interval=timeout)
