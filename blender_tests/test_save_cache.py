"""Saving keeps the panel's Cache and the Volume on one directory: the first save of an unsaved .blend moves
the frames out of the temporary folder next to the file; Save As elsewhere keeps playing (and freeing) the
same frames; a folder that holds another bake is never merged into, and the frames then stay put."""

import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import baking, cache_sync, native  # noqa: E402

FRAMES = 2
TMP = tempfile.mkdtemp(prefix="snow_save_")
PROJECT, OTHER, TAKEN = (os.path.join(TMP, name) for name in ("project", "other", "taken"))
state = {}


def _bake_unsaved():
    _support.snow_scene()
    p = bpy.context.scene.snow_buildup
    p.voxel_size, p.radius, p.snowfall, p.frame_start, p.frame_end = 0.08, 0.1, 0.03, 1, FRAMES
    check(bpy.ops.snow_buildup.accumulate() == {"FINISHED"}, "bake")
    return baking.cache_directory(bpy.context.scene)


def _played():
    """The directory the scene's Volume plays, and the one the panel shows."""
    scene = bpy.context.scene
    p = scene.snow_buildup
    played = os.path.dirname(os.path.normpath(bpy.path.abspath(p.volume_object.data.filepath)))
    return played, baking.cache_directory(scene)


def _check_one_cache(where, label):
    played, shown = _played()
    scene = bpy.context.scene
    info = baking.cache_info(scene)
    vertices = len(_support.evaluated_points(scene.snow_buildup.mesh_object, FRAMES))
    print(f"     {label}: Volume {bpy.context.scene.snow_buildup.volume_object.data.filepath}, panel "
          f"{scene.snow_buildup.cache_directory} -> {shown}; {info.last_frame} frames, {vertices} snow vertices")
    check(played == shown == where, f"{label}: Volume plays {played}, the panel shows {shown}, want {where}")
    check(info.last_frame == FRAMES and baking.is_locked(scene), f"{label}: the panel says {info}")
    check(vertices > 100, f"{label}: the snow mesh has {vertices} vertices")


def test_first_save_moves_the_cache_next_to_the_file():
    temporary = _bake_unsaved()
    check(temporary.startswith(baking.private_temp_directory()), temporary)
    files = sorted(os.listdir(temporary))
    os.makedirs(PROJECT)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(PROJECT, "a.blend"))
    target = os.path.join(PROJECT, "snow_cache", "Scene")
    check(sorted(os.listdir(target)) == files, f"moved {sorted(os.listdir(target))}, want {files}")
    check(not os.path.exists(temporary), f"{temporary} is still there")
    check(bpy.context.scene.snow_buildup.volume_object.data.filepath == "//snow_cache/Scene/snow_0000.vdb",
          bpy.context.scene.snow_buildup.volume_object.data.filepath)
    _check_one_cache(target, "saved")
    bpy.ops.wm.open_mainfile(filepath=os.path.join(PROJECT, "a.blend"))
    _check_one_cache(target, "reopened")
    check(cache_sync.notice(bpy.context.scene) is None, cache_sync.notice(bpy.context.scene))
    state["target"] = target


def test_save_as_elsewhere_keeps_the_same_frames():
    os.makedirs(OTHER)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(OTHER, "b.blend"))
    _check_one_cache(state["target"], "saved as")
    bpy.ops.wm.open_mainfile(filepath=os.path.join(OTHER, "b.blend"))
    _check_one_cache(state["target"], "saved as, reopened")
    check(bpy.context.scene.snow_buildup.cache_directory == "//../project/snow_cache/Scene/",
          bpy.context.scene.snow_buildup.cache_directory)
    check(bpy.ops.snow_buildup.free() == {"FINISHED"}, "free")
    check(native.submodule("bake").cached_frames(state["target"]) == -1 and not os.listdir(state["target"]),
          f"Free left {os.listdir(state['target'])}")


def test_a_folder_of_another_bake_is_left_alone():
    bpy.ops.wm.read_homefile(use_empty=True)
    temporary = _bake_unsaved()
    theirs = os.path.join(TAKEN, "snow_cache", "Scene")
    os.makedirs(theirs)
    with open(os.path.join(theirs, "snow_0000.vdb"), "wb") as f:
        f.write(b"another bake's frame\n")
    files = sorted(os.listdir(temporary))
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(TAKEN, "c.blend"))
    notice = cache_sync.notice(bpy.context.scene)
    print(f"     the panel says: {notice}")
    check(os.listdir(theirs) == ["snow_0000.vdb"], f"the other folder holds {os.listdir(theirs)}")
    with open(os.path.join(theirs, "snow_0000.vdb"), "rb") as f:
        check(f.read() == b"another bake's frame\n", "another bake's file was changed")
    check(sorted(os.listdir(temporary)) == files, "the frames left the temporary folder")
    check(notice and "stays in" in notice and temporary in notice, f"{notice}")
    _check_one_cache(temporary, "kept")
    bpy.ops.wm.open_mainfile(filepath=os.path.join(TAKEN, "c.blend"))
    _check_one_cache(temporary, "kept, reopened")
    notice = cache_sync.notice(bpy.context.scene)
    print(f"     reopened, the panel says: {notice}")
    check(notice and "temporary folder" in notice, f"{notice}")
    bpy.ops.snow_buildup.free()


snow_buildup.register()
try:
    _support.run(test_first_save_moves_the_cache_next_to_the_file, test_save_as_elsewhere_keeps_the_same_frames,
                 test_a_folder_of_another_bake_is_left_alone)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
