"""Accumulate Snow without the UI: the scene's settings to a bake, the bake's frames to scene objects, and
Free. The operators, the panel and the command line are thin layers over these functions.

Frame numbers: the bake's frame n (n frames of snowfall; 0 is the bare scene) is file snow_000n.vdb and
shows at scene frame Start - 1 + n, so with Start = 1 (the default) file number = scene frame.
"""

import dataclasses
import os
import stat
import tempfile
from typing import Any, NamedTuple

import bpy

from . import (bake_job, cache, geometry_watch, mesh_export, native, preferences, properties, scene_import,
               settings_table)
from .settings_table import GRID_OF_OUTPUT


def props(scene):
    return scene.snow_buildup


# ---- settings ------------------------------------------------------------------------------------------

def engine_setting_names():
    return native.submodule("scene").valid_setting_names()


def visible_settings(section=None):
    """The table rows the loaded engine has (of one panel section)."""
    rows = settings_table.available(engine_setting_names())
    return [s for s in rows if section is None or s.section == section]


def frame_count(scene):
    p = props(scene)
    if p.frame_end < p.frame_start:
        raise ValueError(f"the frame range {p.frame_start}-{p.frame_end} is empty: End must not be before Start")
    return p.frame_end - p.frame_start + 1


def bake_settings(scene):
    """The engine's full settings dict for this scene's bake: the panel's values, the engine's defaults for
    settings the panel does not show (as the cache stores them). ValueError for a bad value or frame range."""
    p = props(scene)
    values = {s.name: getattr(p, s.name) for s in settings_table.SETTINGS}
    settings = settings_table.engine_settings(values, engine_setting_names(), frame_count(scene))
    return native.submodule("scene").validate_settings(settings, "Snow settings")


def output_path(filepath):
    """Absolute path for ``filepath``; '//' means this document's private temporary folder while the .blend
    is unsaved (unsaved_directory())."""
    if filepath.startswith("//") and not bpy.data.filepath:
        return os.path.normpath(os.path.join(unsaved_directory(), filepath[2:]))
    return os.path.normpath(os.path.abspath(bpy.path.abspath(filepath)))


_unsaved = {"directory": None}


def unsaved_directory():
    """What '//' means in this unsaved document: a folder of its own in private_temp_directory() (mode
    0700, by mkdtemp), so two unsaved files (two Blenders, or File > New) never share a cache."""
    base = private_temp_directory()  # checked every time: the folder may have been replaced meanwhile
    directory = _unsaved["directory"]
    if directory is None or os.path.dirname(directory) != base or not _own_directory(directory):
        directory = _unsaved["directory"] = tempfile.mkdtemp(prefix="unsaved-", dir=base)
    return directory


def _own_directory(path):
    try:
        st = os.lstat(path)
    except OSError:
        return False
    return stat.S_ISDIR(st.st_mode) and st.st_uid == os.getuid()


def new_document():
    """Another .blend was opened (or File > New): its unsaved '//' gets a new folder when it is first used."""
    _unsaved["directory"] = None


def private_temp_directory():
    """``$TMPDIR/snow_buildup-<uid>``, mode 0700 and this user's: never a shared fixed path another user
    could plant links in. ValueError when something else already has that name."""
    path = os.path.join(tempfile.gettempdir(), f"snow_buildup-{os.getuid()}")
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    st = os.lstat(path)
    if not stat.S_ISDIR(st.st_mode) or st.st_uid != os.getuid() or st.st_mode & 0o077:
        raise ValueError(f"{path} is not a private folder of yours (a link, another user's, or open to others); "
                         f"remove it, or save the .blend or set a Cache directory")
    return path


def resolved_cache_directory(scene):
    """The absolute cache directory of the scene's Cache setting."""
    directory = props(scene).cache_directory.strip()
    if not directory:
        raise ValueError(f"the Cache directory of scene '{scene.name}' is empty; set one, e.g. //snow_cache/")
    return output_path(directory)


