"""VDB files (one, or a numbered sequence) into the scene: a Volume object and a mesh of one of its grids.

Files stay in OpenVDB's convention, where voxel (i, j, k) is centred at (i, j, k) * dx. Blender's volume
display and its Volume to Mesh modifier put voxel centres at (i + 1/2, j + 1/2, k + 1/2) * dx instead, so
the Volume object is moved back by half a voxel on every axis.
"""

import os
import re

import bpy
from mathutils import Matrix, Vector

from .mesh_export import GENERATED_KEY

COLLECTION_NAME = "Snow Buildup"

# The last run of digits before ".vdb" is the frame number, as Blender's own sequence detection reads it.
_NUMBERED = re.compile(r"^(.*?)(\d+)(\.vdb)$", re.IGNORECASE)


def import_level_sets(filepath, name="Snow Level Sets", grid_name="surface", sequence=False, collection=None):
    """Show ``filepath`` as Volume object ``name`` and mesh its grid ``grid_name`` in a second object.

    With ``sequence``, ``filepath`` is any file of a numbered sequence and file number N shows at scene
    frame N. Objects of these names are reused, each import gets a new Volume datablock. Returns
    (volume_object, mesh_object).
    """
    filepath = os.path.abspath(bpy.path.abspath(filepath))
    offset = half_voxel_offset(filepath, grid_name)
    collection = collection or _snow_collection(bpy.context.scene)
    volume = new_volume(filepath, name, sequence)
    volume_object = _object_with_data(name, volume, collection)
    volume_object.matrix_world = Matrix.Translation(offset)
    # The level set displayed as density would fill its outside band with fog, and render as smoke.
    volume_object.display_type = "BOUNDS"
    volume_object.hide_render = True
    mesher = add_mesher(f"{name} {grid_name}", volume_object, grid_name, collection)
    return volume_object, mesher


def new_volume(filepath, name, sequence=False):
    # Always a new datablock: one that has read a file keeps showing its grids after the file is rewritten.
    volume = bpy.data.volumes.new(name)
    volume.filepath = filepath
    if sequence:
        first, last = sequence_range(filepath)
        volume.is_sequence = True
        volume.frame_start = first
        volume.frame_duration = last - first + 1
        # Blender reads file wrap(frame - frame_start + 1) + frame_offset; this makes it file = frame.
        volume.frame_offset = first - 1
        # Past the last baked frame, keep showing the last snow rather than nothing.
        volume.sequence_mode = "EXTEND"
    return volume


def sequence_range(filepath):
    """First and last frame numbers of the files numbered like ``filepath`` in its directory."""
    directory, base = os.path.split(filepath)
    match = _NUMBERED.match(base)
    if not match:
        raise ValueError(f"'{base}' has no frame number before '.vdb', so it cannot start a sequence")
    prefix, digits, extension = match.groups()
    sibling = re.compile(re.escape(prefix) + r"(\d{%d})" % len(digits) + re.escape(extension), re.IGNORECASE)
    numbers = [int(m.group(1)) for m in map(sibling.fullmatch, os.listdir(directory or ".")) if m]
    return min(numbers), max(numbers)


def half_voxel_offset(filepath, grid_name):
    """World translation that puts Blender's voxel centres where the file's OpenVDB transform has them."""
    probe = bpy.data.volumes.new(".snow_buildup_probe")
    try:
        probe.filepath = filepath
        if not probe.grids.load():
            raise OSError(f"Blender cannot read '{filepath}': {probe.grids.error_message}")
        grid = probe.grids.get(grid_name) or probe.grids[0]
        index_to_object = grid.matrix_object.to_3x3()
    finally:
        bpy.data.volumes.remove(probe)
    return -(index_to_object @ Vector((0.5, 0.5, 0.5)))


def add_mesher(name, volume_object, grid_name, collection):
    """A mesh object whose Volume to Mesh modifier shows the zero level of ``grid_name``."""
    mesher = bpy.data.objects.get(name)
    if mesher is None or mesher.type != "MESH":
        mesher = bpy.data.objects.new(name, bpy.data.meshes.new(name))
    if mesher.name not in collection.objects:
        collection.objects.link(mesher)
    mesher[GENERATED_KEY] = True
    # The modifier adds its half-voxel shift along the mesher's own axes, so only an untransformed mesher
    # lands exactly where the (corrected) Volume object says.
    mesher.parent = None
    mesher.matrix_world = Matrix.Identity(4)
    modifier = next((m for m in mesher.modifiers if m.type == "VOLUME_TO_MESH"), None)
    modifier = modifier or mesher.modifiers.new("Snow Level Set", "VOLUME_TO_MESH")
    modifier.object = volume_object
    modifier.grid_name = grid_name
    modifier.resolution_mode = "GRID"
    modifier.threshold = 0.0  # the zero crossing of a signed distance field is its surface
    modifier.adaptivity = 0.0
    modifier.use_smooth_shade = True
    return mesher


def _object_with_data(name, data, collection):
    ob = bpy.data.objects.get(name)
    if ob is None or ob.type != "VOLUME":
        ob = bpy.data.objects.new(name, data)
    else:
        old, ob.data = ob.data, data
        if old.users == 0:
            bpy.data.volumes.remove(old)
    if ob.name not in collection.objects:
        collection.objects.link(ob)
    ob[GENERATED_KEY] = True
    return ob


def _snow_collection(scene):
    collection = bpy.data.collections.get(COLLECTION_NAME)
    if collection is None:
        collection = bpy.data.collections.new(COLLECTION_NAME)
    if collection.name not in scene.collection.children:
        scene.collection.children.link(collection)
    return collection
