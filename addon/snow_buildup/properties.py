"""Scene properties (``scene.snow_buildup``): every simulation setting, made from settings_table, plus the
cache, the frame range, the display and what the last bake used.

Every row of the table gets a property whether or not the loaded engine has the setting, so a .blend keeps
its values across engine versions; the panel and the bake use only the rows the engine has.
"""

import bpy
from bpy.props import (BoolProperty, CollectionProperty, EnumProperty, FloatProperty, IntProperty,
                       PointerProperty, StringProperty)

from . import settings_table

# A scene's cache is DEFAULT_CACHE_ROOT/<scene name>/ until it is set: one folder per scene, as Blender
# gives each fluid domain a cache folder of its own. The first bake pins it (baking.prepare), so renaming
# the scene later never separates it from its frames.
DEFAULT_CACHE_ROOT = "//snow_cache/"
# What to do when Output or Gap changes: set by register() in __init__.py (baking.update_display), so
# this module needs nothing of the logic that acts on the properties.
display_changed = None
cache_changed = None  # and when the Cache changes (baking.follow_cache)


def _display_changed(self, context):
    if display_changed is not None:
        display_changed(context.scene)


def _cache_changed(self, _context):
    if cache_changed is not None:
        cache_changed(self.id_data)  # this scene's, which need not be the context's


def automatic_cache_directory(scene):
    """The cache folder of a scene whose Cache was never set: one per scene name, next to the .blend."""
    return f"{DEFAULT_CACHE_ROOT}{bpy.path.clean_name(scene.name)}/"


def is_cache_set(settings):
    return bool(settings.get("cache_directory"))


def _get_cache_directory(self):
    # Stored under the name the property had when it was a plain StringProperty, so a .blend that set it
    # keeps its value; unset, it is the scene's own folder (not a folder every scene would share).
    return self.get("cache_directory") or automatic_cache_directory(self.id_data)


def _set_cache_directory(self, value):
    if value.strip():
        self["cache_directory"] = value
    elif "cache_directory" in self:
        del self["cache_directory"]  # cleared: back to the scene's own folder


def _bpy_property(setting):
    """The bpy.props definition of one table row."""
    common = {"name": setting.label, "description": setting.description}
    limits = {key: getattr(setting, key) for key in ("min", "max", "soft_min", "soft_max")
              if getattr(setting, key) is not None}
    if setting.kind == "enum":
        return EnumProperty(items=list(setting.items), default=setting.default, **common)
    if setting.kind == "int":
        return IntProperty(default=setting.default, **limits, **common)
    return FloatProperty(default=setting.default, precision=setting.precision, subtype=setting.subtype,
                         unit=setting.unit, step=_step(setting), **limits, **common)


def _step(setting):
    # Dragging a length of a few centimetres should move in millimetres (bpy's step is in 1/100 units).
    return 0.1 if setting.unit in ("LENGTH", "VOLUME") else 10


class SnowBuildupObject(bpy.types.PropertyGroup):
    object: PointerProperty(type=bpy.types.Object, name="Object")


# An object's part in the bake (``object.snow_buildup``), as the scene format's "role" (snowbuild.scene.ROLES).
ROLES = (
    ("RECEIVE", "Receive Snow", "Snow falls on it and stays: it is covered, and it shelters what lies below"),
    ("BLOCK", "Block Only", "It stops falling snow and the wind but holds none: snow that lands on it slides "
     "off its edges (a tree canopy, a fence, a railing)"),
    ("IGNORE", "Ignore", "Left out of the bake: snow and wind pass through it as if it were not there"),
)
STICK_MASKS = (
    ("ALL", "All Faces", "Snow may stay on every face steady enough to hold it"),
    ("SELECTED", "Selected Faces", "Snow stays only on the faces selected in Edit Mode; the other faces still "
     "stop snow and wind, but shed what lands on them"),
    ("VERTEX_GROUP", "Vertex Group", "Snow stays only on faces whose corners all have a weight of 0.5 or more "
     "in the vertex group; the other faces still stop snow and wind, but shed what lands on them"),
)
object_changed = None  # what to do when an object's role or mask changes: set by register() (geometry_watch)


def _object_changed(self, _context):
    if object_changed is not None:
        object_changed(self.id_data)


class SnowBuildupObjectSettings(bpy.types.PropertyGroup):
    """Snow Buildup settings of one object (``object.snow_buildup``): its role and where snow may stay."""

    role: EnumProperty(name="Snow Role", items=ROLES, default="RECEIVE", update=_object_changed,
                       description="What this object does in the snow bake")
    stick_mask: EnumProperty(name="Snow Sticks On", items=STICK_MASKS, default="ALL", update=_object_changed,
                             description="Where snow may stay on this object")
    vertex_group: StringProperty(name="Vertex Group", update=_object_changed,
                                 description="Vertex group of the faces that hold snow (weight 0.5 or more at "
                                 "every corner of a face)")


_annotations = {s.name: _bpy_property(s) for s in settings_table.SETTINGS}
_annotations.update(
    frame_start=IntProperty(
        name="Start", default=1, min=0, max=1048574,
        description="Scene frame of the first snowfall: one frame of snow shows here, the bare scene before"),
    frame_end=IntProperty(
        name="End", default=24, min=0, max=1048574,
        description="Last scene frame to bake (raise it after a bake and Resume to bake more)"),
    cache_directory=StringProperty(
        name="Cache", subtype="DIR_PATH", get=_get_cache_directory, set=_set_cache_directory,
        update=_cache_changed,
        description="Directory for the baked frames (snow_NNNN.vdb and .json); '//' is the .blend file's "
        "folder (a private temporary folder while the .blend is unsaved). Clear it for the scene's own "
        "folder, //snow_cache/<scene>/"),
    output=EnumProperty(name="Output", items=settings_table.OUTPUTS, default="SNOW", update=_display_changed,
                        description="What the snow mesh shows"),
    gap=FloatProperty(
        name="Gap", default=0.25, min=0.0, max=2.0, precision=2, update=_display_changed,
        description="Push the snow mesh out along its normals by this many voxels, so that its underside "
        "lies inside the objects and does not flicker against them (0: exactly the level set)"),
    objects=CollectionProperty(type=SnowBuildupObject, name="Baked Objects",
                               description="The objects the cache was baked from (Resume bakes these)"),
    volume_object=PointerProperty(type=bpy.types.Object, name="Volume Object"),
    mesh_object=PointerProperty(type=bpy.types.Object, name="Snow Mesh"),
    collection=PointerProperty(type=bpy.types.Collection, name="Snow Collection",
                               description="The collection holding this scene's Snow objects"),
    show_advanced=BoolProperty(name="Advanced", default=False),
    follow_bake=BoolProperty(
        name="Show Latest Frame", default=True,
        description="While baking, move the playhead to each frame as it is baked, so the snow grows in the "
        "viewport"),
)

SnowBuildupSettings = type("SnowBuildupSettings", (bpy.types.PropertyGroup,), {
    "__annotations__": _annotations,
    "__doc__": "Snow Buildup settings of a scene",
})

classes = (SnowBuildupObject, SnowBuildupObjectSettings, SnowBuildupSettings)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Scene.snow_buildup = PointerProperty(type=SnowBuildupSettings)
    bpy.types.Object.snow_buildup = PointerProperty(type=SnowBuildupObjectSettings)


def unregister():
    del bpy.types.Object.snow_buildup
    del bpy.types.Scene.snow_buildup
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
