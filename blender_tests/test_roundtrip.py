"""Evaluated, transformed mesh -> level set -> VDB -> Volume object -> Volume to Mesh, checked in world space.

The source is a cube with a Subdivision Surface modifier (which shrinks it well beyond a voxel, so an
unevaluated export would fail) under translation, rotation and non-uniform scale.
"""

import math
import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402
from mathutils import Euler, Matrix, Vector  # noqa: E402

from _support import check  # noqa: E402
from snow_buildup import convert, native, scene_import  # noqa: E402

DX = 0.05
HALF_WIDTH = 3.0
OUT = tempfile.mkdtemp(prefix="snow_roundtrip_")
PATH = os.path.join(OUT, "roundtrip.vdb")
state = {}


def _source():
    ob = _support.cube_object("Blob")
    subsurf = ob.modifiers.new("Subdivision", "SUBSURF")
    subsurf.levels = 2
    ob.matrix_world = Matrix.LocRotScale(
        Vector((1.5, -0.7, 0.4)), Euler((math.radians(30), math.radians(20), math.radians(45))),
        Vector((1.2, 0.6, 0.8)),
    )
    return ob


def _surface_samples(ob, count=300):
    """World-space (centre, outward normal) of evaluated faces, read through mathutils."""
    ob_eval = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ob_eval.to_mesh()
    try:
        matrix = ob_eval.matrix_world.copy()
        normal_matrix = matrix.to_3x3().inverted().transposed()
        step = max(1, len(mesh.polygons) // count)
        samples = [
            (tuple(matrix @ p.center), tuple((normal_matrix @ p.normal).normalized()))
            for p in list(mesh.polygons)[::step]
        ]
    finally:
        ob_eval.to_mesh_clear()
    return np.array([s[0] for s in samples]), np.array([s[1] for s in samples])


def _mesh_volume(ob):
    """Volume enclosed by the evaluated world-space triangles (divergence theorem)."""
    ob_eval = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
    mesh = ob_eval.to_mesh()
    try:
        mesh.calc_loop_triangles()
        matrix = ob_eval.matrix_world.copy()
        tris = [[matrix @ mesh.vertices[i].co for i in t.vertices] for t in mesh.loop_triangles]
    finally:
        ob_eval.to_mesh_clear()
    return sum(a.dot(b.cross(c)) for a, b, c in tris) / 6.0


def test_convert_evaluated_transformed_mesh():
    _support.clear_scene()
    ob = _source()
    raw = np.array([tuple(ob.matrix_world @ v.co) for v in ob.data.vertices])
    lo, hi = _support.world_bbox(ob)
    # The test only means something if the modifier moves the surface by much more than a voxel.
    check(np.min(raw.max(axis=0) - hi) > 2 * DX, f"subsurf changes the bbox too little: {raw.max(axis=0) - hi}")
    result = convert.convert_objects([ob], bpy.context.evaluated_depsgraph_get(), DX, HALF_WIDTH)
    check(result.warnings == [], f"warnings {result.warnings}")
    check([g.name for g in result.grids] == list(convert.GRID_NAMES), f"grids {[g.name for g in result.grids]}")
    state.update(ob=ob, solid=result.grids[0], grids=result.grids, bbox=(lo, hi))


def test_level_set_matches_world_geometry():
    ob, solid = state["ob"], state["solid"]
    centres, normals = _surface_samples(ob)
    d = 1.5 * DX  # inside the 3-voxel band
    outside = solid.sample(centres + d * normals).astype(np.float64)
    inside = solid.sample(centres - d * normals).astype(np.float64)
    on_surface = solid.sample(centres).astype(np.float64)
    errors = np.concatenate([outside - d, inside + d, on_surface])
    print(f"     {len(centres)} faces: phi at +/-{d / DX:g} voxel and 0 off the surface, max error "
          f"{np.abs(errors).max() / DX:.3f} voxel, mean {np.abs(errors).mean() / DX:.3f} voxel")
    check(np.all(outside > 0) and np.all(inside < 0), "a point off the surface has the wrong sign")
    check(np.abs(errors).max() < 0.5 * DX, f"distance error {np.abs(errors).max()} m exceeds half a voxel")
    centre = np.array([tuple(ob.matrix_world.translation)])
    far = centre + np.array([[3.0, 0.0, 0.0]])
    check(solid.sample(centre)[0] < 0 and solid.sample(far)[0] > 0, "centre/far point sign")
    mesh_volume, ls_volume = _mesh_volume(ob), solid.volume()
    print(f"     volume: mesh {mesh_volume:.4f} m3, level set {ls_volume:.4f} m3 "
          f"({100 * (ls_volume / mesh_volume - 1):+.2f} %)")
    check(abs(ls_volume / mesh_volume - 1) < 0.01, "level set volume differs from the mesh's by over 1 %")


def test_vdb_file_round_trip():
    convert.write_level_sets(PATH, state["grids"], frame=0, voxel_size=DX, half_width=HALF_WIDTH)
    grids, metadata = native.load().read_vdb(PATH)
    check(sorted(grids) == sorted(convert.GRID_NAMES), f"grids in file: {sorted(grids)}")
    check(metadata.get("frame") == 0 and abs(metadata.get("voxel_size", 0) - DX) < 1e-9, f"metadata {metadata}")
    check(metadata.get("half_width") == HALF_WIDTH, f"metadata {metadata}")
    check(metadata.get("snowbuild_version") == native.load().__version__, f"metadata {metadata}")
    points = np.random.default_rng(1).uniform(-1, 1, (500, 3)) + np.array(state["ob"].matrix_world.translation)
    diff = np.abs(grids["solid"].sample(points) - state["solid"].sample(points)).max()
    check(diff == 0.0, f"read-back solid differs by {diff}")


def _evaluated_world_points(ob):
    points = _support.world_vertices(ob)
    check(len(points) > 100, f"'{ob.name}' meshes to only {len(points)} vertices")
    return points


def test_volume_to_mesh_matches_source_bbox():
    volume_object, mesher = scene_import.import_level_sets(PATH, name="Roundtrip", grid_name="solid")
    check(volume_object.type == "VOLUME" and mesher.type == "MESH", "object types")
    check((Vector(volume_object.location) + Vector((DX / 2,) * 3)).length < 1e-6,
          f"volume object at {tuple(volume_object.location)}, expected -dx/2 on every axis")
    points = _evaluated_world_points(mesher)
    lo, hi = state["bbox"]
    d_lo, d_hi = points.min(axis=0) - lo, points.max(axis=0) - hi
    shift = (d_lo + d_hi) / 2
    print(f"     bbox min diff {np.round(d_lo / DX, 3)} voxel, max diff {np.round(d_hi / DX, 3)} voxel, "
          f"centre shift {np.round(shift / DX, 3)} voxel")
    check(np.all(np.abs(d_lo) < DX) and np.all(np.abs(d_hi) < DX), "bbox differs by a voxel or more")
    # Blender's uncorrected half-voxel offset would show as a 0.5-voxel shift of the bbox centre.
    check(np.all(np.abs(shift) < 0.1 * DX), f"bbox centre shifted by {shift / DX} voxel")
    native_points = state["solid"].to_mesh()[0].astype(np.float64)
    gap = max(np.abs(points.min(axis=0) - native_points.min(axis=0)).max(),
              np.abs(points.max(axis=0) - native_points.max(axis=0)).max())
    print(f"     Blender mesh vs snowbuild to_mesh bbox: {gap / DX:.2e} voxel, "
          f"{len(points)} vs {len(native_points)} vertices")
    check(gap < 1e-3 * DX, f"Blender's mesh and the engine's mesh differ by {gap} m")


def test_surface_grid_meshes_too():
    _, mesher = scene_import.import_level_sets(PATH, name="Roundtrip surface", grid_name="surface")
    lo, hi = state["bbox"]
    points = _evaluated_world_points(mesher)
    check(np.abs(points.min(axis=0) - lo).max() < DX and np.abs(points.max(axis=0) - hi).max() < DX, "surface")


try:
    _support.run(
        test_convert_evaluated_transformed_mesh,
        test_level_set_matches_world_geometry,
        test_vdb_file_round_trip,
        test_volume_to_mesh_matches_source_bbox,
        test_surface_grid_meshes_too,
    )
finally:
    shutil.rmtree(OUT, ignore_errors=True)
