"""Accumulate Snow in --background: frames on disk, file k at scene frame k, growth, alignment, no z-fighting,
the snow material, locking, Start offset, re-baking without stale grids, and Free."""

import os
import shutil
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from mathutils.bvhtree import BVHTree  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import baking, native, scene_import, settings_table  # noqa: E402

DX = 0.06
SOLIDIFY_VOXELS = 3.0  # the thickness the engine gives an open mesh (scan_convert's solidify_thickness)
FRAMES = 4
TMP = tempfile.mkdtemp(prefix="snow_bake_")
CACHE = os.path.join(TMP, "cache")
state = {}


def _props():
    return bpy.context.scene.snow_buildup


def _files(directory=CACHE):
    return sorted(os.listdir(directory))


def _engine_grid(frame, grid="snow", directory=CACHE):
    grids, _ = native.load().read_vdb(os.path.join(directory, f"snow_{frame:04d}.vdb"))
    return grids[grid]


def _snow_points(frame):
    return _support.evaluated_points(_props().mesh_object, frame)


def test_settings_table_matches_engine():
    engine = native.load().BuildupSettings().to_dict()
    names = set(baking.engine_setting_names())
    for s in settings_table.SETTINGS:
        if s.name in engine:
            got = settings_table.engine_value(s, s.default)
            check(got == engine[s.name], f"{s.name}: panel default {got!r}, engine default {engine[s.name]!r}")
        check(hasattr(_props(), s.name), f"no scene property {s.name}")
    shown = [s.name for s in baking.visible_settings()]
    print(f"     panel shows {len(shown)} engine settings; engine-only (defaults kept): "
          f"{sorted(names - set(shown) - {'frames'})}")
    check({"voxel_size", "temperature", "radius", "snowfall", "terminal_speed", "seed"} <= set(shown), f"{shown}")
    # An engine without wind: the wind rows disappear from the panel and from the settings dict.
    still_air = names - {"wind_speed", "wind_direction", "wind_resolution", "flutter"}
    check(not [s for s in settings_table.available(still_air) if s.section == "WIND"], "wind rows shown")
    values = {s.name: s.default for s in settings_table.SETTINGS}
    check("wind_speed" not in settings_table.engine_settings(values, still_air, 3), "wind in the settings dict")
    # Degrees on [0, 360) reach the engine, however the angle was typed.
    row = settings_table.BY_NAME["wind_direction"]
    check(settings_table.engine_value(row, np.radians(-90.0)) == 270.0, "wind direction -90 degrees")


