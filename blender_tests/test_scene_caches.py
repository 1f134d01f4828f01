"""Each scene has its own cache folder, collection and Snow objects; nothing one scene does touches another's;
a refused Accumulate Snow makes no objects; a file from before (one shared //snow_cache/) keeps its bake."""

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
from snow_buildup import baking, native  # noqa: E402

FRAMES = 2
TMP = tempfile.mkdtemp(prefix="snow_scenes_")
state = {}


def _quick(scene):
    p = scene.snow_buildup
    p.voxel_size, p.radius, p.snowfall, p.frame_start, p.frame_end = 0.08, 0.1, 0.03, 1, FRAMES
    return p


def _in(scene, call):
    with bpy.context.temp_override(scene=scene, view_layer=scene.view_layers[0]):
        return call()


def _frames(directory):
    return native.submodule("bake").cached_frames(directory)


def _snow_objects():
    return sorted(ob.name for ob in bpy.data.objects if ob.get("snow_buildup_generated"))


def test_each_scene_has_its_own_default_folder():
    first = bpy.context.scene
    _support.snow_scene()
    second = bpy.data.scenes.new("Second Scene")
    for name in ("Ground", "Sphere", "Box"):
        second.collection.objects.link(bpy.data.objects[name])
    a, b = _quick(first), _quick(second)
    dir_a, dir_b = baking.cache_directory(first), baking.cache_directory(second)
    print(f"     '{first.name}': {a.cache_directory} -> {dir_a}\n     '{second.name}': {b.cache_directory} -> {dir_b}")
    check(a.cache_directory == "//snow_cache/Scene/" and b.cache_directory == "//snow_cache/Second_Scene/",
          f"{a.cache_directory!r}, {b.cache_directory!r}")
    check(dir_a != dir_b and os.path.dirname(dir_a) == os.path.dirname(dir_b), f"{dir_a} vs {dir_b}")
    # Unsaved: under a folder of this document's own in the private temporary folder, not a shared one.
    private = baking.private_temp_directory()
    check(os.path.dirname(os.path.dirname(os.path.dirname(dir_a))) == private
          and os.path.basename(os.path.dirname(os.path.dirname(dir_a))).startswith("unsaved-"), dir_a)
    state.update(first=first, second=second, dir_a=dir_a, dir_b=dir_b)


def test_a_bake_pins_its_folder_and_stays_in_its_scene():
    first, second = state["first"], state["second"]
    check(_in(first, lambda: bpy.ops.snow_buildup.accumulate()) == {"FINISHED"}, "bake in the first scene")
    a = first.snow_buildup
    check(_frames(state["dir_a"]) == FRAMES, f"frames in {state['dir_a']}")
    check(a.get("cache_directory") == "//snow_cache/Scene/", "the bake did not pin its folder")
    first.name = "Renamed"
    check(baking.cache_directory(first) == state["dir_a"], "renaming the scene moved its cache away")
    check(a.collection is not None and a.volume_object.users_collection[0] == a.collection, "collection")
    check(a.collection.name not in second.collection.children, "the second scene links the first's collection")
    info = baking.cache_info(second)
    print(f"     second scene's panel: empty {info.empty} ({_frames(state['dir_b'])} frames in its folder)")
    check(info.empty and not baking.is_locked(second), f"the second scene sees {info}")


def test_free_in_one_scene_leaves_the_other():
    first, second = state["first"], state["second"]
    before = sorted(os.listdir(state["dir_a"]))
    check(_in(second, lambda: bpy.ops.snow_buildup.free()) == {"FINISHED"}, "free in the second scene")
    check(sorted(os.listdir(state["dir_a"])) == before, "Free in the second scene deleted the first's files")
    a = first.snow_buildup
    check(a.volume_object is not None and a.volume_object.name in bpy.data.objects, "the first's objects went")


def test_second_scene_bakes_into_its_own_objects():
    first, second = state["first"], state["second"]
    objects_before = set(_snow_objects())
    check(_in(second, lambda: bpy.ops.snow_buildup.accumulate()) == {"FINISHED"}, "bake in the second scene")
    a, b = first.snow_buildup, second.snow_buildup
    check(_frames(state["dir_b"]) == FRAMES and _frames(state["dir_a"]) == FRAMES, "frames")
    check({b.volume_object, b.mesh_object}.isdisjoint({a.volume_object, a.mesh_object}), "shared objects")
    check(b.collection != a.collection and b.collection.name in second.collection.children
          and b.collection.name not in first.collection.children, f"collections {a.collection} {b.collection}")
    new = set(_snow_objects()) - objects_before
    print(f"     new objects {sorted(new)} in '{b.collection.name}'; first keeps '{a.collection.name}'")
    check(len(new) == 2 and all(bpy.data.objects[n].users_collection[0] == b.collection for n in new), f"{new}")
    check(b.volume_object.data.filepath.startswith(state["dir_b"]), b.volume_object.data.filepath)


