"""Object roles and face masks: Block Only and Ignore objects and a face mask are exported as the engine's
per-face flags, bake headless into snow that stays off them, and a role changed after the bake makes the
cache refuse a Resume (in the panel's operator and the headless CLI), naming the object."""

import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bmesh  # noqa: E402
import bpy  # noqa: E402
import numpy as np  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import baking, mesh_export, native  # noqa: E402

DX = 0.06
FRAMES = 2
TMP = tempfile.mkdtemp(prefix="snow_roles_")
BLEND = os.path.join(TMP, "roles.blend")


def _box(name, size, location):
    mesh = bpy.data.meshes.new(name)
    bm = bmesh.new()
    bmesh.ops.create_cube(bm, size=1.0)
    bmesh.ops.scale(bm, vec=size, verts=bm.verts)
    bm.to_mesh(mesh)
    bm.free()
    ob = _support.link(bpy.data.objects.new(name, mesh))
    ob.location = location
    return ob


def _scene():
    _support.clear_scene()
    ground = _box("Ground", (2.0, 2.0, 0.2), (0.0, 0.0, -0.1))
    canopy = _box("Canopy", (0.6, 0.6, 0.1), (-0.45, 0.45, 0.65))
    canopy.snow_buildup.role = "BLOCK"
    ghost = _box("Ghost", (0.4, 0.4, 0.4), (0.45, 0.45, 0.5))
    ghost.snow_buildup.role = "IGNORE"
    crate = _box("Crate", (0.4, 0.4, 0.3), (0.0, -0.45, 0.15))
    for polygon in crate.data.polygons:  # every face but the top one holds snow
        polygon.select = polygon.normal.z < 0.5
    crate.snow_buildup.stick_mask = "SELECTED"
    _support.select_only([ground, canopy, ghost, crate])
    bpy.context.view_layer.objects.active = crate
    return ground, canopy, ghost, crate


def _depsgraph():
    return bpy.context.evaluated_depsgraph_get()


def test_export_carries_roles_and_masks():
    objects = _scene()
    exported = mesh_export.export_objects(objects, _depsgraph())
    names = [m.name for m in exported.meshes]
    check(names == ["Ground", "Canopy", "Crate"], f"meshes {names}: the Ignore object must be left out")
    faces = {m.name: m.non_sticking_faces for m in exported.meshes}
    check(faces == {"Ground": 0, "Canopy": 6, "Crate": 1}, f"non-sticking faces {faces}")
    check([ob.name for ob in exported.objects] == ["Ground", "Canopy", "Ghost", "Crate"],
          "the Ignore object is remembered with the others")
    check('"Ghost","","ignore"' in exported.digest and '"Canopy",' in exported.digest, exported.digest)
    check('"Ground",' in exported.digest and '"receive"' in exported.digest, "the masked crate's role")


def test_vertex_group_mask():
    crate = bpy.data.objects["Crate"]
    crate.snow_buildup.stick_mask = "VERTEX_GROUP"
    crate.snow_buildup.vertex_group = "Snow"
    try:
        mesh_export.export_objects([crate], _depsgraph())
    except ValueError as error:
        check("object 'Crate'" in str(error) and "'Snow' is not one of its vertex groups" in str(error), str(error))
    else:
        raise AssertionError("a missing vertex group was not refused")
    group = crate.vertex_groups.new(name="Snow")
    low = [v.index for v in crate.data.vertices if v.co.z < 0]  # the bottom corners only
    group.add(low, 1.0, "REPLACE")
    exported = mesh_export.export_objects([crate], _depsgraph())
    # Only the bottom face has every corner in the group: the top and the four sides shed snow.
    check(exported.meshes[0].non_sticking_faces == 5, f"{exported.meshes[0].non_sticking_faces} faces")
    group.add([v.index for v in crate.data.vertices], 1.0, "REPLACE")
    check(mesh_export.export_objects([crate], _depsgraph()).meshes[0].non_sticking_faces == 0, "full group")
    crate.snow_buildup.stick_mask = "SELECTED"