def test_background_bake_writes_frames():
    _support.snow_scene()
    camera = _support.link(bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam")))
    camera.select_set(True)  # not a mesh: skipped with a warning
    _support.configure(CACHE, voxel_size=DX, frame_end=FRAMES)
    start = time.perf_counter()
    result = bpy.ops.snow_buildup.accumulate("INVOKE_DEFAULT")  # --background: invoke goes to execute()
    seconds = time.perf_counter() - start
    check(result == {"FINISHED"}, f"operator returned {result}")
    want = [f"snow_{n:04d}.{ext}" for n in range(FRAMES + 1) for ext in ("json", "vdb")]
    check(_files() == want, f"cache holds {_files()}")
    print(f"     {FRAMES} frames + frame 0 of 3 objects at {DX} m voxels in {seconds:.2f} s; {len(want)} files")
    p = _props()
    check([item.object.name for item in p.objects] == ["Ground", "Sphere", "Box"], "remembered objects")
    check(p.volume_object.type == "VOLUME" and p.mesh_object.type == "MESH", "objects")
    for ob in (p.volume_object, p.mesh_object):
        check(ob.users_collection[0].name == scene_import.COLLECTION_NAME, f"{ob.name} collection")
    info = baking.cache_info(bpy.context.scene)
    check(info.complete and info.last_frame == FRAMES, f"{info}")
    # Repeat Last and the redo panel repeat REGISTER operators through execute(), the blocking bake, on
    # the UI thread; the bake is not one of them, and keeps its undo step. (A background Blender records
    # no operators, so the flags are what can be checked here.)
    options = bpy.types.SNOW_BUILDUP_OT_accumulate.bl_options
    check("REGISTER" not in options and "UNDO" in options, f"Accumulate Snow's bl_options {options}")


def test_scene_frame_k_reads_file_k():
    p = _props()
    p.gap = 0.0  # the mesh exactly at the level set, to compare with the engine's own meshing
    volume = p.volume_object.data
    print(f"     volume frame_start {volume.frame_start}, duration {volume.frame_duration}, "
          f"offset {volume.frame_offset}, mode {volume.sequence_mode}")
    for frame in range(0, FRAMES + 3):
        bpy.context.scene.frame_set(frame)
        grids = p.volume_object.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.grids
        grids.load()
        shown = min(frame, FRAMES)  # past the last frame the last one stays
        check(os.path.basename(grids.frame_filepath) == f"snow_{shown:04d}.vdb",
              f"scene frame {frame} reads {grids.frame_filepath}")
        engine = _engine_grid(shown).to_mesh()[0].astype(np.float64)
        points = _support.world_vertices(p.mesh_object)
        if frame == 0:
            check(len(points) == 0 and len(engine) == 0, f"frame 0 has {len(points)} snow vertices")
            continue
        gap = max(np.abs(points.min(0) - engine.min(0)).max(), np.abs(points.max(0) - engine.max(0)).max())
        check(len(points) == len(engine), f"frame {frame}: {len(points)} vertices, engine {len(engine)}")
        check(gap < 1e-3 * DX, f"frame {frame}: Blender's mesh is {gap} m off the engine's mesh of file {shown}")
    print(f"     scene frames 0-{FRAMES + 2} read files 0-{FRAMES} (then the last), meshes match the engine's")


def test_snow_grows_frame_to_frame():
    counts, tops, volumes = [], [], []
    for frame in range(1, FRAMES + 1):
        points = _snow_points(frame)
        counts.append(len(points))
        tops.append(points[:, 2].max())
        # surface - solid: the snow grid's own volume() also counts its zero-thickness band on bare objects.
        volumes.append(_engine_grid(frame, "surface").volume() - _engine_grid(frame, "solid").volume())
    print(f"     vertices {counts}, top z {np.round(tops, 3).tolist()}, snow volume m3 {np.round(volumes, 4).tolist()}")
    check(all(b > a for a, b in zip(volumes, volumes[1:])), f"snow volume does not grow: {volumes}")
    # Re-initializing near the peak may move it by a thousandth of a voxel either way.
    check(all(b >= a - 0.01 * DX for a, b in zip(tops, tops[1:])), f"snow top sinks: {tops}")
    check(counts[-1] > counts[0], f"vertex count {counts}")


def test_mesh_lines_up_with_the_source():
    p = _props()
    ground, sphere, box = (bpy.data.objects[n] for n in ("Ground", "Sphere", "Box"))
    p.output = "SURFACE"
    surface = _support.evaluated_points(p.mesh_object, 0)  # frame 0: snow + objects = the objects
    source = np.vstack([_support.world_vertices(ob) for ob in (ground, sphere, box)])
    lo, hi = surface.min(0), surface.max(0)
    d_lo, d_hi = lo - source.min(0), hi - source.max(0)
    print(f"     frame 0 surface mesh vs objects: bbox min {np.round(d_lo / DX, 3)} voxel, max "
          f"{np.round(d_hi / DX, 3)} voxel (z min: the ground's {SOLIDIFY_VOXELS:g}-voxel base)")
    check(np.all(np.abs(d_lo[:2]) < DX) and np.all(np.abs(d_hi) < DX), "surface mesh off the objects by a voxel")
    check(abs(d_lo[2] + SOLIDIFY_VOXELS * DX) < DX, f"ground base {d_lo[2]}")
    # The snow rests on the ground plane itself, not on a shell a voxel above it.
    p.output = "SNOW"
    snow = _snow_points(FRAMES)
    open_ground = snow[(np.hypot(snow[:, 0] + 0.15, snow[:, 1]) > 0.5) & (np.abs(snow[:, 0]) < 0.6)
                       & (np.abs(snow[:, 1]) < 0.6) & ~((snow[:, 0] > 0.25) & (snow[:, 1] > 0.15))]
    bottom = np.percentile(open_ground[:, 2], 1)
    print(f"     snow underside on open ground at z = {bottom / DX:+.3f} voxel (the plane is at 0)")
    check(abs(bottom) < 0.25 * DX, f"snow underside at {bottom} m, not on the ground")
    # Snow on the sphere's top is thinner than a voxel at this resolution: snow + objects shows it.
    p.output = "SURFACE"
    top = _snow_points(FRAMES)[:, 2].max() - (sphere.location.z + 0.3)
    print(f"     snow on the sphere's top: {100 * top:.1f} cm after {FRAMES} frames")
    check(top > 0.1 * DX, f"no snow on top of the sphere ({top} m)")
    p.output = "SNOW"


def _bvh(ob):
    points = _support.world_vertices(ob)
    ob_eval = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ob_eval.to_mesh()
    polygons = [tuple(poly.vertices) for poly in mesh.polygons]
    ob_eval.to_mesh_clear()
    return BVHTree.FromPolygons([tuple(v) for v in points], polygons)


def test_no_z_fighting_with_the_objects():
    """Snow-mesh vertices on an object's surface mean coincident faces: the gap moves them inside."""
    p = _props()
    trees = [_bvh(bpy.data.objects[n]) for n in ("Ground", "Sphere", "Box")]
    fractions = {}
    for output in ("SNOW", "SURFACE"):
        for gap in (0.0, 0.25):
            p.output, p.gap = output, gap
            points = _snow_points(FRAMES)
            d = np.array([min(t.find_nearest(tuple(q))[3] for t in trees) for q in points]) / DX
            fractions[output, gap] = (d < 0.05).mean()
    print("     snow-mesh vertices within 0.05 voxel of an object: " + ", ".join(
        f"{o.lower()} gap {g:g}: {100 * f:.1f} %" for (o, g), f in fractions.items()))
    for output in ("SNOW", "SURFACE"):
        # The scene must have coincident faces to fix: more than the gap may leave (9% of the surface
        # mesh's vertices since the deposits' first-order re-initialization, 25% of the snow mesh's).
        check(fractions[output, 0.0] > 0.05, f"{output}: the test scene has no coincident faces to fix")
        check(fractions[output, 0.25] < 0.05, f"{output}: {fractions[output, 0.25]:.3f} still on the objects")
    check(abs(p.mesh_object.modifiers[scene_import.GAP_MODIFIER].strength - 0.25 * DX) < 1e-7,
          "gap strength")


def test_material_and_smooth_shading():
    p = _props()
    p.output, p.gap = "SNOW", 0.25
    ob = p.mesh_object
    material = ob.data.materials[0]
    bsdf = next(n for n in material.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    color = list(bsdf.inputs["Base Color"].default_value)[:3]
    subsurface = bsdf.inputs["Subsurface"].default_value
    print(f"     material '{material.name}': base colour {np.round(color, 2).tolist()}, subsurface {subsurface}, "
          f"radius {list(np.round(bsdf.inputs['Subsurface Radius'].default_value, 2))}")
    check(min(color) > 0.9 and subsurface > 0, "not a white subsurface material")
    modifier = next(m for m in ob.modifiers if m.type == "VOLUME_TO_MESH")
    check(modifier.threshold == 0.0 and modifier.use_smooth_shade, "modifier settings")
    bpy.context.scene.frame_set(FRAMES)
    mesh = ob.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh()
    smooth = all(poly.use_smooth for poly in mesh.polygons)
    ob.evaluated_get(bpy.context.evaluated_depsgraph_get()).to_mesh_clear()
    check(smooth, "snow mesh not smooth shaded")


def test_settings_locked_while_baked():
    check(baking.is_locked(bpy.context.scene), "settings not locked with a full cache")
    p = _props()
    p.frame_end = FRAMES + 2  # more frames: the same cache can continue
    info = baking.cache_info(bpy.context.scene)
    check(info.resumable and not info.complete, f"{info}")
    p.frame_end = FRAMES


def test_rebake_shows_the_new_result():
    before = len(_snow_points(FRAMES))
    check(bpy.ops.snow_buildup.free() == {"FINISHED"}, "free")
    _support.select_only([bpy.data.objects[n] for n in ("Ground", "Sphere", "Box")])
    _props().snowfall = 0.06
    check(bpy.ops.snow_buildup.accumulate() == {"FINISHED"}, "second bake")
    after = _snow_points(FRAMES)
    engine = _engine_grid(FRAMES).to_mesh()[0]
    _props().gap = 0.0
    exact = _snow_points(FRAMES)
    print(f"     frame {FRAMES}: {before} vertices before, {len(after)} after re-baking with twice the snowfall "
          f"(engine {len(engine)})")
    check(len(after) != before, "the re-baked frame shows the old grid")
    check(len(exact) == len(engine) and np.abs(exact.max(0) - engine.max(0)).max() < 1e-3 * DX, "stale mesh")
    check(len(bpy.data.volumes) == 1, f"Volume datablocks {[v.name for v in bpy.data.volumes]}")


def test_start_frame_offsets_the_files():
    check(bpy.ops.snow_buildup.free() == {"FINISHED"}, "free")
    _support.select_only([bpy.data.objects[n] for n in ("Ground", "Sphere", "Box")])
    _support.configure(CACHE, voxel_size=DX, frame_start=11, frame_end=12)
    check(bpy.ops.snow_buildup.accumulate() == {"FINISHED"}, "bake")
    check(_files()[-1] == "snow_0002.vdb", f"files {_files()}")
    shown = {}
    for frame in (1, 10, 11, 12, 13):
        bpy.context.scene.frame_set(frame)
        grids = _props().volume_object.evaluated_get(bpy.context.evaluated_depsgraph_get()).data.grids
        grids.load()
        shown[frame] = os.path.basename(grids.frame_filepath)
    print(f"     Start 11: {shown}")
    check(shown == {1: "snow_0000.vdb", 10: "snow_0000.vdb", 11: "snow_0001.vdb", 12: "snow_0002.vdb",
                    13: "snow_0002.vdb"}, f"{shown}")


def test_the_playhead_follows_a_live_bake():
    scene = bpy.context.scene
    p = _props()
    Progress = native.submodule("bake").Progress
    scene.frame_current = p.frame_start
    baking.apply_progress(scene, [Progress("frame", 2, FRAMES)], shown=True)
    check(scene.frame_current == p.frame_start + 1, f"playhead at {scene.frame_current} after frame 2 landed")
    p.follow_bake = False
    baking.apply_progress(scene, [Progress("frame", 3, FRAMES)], shown=True)
    check(scene.frame_current == p.frame_start + 1, "the playhead moved with Show Latest Frame off")
    p.follow_bake = True
    scene.frame_current = p.frame_start


def test_free_removes_only_its_own_files():
    others = ["notes.txt", "snow_final.vdb", "snow_12.vdb", "snow_0001.vdb.bak"]
    for name in others:
        with open(os.path.join(CACHE, name), "w") as f:
            f.write("not the add-on's\n")
    check(bpy.ops.snow_buildup.free() == {"FINISHED"}, "free")
    check(_files() == sorted(others), f"left in the cache: {_files()}")
    p = _props()
    check(p.volume_object is None and p.mesh_object is None and len(p.objects) == 0, "objects left")
    check(not [o for o in bpy.data.objects if o.name.startswith("Snow")], "snow objects left")
    check(scene_import.COLLECTION_NAME not in bpy.data.collections, "an empty 'Snow Buildup' collection left")
    check(not baking.is_locked(bpy.context.scene), "still locked after Free")
    print(f"     Free left {len(others)} other files and deleted the snow objects")


def test_wind_settings_reach_the_engine():
    import json
    import math

    _support.select_only([bpy.data.objects[n] for n in ("Ground", "Sphere", "Box")])
    _support.configure(CACHE, voxel_size=0.08, radius=0.1, frame_start=1, frame_end=2, wind_speed=2.0,
                       wind_direction=math.radians(90.0), wind_resolution=16)
    start = time.perf_counter()
    check(bpy.ops.snow_buildup.accumulate() == {"FINISHED"}, "wind bake")
    with open(os.path.join(CACHE, "snow_0002.json")) as f:
        frame = json.load(f)
    settings, stats = frame["settings"], frame["statistics"]
    print(f"     wind bake, 2 frames in {time.perf_counter() - start:.2f} s: wind_speed {settings['wind_speed']}, "
          f"wind_direction {settings['wind_direction']}, wind_resolution {settings['wind_resolution']}; "
          f"frame 2 wind solved {stats.get('wind_solved')}, {stats.get('wind_iterations')} iterations")
    check((settings["wind_speed"], settings["wind_direction"], settings["wind_resolution"]) == (2.0, 90.0, 16),
          f"{settings}")
    check(bpy.ops.snow_buildup.free() == {"FINISHED"}, "free")


snow_buildup.register()
try:
    _support.run(
        test_settings_table_matches_engine,
        test_background_bake_writes_frames,
        test_scene_frame_k_reads_file_k,
        test_snow_grows_frame_to_frame,
        test_mesh_lines_up_with_the_source,
        test_no_z_fighting_with_the_objects,
        test_material_and_smooth_shading,
        test_settings_locked_while_baked,
        test_rebake_shows_the_new_result,
        test_start_frame_offsets_the_files,
        test_the_playhead_follows_a_live_bake,
        test_free_removes_only_its_own_files,
        test_wind_settings_reach_the_engine,
    )
finally:
    shutil.rmtree(TMP, ignore_errors=True)
