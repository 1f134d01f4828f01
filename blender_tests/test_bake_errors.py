"""Bad selections, bad settings and unwritable or foreign caches give messages, never a crash or a file."""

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
from snow_buildup import bake_job, baking, cache  # noqa: E402

TMP = tempfile.mkdtemp(prefix="snow_errors_")
CACHE = os.path.join(TMP, "cache")


def _accumulate():
    return bpy.ops.snow_buildup.accumulate("INVOKE_DEFAULT")


def _nothing_written(directory=CACHE):
    check(not os.path.exists(directory) or not os.listdir(directory), f"files in {directory}")


def test_nothing_selected():
    _support.snow_scene()
    _support.configure(CACHE, voxel_size=0.08, frame_end=1)
    _support.select_only([])
    _support.expect_operator_error(_accumulate, "no mesh objects", "select at least one mesh object")
    _nothing_written()


def test_only_non_mesh_objects_selected():
    camera = _support.link(bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam")))
    empty = _support.link(bpy.data.objects.new("Marker", None))
    _support.select_only([camera, empty])
    _support.expect_operator_error(_accumulate, "no mesh objects", "'Cam'", "'Marker'")
    _nothing_written()


def test_unwritable_cache_directory():
    blocker = os.path.join(TMP, "a_file")
    with open(blocker, "w") as f:
        f.write("x")
    _support.select_only([bpy.data.objects["Sphere"]])
    _support.configure(os.path.join(blocker, "cache"), voxel_size=0.08, frame_end=1)
    _support.expect_operator_error(_accumulate, "cannot write the cache directory", "a_file",
                                   "choose another Cache directory")
    # Cleared, the Cache is the scene's own folder again (not an error, not a folder shared by scenes).
    p = _support.configure("", voxel_size=0.08, frame_end=1)
    check(p.cache_directory == f"//snow_cache/{bpy.context.scene.name}/", p.cache_directory)
    p.cache_directory = "   "
    check(p.cache_directory == f"//snow_cache/{bpy.context.scene.name}/", "a blank Cache")


def test_empty_frame_range():
    _support.configure(CACHE, voxel_size=0.08, frame_start=5, frame_end=3)
    _support.expect_operator_error(_accumulate, "5-3 is empty", "End must not be before Start")
    _nothing_written()


def test_cache_of_other_settings_is_refused_not_overwritten():
    _support.configure(CACHE, voxel_size=0.08, radius=0.1, frame_end=1)
    check(_accumulate() == {"FINISHED"}, "first bake")
    files = sorted(os.listdir(CACHE))
    p = bpy.context.scene.snow_buildup
    p.temperature = -12.0  # the panel greys it out; a script can still change it
    info = baking.cache_info(bpy.context.scene)
    print(f"     panel: {cache.frame_range_text(info)}, mismatch: {info.mismatch}")
    check("temperature: -5.0 in the cache, -12.0 now" in info.mismatch, info.mismatch)
    _support.expect_operator_error(lambda: bpy.ops.snow_buildup.accumulate(resume=True),
                                   "baked with different settings", "temperature", "Free it")
    check(sorted(os.listdir(CACHE)) == files, "the cache was changed")


def test_resume_without_a_bake_or_a_selection():
    check(bpy.ops.snow_buildup.free() == {"FINISHED"}, "free")
    _support.select_only([])
    _support.expect_operator_error(lambda: bpy.ops.snow_buildup.accumulate(resume=True), "no mesh objects")


def test_failure_mid_bake_names_the_frame():
    """The cache directory disappears after frame 1 (a full disk would do the same): frame 2 fails."""
    broken = os.path.join(TMP, "vanishing")

    def pull_the_directory(job, progress):
        if progress.kind == "frame" and progress.frame == 1:
            shutil.rmtree(broken)
            with open(broken, "w") as f:  # a file where the directory was: nothing can be written there
                f.write("x")

    _support.select_only([bpy.data.objects["Sphere"]])
    _support.configure(broken, voxel_size=0.08, frame_end=3)
    bake_job.observers.append(pull_the_directory)
    try:
        _support.expect_operator_error(_accumulate, "Snow: failed at frame 2:")
    finally:
        bake_job.observers.clear()


HOLD_LOCK = """
import sys, time
from snowbuild import cache_files
with cache_files.CacheLock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


def test_cache_being_written_by_another_bake_is_refused_at_once():
    busy = os.path.join(TMP, "busy")
    os.makedirs(busy)
    env = dict(os.environ, PYTHONPATH=_support.build_python_dir())
    holder = subprocess.Popen(["/usr/bin/python3", "-c", HOLD_LOCK, busy], stdout=subprocess.PIPE, text=True, env=env)
    try:
        check(holder.stdout.readline().strip() == "held", "the holder did not take the lock")
        _support.select_only([bpy.data.objects["Sphere"]])
        _support.configure(busy, voxel_size=0.08, frame_end=2)
        _support.expect_operator_error(_accumulate, f"being written by process {holder.pid}")
        check(sorted(os.listdir(busy)) == ["snow_cache.lock"], f"files in {busy}: {os.listdir(busy)}")
    finally:
        holder.kill()
        holder.wait()
        holder.stdout.close()


snow_buildup.register()
try:
    _support.run(
        test_nothing_selected,
        test_only_non_mesh_objects_selected,
        test_unwritable_cache_directory,
        test_empty_frame_range,
        test_cache_of_other_settings_is_refused_not_overwritten,
        test_resume_without_a_bake_or_a_selection,
        test_failure_mid_bake_names_the_frame,
        test_cache_being_written_by_another_bake_is_refused_at_once,
    )
finally:
    shutil.rmtree(TMP, ignore_errors=True)