def _top_depth(grids, x, y, half, z_lo, z_hi):
    """Mean depth of snow on the top found coming down over a square around (x, y)."""
    from snowbuild.analysis import top_surface_height

    xs, ys = np.linspace(x - half, x + half, 5), np.linspace(y - half, y + half, 5)
    snow = top_surface_height(grids["surface"], xs, ys, (z_lo, z_hi), 0.002)
    solid = top_surface_height(grids["solid"], xs, ys, (z_lo, z_hi), 0.002)
    return float(np.nanmean(snow - solid))


def test_bake_keeps_snow_off_block_and_masked_faces():
    _support.configure(os.path.join(TMP, "cache"), voxel_size=DX, radius=0.08, snowfall=0.04, frame_end=FRAMES)
    bpy.context.preferences.filepaths.save_version = 0
    bpy.ops.wm.save_as_mainfile(filepath=BLEND)  # as the scene stands before the bake: for the CLI below
    check(bpy.ops.snow_buildup.accumulate() == {"FINISHED"}, "bake")
    grids = native.load().read_vdb(os.path.join(TMP, "cache", f"snow_{FRAMES:04d}.vdb"))[0]
    canopy = _top_depth(grids, -0.45, 0.45, 0.15, 0.5, 1.0)
    crate = _top_depth(grids, 0.0, -0.45, 0.08, 0.2, 0.7)
    under_ghost = _top_depth(grids, 0.45, 0.45, 0.15, -0.1, 1.0)
    open_ground = _top_depth(grids, 0.55, -0.45, 0.15, -0.1, 0.3)  # 0.2 m beside the crate, nothing above
    print(f"     snow on: canopy top {canopy:.4f} m, crate top {crate:.4f} m, ground under the ignored "
          f"cube {under_ghost:.4f} m, open ground {open_ground:.4f} m")
    check(open_ground > 0.5 * 0.04 * FRAMES, f"open ground {open_ground}")
    check(canopy <= 0.25 * DX and crate <= 0.25 * DX, f"canopy {canopy}, crate {crate}")
    check(under_ghost > 0.5 * 0.04 * FRAMES, f"under the ignored cube {under_ghost}")
    check(baking.is_locked(bpy.context.scene), "the cache holds frames: the Object section is locked")


def test_a_role_change_refuses_the_resume():
    scene = bpy.context.scene
    scene.snow_buildup.frame_end = FRAMES + 1
    bpy.data.objects["Canopy"].snow_buildup.role = "RECEIVE"
    _support.expect_operator_error(lambda: bpy.ops.snow_buildup.accumulate(resume=True),
                                   "'Canopy' changed role (block in the cache, receive now)")
    bpy.data.objects["Canopy"].snow_buildup.role = "BLOCK"
    check(bpy.ops.snow_buildup.accumulate(resume=True) == {"FINISHED"}, "the same roles again resume")


def test_headless_cli_carries_roles():
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([_support.build_python_dir(), _support.ADDON_DIR]))
    command = [bpy.app.binary_path, "-b", "--factory-startup", BLEND, "--python-expr",
               "import snow_buildup.cli as c; c.main()", "--", "--frames", f"1-{FRAMES + 1}"]
    # The .blend was saved before the bake with these roles: the CLI resumes the same cache.
    run = subprocess.run(command, capture_output=True, text=True, timeout=60, env=env)
    check(run.returncode == 0 and "Traceback" not in run.stderr, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}")
    bpy.ops.wm.open_mainfile(filepath=BLEND)
    bpy.data.objects["Ghost"].snow_buildup.role = "RECEIVE"
    bpy.ops.wm.save_as_mainfile(filepath=BLEND)
    run = subprocess.run(command[:-1] + [f"1-{FRAMES + 2}"], capture_output=True, text=True, timeout=60, env=env)
    print(f"     {run.stderr.strip()}")
    check(run.returncode == 1 and "'Ghost' changed role (ignore in the cache, receive now)" in run.stderr,
          f"exit {run.returncode}\n{run.stdout}\n{run.stderr}")


snow_buildup.register()
if __name__ == "__main__":
    _support.run(test_export_carries_roles_and_masks, test_vertex_group_mask,
                 test_bake_keeps_snow_off_block_and_masked_faces, test_a_role_change_refuses_the_resume,
                 test_headless_cli_carries_roles)
