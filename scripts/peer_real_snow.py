"""Peer benchmark: Blender's bundled "Real Snow" add-on and Snow Buildup on the same scene, same process.

    blender --background --factory-startup --python scripts/peer_real_snow.py -- \
        --out DIR --scene bunny|slab [--frames N] [--height H] [--spacing S] [--margin M] [--only real|ours]

(``bench/peer.py``'s ``run`` starts this for every scene; PYTHONPATH must hold the build's python directory,
or the script finds ``<repo>/build/python`` itself.)

Scenes, built from Python geometry so both tools get the very same meshes (plain Blender mesh objects,
world-space vertices, identity matrices):

* ``bunny``: ``bench/bench.py``'s ``scene_fig10`` geometry (CGAL's bunny, 0.8 m high, on a 1.2 x 1.2 x 0.05 m
  plate, from ``bench.scan_model`` and ``snowbuild.scene.box_mesh``) and its settings (voxel 1.2/128 m, r = 0.10 m,
  -5 degC, the benchmark's snowfall per frame), 25 frames as the benchmark runs it.
* ``slab``: ``tests/test_buildup.py::test_sheltered_ground_under_a_slab_gets_almost_no_snow``: a 2.8 x
  2.8 x 0.2 m ground slab (top at z = 0), four 0.1 x 0.1 x 0.5 m legs at (+-0.6, +-0.6) and a 1.5 x 1.5 x
  0.1 m slab on them (z 0.5..0.6), with the test's settings: voxel 0.025 m, r = 0.03 m, 0.02 m/frame, -5
  degC, seed 4, 5 frames.

The two tools, each through its own operator, timed by wall clock (time.perf_counter) around the
operator call plus the depsgraph evaluation of the snow objects it leaves (both finish their meshes
there: Real Snow's Decimate + Subdivision modifiers, our Volume to Mesh modifier):

* Real Snow (``bpy.ops.snow.create``, ``scene.snow``): ``height`` chosen so that both tools put the same
  depth of snow on open ground: Real Snow's height is not the depth it makes, its layer on flat ground
  measures about a third of it (0.033 / 0.100 / 0.20 m for height 0.1 / 0.3 / 0.6 on the slab scene),
  so height = 3 x the open-ground depth our run measured (ours runs first), within Real Snow's range
  [0.1, 1] (its default is 0.3; ``--height`` overrides). ``coverage`` 100 % (its default); ``vertices``
  ("Selected Faces") off (its default: every upward face gets snow). Real Snow draws its particle seed
  from Python's ``random``: ``random.seed(0)`` first, so a run is repeatable.
* Ours (``bpy.ops.snow_buildup.accumulate``, ``scene.snow_buildup``) with the scene's settings into a fresh
  cache ``<out>/cache_<scene>`` (VDB writes included), on all cores, Output "Snow Layer", Gap 0 (the
  display offset would thicken the mesh by half a voxel; it is not a simulation setting).

Measurement, one method for both: vertical lines on a grid (``--spacing``), each intersected with every
snow object's evaluated world-space mesh and with every scene object (mathutils BVH trees, repeated
ray casts downward). Along a line, a crossing of an upward-facing surface enters a body and one of a
downward-facing surface leaves it, giving the line's intervals inside snow and inside the objects. Snow
depth of a column = length of (inside snow) minus (inside an object), within a height window:

* ``under_slab``: between the ground's top (z = 0) and the slab's underside (z = 0.5), over the slab's
  footprint shrunk by ``--margin`` (0.1 m) on every side, leaving out the columns through the legs;
  also reported for the middle +-0.35 m, the area the unit test checks (snow hopping in from the edges
  reaches ~10 r under).
* ``on_top``: above the slab's underside over the same footprint (slab) / above z = 0.02 over the bunny
  (columns whose top object is the bunny).
* ``open_ground``: above the ground's top (z = 0) over the test's strip x 0.95..1.1, y -0.3..0.3 (slab)
  / the plate's border ring at least 7 cm outside the bunny's bounding box and 5 cm inside the plate's
  edge (bunny).
* ``total_volume_m3``: the summed column depth x cell area over the whole scene: snow outside objects;
  ``below_ground_top_m3`` the part of it below z = 0 (hanging under the ground slab / plate or off its
  sides).

Each region reports ``depth_m`` (mean column depth, m), ``max_depth_m``, ``covered`` (fraction of the
columns with more than 1 cm of snow) and ``volume_m3`` (mean depth x region area).

Real Snow's snow objects are closed metaball surfaces that reach into the objects; the subtraction
leaves the part above them. Ours is measured on its Output "Snow + Objects" mesh (phi_D, re-meshed from
the same cache after the timing), minus the objects: the "Snow Layer" mesh the bake shows cannot hold a
layer thinner than about a voxel (its grid, phi_D minus phi_S, never goes negative at a voxel centre
there), so it would hide thin snow creeping under the slab; its numbers are kept as
``ours.snow_layer_mesh``. Cross-checks of the mesh method for ours: ``ours.levelset`` (phi_D and phi_S
sampled up each line from inside the ground, as the unit test does, and
``snowbuild.analysis.snow_depth_map``), and ``total_volume_m3`` against the sum of the frames'
``volume_added`` statistic (``ours.volume_added_m3``).

Writes ``<out>/peer_<scene>.json`` {scene, settings, real_snow: {...}, ours: {...}} and prints one line
starting with ``peer:``.
"""

