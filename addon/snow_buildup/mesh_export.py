"""Blender objects to the engine's world-space meshes, as the viewport shows them (modifiers applied)."""

from typing import NamedTuple

import numpy as np

from . import native

# Set on the objects scene_import makes, so that converting them again is never mistaken for scene geometry.
GENERATED_KEY = "snow_buildup_generated"


class Export(NamedTuple):
    meshes: list  # of snowbuild.Mesh
    warnings: list  # of str, one per skipped object
    objects: list = []  # the exported objects, in the order of meshes
    digest: str = ""  # snowbuild.scene.geometry_digest of the world-space meshes: a cache is of this geometry


class Faces(NamedTuple):
    """World-space vertices (N, 3) float64 and faces wound outward: triangles (M, 3) and quads (K, 4) int32."""
    vertices: np.ndarray
    triangles: np.ndarray
    quads: np.ndarray


def export_objects(objects, depsgraph, close_open=0.0):
    """World-space meshes of the mesh objects among ``objects``; others are skipped with a warning.

    With ``close_open`` > 0, a mesh with holes (a ground plane, a terrain) is given that thickness below
    its surface first (see solidify_down). Raises ValueError when nothing is left to convert, or when a
    mesh object has no faces.
    """
    snowbuild = native.load()
    meshes, warnings, exported, arrays = [], [], [], []
    for ob in objects:
        if ob.type != "MESH":
            warnings.append(f"skipped '{ob.name}' ({ob.type.lower()}): not a mesh object")
            continue
        if ob.get(GENERATED_KEY):
            warnings.append(f"skipped '{ob.name}': Snow Buildup made it from a level set")
            continue
        faces = world_faces(ob, depsgraph)
        if close_open > 0.0 and has_boundary(faces):
            faces = solidify_down(faces, close_open)
        faces = canonical(faces)
        meshes.append(snowbuild.Mesh(ob.name, faces.vertices, _or_none(faces.triangles), _or_none(faces.quads)))
        exported.append(ob)
        arrays.append((ob.name, *faces))
    if not meshes:
        skipped = f" ({'; '.join(warnings)})" if warnings else ""
        raise ValueError(f"no mesh objects to convert{skipped}; select at least one mesh object")
    digest = native.submodule("scene").geometry_digest(arrays)
    return Export(meshes, warnings, exported, digest)


def canonical(faces):
    """The same faces in one order: each starts at its lowest vertex index (winding kept), sorted.

    Blender may store the same geometry with faces in another order or starting at another corner from
    one session to the next (bmesh operators do); the engine's quad split and the cache's geometry check
    would see a different scene.
    """
    def ordered(a):
        if not len(a):
            return a
        k = a.shape[1]
        start = np.argmin(a, axis=1)[:, None]
        rolled = np.take_along_axis(a, (start + np.arange(k)) % k, axis=1)
        return np.ascontiguousarray(rolled[np.lexsort(rolled.T[::-1])])

    return Faces(faces.vertices, ordered(faces.triangles), ordered(faces.quads))


def _or_none(a):
    return a if len(a) else None


def world_mesh(ob, depsgraph):
    """The evaluated triangles of mesh object ``ob`` in world space, as a snowbuild.Mesh."""
    snowbuild = native.load()
    vertices, triangles = world_triangles(ob, depsgraph)
    return snowbuild.Mesh(ob.name, vertices, triangles)


def world_triangles(ob, depsgraph):
    """(vertices (N, 3) float64 in world space, triangles (M, 3) int32, wound outward) of ``ob``."""
    vertices, triangles, matrix = _evaluated_triangles(ob, depsgraph)
    _require_faces(ob, vertices, triangles)
    world = vertices @ matrix[:3, :3].T + matrix[:3, 3]
    if np.linalg.det(matrix[:3, :3]) < 0:
        # A mirroring transform turns the faces inside out; flip them so the normals point outward again.
        triangles = np.ascontiguousarray(triangles[:, ::-1])
    return world, triangles


def world_faces(ob, depsgraph):
    """Faces of ``ob`` in world space, quads kept as quads.

    Not Blender's loop triangles: the diagonal it picks for a quad whose diagonals are equally long (every
    quad of a UV sphere) varies from one Blender session to the next, and with it the geometry a cache is
    checked against. The engine splits quads itself, the same way every time. N-gons (rare) are the one
    place loop triangles are used.
    """
    ob_eval = ob.evaluated_get(depsgraph)
    mesh = ob_eval.to_mesh()
    try:
        vertices, triangles, quads = _mesh_faces(mesh)
        matrix = np.array(ob_eval.matrix_world, dtype=np.float64)
    finally:
        ob_eval.to_mesh_clear()
    _require_faces(ob, vertices, triangles, quads)
    world = vertices @ matrix[:3, :3].T + matrix[:3, 3]
    if np.linalg.det(matrix[:3, :3]) < 0:
        triangles, quads = (np.ascontiguousarray(a[:, ::-1]) for a in (triangles, quads))
    return Faces(world, triangles, quads)