def cache_directory(scene):
    """The scene's cache directory; ValueError when an earlier scene of this file has the same one (one
    scene's Free or bake would delete or refuse the other's frames)."""
    directory = resolved_cache_directory(scene)
    owner = next((other for other in bpy.data.scenes if other != scene and _resolves_to(other, directory)), None)
    if owner is not None and list(bpy.data.scenes).index(owner) < list(bpy.data.scenes).index(scene):
        raise ValueError(f"scene '{scene.name}' has the Cache directory of scene '{owner.name}' ({directory}); "
                         f"clear its Cache field to give it a folder of its own")
    return directory


def _resolves_to(scene, directory):
    try:
        return resolved_cache_directory(scene) == directory
    except (ValueError, OSError):
        return False


def pin_cache_directory(scene):
    """A bake is about to write the scene's automatic folder: store it, so that renaming the scene keeps it."""
    p = props(scene)
    if not properties.is_cache_set(p):
        p.cache_directory = p.cache_directory


def frame0_filepath(scene):
    """snow_0000.vdb as the Volume should store it: relative to the .blend when the setting is, so the
    folder of a saved .blend can move with its cache."""
    path = cache.first_file(cache_directory(scene))
    if props(scene).cache_directory.startswith("//") and bpy.data.filepath:
        return bpy.path.relpath(path)
    return path


# ---- cache state ---------------------------------------------------------------------------------------

def cache_info(scene):
    """snowbuild.bake.CacheState of this scene's cache for its current settings and, once
    geometry_watch knows it, the geometry of the objects it was baked from: the panel offers Resume only
    where the bake will accept it."""
    return cache.inspect(cache_directory(scene), bake_settings(scene), geometry_watch.digest(scene))


def is_locked(scene):
    """Settings that a cached frame depends on cannot change while the cache holds frames (or a bake runs)."""
    if bake_job.current() is not None:
        return True
    try:
        return not cache_info(scene).empty
    except (ValueError, RuntimeError, OSError):
        return False


# ---- baking --------------------------------------------------------------------------------------------

def bake_objects(context, resume):
    """The objects to bake: the selection for a new bake, the remembered ones for Resume.

    Resume falls back to the selection when nothing is remembered (an undo can take the list back while
    the cache stays on disk); the cache's geometry check still refuses objects it was not baked from.
    """
    p = props(context.scene)
    if not resume or not p.objects:
        return list(context.selected_objects)
    if any(item.object is None for item in p.objects):
        raise ValueError("an object the cache was baked from no longer exists; Free the cache and bake again")
    return [item.object for item in p.objects]


class Plan(NamedTuple):
    """A bake checked and ready to start (plan()), nothing of the scene changed yet."""

    settings: dict
    directory: str
    exported: Any  # mesh_export's result: meshes, digest, objects, warnings
    cached: Any  # snowbuild.bake.CacheState of the directory for this bake

    @property
    def starts_with_scan(self):
        """A bake from scratch (not a Resume): it scan-converts the objects first."""
        return self.cached.empty


def plan(context, resume=False):
    """Check a bake of the scene (the selection, or the cache's objects on Resume) without changing anything.

    Raises ValueError (nothing to bake, bad settings, a cache of another bake), OSError (the cache
    directory cannot be written) or native.NativeModuleError, each with a message for the user.
    """
    scene = context.scene
    if bake_job.current() is not None:
        raise ValueError("a snow bake is already running; wait for it or press Esc")
    settings = bake_settings(scene)
    directory = cache_directory(scene)
    exported = mesh_export.export_objects(bake_objects(context, resume), context.evaluated_depsgraph_get())
    cache.check_writable(directory)
    held = native.submodule("cache_files").busy(directory)
    if held:
        raise ValueError(held)
    info = cache.inspect(directory, settings, exported.digest)
    if info.mismatch:
        raise ValueError(f"the cache {info.mismatch}; Free it "
                         f"or choose another Cache directory")
    return Plan(settings, directory, exported, info)


def estimate(scene, planned):
    """snowbuild.estimate.BakeEstimate of a planned bake from scratch (a quick probe, about 0.3 s),
    remembered for the panel; None for a Resume (its frames' times are known) or when the probe itself
    failed (the bake then says why, with its own message)."""
    if not planned.starts_with_scan:
        return None
    try:
        result = native.submodule("estimate").estimate_bake(planned.exported.meshes, planned.settings)
    except (ValueError, RuntimeError) as error:
        print(f"Snow: no estimate for scene '{scene.name}': {error}")
        return None
    # The panel keeps the figures only: the probe's grid (result.solid) goes to the bake, and no further.
    _estimates[scene.name] = (_compared_settings(planned.settings), dataclasses.replace(result, solid=None))
    return result


