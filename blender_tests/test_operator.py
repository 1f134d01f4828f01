"""snow_buildup.convert_selected writes solid/surface/snow and shows them; running it again shows the new file."""

import os
import shutil
import stat
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import native, operators, scene_import  # noqa: E402

DX = 0.05
OUT = tempfile.mkdtemp(prefix="snow_operator_")
PATH = os.path.join(OUT, "sub", "levelsets.vdb")
state = {}


def _mesher():
    return bpy.data.objects["Snow Level Sets surface"]


def _check_mesher_bbox(lo, hi):
    got_lo, got_hi = _support.world_bbox(_mesher())
    err = max(np.abs(got_lo - lo).max(), np.abs(got_hi - hi).max())
    print(f"     mesher bbox {np.round(got_lo, 4)} .. {np.round(got_hi, 4)}, error {err / DX:.2e} voxel")
    check(err < 0.01 * DX, f"mesher bbox off by {err} m")


def test_convert_selected():
    _support.clear_scene()
    box = _support.cube_object("Box", size=1.0)
    box.location = (0.2, 0.1, 0.5)
    camera = _support.link(bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam")))
    _support.select_only([box, camera])
    bpy.context.scene.frame_set(7)
    check(bpy.ops.snow_buildup.convert_selected(filepath=PATH, voxel_size=DX) == {"FINISHED"}, "operator")
    grids, metadata = native.load().read_vdb(PATH)
    print(f"     grids {sorted(grids)}, metadata {metadata}")
    check(sorted(grids) == ["snow", "solid", "surface"], f"grids {sorted(grids)}")
    check(metadata["frame"] == 7 and abs(metadata["voxel_size"] - DX) < 1e-7, f"metadata {metadata}")
    check(metadata["snowbuild_version"] == native.load().__version__, f"metadata {metadata}")
    volume_object = bpy.data.objects["Snow Level Sets"]
    check(volume_object.type == "VOLUME", volume_object.type)
    check(volume_object.users_collection[0].name == scene_import.COLLECTION_NAME, "collection")
    check(volume_object.data.filepath == PATH, volume_object.data.filepath)
    _check_mesher_bbox(np.array([-0.3, -0.4, 0.0]), np.array([0.7, 0.6, 1.0]))
    state["box"] = box


def test_second_run_shows_the_rewritten_file():
    box = state["box"]
    box.location.x += 1.0
    # The mesher is selected too: it must be skipped, not converted into the scene.
    _support.select_only([box, _mesher()])
    check(bpy.ops.snow_buildup.convert_selected(filepath=PATH, voxel_size=DX) == {"FINISHED"}, "operator")
    _check_mesher_bbox(np.array([0.7, -0.4, 0.0]), np.array([1.7, 0.6, 1.0]))
    check(len(bpy.data.volumes) == 1, f"old Volume datablocks left: {[v.name for v in bpy.data.volumes]}")
    check(len([o for o in bpy.data.objects if o.type == "VOLUME"]) == 1, "a second Volume object")


def test_unsaved_blend_relative_path_goes_to_a_private_temp_folder():
    path = operators.output_path("//snow_buildup/x.vdb")
    private = os.path.join(tempfile.gettempdir(), f"snow_buildup-{os.getuid()}")
    document = os.path.dirname(os.path.dirname(path))  # this unsaved document's own folder in it
    check(os.path.dirname(document) == private and os.path.basename(document).startswith("unsaved-")
          and path == os.path.join(document, "snow_buildup", "x.vdb"), path)
    check(operators.output_path("//a") == os.path.join(document, "a"), "a second folder for one document")
    for folder in (private, document):
        st = os.lstat(folder)
        check(stat.S_ISDIR(st.st_mode) and st.st_mode & 0o777 == 0o700 and st.st_uid == os.getuid(),
              f"{folder}: mode {oct(st.st_mode)}")
    # A planted link (or another user's folder) under that name is refused, not followed.
    os.rename(private, private + ".saved")
    try:
        os.symlink(OUT, private)
        try:
            operators.output_path("//snow_buildup/x.vdb")
            raise AssertionError("a planted link was followed")
        except ValueError as error:
            check("not a private folder of yours" in str(error), str(error))
        finally:
            os.remove(private)
    finally:
        os.rename(private + ".saved", private)


def test_the_menu_entry_is_a_quick_effect():
    quick = [f.__name__ for f in bpy.types.VIEW3D_MT_object_quick_effects._dyn_ui_initialize()]
    main = [f.__name__ for f in bpy.types.VIEW3D_MT_object._dyn_ui_initialize()]
    check("draw_quick_effects_menu" in quick, f"Object > Quick Effects draws {quick}")
    check(not any("snow" in name or "quick_effects" in name for name in main), f"Object menu draws {main}")


snow_buildup.register()
try:
    _support.run(test_the_menu_entry_is_a_quick_effect, test_convert_selected, test_second_run_shows_the_rewritten_file,
                 test_unsaved_blend_relative_path_goes_to_a_private_temp_folder)
finally:
    shutil.rmtree(OUT, ignore_errors=True)
