"""Selected objects to the three level sets of a scene, written to one VDB file.

The file holds ``solid`` (the scene, phi_S), ``surface`` (the snow surface, phi_D) and ``snow`` (the layer
between them); before any snow falls, surface equals solid.
"""

from typing import NamedTuple

from . import mesh_export, native

GRID_NAMES = ("solid", "surface", "snow")


class Conversion(NamedTuple):
    grids: list  # of snowbuild.LevelSet, named as GRID_NAMES
    warnings: list  # of str


def convert_objects(objects, depsgraph, voxel_size, half_width=3.0, interrupter=None):
    """Scan-convert the mesh objects among ``objects``; ValueError when there are none to convert."""
    exported = mesh_export.export_objects(objects, depsgraph)
    return Conversion(level_sets(exported.meshes, voxel_size, half_width, interrupter), exported.warnings)


def level_sets(meshes, voxel_size, half_width=3.0, interrupter=None):
    snowbuild = native.load()
    solid = snowbuild.scan_convert(meshes, voxel_size, half_width=half_width, interrupter=interrupter)
    dual = snowbuild.DualLevelSet(solid)
    return [dual.solid, dual.surface, dual.snow_layer()]


def write_level_sets(path, grids, frame, voxel_size, half_width):
    """Write ``grids`` to ``path`` atomically; snowbuild adds its version to the metadata."""
    metadata = {"frame": int(frame), "voxel_size": float(voxel_size), "half_width": float(half_width)}
    native.load().write_vdb(path, grids, metadata)