import argparse
import json
import math
import os
import random
import sys
import time

import bpy
import numpy as np
from mathutils import Vector
from mathutils.bvhtree import BVHTree

HERE = os.path.dirname(os.path.abspath(__file__))
REPO = os.path.dirname(HERE)
for _path in (os.path.join(REPO, "build", "python"), os.path.join(REPO, "addon")):
    if os.path.isdir(_path) and _path not in sys.path:
        sys.path.append(_path)  # after PYTHONPATH: a build dir given there wins
# The benchmark tool (bench/bench.py, outside the shipped package) gives the bunny scene's geometry and
# settings; its modules import as top-level modules from bench/ itself.
sys.path.insert(0, os.path.join(REPO, "bench"))

import bench  # noqa: E402
import snowbuild  # noqa: E402
from snowbuild.analysis import snow_depth_map  # noqa: E402
from snowbuild.scene import box_mesh  # noqa: E402

# Real Snow's "height" is not the depth it gives: on flat open ground its layer measured 0.033, 0.100 and
# 0.20 m deep for height 0.1, 0.3 and 0.6 (this script, slab scene). Its height is set to 3 x the depth
# our run put on open ground, so that both put about the same depth there.
REAL_SNOW_DEPTH_PER_HEIGHT = 1.0 / 3.0
COVERED_DEPTH = 0.01  # m: a column "has snow" above this
GROUND_TOP = 0.0  # both scenes: the top of the ground slab / the bunny's plate
SLAB = dict(lo=(-0.75, -0.75, 0.5), hi=(0.75, 0.75, 0.6))
LEGS = [(x, y) for x in (-0.6, 0.6) for y in (-0.6, 0.6)]
LEG_HALF = 0.05


# ---- scenes ------------------------------------------------------------------------------------------

def _placed(size, lo):
    v, t, q = box_mesh(*size)
    return v + np.asarray(lo) + np.asarray(size) / 2, t, q


def scene_slab(_cache):
    parts = [("ground", _placed((2.8, 2.8, 0.2), (-1.4, -1.4, -0.2)))]
    parts += [(f"leg{i}", _placed((0.1, 0.1, 0.5), (x - LEG_HALF, y - LEG_HALF, 0.0)))
              for i, (x, y) in enumerate(LEGS)]
    size = np.subtract(SLAB["hi"], SLAB["lo"])
    parts.append(("slab", _placed(tuple(size), SLAB["lo"])))
    settings = dict(voxel_size=0.025, radius=0.03, snowfall=0.02, temperature=-5.0, seed=4)
    return parts, settings, 5


