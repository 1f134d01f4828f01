"""Demo scene: a ground plane, two spheres and a box, with a camera, a sun, the Snow settings and Cycles set
up for a small CPU render; saved as DIR/scene.blend, ready for the headless bake.

    blender --background --factory-startup --python scripts/demo_scene.py -- --out DIR [options]

Options: --voxel-size (0.02 m), --radius (0.04 m), --snowfall (0.012 m per frame), --frames (16),
--temperature (-5), --resolution (320x240), --samples (16). The scene's objects are selected and its Snow
cache is //snow_cache/, so the bake is

    blender -b DIR/scene.blend --python-expr "import snow_buildup.cli as c; c.main()" -- --save DIR/snow.blend

The add-on is taken from <repo>/addon and the engine from <repo>/build/python (or SNOWBUILD_PYTHONPATH).
Exits non-zero on any failure (Blender itself exits 0 after a script raises).
"""

import argparse
import math
import os
import sys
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
    parser.add_argument("--out", required=True, help="directory for scene.blend")
    parser.add_argument("--voxel-size", type=float, default=0.02, help="voxel edge in metres (0.02)")
    parser.add_argument("--radius", type=float, default=0.04, help="snow package radius in metres (0.04)")
    parser.add_argument("--snowfall", type=float, default=0.012, help="metres of snow per frame (0.012)")
    parser.add_argument("--frames", type=int, default=16, help="frames of snowfall (16)")
    parser.add_argument("--temperature", type=float, default=-5.0, help="degrees Celsius (-5)")
    parser.add_argument("--resolution", default="320x240", help="render size WxH (320x240)")
    parser.add_argument("--samples", type=int, default=16, help="Cycles samples (16)")
    args = parser.parse_args(argv)
    try:
        args.width, args.height = (int(n) for n in args.resolution.lower().split("x"))
    except ValueError:
        parser.error(f"--resolution must be WxH, e.g. 320x240; got {args.resolution!r}")
    if not (args.voxel_size > 0 and args.radius > 0 and args.snowfall >= 0 and args.frames >= 1
            and args.samples >= 1 and args.width > 0 and args.height > 0):
        parser.error("--voxel-size and --radius must be > 0, --snowfall >= 0, --frames and --samples >= 1")
    return args


def build_scene():
    """A 3 m ground plane, two spheres and a turned box; returns the three objects snow falls on."""
    import bpy

    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    bpy.ops.mesh.primitive_plane_add(size=3.0, location=(0.0, 0.0, 0.0))
    ground = _named(bpy.context.active_object, "Ground")
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.45, segments=32, ring_count=16, location=(-0.7, -0.3, 0.55))
    sphere = _named(bpy.context.active_object, "Sphere")
    bpy.ops.object.shade_smooth()
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.28, segments=32, ring_count=16, location=(0.2, 0.75, 0.28))
    small = _named(bpy.context.active_object, "Small Sphere")
    bpy.ops.object.shade_smooth()
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.65, -0.35, 0.25), rotation=(0.0, 0.0, math.radians(30)))
    box = _named(bpy.context.active_object, "Box")
    box.scale = (0.8, 0.5, 0.5)
    _colour(ground, "Ground", (0.25, 0.22, 0.18, 1.0))
    for ob, colour in ((sphere, (0.6, 0.1, 0.08, 1.0)), (small, (0.1, 0.25, 0.6, 1.0)), (box, (0.2, 0.45, 0.15, 1.0))):
        _colour(ob, ob.name, colour)
    objects = [ground, sphere, small, box]
    for ob in bpy.context.view_layer.objects:
        ob.select_set(ob in objects)
    return objects


def _named(ob, name):
    ob.name = ob.data.name = name
    return ob


def _colour(ob, name, rgba):
    import bpy

    material = bpy.data.materials.new(name)
    material.use_nodes = True
    material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = rgba
    material.diffuse_color = rgba
    ob.data.materials.append(material)


def camera_and_light(scene):
    import bpy

    camera = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    camera.location = (3.6, -3.6, 2.6)
    camera.rotation_euler = (math.radians(64), 0.0, math.radians(45))
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", "SUN"))
    sun.data.energy = 3.0
    sun.rotation_euler = (math.radians(40), math.radians(10), math.radians(30))
    for ob in (camera, sun):
        scene.collection.objects.link(ob)
    scene.camera = camera
    world = scene.world or bpy.data.worlds.new("World")
    scene.world = world
    world.use_nodes = True
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.45, 0.55, 0.7, 1.0)


def render_settings(scene, args):
    scene.render.engine = "CYCLES"
    scene.cycles.device = "CPU"
    scene.cycles.samples = args.samples
    scene.cycles.use_denoising = False  # denoising a 16-sample image costs more than it gives here
    scene.render.resolution_x, scene.render.resolution_y = args.width, args.height
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.frame_start, scene.frame_end = 1, args.frames
    scene.frame_current = args.frames


def snow_settings(scene, args):
    p = scene.snow_buildup
    p.cache_directory = "//snow_cache/"
    p.voxel_size, p.radius, p.snowfall, p.temperature = args.voxel_size, args.radius, args.snowfall, args.temperature
    p.frame_start, p.frame_end = 1, args.frames


def main():
    args = parse_args()
    setup_paths()
    import bpy

    import snow_buildup
    from snow_buildup import native

    snowbuild = native.load()
    snow_buildup.register()
    out = os.path.abspath(args.out)
    os.makedirs(out, exist_ok=True)
    blend_path = os.path.join(out, "scene.blend")
    scene = bpy.context.scene
    objects = build_scene()
    camera_and_light(scene)
    render_settings(scene, args)
    snow_settings(scene, args)
    bpy.context.preferences.filepaths.save_version = 0  # no scene.blend1
    bpy.ops.wm.save_as_mainfile(filepath=blend_path)
    print(f"demo_scene: snowbuild {snowbuild.__version__}; {len(objects)} objects "
          f"({', '.join(ob.name for ob in objects)}), voxel {args.voxel_size} m, {args.frames} frames of "
          f"{args.snowfall} m snowfall at {args.temperature} °C")
    print(f"demo_scene: wrote {blend_path}")


if __name__ == "__main__":
    try:
        main()
    except SystemExit:
        raise
    except BaseException:  # noqa: BLE001  (any failure must reach the exit code)
        traceback.print_exc()
        print("demo_scene: FAILED", file=sys.stderr)
        sys.exit(1)
