"""What gets converted: non-mesh objects are skipped with a warning, bad selections raise clear errors."""

import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import mesh_export, native  # noqa: E402


def _depsgraph():
    return bpy.context.evaluated_depsgraph_get()


def _expect_value_error(objects, *fragments):
    try:
        mesh_export.export_objects(objects, _depsgraph())
    except ValueError as error:
        message = str(error)
        print(f"     ValueError: {message}")
        for fragment in fragments:
            check(fragment in message, f"{fragment!r} not in {message!r}")
    else:
        raise AssertionError(f"no ValueError for {[ob.name for ob in objects]}")


def _camera_and_empty():
    camera = _support.link(bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam")))
    empty = _support.link(bpy.data.objects.new("Marker", None))
    return camera, empty


def test_non_mesh_objects_are_skipped_with_a_warning():
    _support.clear_scene()
    box = _support.cube_object("Box")
    camera, empty = _camera_and_empty()
    exported = mesh_export.export_objects([camera, box, empty], _depsgraph())
    check([m.name for m in exported.meshes] == ["Box"], f"meshes {[m.name for m in exported.meshes]}")
    check(len(exported.warnings) == 2, f"warnings {exported.warnings}")
    print(f"     warnings: {exported.warnings}")
    check("'Cam'" in exported.warnings[0] and "camera" in exported.warnings[0], exported.warnings[0])
    check("'Marker'" in exported.warnings[1] and "empty" in exported.warnings[1], exported.warnings[1])
    box_mesh = exported.meshes[0]
    check(box_mesh.quad_count == 6 and box_mesh.triangle_count == 0,  # quads stay quads (see world_faces)
          f"{box_mesh.quad_count} quads, {box_mesh.triangle_count} triangles")


def test_empty_selection_raises():
    _expect_value_error([], "no mesh objects", "select at least one mesh")


def test_only_non_meshes_raises_naming_them():
    _support.clear_scene()
    _expect_value_error(list(_camera_and_empty()), "no mesh objects", "'Cam'", "'Marker'")


def test_mesh_without_faces_raises_naming_it():
    _support.clear_scene()
    mesh = bpy.data.meshes.new("Wire")
    mesh.from_pydata([(0, 0, 0), (1, 0, 0), (1, 1, 0)], [(0, 1), (1, 2)], [])
    wire = _support.link(bpy.data.objects.new("Wire", mesh))
    _expect_value_error([_support.cube_object("Box"), wire], "'Wire'", "no faces")


def test_mirrored_object_stays_solid():
    _support.clear_scene()
    box = _support.cube_object("Mirrored")
    box.location = (0.3, 0.2, 0.1)
    box.scale = (-1.0, 0.5, 1.0)
    faces = mesh_export.world_faces(box, _depsgraph())
    q = faces.quads
    triangles = np.concatenate([faces.triangles.reshape(-1, 3), q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
    a, b, c = (faces.vertices[triangles[:, i]] for i in range(3))
    signed_volume = np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6
    check(abs(signed_volume - 4.0) < 1e-6, f"signed volume of the exported mirrored box {signed_volume}")
    exported = mesh_export.export_objects([box], _depsgraph())
    solid = native.load().scan_convert(exported.meshes, 0.05)
    inside = solid.sample(np.array([[0.3, 0.2, 0.1]]))[0]
    volume = solid.volume()
    print(f"     mirrored 2 x 1 x 2 box: phi(centre) {inside:.3f}, volume {volume:.4f} m3 (expected 4)")
    check(inside < 0, f"centre of a mirrored box reads {inside}")
    check(abs(volume - 4.0) < 0.04, f"mirrored box volume {volume}")


def test_operator_errors_do_not_crash():
    snow_buildup.register()
    try:
        _support.clear_scene()
        _support.select_only([])
        for objects, fragment in (([], "no mesh objects"), (list(_camera_and_empty()), "'Cam'")):
            _support.select_only(objects)
            try:
                bpy.ops.snow_buildup.convert_selected(filepath="/tmp/never_written.vdb")
            except RuntimeError as error:
                check(fragment in str(error), f"{fragment!r} not in {error}")
            else:
                raise AssertionError("the operator succeeded on a selection with no mesh")
        check(not os.path.exists("/tmp/never_written.vdb"), "a file was written")
    finally:
        snow_buildup.unregister()


_support.run(
    test_non_mesh_objects_are_skipped_with_a_warning,
    test_empty_selection_raises,
    test_only_non_meshes_raises_naming_them,
    test_mesh_without_faces_raises_naming_it,
    test_mirrored_object_stays_solid,
    test_operator_errors_do_not_crash,
)