def scene_bunny(cache):
    v, t, q = bench.scan_model("data/meshes/bunny00.off", cache, 0.8)
    pv, pt, pq = box_mesh(1.2, 1.2, 0.05)
    parts = [("bunny", (v, t, q)), ("plane", (pv + [0.0, 0.0, -0.025], pt, pq))]
    _, settings, _ = bench.scene_fig10(cache)  # the benchmark's own settings (the same geometry as above)
    return parts, dict(settings), 25


SCENES = {"slab": scene_slab, "bunny": scene_bunny}


def make_objects(parts):
    objects = []
    for name, (v, t, q) in parts:
        mesh = bpy.data.meshes.new(name)
        corners = np.concatenate([np.asarray(t, np.int32).ravel(), np.asarray(q, np.int32).ravel()])
        total = np.concatenate([np.full(len(t), 3), np.full(len(q), 4)]).astype(np.int32)
        mesh.vertices.add(len(v))
        mesh.vertices.foreach_set("co", np.asarray(v, np.float32).ravel())
        mesh.loops.add(len(corners))
        mesh.loops.foreach_set("vertex_index", corners.astype(np.int32))
        mesh.polygons.add(len(total))
        mesh.polygons.foreach_set("loop_start", (np.cumsum(total) - total).astype(np.int32))
        mesh.polygons.foreach_set("loop_total", total)
        mesh.update(calc_edges=True)
        mesh.validate()
        ob = bpy.data.objects.new(name, mesh)
        bpy.context.scene.collection.objects.link(ob)
        objects.append(ob)
    return objects


def clear_scene():
    for ob in list(bpy.data.objects):
        bpy.data.objects.remove(ob)
    for blocks in (bpy.data.meshes, bpy.data.materials, bpy.data.volumes, bpy.data.metaballs):
        for block in list(blocks):
            blocks.remove(block)


def select_only(objects):
    for ob in bpy.context.view_layer.objects:
        ob.select_set(False)
    for ob in objects:
        ob.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]


# ---- measuring: vertical lines through evaluated meshes ----------------------------------------------

class Body:
    """The evaluated world-space faces of one object, as a BVH tree."""

    def __init__(self, ob, depsgraph):
        ob_eval = ob.evaluated_get(depsgraph)
        mesh = ob_eval.to_mesh()
        try:
            matrix = ob_eval.matrix_world.copy()
            verts = [matrix @ v.co for v in mesh.vertices]
            polys = [tuple(p.vertices) for p in mesh.polygons]
        finally:
            ob_eval.to_mesh_clear()
        self.name = ob.name
        self.faces = len(polys)
        self.tree = BVHTree.FromPolygons(verts, polys, all_triangles=False, epsilon=0.0) if polys else None
        pts = np.array([tuple(v) for v in verts]) if verts else np.zeros((0, 3))
        self.lo, self.hi = (pts.min(0), pts.max(0)) if len(pts) else (None, None)

    def intervals(self, x, y, z_top, z_bottom):
        """Sorted [(z_low, z_high)] of the vertical line at (x, y) inside this body."""
        if self.tree is None or not (self.lo[0] <= x <= self.hi[0] and self.lo[1] <= y <= self.hi[1]):
            return []
        down = Vector((0.0, 0.0, -1.0))
        origin = Vector((x, y, z_top))
        out, entered = [], None
        for _ in range(10000):
            hit, normal, _index, _dist = self.tree.ray_cast(origin, down, origin.z - z_bottom)
            if hit is None:
                break
            if normal.z > 0.0 and entered is None:  # an upward-facing surface: going down, we enter
                entered = hit.z
            elif normal.z < 0.0 and entered is not None:  # a downward-facing one: we leave
                out.append((hit.z, entered))
                entered = None
            origin = Vector((x, y, hit.z - 1e-6))
        return out[::-1]


def union(intervals):
    merged = []
    for lo, hi in sorted(intervals):
        if merged and lo <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], hi)
        else:
            merged.append([lo, hi])
    return merged


