"""VDB files (one, or a numbered sequence) into the scene: a Volume object and a mesh of one of its grids.

Files stay in OpenVDB's convention, where voxel (i, j, k) is centred at (i, j, k) * dx. Blender's volume
display and its Volume to Mesh modifier put voxel centres at (i + 1/2, j + 1/2, k + 1/2) * dx instead, so
the Volume object is moved back by half a voxel on every axis.
"""

import os
import re

import bpy
from mathutils import Matrix, Vector

from . import material
from .mesh_export import GENERATED_KEY

COLLECTION_NAME = "Snow Buildup"
VOLUME_NAME = "Snow Volume"
MESH_NAME = "Snow"
GAP_MODIFIER = "Snow Gap"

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
    collection = collection or snow_collection(bpy.context.scene)  # a new one: pass the scene's own
    volume = new_volume(filepath, name, sequence)
    volume_object = _object_with_data(name, volume, collection)
    volume_object.matrix_world = Matrix.Translation(offset)
    # The level set displayed as density would fill its outside band with fog, and render as smoke.
    volume_object.display_type = "BOUNDS"
    volume_object.hide_render = True
    mesher = add_mesher(f"{name} {grid_name}", volume_object, grid_name, collection)
    return volume_object, mesher


def new_volume(filepath, name, sequence=False, frames=None, scene_start=None):
    """A new Volume datablock reading ``filepath``, or with ``sequence`` the numbered files beside it.

    ``frames`` (first, last) are the file numbers to play (default: every file numbered like
    ``filepath``); ``scene_start`` is the scene frame that shows file ``first`` (default: ``first``, so
    that file number = scene frame).
    """
    # Always a new datablock: one that has read a file keeps showing its grids after the file is rewritten.
    volume = bpy.data.volumes.new(name)
    volume.filepath = filepath
    if sequence:
        first, last = frames if frames is not None else sequence_range(filepath)
        volume.is_sequence = True
        set_sequence_frames(volume, first, last, first if scene_start is None else scene_start)
        # Past the last baked frame, keep showing the last snow rather than nothing.
        volume.sequence_mode = "EXTEND"
    return volume


def set_sequence_frames(volume, first, last, scene_start):
    """Play files ``first``..``last`` from scene frame ``scene_start`` on."""
    volume.frame_start = scene_start
    volume.frame_duration = last - first + 1
    # Blender reads file wrap(frame - frame_start + 1) + frame_offset; at scene_start that is file first.
    volume.frame_offset = first - 1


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


def add_mesher(name, volume_object, grid_name, collection, mesher=None, threshold=0.0):
    """A mesh object whose Volume to Mesh modifier shows the ``threshold`` level of ``grid_name``.

    ``mesher`` is the object to use; without it, the mesh object called ``name`` or a new one.
    """
    mesher = mesher if mesher is not None else bpy.data.objects.get(name)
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
    modifier.resolution_mode = "GRID"
    modifier.adaptivity = 0.0
    modifier.use_smooth_shade = True
    set_mesher_level(mesher, grid_name, threshold)
    return mesher


def set_mesher_level(mesher, grid_name, threshold=0.0):
    """Mesh ``grid_name`` at distance ``threshold`` (0: the zero crossing of a signed distance field)."""
    modifier = next(m for m in mesher.modifiers if m.type == "VOLUME_TO_MESH")
    if modifier.grid_name != grid_name:
        modifier.grid_name = grid_name
    if modifier.threshold != threshold:
        modifier.threshold = threshold


def set_preview(mesher, voxel_size=None):
    """Mesh the grid at ``voxel_size`` (m) instead of at its own voxels; None: at its own again.

    While a bake runs, every frame that lands is meshed and drawn on Blender's main thread, which stalls
    the UI meanwhile (measured on the demo scene in Xvfb: meshing ~0.09 s and a redraw ~0.18 s at the
    grid's voxels, the redraw ~0.07 s at twice their size); a coarser preview keeps it responsive.
    """
    modifier = next((m for m in mesher.modifiers if m.type == "VOLUME_TO_MESH"), None)
    if modifier is None:
        return
    if voxel_size is None:
        if modifier.resolution_mode != "GRID":
            modifier.resolution_mode = "GRID"
        return
    if modifier.resolution_mode != "VOXEL_SIZE":
        modifier.resolution_mode = "VOXEL_SIZE"
    if abs(modifier.voxel_size - voxel_size) > 1e-9:
        modifier.voxel_size = voxel_size