def _require_faces(ob, vertices, *faces):
    if not any(len(f) for f in faces):
        raise ValueError(
            f"object '{ob.name}' has no faces after its modifiers ({len(vertices)} vertices); "
            "give it faces or leave it out of the selection"
        )


def _mesh_faces(mesh):
    """(vertices float64 (N, 3), triangles (M, 3), quads (K, 4)) of a mesh, in its own space."""
    # float32/int32 buffers match the RNA types, which keeps foreach_get on its fast path.
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    corners = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corners)
    start = np.empty(len(mesh.polygons), dtype=np.int32)
    total = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", start)
    mesh.polygons.foreach_get("loop_total", total)
    tris = [corners[start[total == 3][:, None] + np.arange(3)]]
    quads = corners[start[total == 4][:, None] + np.arange(4)]
    if (total > 4).any():
        mesh.calc_loop_triangles()
        lt = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", lt)
        owner = np.empty(len(mesh.loop_triangles), dtype=np.int32)
        mesh.loop_triangles.foreach_get("polygon_index", owner)
        tris.append(lt.reshape(-1, 3)[total[owner] > 4])
    triangles = np.concatenate(tris).reshape(-1, 3).astype(np.int32)
    return co.reshape(-1, 3).astype(np.float64), triangles, quads.reshape(-1, 4).astype(np.int32)


def _evaluated_triangles(ob, depsgraph):
    ob_eval = ob.evaluated_get(depsgraph)
    mesh = ob_eval.to_mesh()
    try:
        mesh.calc_loop_triangles()
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
        matrix = np.array(ob_eval.matrix_world, dtype=np.float64)
    finally:
        ob_eval.to_mesh_clear()
    return co.reshape(-1, 3).astype(np.float64), tris.reshape(-1, 3), matrix


def has_boundary(faces):
    """Whether some edge belongs to one face only: the mesh has a hole or an open rim."""
    t, q = faces.triangles, faces.quads
    edges = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]],
                            q[:, [0, 1]], q[:, [1, 2]], q[:, [2, 3]], q[:, [3, 0]]])
    _, counts = np.unique(np.sort(edges, axis=1), axis=0, return_counts=True)
    return bool((counts == 1).any())


def solidify_down(faces, thickness):
    """The open surface closed into a solid ``thickness`` thick *behind* it: its own faces stay on top.

    The engine would close an open mesh itself, but as a shell around it, so snow would settle one voxel
    above a ground plane and float above it in the render. Extruded down (along the side its normals
    face away from; flipped first when they mostly face down, as on a plane turned over), the plane's
    surface is where the snow rests.
    """
    import bmesh
    import bpy

    mesh = _mesh_from_faces(faces)
    bm = bmesh.new()
    try:
        bm.from_mesh(mesh)
        if sum(f.normal.z * f.calc_area() for f in bm.faces) < 0.0:
            bmesh.ops.reverse_faces(bm, faces=bm.faces[:])
        bmesh.ops.solidify(bm, geom=bm.faces[:], thickness=thickness)
        bm.to_mesh(mesh)
        vertices, triangles, quads = _mesh_faces(mesh)
    finally:
        bm.free()
        bpy.data.meshes.remove(mesh)
    # The original vertices keep their exact float64 positions; only the new ones come from float32.
    vertices[:len(faces.vertices)] = faces.vertices
    return Faces(vertices, triangles, quads)


def _mesh_from_faces(faces):
    import bpy

    corners = np.concatenate([faces.triangles.ravel(), faces.quads.ravel()]).astype(np.int32)
    total = np.concatenate([np.full(len(faces.triangles), 3), np.full(len(faces.quads), 4)]).astype(np.int32)
    mesh = bpy.data.meshes.new(".snow_buildup_solidify")
    mesh.vertices.add(len(faces.vertices))
    mesh.vertices.foreach_set("co", faces.vertices.astype(np.float32).ravel())
    mesh.loops.add(len(corners))
    mesh.loops.foreach_set("vertex_index", corners)
    mesh.polygons.add(len(total))
    mesh.polygons.foreach_set("loop_start", (np.cumsum(total) - total).astype(np.int32))
    mesh.polygons.foreach_set("loop_total", total)
    # The loops' edge indices are still unset: calc_edges makes the edges and fills them in.
    mesh.update(calc_edges=True)
    return mesh