def length_outside(snow, solid, lo, hi):
    """Length of (snow minus solid) within [lo, hi]; both are merged interval lists."""
    total = 0.0
    for a, b in snow:
        a, b = max(a, lo), min(b, hi)
        if b <= a:
            continue
        covered = sum(max(0.0, min(b, d) - max(a, c)) for c, d in solid)
        total += (b - a) - covered
    return total


def lattice(extent, spacing, shift):
    """Cell centres k * spacing + spacing / 2 within ``extent``, on one lattice whatever the extent (so both
    tools are measured on the same lines), moved off the boxes' edges by a small odd fraction of a cell
    so that no line runs along an edge."""
    k = np.arange(math.floor(extent[0] / spacing), math.ceil(extent[1] / spacing))
    return (k + 0.5 + 0.137 * shift) * spacing


class Columns:
    """Snow and object intervals of every vertical line of a grid."""

    def __init__(self, snow_bodies, solid_bodies, x_range, y_range, spacing, z_top, z_bottom):
        self.xs, self.ys = lattice(x_range, spacing, 0.29), lattice(y_range, spacing, 0.61)
        self.spacing = spacing
        self.cell = spacing * spacing
        self.snow, self.solid = {}, {}
        for x in self.xs:
            for y in self.ys:
                self.snow[x, y] = union([i for b in snow_bodies for i in b.intervals(x, y, z_top, z_bottom)])
                self.solid[x, y] = union([i for b in solid_bodies for i in b.intervals(x, y, z_top, z_bottom)])

    def region(self, keep, lo=-math.inf, hi=math.inf):
        """Depth statistics over the columns (x, y, solid intervals) -> keep(...) true, window [lo, hi]."""
        depths = [length_outside(self.snow[k], self.solid[k], lo, hi) for k in self.snow
                  if keep(k[0], k[1], self.solid[k])]
        if not depths:
            return None
        d = np.array(depths)
        return {"columns": int(len(d)), "depth_m": float(d.mean()), "max_depth_m": float(d.max()),
                "covered": float((d > COVERED_DEPTH).mean()), "volume_m3": float(d.sum() * self.cell),
                "area_m2": float(len(d) * self.cell)}

    def total_volume(self, lo=-math.inf, hi=math.inf):
        return self.cell * float(sum(length_outside(self.snow[k], self.solid[k], lo, hi) for k in self.snow))


def inside_any(solid, z):
    return any(a <= z <= b for a, b in solid)


def top_of(solid):
    return solid[-1][1] if solid else -math.inf


def measure(scene, snow_objects, scene_objects, spacing, margin):
    depsgraph = bpy.context.evaluated_depsgraph_get()
    snow = [Body(ob, depsgraph) for ob in snow_objects]
    solid = [Body(ob, depsgraph) for ob in scene_objects]
    start = time.perf_counter()
    out = {"snow_objects": {b.name: b.faces for b in snow}}
    # The grid spans every object and every snow body (snow may spill over the ground's edge).
    lo = np.min([b.lo for b in snow + solid if b.lo is not None], axis=0) - spacing
    hi = np.max([b.hi for b in snow + solid if b.hi is not None], axis=0) + spacing
    cols = Columns(snow, solid, (lo[0], hi[0]), (lo[1], hi[1]), spacing, hi[2] + 1.0, lo[2] - 1.0)
    if scene == "slab":
        (x0, y0, z0), (x1, y1, _) = SLAB["lo"], SLAB["hi"]

        def footprint(m):
            return lambda x, y, s: (x0 + m <= x <= x1 - m and y0 + m <= y <= y1 - m and not inside_any(s, z0 / 2))

        def middle(x, y, s):
            return abs(x) <= 0.35 and abs(y) <= 0.35

        out["under_slab"] = cols.region(footprint(margin), lo=GROUND_TOP, hi=z0)
        out["under_slab_middle"] = cols.region(middle, lo=GROUND_TOP, hi=z0)
        out["on_top"] = cols.region(footprint(margin), lo=z0)
        out["open_ground"] = cols.region(lambda x, y, s: 0.95 <= x <= 1.1 and abs(y) <= 0.3, lo=GROUND_TOP)
    else:
        bunny = next(b for b in solid if b.name == "bunny")
        (bx0, by0, _), (bx1, by1, _) = bunny.lo, bunny.hi

        def ring(x, y, s):
            inner = (bx0 - 0.07 <= x <= bx1 + 0.07) and (by0 - 0.07 <= y <= by1 + 0.07)
            return abs(x) <= 0.55 and abs(y) <= 0.55 and not inner

        out["under_slab"] = out["under_slab_middle"] = None
        out["on_top"] = cols.region(lambda x, y, s: top_of(s) > 0.02, lo=0.02)
        out["open_ground"] = cols.region(ring, lo=GROUND_TOP)
    out["total_volume_m3"] = cols.total_volume()
    # Snow below the ground's top face: hanging under the ground slab / the bunny's plate, or off its sides.
    out["below_ground_top_m3"] = cols.total_volume(hi=GROUND_TOP)
    out["columns"] = int(len(cols.snow))
    out["spacing_m"] = spacing
    out["measure_seconds"] = time.perf_counter() - start
    return out