_estimates = {}  # scene name -> (settings without 'frames', BakeEstimate): the last estimate made


def _compared_settings(settings):
    return {k: v for k, v in settings.items() if k != "frames"}


def last_estimate(scene):
    """The last estimate made for the scene while its settings are still the ones it was made for, or None."""
    entry = _estimates.get(scene.name)
    if entry is None:
        return None
    try:
        same = entry[0] == _compared_settings(bake_settings(scene))
    except (ValueError, RuntimeError):
        return None
    return entry[1] if same else None


def confirmation_reasons(context, estimated):
    """Why the bake should be confirmed before it starts (empty: start at once): the estimate's figures
    over the preferences' limits. Not for a scene over the memory budget: the bake refuses it at once, with
    the engine's message, and asking first would only delay that."""
    if estimated is None or estimated.over_budget:
        return []
    return estimated.large_reasons(*preferences.confirm_limits(context))


def confirmation_lines(estimated, reasons):
    """The confirmation dialog's text, line by line."""
    return ([f"This bake looks large: {', '.join(reasons)}."] + estimated.lines() +
            ["OK bakes; Esc or moving away cancels. A larger Voxel Size or Package Radius makes it smaller."])


def start(context, planned, estimated=None):
    """The BakeJob of a planned bake (not started): from here the scene remembers the bake (its cache folder,
    its objects)."""
    scene = context.scene
    if bake_job.current() is not None:
        raise ValueError("a snow bake is already running; wait for it or press Esc")
    exported = planned.exported
    job = bake_job.BakeJob(exported.meshes, planned.settings, planned.directory, exported.digest,
                           estimate=estimated, sources=exported.sources)
    pin_cache_directory(scene)
    _remember_objects(scene, exported.objects)
    geometry_watch.remember(scene, exported.digest)
    return job


def prepare(context, resume=False, estimated=None):
    """A BakeJob for the scene (not started) and the warnings about skipped objects: plan() then start().
    ``estimated``: a BakeEstimate to report before the scan, or True to make one in the bake itself."""
    planned = plan(context, resume)
    return start(context, planned, estimated), planned.exported.warnings


def _remember_objects(scene, objects):
    p = props(scene)
    if [item.object for item in p.objects] == list(objects):
        return
    p.objects.clear()
    for ob in objects:
        p.objects.add().object = ob


def run_blocking(context, resume=False, on_progress=None):
    """Bake in this thread (the operator's execute()); returns (job, warnings) and shows the frames."""
    job, warnings = prepare(context, resume)
    job.run(on_progress)
    finish(context.scene, job)
    return job, warnings


def finish(scene, job, shown=False):
    """A bake ended (done, canceled or failed): show every frame on disk (asked of the directory, not the
    job: after a failure the files may be gone). A bake refused before it reached a frame shows nothing:
    the frames on disk are not its own to show."""
    cache.forget()
    last = native.submodule("bake").cached_frames(job.directory)
    if last >= 0 and (shown or job.last_done >= 0):
        (extend_frames if shown else show_frames)(scene, last)
    if props(scene).mesh_object is not None:
        scene_import.set_preview(props(scene).mesh_object)  # the finished snow at full resolution


# ---- the scene objects ---------------------------------------------------------------------------------

def show_frames(scene, last):
    """Show cached frames 0..``last`` (new Volume datablock); nothing when there are none."""
    if last < 0:
        return
    p = props(scene)
    volume_object, mesher = scene_import.show_cache(
        frame0_filepath(scene), last, p.frame_start - 1, GRID_OF_OUTPUT[p.output], gap_metres(scene),
        snow_collection(scene), volume_object=p.volume_object, mesher=p.mesh_object)
    p.volume_object, p.mesh_object = volume_object, mesher


def snow_collection(scene):
    """The collection of the scene's Snow objects, made and linked to the scene when needed."""
    p = props(scene)
    p.collection = scene_import.snow_collection(scene, own_collection(scene))
    return p.collection


