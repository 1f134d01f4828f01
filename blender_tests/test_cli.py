"""The headless run: blender -b scene.blend --python-expr "import snow_buildup.cli as c; c.main()" -- ...
bakes into the scene's cache, prints a line per frame, saves the snow objects with --save, resumes in a new
session, and exits non-zero on failure."""

import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import native  # noqa: E402

TMP = tempfile.mkdtemp(prefix="snow_cli_")
BLEND = os.path.join(TMP, "scene.blend")
CACHE = os.path.join(TMP, "snow_cache")
EXPR = "import snow_buildup.cli as c; c.main()"


def _cli(*args, blend=BLEND):
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([_support.build_python_dir(), _support.ADDON_DIR]))
    command = [bpy.app.binary_path, "-b", "--factory-startup", blend, "--python-expr", EXPR, "--", *args]
    run = subprocess.run(command, capture_output=True, text=True, timeout=60, env=env)
    check("Traceback" not in run.stdout + run.stderr, f"a traceback:\n{run.stdout}\n{run.stderr}")
    return run


def _lines(run, prefix="Snow:"):
    return [line for line in run.stdout.splitlines() if line.startswith(prefix)]


def test_headless_bake_and_save():
    _support.snow_scene()
    _support.configure("//snow_cache/", voxel_size=0.08, radius=0.1, frame_end=24)  # --frames overrides
    bpy.context.preferences.filepaths.save_version = 0
    bpy.ops.wm.save_as_mainfile(filepath=BLEND)
    run = _cli("--frames", "1-3", "--save")
    for line in _lines(run):
        print(f"     {line}")
    check(run.returncode == 0, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}")
    check(any(line.startswith("Snow: frame 3/3") for line in _lines(run)), "no progress line for frame 3")
    # The estimate comes before the scan conversion, and nothing asks (this is not a terminal).
    starts = [line.split()[1] for line in _lines(run) if line.startswith(("Snow: estimate:", "Snow: scan-converting"))]
    check(starts == ["estimate:", "scan-converting"], f"no estimate before the scan: {_lines(run)[:4]}")
    check(native.submodule("bake").cached_frames(CACHE) == 3, f"cache {sorted(os.listdir(CACHE))}")
    bpy.ops.wm.open_mainfile(filepath=BLEND)
    p = bpy.context.scene.snow_buildup
    check(p.volume_object is not None and p.mesh_object is not None, "snow objects not saved in the .blend")
    check(p.volume_object.data.filepath == "//snow_cache/snow_0000.vdb", p.volume_object.data.filepath)
    check((p.frame_start, p.frame_end) == (1, 3), f"frames {p.frame_start}-{p.frame_end}")
    points = _support.evaluated_points(p.mesh_object, 3)
    print(f"     reopened: '{p.mesh_object.name}' shows {len(points)} vertices at frame 3")
    check(len(points) > 100, "the saved snow mesh shows nothing")


def test_second_session_resumes():
    run = _cli("--frames", "1-4", "--save")
    lines = _lines(run)
    check(run.returncode == 0, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}")
    check(any("resuming after frame 3" in line for line in lines), f"did not resume: {lines}")
    check(not any(line.startswith(("Snow: frame 1/", "Snow: frame 0/")) for line in lines), f"re-baked: {lines}")
    check(native.submodule("bake").cached_frames(CACHE) == 4, "frame 4 not baked")
    print(f"     second session: {[line for line in lines if 'resuming' in line or 'frame 4' in line]}")


def test_failures_exit_non_zero():
    cases = (
        (("--objects", "Nope"), 2, "no object 'Nope'"),
        (("--frames", "5-2"), 2, "need 0 <= FIRST <= LAST"),
        (("--frames", "1-1000000000"), 2, "at most 1000000"),
        (("--temperature", "5"), 2, "out of range"),
        (("--voxel-size", "abc"), 2, "invalid float"),
        (("--voxel-size", "nan"), 2, "--voxel-size must be a finite number"),
        (("--seed", "99999999999"), 2, "--seed 99999999999 is out of range"),
        (("--cache", ""), 2, "--cache: give a directory"),
        (("--cache", os.path.join(BLEND, "x")), 1, "cannot write the cache directory"),
    )
    for args, code, fragment in cases:
        run = _cli(*args)
        message = (run.stderr.strip().splitlines() or [""])[-1]
        print(f"     {' '.join(args)!s:50.50} -> exit {run.returncode}: {message[:110]}")
        check(run.returncode == code and fragment in run.stderr, f"{args}: exit {run.returncode}\n{run.stderr}")
    check(native.submodule("bake").cached_frames(CACHE) == 4, "a failing run changed the cache")


def test_skipped_objects_are_reported_before_the_bake():
    blend = os.path.join(TMP, "with_curve.blend")
    _support.snow_scene()
    curve = _support.link(bpy.data.objects.new("Path", bpy.data.curves.new("Path", "CURVE")))
    _support.configure("//curve_cache/", voxel_size=0.08, radius=0.1, frame_end=2)
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    run = _cli("--objects", f"Ground,Sphere,{curve.name}", blend=blend)
    lines = _lines(run)
    check(run.returncode == 0, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}")
    warning = next((i for i, line in enumerate(lines) if "skipped 'Path'" in line), None)
    first_frame = next((i for i, line in enumerate(lines) if line.startswith("Snow: frame 1/")), None)
    print(f"     warning at line {warning}, frame 1 at line {first_frame}")
    check(warning is not None and first_frame is not None and warning < first_frame, "\n".join(lines))


snow_buildup.register()
try:
    _support.run(test_headless_bake_and_save, test_second_session_resumes, test_failures_exit_non_zero,
                 test_skipped_objects_are_reported_before_the_bake)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