def levelset_check(scene, cache_dir, frame, spacing, margin, bunny_box=None):
    """Our numbers straight from the level sets of the last cached frame, no mesh: the unit test's way.

    Under the slab, phi_D and phi_S are sampled up the vertical line from inside the ground (1 mm steps)
    and the depth is the height where phi_D turns positive minus the one where phi_S does; elsewhere
    snowbuild.analysis.snow_depth_map (top of phi_D minus top of phi_S, seen from above). The columns
    are the mesh method's cell centres (legs left out).
    """
    grids, _ = snowbuild.read_vdb(os.path.join(cache_dir, f"snow_{frame:04d}.vdb"))
    surface, solid = grids["surface"], grids["solid"]
    dx = surface.voxel_size

    def centres(lo, hi):
        xs = lattice((lo, hi), spacing, 0.29)
        return xs[(xs >= lo) & (xs <= hi)]

    if scene != "slab":  # the mesh method's open-ground ring around the bunny
        xs = lattice((-0.55, 0.55), spacing, 0.29)
        ys = lattice((-0.55, 0.55), spacing, 0.61)
        depth = snow_depth_map(surface, solid, xs, ys, (-0.1, 1.0), dx / 4)
        (bx0, by0), (bx1, by1) = bunny_box
        gx, gy = np.meshgrid(xs, ys, indexing="xy")
        ring = ~((bx0 - 0.07 <= gx) & (gx <= bx1 + 0.07) & (by0 - 0.07 <= gy) & (gy <= by1 + 0.07))
        return {"open_ground_depth_m": float(depth[ring].mean())}
    (x0, _, z0), (x1, _, z1) = SLAB["lo"], SLAB["hi"]
    zs = np.arange(-0.05, z0 - 0.05, 0.001)

    def first_outside(grid, x, y):
        phi = grid.sample(np.c_[np.full_like(zs, x), np.full_like(zs, y), zs])
        return float(zs[np.argmax(phi > 0)])

    def depths(xs):
        return np.array([first_outside(surface, x, y) - first_outside(solid, x, y) for x in xs for y in xs
                         if not any(abs(x - lx) <= LEG_HALF and abs(y - ly) <= LEG_HALF for lx, ly in LEGS)])

    under = depths(centres(x0 + margin, x1 - margin))
    middle = depths(centres(-0.35, 0.35))
    foot = centres(x0 + margin, x1 - margin)
    on_top = snow_depth_map(surface, solid, foot, foot, (z0 + 0.05, z1 + 0.6), dx / 4)
    ground = snow_depth_map(surface, solid, centres(0.95, 1.1), centres(-0.3, 0.3), (-0.1, z0 - 0.05), dx / 4)
    return {"under_slab_depth_m": float(under.mean()), "under_slab_max_m": float(under.max()),
            "under_slab_covered": float((under > COVERED_DEPTH).mean()),
            "under_slab_middle_depth_m": float(middle.mean()), "on_top_depth_m": float(on_top.mean()),
            "open_ground_depth_m": float(ground.mean())}


