"""Blender objects to the engine's world-space meshes, as the viewport shows them (modifiers applied)."""

from typing import NamedTuple, Optional

import numpy as np

from . import native

# Set on the objects scene_import makes, so that converting them again is never mistaken for scene geometry.
GENERATED_KEY = "snow_buildup_generated"


class Export(NamedTuple):
    meshes: list  # of snowbuild.Mesh
    warnings: list  # of str, one per skipped object
    objects: list = []  # the exported objects (those whose role is Ignore too: the cache depends on it)
    digest: str = ""  # snowbuild.scene.geometry_digest of the world-space meshes: a cache is of this geometry
    sources: list = []  # per mesh: (name, vertices, triangles, quads, sticks), what it was made from


class Faces(NamedTuple):
    """World-space vertices (N, 3) float64 and faces wound outward: triangles (M, 3) and quads (K, 4) int32;
    sticks: per face (triangles, then quads) whether snow may stay there, or None for every face."""
    vertices: np.ndarray
    triangles: np.ndarray
    quads: np.ndarray
    sticks: Optional[np.ndarray] = None


def role(ob):
    """The object's Snow role as the scene format spells it: "receive", "block" or "ignore"."""
    settings = getattr(ob, "snow_buildup", None)
    return settings.role.lower() if settings is not None else "receive"


def export_objects(objects, depsgraph):
    """World-space meshes of the mesh objects among ``objects``; others are skipped with a warning.

    Open meshes (a ground plane) go as they are: the engine's scan conversion gives them thickness, the
    same way for a bake, *Convert Selected* and the command line. Raises ValueError when nothing is left
    to convert, or when a mesh object has no faces.
    """
    snowbuild = native.load()
    meshes, warnings, exported, arrays, sources = [], [], [], [], []
    for ob in objects:
        if ob.type != "MESH":
            warnings.append(f"skipped '{ob.name}' ({ob.type.lower()}): not a mesh object")
            continue
        if ob.get(GENERATED_KEY):
            warnings.append(f"skipped '{ob.name}': Snow Buildup made it from a level set")
            continue
        if role(ob) == "ignore":  # remembered, so that a bake with it as a receiver is another bake
            exported.append(ob)
            arrays.append((ob.name, None, None, None, "ignore", None))
            continue
        faces = canonical(world_faces(ob, depsgraph))
        source = (ob.name, faces.vertices, _or_none(faces.triangles), _or_none(faces.quads), faces.sticks)
        meshes.append(snowbuild.Mesh(*source))
        sources.append(source)
        exported.append(ob)
        arrays.append((ob.name, faces.vertices, faces.triangles, faces.quads, role(ob), faces.sticks))
    if not meshes:
        if exported:
            raise ValueError("every selected object's Snow Role is Ignore, so snow has nothing to fall on; set "
                             "one to Receive Snow in the Snow panel's Object section")
        skipped = f" ({'; '.join(warnings)})" if warnings else ""
        raise ValueError(f"no mesh objects to convert{skipped}; select at least one mesh object")
    digest = native.submodule("scene").geometry_digest(arrays)
    return Export(meshes, warnings, exported, digest, sources)


def canonical(faces):
    """The same faces in one order: each starts at its lowest vertex index (winding kept), sorted.

    Blender may store the same geometry with faces in another order or starting at another corner from
    one session to the next (bmesh operators do); the engine's quad split and the cache's geometry check
    would see a different scene. The per-face sticks follow their faces.
    """
    def ordered(a):
        if not len(a):
            return a, np.zeros(0, np.int64)
        k = a.shape[1]
        start = np.argmin(a, axis=1)[:, None]
        rolled = np.take_along_axis(a, (start + np.arange(k)) % k, axis=1)
        order = np.lexsort(rolled.T[::-1])
        return np.ascontiguousarray(rolled[order]), order

    triangles, t_order = ordered(faces.triangles)
    quads, q_order = ordered(faces.quads)
    sticks = faces.sticks
    if sticks is not None:
        sticks = np.concatenate([sticks[:len(t_order)][t_order], sticks[len(t_order):][q_order]])
    return Faces(faces.vertices, triangles, quads, sticks)


