"""One open-mesh rule: the bake from Blender, *Convert Selected* and `snowbuild run` on the same scene (an
open ground plane, a sphere, a tilted open sheet and a box) scan-convert bit-identical solids."""

import json
import math
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import mesh_export, native  # noqa: E402

TMP = tempfile.mkdtemp(prefix="snow_one_solid_")
VOXEL, RADIUS = 0.05, 0.07


def _scene():
    ground, sphere, box = _support.snow_scene()
    bpy.ops.mesh.primitive_plane_add(size=0.6, location=(0.3, -0.3, 0.5), rotation=(math.radians(30), 0, 0))
    roof = bpy.context.active_object
    roof.name = "Roof"
    objects = [ground, sphere, box, roof]
    _support.select_only(objects)
    _support.configure("//snow_cache/", voxel_size=VOXEL, radius=RADIUS, frame_start=1, frame_end=1)
    return objects


def _blender_bake_solid():
    """Frame 0's solid of a bake by the add-on's headless command line, as a pipeline runs it."""
    blend = os.path.join(TMP, "scene.blend")
    bpy.context.preferences.filepaths.save_version = 0
    bpy.ops.wm.save_as_mainfile(filepath=blend)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([_support.build_python_dir(), _support.ADDON_DIR]))
    command = [bpy.app.binary_path, "-b", "--factory-startup", blend, "--python-expr",
               "import snow_buildup.cli as c; c.main()", "--", "--frames", "1-1"]
    run = subprocess.run(command, capture_output=True, text=True, timeout=120, env=env)
    check(run.returncode == 0 and "Traceback" not in run.stderr, f"exit {run.returncode}\n{run.stdout}\n{run.stderr}")
    return _solid(os.path.join(TMP, "snow_cache", "snow_0000.vdb"))


def _convert_selected_solid(half_width):
    path = os.path.join(TMP, "converted.vdb")
    bpy.ops.snow_buildup.convert_selected(filepath=path, voxel_size=VOXEL, half_width=half_width)
    return _solid(path)


def _command_line_solid(objects):
    """`snowbuild run` on a scene file whose objects are OBJ files of the same world-space faces."""
    entries = []
    depsgraph = bpy.context.evaluated_depsgraph_get()
    for ob in objects:
        faces = mesh_export.canonical(mesh_export.world_faces(ob, depsgraph))
        path = os.path.join(TMP, f"{ob.name}.obj")
        with open(path, "w") as out:
            # %.9g round-trips a float32 exactly, and the engine keeps float32 vertices.
            out.writelines(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in faces.vertices.astype(np.float32))
            for face in (*faces.triangles, *faces.quads):
                out.write("f " + " ".join(str(i + 1) for i in face) + "\n")
        entries.append({"name": ob.name, "mesh": path})
    scene_path = os.path.join(TMP, "scene.json")
    with open(scene_path, "w") as out:
        json.dump({"objects": entries, "settings": {"voxel_size": VOXEL, "radius": RADIUS}}, out)
    out_dir = os.path.join(TMP, "cli_out")
    env = dict(os.environ, PYTHONPATH=_support.build_python_dir())
    python = "/usr/bin/python3"  # Debian's, with numpy (PATH may list another one first)
    run = subprocess.run([python, "-m", "snowbuild", "run", scene_path, "--out", out_dir, "--frames", "1"],
                         capture_output=True, text=True, timeout=120, env=env)
    check(run.returncode == 0, f"snowbuild run: exit {run.returncode}\n{run.stdout}\n{run.stderr}")
    return _solid(os.path.join(out_dir, "snow_0000.vdb"))


def _solid(path):
    return native.load().read_vdb(path)[0]["solid"]


def _voxel_values(grid):
    """Every value of the grid's bounding box of active voxels, read at the voxel centres."""
    lo, hi = (np.array(c) for c in grid.bounds())
    axes = [np.arange(a, b + 0.5 * VOXEL, VOXEL) for a, b in zip(lo, hi)]
    points = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return grid.sample(points)


def test_same_solid_from_every_entry_point():
    snow_buildup.register()
    try:
        objects = _scene()
        baked = _blender_bake_solid()
        converted = _convert_selected_solid(baked.half_width)
        command_line = _command_line_solid(objects)
    finally:
        snow_buildup.unregister()
    reference = _voxel_values(baked)
    # The ground is open and solidified below its surface: the snow rests on the plane itself.
    ground_top = baked.sample(np.array([[0.6, -0.6, 0.0], [0.6, -0.6, 0.1]]))
    print(f"     bake: {baked.active_voxel_count} voxels, band {baked.half_width:g} voxels; phi at the ground's "
          f"surface and 0.1 m above: {np.round(ground_top, 4).tolist()}")
    check(np.allclose(ground_top, [0.0, 0.1], atol=0.1 * VOXEL), f"ground surface moved: {ground_top}")
    for name, grid in (("Convert Selected", converted), ("snowbuild run", command_line)):
        same_box = grid.bounds() == baked.bounds() and grid.active_voxel_count == baked.active_voxel_count
        differing = int(np.count_nonzero(_voxel_values(grid) != reference)) if same_box else -1
        print(f"     {name}: {grid.active_voxel_count} voxels, {differing} values differ from the bake's")
        check(same_box, f"{name}: bounds {grid.bounds()} / {grid.active_voxel_count} voxels differ from the "
                        f"bake's {baked.bounds()} / {baked.active_voxel_count}")
        check(differing == 0, f"{name}: {differing} voxel values differ from the bake's solid")


if __name__ == "__main__":
    _support.run(test_same_solid_from_every_entry_point)
