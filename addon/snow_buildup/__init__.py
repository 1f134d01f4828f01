"""Snow Buildup: wind-driven snow accumulation on Blender scenes (Hinks & Museth 2009).

This package is the only code that imports bpy; the engine is the ``snowbuild`` package (see native.py).
"""

bl_info = {
    "name": "Snow Buildup",
    "author": "Snow Buildup contributors",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "Object > Snow Buildup",
    "description": "Grow snow on the selected objects with an OpenVDB level-set engine",
    "category": "Physics",
}

# Submodules are imported here, not by register(), so that a missing engine (native.py loads it lazily)
# never stops the add-on from being enabled.
from . import native, operators, preferences  # noqa: E402

_classes = (
    preferences.SnowBuildupPreferences,
    operators.SNOW_BUILDUP_OT_convert_selected,
)


def register():
    import bpy

    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_object.append(operators.draw_object_menu)
    try:
        native.load()
    except native.NativeModuleError as error:
        # Enabling must succeed so that the preferences can show this message; operators report it again.
        print(f"Snow Buildup: {error}")


def unregister():
    import bpy

    bpy.types.VIEW3D_MT_object.remove(operators.draw_object_menu)
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
