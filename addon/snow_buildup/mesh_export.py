"""Blender objects to the engine's world-space meshes, as the viewport shows them (modifiers applied)."""

from typing import NamedTuple

import numpy as np

from . import native

# Set on the objects scene_import makes, so that converting them again is never mistaken for scene geometry.
GENERATED_KEY = "snow_buildup_generated"


class Export(NamedTuple):
    meshes: list  # of snowbuild.Mesh
    warnings: list  # of str, one per skipped object


def export_objects(objects, depsgraph):
    """World-space meshes of the mesh objects among ``objects``; others are skipped with a warning.

    Raises ValueError when nothing is left to convert, or when a mesh object has no faces.
    """
    meshes, warnings = [], []
    for ob in objects:
        if ob.type != "MESH":
            warnings.append(f"skipped '{ob.name}' ({ob.type.lower()}): not a mesh object")
            continue
        if ob.get(GENERATED_KEY):
            warnings.append(f"skipped '{ob.name}': Snow Buildup made it from a level set")
            continue
        meshes.append(world_mesh(ob, depsgraph))
    if not meshes:
        skipped = f" ({'; '.join(warnings)})" if warnings else ""
        raise ValueError(f"no mesh objects to convert{skipped}; select at least one mesh object")
    return Export(meshes, warnings)


def world_mesh(ob, depsgraph):
    """The evaluated triangles of mesh object ``ob`` in world space, as a snowbuild.Mesh."""
    snowbuild = native.load()
    vertices, triangles = world_triangles(ob, depsgraph)
    return snowbuild.Mesh(ob.name, vertices, triangles)


def world_triangles(ob, depsgraph):
    """(vertices (N, 3) float64 in world space, triangles (M, 3) int32, wound outward) of ``ob``."""
    vertices, triangles, matrix = _evaluated_triangles(ob, depsgraph)
    if len(triangles) == 0:
        raise ValueError(
            f"object '{ob.name}' has no faces after its modifiers ({len(vertices)} vertices); "
            "give it faces or leave it out of the selection"
        )
    world = vertices @ matrix[:3, :3].T + matrix[:3, 3]
    if np.linalg.det(matrix[:3, :3]) < 0:
        # A mirroring transform turns the faces inside out; flip them so the normals point outward again.
        triangles = np.ascontiguousarray(triangles[:, ::-1])
    return world, triangles


def _evaluated_triangles(ob, depsgraph):
    ob_eval = ob.evaluated_get(depsgraph)
    mesh = ob_eval.to_mesh()
    try:
        mesh.calc_loop_triangles()
        # float32/int32 buffers match the RNA types, which keeps foreach_get on its fast path.
        co = np.empty(len(mesh.vertices) * 3, dtype=np.float32)
        mesh.vertices.foreach_get("co", co)
        tris = np.empty(len(mesh.loop_triangles) * 3, dtype=np.int32)
        mesh.loop_triangles.foreach_get("vertices", tris)
        matrix = np.array(ob_eval.matrix_world, dtype=np.float64)
    finally:
        ob_eval.to_mesh_clear()
    return co.reshape(-1, 3).astype(np.float64), tris.reshape(-1, 3), matrix
