"""Demo: build a small scene, turn it into level sets with the Snow Buildup add-on, and save the result.

    blender --background --factory-startup --python scripts/demo_scene.py -- --out DIR [--voxel-size 0.05]

Writes DIR/scene_levelsets.vdb (grids surface, solid, snow) and DIR/demo.blend, which shows the file as a
Volume object and meshes its surface. The engine is taken from <repo>/build/python, or from the directory
in the SNOWBUILD_PYTHONPATH environment variable. Exits non-zero on any failure (Blender itself exits 0
after a script raises).
"""

import argparse
import math
import os
import sys
import time
import traceback

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def setup_paths():
    engine_dir = os.environ.get("SNOWBUILD_PYTHONPATH") or os.path.join(REPO, "build", "python")
    for path in (engine_dir, os.path.join(REPO, "addon")):
        if path not in sys.path:
            sys.path.insert(0, path)


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    parser = argparse.ArgumentParser(prog="demo_scene.py", description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="directory for scene_levelsets.vdb and demo.blend")
    parser.add_argument("--voxel-size", type=float, default=0.05, help="voxel edge in metres (0.05)")
    parser.add_argument("--half-width", type=float, default=3.0, help="narrow band half width in voxels (3)")
    args = parser.parse_args(argv)
    if not args.voxel_size > 0 or not args.half_width >= 1:
        parser.error("--voxel-size must be > 0 and --half-width >= 1")
    return args


def build_scene():
    """A ground plane, a subdivided sphere and a rotated, stretched box; returns the meshes to convert."""
    import bpy

    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    bpy.ops.mesh.primitive_plane_add(size=6.0, location=(0.0, 0.0, 0.0))
    ground = _named(bpy.context.active_object, "Ground")
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.6, segments=24, ring_count=12, location=(-1.0, -0.4, 0.7))
    sphere = _named(bpy.context.active_object, "Sphere")
    sphere.modifiers.new("Subdivision", "SUBSURF").levels = 2
    bpy.ops.object.shade_smooth()
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(1.1, 0.5, 0.45), rotation=(0.0, 0.0, math.radians(30)))
    box = _named(bpy.context.active_object, "Box")
    box.scale = (1.4, 0.7, 0.9)
    _camera_and_sun()
    meshes = [ground, sphere, box]
    for ob in bpy.context.view_layer.objects:
        ob.select_set(ob in meshes)
    return meshes


def _named(ob, name):
    ob.name = ob.data.name = name
    return ob


def _camera_and_sun():
    import bpy

    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.location = (6.5, -6.5, 4.5)
    camera.rotation_euler = (math.radians(65), 0.0, math.radians(45))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
    for ob in (camera, sun):
        bpy.context.scene.collection.objects.link(ob)
    bpy.context.scene.camera = camera


def main():
    args = parse_args()
    setup_paths()
    import bpy

    from snow_buildup import convert, native, scene_import

    snowbuild = native.load()
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    vdb_path = os.path.join(out, "scene_levelsets.vdb")
    blend_path = os.path.join(out, "demo.blend")

    meshes = build_scene()
    start = time.perf_counter()
    result = convert.convert_objects(meshes, bpy.context.evaluated_depsgraph_get(), args.voxel_size,
                                     args.half_width)
    seconds = time.perf_counter() - start
    for warning in result.warnings:
        print(f"demo_scene: warning: {warning}")
    convert.write_level_sets(vdb_path, result.grids, frame=0, voxel_size=args.voxel_size,
                             half_width=args.half_width)
    volume_object, mesher = scene_import.import_level_sets(vdb_path, name="Snow Level Sets", grid_name="surface")

    bpy.context.preferences.filepaths.save_version = 0  # no demo.blend1 from the second save
    bpy.ops.wm.save_as_mainfile(filepath=blend_path)
    # Saved next to the .blend, the VDB is referenced as "//scene_levelsets.vdb": the folder can move.
    bpy.ops.file.make_paths_relative()
    bpy.ops.wm.save_mainfile()

    solid = result.grids[0]
    print(f"demo_scene: snowbuild {snowbuild.__version__}; {len(meshes)} meshes -> level sets in {seconds:.2f} s "
          f"at {args.voxel_size} m voxels: {solid.active_voxel_count} active voxels, "
          f"solid volume {solid.volume():.3f} m3")
    print(f"demo_scene: wrote {vdb_path} (grids {', '.join(g.name for g in result.grids)})")
    print(f"demo_scene: wrote {blend_path} (objects '{volume_object.name}' and '{mesher.name}')")


if __name__ == "__main__":
    try:
        main()
    except SystemExit:
        raise
    except BaseException:  # noqa: BLE001  (any failure must reach the exit code)
        traceback.print_exc()
        print("demo_scene: FAILED", file=sys.stderr)
        sys.exit(1)