# ---- the two tools -----------------------------------------------------------------------------------

def run_real_snow(objects, height):
    import addon_utils

    addon_utils.enable("real_snow", default_set=False, handle_error=None)
    if not hasattr(bpy.types.Scene, "snow"):
        raise RuntimeError("the Real Snow add-on did not register scene.snow")
    scene = bpy.context.scene
    scene.snow.height = height
    scene.snow.coverage = 100
    scene.snow.vertices = False
    settings = {"height": scene.snow.height, "coverage": scene.snow.coverage, "selected_faces": scene.snow.vertices,
                "python_random_seed": 0}
    select_only(objects)
    before = set(bpy.data.objects)
    random.seed(0)
    start = time.perf_counter()
    result = bpy.ops.snow.create()
    operator_seconds = time.perf_counter() - start
    snow_objects = [ob for ob in bpy.data.objects if ob not in before and ob.type == "MESH"]
    depsgraph = bpy.context.evaluated_depsgraph_get()
    faces = 0
    for ob in snow_objects:  # evaluate the Decimate + Subdivision modifiers: the snow as it shows
        ob_eval = ob.evaluated_get(depsgraph)
        faces += len(ob_eval.to_mesh().polygons)
        ob_eval.to_mesh_clear()
    seconds = time.perf_counter() - start
    if result != {"FINISHED"} or not snow_objects:
        raise RuntimeError(f"snow.create returned {result} and made {len(snow_objects)} snow objects")
    return snow_objects, {"seconds": seconds, "operator_seconds": operator_seconds, "settings": settings,
                          "snow_faces": faces, "metaballs": metaball_count(objects, height),
                          "threads": 1}


def metaball_count(objects, height, coverage=100):
    """The number of metaballs Real Snow scatters: its add_particles() formula over the faces its
    delete_faces() keeps (normal at most pi/2 - 0.5 rad from straight up, i.e. n.z >= sin 0.5)."""
    total = 0
    for ob in objects:
        area = sum(poly.area for poly in ob.data.polygons if poly.normal.z >= math.sin(0.5))
        total += int(area * 50 * height ** -2 * (coverage / 100) ** 2)
    return total


def run_ours(objects, settings, frames, cache_dir):
    import snow_buildup
    from snow_buildup import baking, native

    if not hasattr(bpy.types.Scene, "snow_buildup"):
        snow_buildup.register()
    scene = bpy.context.scene
    p = scene.snow_buildup
    p.cache_directory = cache_dir
    os.makedirs(cache_dir, exist_ok=True)
    native.submodule("bake").free(cache_dir)
    for key, value in settings.items():
        setattr(p, key, value)
    p.frame_start, p.frame_end = 1, frames
    p.output, p.gap = "SNOW", 0.0
    used = baking.bake_settings(scene)
    select_only(objects)
    start = time.perf_counter()
    result = bpy.ops.snow_buildup.accumulate()
    bake_seconds = time.perf_counter() - start
    if result != {"FINISHED"} or p.mesh_object is None:
        raise RuntimeError(f"snow_buildup.accumulate returned {result} (mesh object {p.mesh_object})")
    scene.frame_set(frames)
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ob_eval = p.mesh_object.evaluated_get(depsgraph)
    faces = len(ob_eval.to_mesh().polygons)
    ob_eval.to_mesh_clear()
    seconds = time.perf_counter() - start
    stats = []
    for n in range(frames + 1):
        with open(os.path.join(cache_dir, f"snow_{n:04d}.json"), encoding="utf-8") as f:
            stats.append(json.load(f))
    # The engine's own share (scan conversion, frames, VDB writes); the rest is the add-on's export, the
    # scene objects and the Volume to Mesh evaluation.
    volume_added = sum(s["statistics"].get("volume_added", 0.0) for s in stats)
    engine_seconds = sum(v for s in stats for v in (s.get("timings") or {}).values() if isinstance(v, (int, float)))
    return [p.mesh_object], {"seconds": seconds, "operator_seconds": bake_seconds, "settings": used,
                             "snow_faces": faces, "frames": frames, "threads": os.cpu_count(),
                             "engine_seconds": engine_seconds, "volume_added_m3": volume_added, "cache": cache_dir,
                             "snowbuild_version": snowbuild.__version__,
                             # which build ran: the engine is rebuilt as its sources change
                             "engine_file": snowbuild._core.__file__,
                             "engine_built": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(
                                 os.path.getmtime(snowbuild._core.__file__)))}


