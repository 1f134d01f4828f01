"""The panel's Cache and the Volume that plays it name one directory, across Save, Save As and opening a file.

Blender rewrites the Volume's file path when a .blend is saved elsewhere (a relative path is re-based on
the new folder; an unsaved file's absolute paths become relative), but not the Cache setting, which is a
plain string of this add-on. So, after a save and after a file is opened, the setting follows whichever
of the two holds the scene's frames (the Volume's, when both do: that is the snow the user sees), and
the Volume is pointed back at the setting's directory when only that one does. Blender 3.4's save_pre
is not told where the file goes, so nothing can be decided before the save.

Saving an unsaved .blend moves its frames out of the private temporary folder to where '//' now points
(//snow_cache/<scene>/), so the snow travels with the file; when that folder already holds another
bake's files, nothing moves and the scene keeps its temporary folder, by absolute path, with a warning.
"""

import os

import bpy

from . import app_handlers, baking, cache, native, scene_import
from .mesh_export import GENERATED_KEY

_to_move = {}  # scene name -> its cache directory in the unsaved document's temporary folder
_notices = {}  # scene name -> what the last save could not do, shown in the panel


def notice(scene):
    """What the panel should warn about the scene's cache folder: what the last save could not do, or that
    a saved .blend still keeps its frames in the temporary folder (None: nothing)."""
    if scene.name_full in _notices:
        return _notices[scene.name_full]
    if not bpy.data.filepath:
        return None
    try:
        directory, temporary = baking.resolved_cache_directory(scene), baking.private_temp_directory()
    except (ValueError, OSError):
        return None
    if directory.startswith(temporary + os.sep) and native.submodule("bake").cached_frames(directory) >= 0:
        return (f"the frames are in the temporary folder {directory}, which the system may empty; move them "
                f"next to the .blend and set the Cache there")
    return None


def sync(scene):
    """Point the Cache setting and the scene's Volume at one directory; returns what moved ("cache",
    "volume" or "")."""
    p = baking.props(scene)
    ob = p.volume_object
    if ob is None or ob.type != "VOLUME" or ob.data is None or not ob.get(GENERATED_KEY):
        return ""
    played_path = os.path.dirname(ob.data.filepath)
    played = baking.output_path(played_path)
    try:
        setting = baking.resolved_cache_directory(scene)
    except (ValueError, OSError):
        setting = None
    if setting == played:
        return ""
    bake = native.submodule("bake")
    if bake.cached_frames(played) >= 0:
        p.cache_directory = played_path.rstrip("/") + "/"
        return "cache"
    last = bake.cached_frames(setting) if setting else -1
    if last >= 0:
        baking.show_frames(scene, last)
        return "volume"
    return ""


def _sync_all():
    for scene in bpy.data.scenes:
        try:
            sync(scene)
        except (ValueError, RuntimeError, OSError) as error:  # the engine is missing, a folder unreadable
            print(f"Snow: scene '{scene.name}': cannot check its cache: {error}")


def _move_out_of_temp(scene, source):
    """The unsaved document holding the scene's frames in ``source`` was saved: move them next to it."""
    target = baking.resolved_cache_directory(scene)
    if target == source:
        return
    p = baking.props(scene)
    try:
        moved = cache.move_frames(source, target)
    except (ValueError, RuntimeError, OSError) as error:
        # Kept where the frames are, by absolute path now that '//' means the .blend's folder.
        p.cache_directory = source.rstrip("/") + "/"
        _notices[scene.name_full] = (f"the cache stays in {source}: {error}. Move it by hand, or choose "
                                     f"another Cache and bake again")
        print(f"Snow: scene '{scene.name}': {_notices[scene.name_full]}")
        return
    if moved and p.volume_object is not None:
        baking.show_frames(scene, native.submodule("bake").cached_frames(target))
        print(f"Snow: scene '{scene.name}': moved {moved} cache files from {source} to {target}")


def adopt_collections():
    """Give each scene a Snow collection of its own in a file from before (one "Snow Buildup" linked to
    every scene that baked): the scene's objects move to a new one when an earlier scene claimed it."""
    owners = {}
    for scene in bpy.data.scenes:
        p = baking.props(scene)
        collection = baking.own_collection(scene)
        if collection is None:
            continue
        if collection.name_full in owners:
            shared, collection = collection, scene_import.snow_collection(scene)
            for ob in (p.volume_object, p.mesh_object):
                if ob is not None and ob.name in shared.objects:
                    collection.objects.link(ob)
                    shared.objects.unlink(ob)
        p.collection = collection
        owners[collection.name_full] = scene
    for scene in bpy.data.scenes:
        for child in list(scene.collection.children):
            owner = owners.get(child.name_full)
            if owner is not None and owner != scene and scene_import.is_generated(child):
                scene.collection.children.unlink(child)


@bpy.app.handlers.persistent
def _on_save_pre(*_args):
    _to_move.clear()
    if bpy.data.filepath:
        return
    for scene in bpy.data.scenes:
        if baking.props(scene).cache_directory.startswith("//"):
            try:
                _to_move[scene.name_full] = baking.resolved_cache_directory(scene)
            except (ValueError, OSError):
                pass


@bpy.app.handlers.persistent
def _on_save_post(*_args):
    moves = dict(_to_move)
    _to_move.clear()
    for scene in bpy.data.scenes:
        source = moves.get(scene.name_full)
        if source is not None and bpy.data.filepath:  # not a copy: the document itself is saved now
            try:
                _move_out_of_temp(scene, source)
            except (ValueError, RuntimeError, OSError) as error:
                print(f"Snow: scene '{scene.name}': cannot move its cache: {error}")
    _sync_all()


@bpy.app.handlers.persistent
def _on_load_post(*_args):
    baking.new_document()
    _notices.clear()
    adopt_collections()
    _sync_all()


_HANDLERS = (("save_pre", _on_save_pre), ("save_post", _on_save_post), ("load_post", _on_load_post))


def register():
    app_handlers.add(_HANDLERS)


def unregister():
    app_handlers.remove(_HANDLERS)