def show_cache(filepath, last, scene_start, grid_name, gap, collection, volume_object=None, mesher=None):
    """Play the bake whose frame 0 is ``filepath`` (snow_0000.vdb): files 0..``last``, file 0 at scene frame
    ``scene_start``, as a Volume object and a snow mesh of ``grid_name`` pushed out by ``gap`` (m), both in
    ``collection`` (the scene's own).

    ``volume_object`` and ``mesher`` are the objects of an earlier call to reuse (None: new ones). The
    Volume datablock is always new, so a bake written again under the same file names shows its new grids.
    Returns (volume_object, mesher).
    """
    offset = half_voxel_offset(os.path.abspath(bpy.path.abspath(filepath)), grid_name)
    volume = new_volume(filepath, VOLUME_NAME, sequence=True, frames=(0, last), scene_start=scene_start)
    if volume_object is None or volume_object.type != "VOLUME":
        volume_object = bpy.data.objects.new(VOLUME_NAME, volume)
    else:
        old, volume_object.data = volume_object.data, volume
        if old is not None and old.users == 0:
            bpy.data.volumes.remove(old)
    if volume_object.name not in collection.objects:
        collection.objects.link(volume_object)
    volume_object[GENERATED_KEY] = True
    volume_object.parent = None
    volume_object.matrix_world = Matrix.Translation(offset)
    volume_object.display_type = "BOUNDS"
    volume_object.hide_render = True
    if mesher is None or mesher.type != "MESH":  # never an object found by name: it may be the user's
        mesher = bpy.data.objects.new(MESH_NAME, bpy.data.meshes.new(MESH_NAME))
    add_mesher(MESH_NAME, volume_object, grid_name, collection, mesher=mesher)
    set_gap(mesher, gap)
    material.assign(mesher, material.snow_material())
    return volume_object, mesher


def extend_cache(volume_object, last):
    """Play files 0..``last`` (more frames were baked); the scene frame of file 0 stays."""
    volume = volume_object.data
    if volume.frame_duration != last + 1:
        volume.frame_duration = last + 1


def set_gap(mesher, gap):
    """Push the snow mesh out along its normals by ``gap`` metres.

    The mesh of the snow layer has its underside exactly on the objects, and the mesh of snow + objects
    coincides with them wherever no snow lies: both would flicker (z-fight) against the objects. Moved out,
    the underside sits inside the objects, hidden. (The Volume to Mesh modifier cannot do it: its
    threshold stops at 0.)
    """
    modifier = mesher.modifiers.get(GAP_MODIFIER)
    if gap <= 0.0:
        if modifier is not None:
            mesher.modifiers.remove(modifier)
        return
    if modifier is None:
        modifier = mesher.modifiers.new(GAP_MODIFIER, "DISPLACE")
        modifier.direction = "NORMAL"
        modifier.space = "LOCAL"  # the mesher's matrix is the identity
        modifier.mid_level = 0.0  # without a texture the displacement is (1 - mid_level) x strength
    if abs(modifier.strength - gap) > 1e-9:
        modifier.strength = gap


def remove_objects(*objects, collection=None):
    """Delete the objects this add-on made (and their data when nothing else uses it), and ``collection``
    once they leave it empty."""
    for ob in objects:
        if ob is None or not ob.get(GENERATED_KEY):
            continue
        data = ob.data
        bpy.data.objects.remove(ob)
        if data is not None and data.users == 0:
            if isinstance(data, bpy.types.Volume):
                bpy.data.volumes.remove(data)
            elif isinstance(data, bpy.types.Mesh):
                bpy.data.meshes.remove(data)
    # Free leaves no empty "Snow Buildup" behind, but never removes one a user filled or made.
    if collection is not None and is_generated(collection) and not collection.all_objects \
            and not collection.children:
        bpy.data.collections.remove(collection)


def is_generated(collection):
    return bool(collection.get(GENERATED_KEY))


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


def snow_collection(scene, collection=None):
    """``collection`` (a scene's own Snow collection) or a new one, linked to ``scene``: each scene gets its
    own, so no scene shows another's snow (Blender names a second one "Snow Buildup.001")."""
    if collection is None:
        collection = bpy.data.collections.new(COLLECTION_NAME)
        collection[GENERATED_KEY] = True
    if collection.name not in scene.collection.children:
        scene.collection.children.link(collection)
    return collection