def measure_surface_output(scene, objects, spacing, margin):
    """Our snow as Output "Snow + Objects" (phi_D, the engine's whole state) minus the objects.

    The "Snow Layer" mesh (grid 'snow' = phi_D minus phi_S) cannot hold a layer thinner than about a
    voxel: its samples at voxel centres never go negative there, so thin snow vanishes from it. phi_D
    keeps it, so this is the figure that counts all our snow (and the one reported).
    """
    from snow_buildup import baking

    p = bpy.context.scene.snow_buildup
    p.output = "SURFACE"  # re-meshes the other grid of the same frames; no re-bake
    baking.update_display(bpy.context.scene)
    try:
        return measure(scene, [p.mesh_object], objects, spacing, margin)
    finally:
        p.output = "SNOW"


def summary_fields(measured):
    def get(region, key="depth_m"):
        r = measured.get(region)
        return None if r is None else r[key]

    return {"under_slab_depth_m": get("under_slab"), "under_slab_covered": get("under_slab", "covered"),
            "under_slab_volume_m3": get("under_slab", "volume_m3"),
            "under_slab_middle_depth_m": get("under_slab_middle"),
            "on_top_depth_m": get("on_top"), "on_top_covered": get("on_top", "covered"),
            "open_ground_depth_m": get("open_ground"), "open_ground_covered": get("open_ground", "covered"),
            "total_volume_m3": measured["total_volume_m3"],
            "below_ground_top_m3": measured["below_ground_top_m3"],
            # under the slab as a fraction of open ground: 1 = no shelter at all, 0 = none gets under
            "under_slab_relative": (get("under_slab") / get("open_ground"))
            if get("under_slab") is not None and get("open_ground") else None}


def real_snow_height(given, ours, nominal):
    """(Real Snow height, how it was chosen): --height, else 3 x the depth ours put on open ground (else 3 x
    the nominal snowfall), within Real Snow's range [0.1, 1]."""
    if given is not None:
        return given, "--height"
    if ours is not None and ours.get("open_ground_depth_m"):
        depth, basis = ours["open_ground_depth_m"], "3 x ours' measured open-ground depth"
    else:
        depth, basis = nominal, "3 x the nominal depth (frames x snowfall)"
    return min(1.0, max(0.1, round(depth / REAL_SNOW_DEPTH_PER_HEIGHT, 3))), basis


def parse_args(argv=None):
    if argv is None:
        argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    p = argparse.ArgumentParser(prog="peer_real_snow.py", description=__doc__.splitlines()[0])
    p.add_argument("--out", required=True)
    p.add_argument("--scene", choices=sorted(SCENES), required=True)
    p.add_argument("--frames", type=int, help="our frames (default: bunny 25, slab 5)")
    p.add_argument("--height", type=float,
                   help="Real Snow height (default: 3 x the depth ours puts on open ground, in [0.1, 1])")
    p.add_argument("--spacing", type=float, help="measuring grid (m; default: slab 0.02, bunny 0.01)")
    p.add_argument("--margin", type=float, default=0.1, help="footprint shrink from the slab's edges (m)")
    p.add_argument("--cache", help="where the bunny mesh is extracted (default OUT/meshes)")
    p.add_argument("--only", choices=("real", "ours"), help="run one tool only")
    for key in ("voxel_size", "radius", "snowfall", "temperature"):
        p.add_argument("--" + key.replace("_", "-"), dest=key, type=float, help=f"our {key} (default: the scene's)")
    return p.parse_args(argv)