def test_a_refused_bake_makes_no_objects():
    first = state["first"]
    third = bpy.data.scenes.new("Third")
    for name in ("Ground", "Sphere", "Box"):
        third.collection.objects.link(bpy.data.objects[name])
    _quick(third).cache_directory = first.snow_buildup.cache_directory  # the first scene's folder
    before, files = _snow_objects(), sorted(os.listdir(state["dir_a"]))
    _in(third, lambda: _support.expect_operator_error(
        lambda: bpy.ops.snow_buildup.accumulate(), "has the Cache directory of scene 'Renamed'", "clear"))
    _in(third, lambda: _support.expect_operator_error(lambda: bpy.ops.snow_buildup.free(), "'Renamed'"))
    check(_snow_objects() == before, f"objects made: {sorted(set(_snow_objects()) - set(before))}")
    check(third.snow_buildup.collection is None and not third.collection.children, "a collection was made")
    check(sorted(os.listdir(state["dir_a"])) == files, "the first scene's cache changed")
    third.snow_buildup.cache_directory = ""  # cleared: its own folder again
    check(third.snow_buildup.cache_directory == "//snow_cache/Third/", third.snow_buildup.cache_directory)
    # Refused once the worker reads the cache back (a VDB damaged under its name, same size): the frames
    # on disk are not this bake's to show.
    damaged = os.path.join(TMP, "damaged")
    shutil.copytree(state["dir_b"], damaged)
    with open(os.path.join(damaged, f"snow_{FRAMES:04d}.vdb"), "r+b") as f:
        f.seek(os.path.getsize(f.name) // 2)
        byte = f.read(1)
        f.seek(-1, 1)
        f.write(bytes([byte[0] ^ 0xFF]))
    p = third.snow_buildup
    p.cache_directory, p.frame_end = damaged, FRAMES + 1
    for ob in third.view_layers[0].objects:
        ob.select_set(True, view_layer=third.view_layers[0])
    check(baking.cache_info(third).resumable, f"the damaged cache is not offered: {baking.cache_info(third)}")
    _in(third, lambda: _support.expect_operator_error(
        lambda: bpy.ops.snow_buildup.accumulate(resume=True), "snow_0002.vdb is not the file this bake wrote"))
    print(f"     damaged cache refused; objects made: {sorted(set(_snow_objects()) - set(before))}")
    check(_snow_objects() == before and p.collection is None, "objects made")
    check(_frames(damaged) == FRAMES, "the damaged cache changed")
    bpy.data.scenes.remove(third)


def test_an_old_file_with_the_shared_default_keeps_its_bake():
    """A .blend of the previous version: the first scene baked into //snow_cache/ (the old default, never
    stored), one "Snow Buildup" collection linked to both scenes."""
    bpy.ops.wm.read_homefile(use_empty=True)
    _support.snow_scene()
    first = bpy.context.scene
    second = bpy.data.scenes.new("Second Scene")
    for name in ("Ground", "Sphere", "Box"):
        second.collection.objects.link(bpy.data.objects[name])
    old = os.path.join(TMP, "old")
    os.makedirs(old)
    bpy.ops.wm.save_as_mainfile(filepath=os.path.join(old, "old.blend"))
    a = _quick(first)
    a.cache_directory = "//snow_cache/"
    _quick(second)
    check(_in(first, lambda: bpy.ops.snow_buildup.accumulate()) == {"FINISHED"}, "bake into //snow_cache/")
    check(a.volume_object.data.filepath == "//snow_cache/snow_0000.vdb", a.volume_object.data.filepath)
    del a["cache_directory"]  # as the old version left it: the default, not stored
    second.collection.children.link(a.collection)
    a.collection = None
    bpy.ops.wm.save_mainfile()
    bpy.ops.wm.open_mainfile(filepath=os.path.join(old, "old.blend"))
    first, second = bpy.data.scenes["Scene"], bpy.data.scenes["Second Scene"]
    a = first.snow_buildup
    print(f"     reopened: '{first.name}' cache {a.cache_directory!r}, {baking.cache_info(first).last_frame} frames; "
          f"'{second.name}' cache {second.snow_buildup.cache_directory!r}")
    check(a.cache_directory == "//snow_cache/" and baking.cache_info(first).last_frame == FRAMES, "lost its bake")
    check(baking.cache_info(second).empty, "the second scene sees the first's bake")
    check(a.collection is not None and a.collection.name in first.collection.children
          and a.collection.name not in second.collection.children, "the old collection is still shared")


snow_buildup.register()
try:
    _support.run(test_each_scene_has_its_own_default_folder, test_a_bake_pins_its_folder_and_stays_in_its_scene,
                 test_free_in_one_scene_leaves_the_other, test_second_scene_bakes_into_its_own_objects,
                 test_a_refused_bake_makes_no_objects, test_an_old_file_with_the_shared_default_keeps_its_bake)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