def own_collection(scene):
    """The scene's Snow collection: the one its settings remember or, in a file from before each scene had
    its own, the add-on's collection holding the scene's Volume object (None: a new one is made)."""
    p = props(scene)
    if p.collection is not None:
        return p.collection
    if p.volume_object is not None:
        return next((c for c in p.volume_object.users_collection if scene_import.is_generated(c)), None)
    return None


def extend_frames(scene, last):
    """More frames are on disk: let the Volume play them too."""
    p = props(scene)
    if p.volume_object is None or p.volume_object.data is None:
        show_frames(scene, last)
    else:
        scene_import.extend_cache(p.volume_object, last)


# While baking, the snow mesh is made at cells of this many voxels (scene_import.set_preview): each frame
# that lands is meshed and drawn on the UI thread. Half the resolution drew in about a third of the time; a
# third of it took the pass that shows a frame in Xvfb from 0.22-0.29 s to 0.21-0.25 s (the target: 0.25 s).
PREVIEW_VOXELS = 3.0


def brings_snow(event):
    """Whether a bake's Progress brings frames to show: a frame from 1 on, or a resumed or finished cache.
    Frame 0 is the scene before any snow: nothing to see yet, and in a viewport drawn in software the
    redraws that taking it in sets off (the anti-aliasing's eight) took the CPU from frame 1's bake."""
    return event.kind in ("resume", "up_to_date") or (event.kind == "frame" and event.frame >= 1)


def apply_progress(scene, events, shown):
    """Bring the scene up to date with a bake's Progress values; returns whether the objects exist now.

    ``shown`` says whether this bake has made its objects yet: the first frame it reports makes them
    (with a new datablock), later frames only extend the sequence.
    """
    last = max((e.frame for e in events if brings_snow(e)), default=None)
    if last is None:
        return shown
    if shown:
        extend_frames(scene, last)
    else:
        show_frames(scene, last)
    p = props(scene)
    if p.mesh_object is not None:
        scene_import.set_preview(p.mesh_object, PREVIEW_VOXELS * settings_table.rounded(p.voxel_size))
    if props(scene).follow_bake and any(e.kind == "frame" for e in events):
        scene.frame_current = props(scene).frame_start - 1 + last  # a live bake: the snow grows on screen
    return True


def gap_metres(scene):
    p = props(scene)
    return p.gap * settings_table.rounded(p.voxel_size)


def update_display(scene):
    """Output or Gap changed: re-mesh the other grid or move the mesh, without re-baking."""
    p = props(scene)
    if p.mesh_object is None or not any(m.type == "VOLUME_TO_MESH" for m in p.mesh_object.modifiers):
        return
    scene_import.set_mesher_level(p.mesh_object, GRID_OF_OUTPUT[p.output], 0.0)
    scene_import.set_gap(p.mesh_object, gap_metres(scene))


def follow_cache(scene):
    """The Cache setting changed: the Volume plays the frames of the new directory (none, if it has none),
    so the panel and the viewport never show two caches. A running bake keeps the directory it writes."""
    p = props(scene)
    ob = p.volume_object
    if ob is None or ob.type != "VOLUME" or ob.data is None or bake_job.current() is not None:
        return
    try:
        directory = cache_directory(scene)
    except (ValueError, OSError):
        return
    if output_path(os.path.dirname(ob.data.filepath)) == directory:
        return
    cache.forget()
    try:
        last = native.submodule("bake").cached_frames(directory)
        if last >= 0:
            show_frames(scene, last)
        else:
            ob.data.filepath = frame0_filepath(scene)
    except (ValueError, RuntimeError, OSError) as error:  # a property update must not raise
        print(f"Snow: scene '{scene.name}': cannot show the frames of {directory}: {error}")


def free(scene):
    """Delete the files a bake wrote in the cache directory (nothing else) and the objects that showed
    them; returns the paths removed."""
    if bake_job.current() is not None:
        raise ValueError("a snow bake is running; press Esc to stop it before freeing its cache")
    p = props(scene)
    removed = native.submodule("bake").free(cache_directory(scene))
    cache.forget()
    scene_import.remove_objects(p.volume_object, p.mesh_object, collection=own_collection(scene))
    p.volume_object = p.mesh_object = p.collection = None
    p.objects.clear()
    return removed