def run_peer(scene, out, frames=None, overrides=None, height=None, spacing=None, margin=0.1, only=None,
             cache=None):
    """Build ``scene`` in an emptied Blender scene, run both tools on it, measure; returns the record."""
    out = os.path.abspath(out)
    os.makedirs(out, exist_ok=True)
    clear_scene()
    parts, settings, default_frames = SCENES[scene](os.path.abspath(cache or os.path.join(out, "meshes")))
    settings.update({k: v for k, v in (overrides or {}).items() if v is not None})
    frames = frames if frames is not None else default_frames
    nominal = frames * settings["snowfall"]  # the depth of snow our engine lets fall on open flat ground
    spacing = spacing or (0.02 if scene == "slab" else 0.01)
    objects = make_objects(parts)
    first = np.asarray(parts[0][1][0])
    bunny_box = (first[:, :2].min(0), first[:, :2].max(0))
    record = {"scene": scene, "frames": frames, "settings": settings, "margin_m": margin,
              "nominal_depth_m": nominal,
              "objects": {ob.name: len(ob.data.polygons) for ob in objects},
              "blender": bpy.app.version_string, "covered_threshold_m": COVERED_DEPTH}
    for tool in ("ours", "real"):  # ours first: its open-ground depth sets Real Snow's height
        if only and only != tool:
            continue
        load = os.getloadavg()[0]  # other work on the machine skews both wall times
        if tool == "real":
            chosen, basis = real_snow_height(height, record.get("ours"), nominal)
            snow_objects, info = run_real_snow(objects, chosen)
            info["settings"]["height_from"] = basis
            key = "real_snow"
        else:
            snow_objects, info = run_ours(objects, settings, frames, os.path.join(out, f"cache_{scene}"))
            key = "ours"
        measured = measure(scene, snow_objects, objects, spacing, margin)
        if tool == "ours":
            info["snow_layer_mesh"] = measured
            measured = measure_surface_output(scene, objects, spacing, margin)
        info.update(summary_fields(measured))
        info["load_average_before"] = load
        info["measured"] = measured
        if tool == "ours":
            info["levelset"] = levelset_check(scene, info["cache"], frames, spacing, margin, bunny_box)
        for ob in snow_objects:  # out of the other tool's way
            ob.hide_set(True)
        record[key] = info
        print(f"peer: {scene} {key}: {info['seconds']:.2f} s, under slab {info['under_slab_depth_m']}, "
              f"on top {info['on_top_depth_m']}, open ground {info['open_ground_depth_m']}", flush=True)
    return record


def main(argv=None):
    args = parse_args(argv)
    overrides = {k: getattr(args, k) for k in ("voxel_size", "radius", "snowfall", "temperature")}
    record = run_peer(args.scene, args.out, args.frames, overrides, args.height, args.spacing, args.margin,
                      args.only, args.cache)
    path = os.path.join(os.path.abspath(args.out), f"peer_{args.scene}.json")
    with open(path, "w", encoding="utf-8") as f:
        json.dump(record, f, indent=1)
    r, o = record.get("real_snow"), record.get("ours")

    def fmt(v):
        return "–" if v is None else f"{v:.4f} m"

    line = f"peer: {args.scene}:"
    if r:
        line += f" Real Snow {r['seconds']:.2f} s, under slab {fmt(r['under_slab_depth_m'])};"
    if o:
        line += f" ours {o['seconds']:.2f} s, under slab {fmt(o['under_slab_depth_m'])};"
    if r and o:
        line += f" ours / Real Snow {o['seconds'] / r['seconds']:.1f}x time;"
    print(line + f" -> {path}", flush=True)


if __name__ == "__main__":
    try:
        main()
    except SystemExit:
        raise
    except BaseException:  # noqa: BLE001  Blender exits 0 after a script raises: say so with the status
        import traceback

        traceback.print_exc()
        sys.stderr.flush()
        sys.exit(1)
