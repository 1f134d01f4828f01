#!/usr/bin/python3
"""Run the Blender tests: each blender_tests/test_*.py in its own headless Blender.

    /usr/bin/python3 blender_tests/run.py [-v] [-k WORD] [--timeout S] [--blender PATH] [FILE ...]

A test fails when Blender exits non-zero, times out, or prints "Traceback" (Blender exits 0 after a
script raises). The last line is "N passed, N failed"; the exit code is 0 only if all of at least one
test passed. Plain Python: no bpy, no numpy.
"""

import argparse
import glob
import os
import shutil
import signal
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))


def parse_args():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*", help="test scripts (default: every test_*.py here)")
    parser.add_argument("-k", dest="keyword", help="only the test files whose name contains this")
    parser.add_argument("-v", "--verbose", action="store_true", help="print the output of passing tests too")
    parser.add_argument("--timeout", type=float, default=90.0, help="seconds per test file (90)")
    parser.add_argument("--blender", default=os.environ.get("BLENDER") or shutil.which("blender")
                        or "/usr/bin/blender", help="Blender binary ($BLENDER, else blender on PATH)")
    parser.add_argument("--build-python", help="directory holding the snowbuild package "
                        "(sets SNOWBUILD_PYTHONPATH; default <repo>/build/python)")
    return parser.parse_args()


def test_files(args):
    files = args.files or sorted(glob.glob(os.path.join(HERE, "test_*.py")))
    if args.keyword:
        files = [f for f in files if args.keyword in os.path.basename(f)]
    return [os.path.abspath(f) for f in files]


def run_one(blender, path, timeout, env):
    """(passed, reason, output, seconds) for one test script."""
    command = [blender, "--background", "--factory-startup", "--python-exit-code", "1", "--python", path, "--"]
    start = time.perf_counter()
    # A session of its own, so that a timeout also ends any Blender the test started.
    process = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                               env=env, start_new_session=True)
    try:
        output, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)
        output, _ = process.communicate()
        return False, f"timed out after {timeout:g} s", output, time.perf_counter() - start
    seconds = time.perf_counter() - start
    if process.returncode != 0:
        return False, f"exit code {process.returncode}", output, seconds
    if "Traceback" in output:
        return False, "a Traceback in the output", output, seconds
    return True, "", output, seconds


def main():
    args = parse_args()
    env = dict(os.environ)
    if args.build_python:
        env["SNOWBUILD_PYTHONPATH"] = os.path.abspath(args.build_python)
    files = test_files(args)
    if not os.path.exists(args.blender):
        print(f"run.py: no Blender at {args.blender} (set --blender or $BLENDER)")
    passed = failed = 0
    start = time.perf_counter()
    for path in files:
        ok, reason, output, seconds = run_one(args.blender, path, args.timeout, env)
        name = os.path.relpath(path)
        if ok:
            passed += 1
            print(f"PASS {name} ({seconds:.1f} s)", flush=True)
        else:
            failed += 1
            print(f"FAIL {name} ({seconds:.1f} s): {reason}", flush=True)
        if args.verbose or not ok:
            print("\n".join(f"    | {line}" for line in output.rstrip().splitlines()), flush=True)
    print(f"blender tests: {len(files)} files in {time.perf_counter() - start:.1f} s")
    print(f"{passed} passed, {failed} failed")
    return 0 if passed and not failed else 1


if __name__ == "__main__":
    sys.exit(main())
