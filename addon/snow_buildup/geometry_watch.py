"""The geometry digest of the objects a scene's cache was baked from, kept current off the panel's draw.

The panel must not export meshes on every redraw (Blender's fluid panel draws state computed elsewhere),
yet it must not offer Resume for a cache the bake would then refuse because one of its objects moved.
A depsgraph handler notes that one of those objects changed; a timer exports them once the edits pause
(QUIET_SECONDS) and remembers the digest, which the panel hands to snowbuild.bake.inspect.
"""

import time

import bpy

from . import app_handlers, bake_job, mesh_export, native

QUIET_SECONDS = 0.3

_digests = {}  # scene name -> digest of its cache's objects as they are now (None: cannot be exported)
_changed = {}  # scene name -> when one of those objects last changed, not yet exported again


def digest(scene):
    """The digest of the scene's cache objects as they are now; None when it is not known (yet)."""
    return _digests.get(scene.name_full)


def remember(scene, value):
    """A bake starts from these objects: their digest is the one just exported."""
    _changed.pop(scene.name_full, None)
    _digests[scene.name_full] = value


def refresh(scene, depsgraph):
    """Export the scene's cache objects again and remember their digest (None when one is gone or has
    no faces: the bake will say why)."""
    objects = [item.object for item in scene.snow_buildup.objects]
    _changed.pop(scene.name_full, None)
    if not objects or any(ob is None for ob in objects):
        _digests.pop(scene.name_full, None)
        return
    try:
        value = mesh_export.export_objects(objects, depsgraph).digest
    except (ValueError, RuntimeError, native.NativeModuleError):
        value = None
    _digests[scene.name_full] = value


def _note_change(scene, depsgraph):
    names = {item.object.name_full for item in scene.snow_buildup.objects if item.object is not None}
    if not names:
        return
    for update in depsgraph.updates:
        changed = update.is_updated_geometry or update.is_updated_transform
        if changed and isinstance(update.id, bpy.types.Object) and update.id.original.name_full in names:
            _changed[scene.name_full] = time.monotonic()
            _schedule_export()
            return


def note_object_settings(ob):
    """An object's Snow role or mask changed: the scenes whose cache it was baked from check again."""
    for scene in bpy.data.scenes:
        if any(item.object == ob for item in scene.snow_buildup.objects):
            _changed[scene.name_full] = 0.0
            _schedule_export()


def export_pending(force=False):
    """Export the changed scenes whose edits paused (all of them with ``force``); True if some still wait."""
    waiting = False
    for name, when in list(_changed.items()):
        if not force and time.monotonic() - when < QUIET_SECONDS:
            waiting = True
            continue
        if bake_job.current() is not None:  # exported again once the bake that reads them ends
            waiting = True
            continue
        scene = bpy.data.scenes.get(name)
        if scene is None:
            _changed.pop(name, None)
            continue
        view_layer = bpy.context.view_layer if bpy.context.scene == scene else scene.view_layers[0]
        refresh(scene, view_layer.depsgraph)
        _redraw_sidebars()
    return waiting


def _schedule_export():
    if not bpy.app.timers.is_registered(_export_when_quiet):
        bpy.app.timers.register(_export_when_quiet, first_interval=QUIET_SECONDS)


def _export_when_quiet():
    return QUIET_SECONDS if export_pending() else None


def _redraw_sidebars():
    for window in bpy.context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                area.tag_redraw()


@bpy.app.handlers.persistent
def _on_depsgraph_update(scene, depsgraph):
    _note_change(scene, depsgraph)


@bpy.app.handlers.persistent
def _on_load(*_args):
    # A file opened (or an undo step that reloads it): what was known belongs to other objects.
    _digests.clear()
    _changed.clear()
    _recheck_every_scene()


@bpy.app.handlers.persistent
def _on_undo(*_args):
    # Undo and redo put objects back without telling the depsgraph handler which: look at all of them.
    _recheck_every_scene()


def _recheck_every_scene():
    for scene in bpy.data.scenes:
        if len(scene.snow_buildup.objects):
            _changed[scene.name_full] = 0.0
    if _changed:
        _schedule_export()


_HANDLERS = (("depsgraph_update_post", _on_depsgraph_update), ("load_post", _on_load),
             ("undo_post", _on_undo), ("redo_post", _on_undo))


def register():
    app_handlers.add(_HANDLERS)


def unregister():
    app_handlers.remove(_HANDLERS)
    if bpy.app.timers.is_registered(_export_when_quiet):
        bpy.app.timers.unregister(_export_when_quiet)
    _digests.clear()
    _changed.clear()
