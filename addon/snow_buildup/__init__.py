"""Snow Buildup: wind-driven snow accumulation on Blender scenes (Hinks & Museth 2009).

This package is the only code that imports bpy; the engine is the ``snowbuild`` package (see native.py).
"""

bl_info = {
    "name": "Snow Buildup",
    "author": "Snow Buildup contributors",
    "version": (0, 1, 0),
    "blender": (3, 4, 0),
    "location": "3D Viewport > Sidebar (N) > Snow",
    "description": "Grow snow on the selected objects with an OpenVDB level-set engine",
    "category": "Physics",
}

# Blender's Reload Scripts re-runs only this file; the submodules are reloaded here, in dependency order.
# (The compiled engine is never reloaded: a second copy of it in one process fails to import.)
_reloading = "native" in locals()

import bpy  # noqa: E402

# native.py loads the engine lazily, so a missing engine never stops the add-on from being enabled.
from . import (native, settings_table, cache, bake_process, bake_job, mesh_export, geometry_watch,  # noqa: E402
               convert, material, scene_import, properties, baking, cache_sync, operators, panel, preferences, cli)

_modules = (native, settings_table, cache, bake_process, bake_job, mesh_export, geometry_watch, convert, material,
            scene_import, properties, baking, cache_sync, operators, panel, preferences, cli)
if _reloading:
    import importlib

    for _module in _modules:
        importlib.reload(_module)

_classes = (preferences.SnowBuildupPreferences,) + operators.classes + panel.classes


def register():
    properties.register()
    properties.display_changed = baking.update_display
    properties.cache_changed = baking.follow_cache
    properties.object_changed = geometry_watch.note_object_settings
    for cls in _classes:
        bpy.utils.register_class(cls)
    bpy.types.VIEW3D_MT_object_quick_effects.append(operators.draw_quick_effects_menu)
    geometry_watch.register()
    cache_sync.register()
    try:
        native.load()
    except native.NativeModuleError as error:
        # Enabling must succeed so that the preferences can show this message; operators report it again.
        print(error)


def unregister():
    job = bake_job.current()
    if job is not None:  # a worker must not outlive the add-on that reads its results
        job.cancel()
        job.wait(10.0)
    bake_process.discard_prestarted()
    bpy.types.VIEW3D_MT_object_quick_effects.remove(operators.draw_quick_effects_menu)
    geometry_watch.unregister()
    cache_sync.unregister()
    for cls in reversed(_classes):
        bpy.utils.unregister_class(cls)
    properties.unregister()
    properties.display_changed = properties.cache_changed = properties.object_changed = None
