"""The add-on laid out as its zip is (engine inside snow_buildup/snowbuild) enables and uses that copy."""

import glob
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
from _support import check  # noqa: E402

# Neither the checkout's add-on nor its engine is importable: only the staged copy is.
_support.hide_engine()
STAGE = tempfile.mkdtemp(prefix="snow_bundle_")

import addon_utils  # noqa: E402
import bpy  # noqa: E402


def _newest_source_mtime():
    sources = glob.glob(os.path.join(_support.ADDON_DIR, "snow_buildup", "**", "*.py"), recursive=True)
    return max(os.path.getmtime(p) for p in sources)


def _stage_like_cmake(addons):
    """What addon/CMakeLists.txt zips: the add-on sources plus the built snowbuild package inside them."""
    shutil.copytree(os.path.join(_support.ADDON_DIR, "snow_buildup"), os.path.join(addons, "snow_buildup"),
                    ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(os.path.join(_support.build_python_dir(), "snowbuild"),
                    os.path.join(addons, "snow_buildup", "snowbuild"), ignore=shutil.ignore_patterns("__pycache__"))


def _enable_and_convert(scripts):
    """Enable the add-on found in ``scripts``/addons as Blender would, convert, Reload Scripts, convert."""
    # A scripts folder of the preferences is an add-on path, so Reload Scripts treats it as installed.
    bpy.context.preferences.filepaths.script_directory = scripts
    bpy.utils.refresh_script_paths()
    module = addon_utils.enable("snow_buildup", default_set=True, handle_error=None)
    check(module is not None, "addon_utils.enable returned None")
    check(os.path.dirname(module.__file__) == os.path.join(scripts, "addons", "snow_buildup"), module.__file__)
    engine = module.native.load()
    check(engine.__name__ == "snow_buildup.snowbuild", f"loaded {engine.__name__} from {engine.__file__}")
    _support.select_only([_support.cube_object("Box")])
    path = os.path.join(scripts, "out.vdb")
    check(bpy.ops.snow_buildup.convert_selected(filepath=path, voxel_size=0.1) == {"FINISHED"}, "operator")
    check(os.path.exists(path), f"{path} not written")
    _accumulate_one_frame(scripts)
    # Reload Scripts (F8; its operator only runs from the event loop) re-runs the add-on's modules, but the
    # engine must stay the one copy already loaded.
    old_class = bpy.types.SNOW_BUILDUP_OT_convert_selected
    bpy.utils.load_scripts(reload_scripts=True)
    check(bpy.types.SNOW_BUILDUP_OT_convert_selected is not old_class, "operator not re-registered")
    check(sys.modules["snow_buildup.native"].load() is engine, "the engine was loaded a second time")
    os.remove(path)
    _support.select_only([bpy.data.objects["Box"]])
    check(bpy.ops.snow_buildup.convert_selected(filepath=path, voxel_size=0.1) == {"FINISHED"}, "after reload")
    check(os.path.exists(path), f"{path} not written after Reload Scripts")
    addon_utils.disable("snow_buildup", default_set=True, handle_error=None)
    check(not hasattr(bpy.types, "SNOW_BUILDUP_OT_convert_selected"), "operator still registered")


def _accumulate_one_frame(scripts):
    """The whole bake (the bundled engine's snowbuild.bake, the panel's settings) works from this copy."""
    p = bpy.context.scene.snow_buildup
    p.cache_directory, p.voxel_size, p.radius, p.frame_end = os.path.join(scripts, "cache"), 0.1, 0.12, 1
    _support.select_only([bpy.data.objects["Box"]])
    check(bpy.ops.snow_buildup.accumulate() == {"FINISHED"}, "Accumulate Snow")
    check(sorted(os.listdir(p.cache_directory))[-1] == "snow_0001.vdb", f"{os.listdir(p.cache_directory)}")
    check(bpy.ops.snow_buildup.free() == {"FINISHED"}, "Free")
    # The modal bake's engine process imports this copy too (the add-on folder on its path, nothing else).
    addon = sys.modules["snow_buildup"]
    job, _ = addon.baking.prepare(bpy.context)
    job.start()
    check(job.wait(60) and job.succeeded, f"the bake in a process: {job.outcome()}")
    check(job.worker_pid not in (None, os.getpid()), f"worker pid {job.worker_pid}")
    check(sorted(os.listdir(p.cache_directory))[-1] == "snow_0001.vdb", f"{os.listdir(p.cache_directory)}")
    bpy.ops.snow_buildup.free()


def test_staged_bundle():
    scripts = os.path.join(STAGE, "staged")
    _stage_like_cmake(os.path.join(scripts, "addons"))
    _enable_and_convert(scripts)


# One engine copy per process: a second copy of the compiled module fails with "already registered",
# so the built zip is checked by test_addon_zip.py in its own Blender.
if __name__ == "__main__":
    try:
        _support.run(test_staged_bundle)
    finally:
        shutil.rmtree(STAGE, ignore_errors=True)