def _or_none(a):
    return a if len(a) else None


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
        vertices, triangles, quads, owners = _mesh_faces(mesh)
        sticks = _face_sticks(ob, mesh, owners, triangles, quads)
        matrix = np.array(ob_eval.matrix_world, dtype=np.float64)
    finally:
        ob_eval.to_mesh_clear()
    _require_faces(ob, vertices, triangles, quads)
    world = vertices @ matrix[:3, :3].T + matrix[:3, 3]
    if np.linalg.det(matrix[:3, :3]) < 0:
        triangles, quads = (np.ascontiguousarray(a[:, ::-1]) for a in (triangles, quads))
    return Faces(world, triangles, quads, sticks)


STICK_WEIGHT = 0.5  # a face holds snow when every corner has at least this weight (snowbuild.scene's rule)


def _face_sticks(ob, mesh, owners, triangles, quads):
    """Per face (triangles, then quads) whether snow may stay there, from the object's role and Snow
    Sticks On; None when it may stay on every face. Raises ValueError naming the object and the fix."""
    settings = getattr(ob, "snow_buildup", None)
    count = len(triangles) + len(quads)
    if settings is None or settings.role == "RECEIVE" and settings.stick_mask == "ALL":
        return None
    if settings.role == "BLOCK":
        return np.zeros(count, bool)
    if settings.stick_mask == "SELECTED":
        selected = np.zeros(len(mesh.polygons), dtype=bool)
        mesh.polygons.foreach_get("select", selected)
        sticks = selected[owners]
    else:
        group = ob.vertex_groups.get(settings.vertex_group) if settings.vertex_group else None
        if group is None:
            why = (f"{settings.vertex_group!r} is not one of its vertex groups" if settings.vertex_group
                   else "no vertex group is chosen")
            raise ValueError(f"object '{ob.name}': Snow Sticks On is Vertex Group but {why}; choose one in "
                             f"the Snow panel's Object section, or stick on All Faces")
        weights = np.zeros(len(mesh.vertices))
        for v in mesh.vertices:
            for g in v.groups:
                if g.group == group.index:
                    weights[v.index] = g.weight
        held = weights >= STICK_WEIGHT
        parts = [held[f].all(axis=1) for f in (triangles, quads) if len(f)]
        sticks = np.concatenate(parts) if parts else np.zeros(0, bool)
    return None if sticks.all() else sticks


def _require_faces(ob, vertices, *faces):
    if not any(len(f) for f in faces):
        raise ValueError(
            f"object '{ob.name}' has no faces after its modifiers ({len(vertices)} vertices); "
            "give it faces or leave it out of the selection"
        )


def _mesh_faces(mesh):
    """(vertices float64 (N, 3), triangles (M, 3), quads (K, 4), owners (M + K,)) of a mesh, in its own
    space; owners[i] is the polygon face i (triangles, then quads) comes from."""
    # float32/int32 buffers match the RNA types, which keeps foreach_get on its fast path.
    co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
    mesh.vertices.foreach_get("co", co)
    corners = np.empty(len(mesh.loops), dtype=np.int32)
    mesh.loops.foreach_get("vertex_index", corners)
    start = np.empty(len(mesh.polygons), dtype=np.int32)
    total = np.empty(len(mesh.polygons), dtype=np.int32)
    mesh.polygons.foreach_get("loop_start", start)
    mesh.polygons.foreach_get("loop_total", total)
    polygons = np.arange(len(total))
    tris = [corners[start[total == 3][:, None] + np.arange(3)]]
    owners = [polygons[total == 3]]
    quads = corners[start[total == 4][:, None] + np.arange(4)]
    if (total > 4).any():
        mesh.calc_loop_triangles()
        lt = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", lt)
        owner = np.empty(len(mesh.loop_triangles), dtype=np.int32)
        mesh.loop_triangles.foreach_get("polygon_index", owner)
        tris.append(lt.reshape(-1, 3)[total[owner] > 4])
        owners.append(owner[total[owner] > 4])
    triangles = np.concatenate(tris).reshape(-1, 3).astype(np.int32)
    owners.append(polygons[total == 4])
    return (co.reshape(-1, 3).astype(np.float64), triangles, quads.reshape(-1, 4).astype(np.int32),
            np.concatenate(owners).astype(np.int64))
