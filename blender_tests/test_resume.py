"""A bake stopped after frame 2 and resumed equals an uninterrupted one, grid for grid; Resume bakes the
objects the cache was made from (not the selection) and refuses when they have moved."""

import os
import shutil
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402
import numpy as np  # noqa: E402

import snow_buildup  # noqa: E402
from _support import check  # noqa: E402
from snow_buildup import bake_job, baking, geometry_watch, native  # noqa: E402

DX = 0.06
FRAMES = 5
STOP_AFTER = 2
TMP = tempfile.mkdtemp(prefix="snow_resume_")
WHOLE, STOPPED = os.path.join(TMP, "whole"), os.path.join(TMP, "stopped")


def _bake(directory, resume=False):
    _support.configure(directory, voxel_size=DX, frame_end=FRAMES)
    return bpy.ops.snow_buildup.accumulate(resume=resume)


def _stop_after(frame):
    """An observer that cancels the job once ``frame`` is on disk, as Esc would (from the bake's thread)."""
    def observer(job, progress):
        if progress.kind == "frame" and progress.frame == frame:
            job.cancel()
    return observer


def _sample_points():
    rng = np.random.default_rng(7)
    box = rng.uniform((-0.8, -0.8, -0.2), (0.8, 0.8, 0.9), (20000, 3))
    near = _grids(WHOLE, FRAMES)["surface"].to_mesh()[0].astype(np.float64)  # on the snow surface itself
    return np.vstack([box, near + rng.normal(0, 0.3 * DX, near.shape)])


def _grids(directory, frame):
    return native.load().read_vdb(os.path.join(directory, f"snow_{frame:04d}.vdb"))[0]


def test_uninterrupted_bake():
    _support.snow_scene()
    check(_bake(WHOLE) == {"FINISHED"}, "uninterrupted bake")
    check(baking.cache_info(bpy.context.scene).last_frame == FRAMES, "frames")


def test_stop_keeps_the_frames_written():
    _support.select_only([bpy.data.objects[n] for n in ("Ground", "Sphere", "Box")])
    bake_job.observers.append(_stop_after(STOP_AFTER))
    try:
        result = _bake(STOPPED)
    finally:
        bake_job.observers.clear()
    # FINISHED: the scene changed (the frames baked are shown), so the operator's undo step keeps them.
    check(result == {"FINISHED"}, f"stopped bake returned {result}")
    k = native.submodule("bake").cached_frames(STOPPED)
    info = baking.cache_info(bpy.context.scene)
    print(f"     stopped: frames 0-{k} on disk, {sorted(os.listdir(STOPPED))[-1]} last; panel: resumable "
          f"{info.resumable}")
    # Frame STOP_AFTER + 1 runs while frame STOP_AFTER is written and reported: when it ends before the
    # cancel reaches it (this scene's frames take milliseconds), it is kept too, never lost.
    check(k in (STOP_AFTER, STOP_AFTER + 1) and info.resumable, f"cached {k}, {info}")
    check(not any(".tmp" in name for name in os.listdir(STOPPED)), "temporary files left")
    check(baking.props(bpy.context.scene).mesh_object is not None, "the frames baked are not shown")


def test_resume_uses_the_baked_objects_and_equals_the_whole_bake():
    _support.select_only([])  # Resume does not need (or use) the selection
    check(_bake(STOPPED, resume=True) == {"FINISHED"}, "resume")
    points = _sample_points()
    worst = {}
    for frame in range(STOP_AFTER + 1, FRAMES + 1):
        whole, resumed = _grids(WHOLE, frame), _grids(STOPPED, frame)
        for name in ("surface", "snow"):
            diff = np.abs(whole[name].sample(points) - resumed[name].sample(points)).max()
            worst[name] = max(worst.get(name, 0.0), float(diff))
            check(whole[name].active_voxel_count == resumed[name].active_voxel_count,
                  f"frame {frame} {name}: {whole[name].active_voxel_count} vs {resumed[name].active_voxel_count} voxels")
    print(f"     frames {STOP_AFTER + 1}-{FRAMES}, {len(points)} points each: max |phi whole - phi resumed| "
          f"surface {worst['surface']:.3g} m, snow {worst['snow']:.3g} m")
    check(worst["surface"] == 0.0 and worst["snow"] == 0.0, f"resumed grids differ: {worst}")
    check(baking.props(bpy.context.scene).volume_object.data.frame_duration == FRAMES + 1, "volume frames")


def _panel_state():
    """What the panel draws after the edits pause: the depsgraph handler saw them, the timer exported."""
    bpy.context.view_layer.update()
    geometry_watch.export_pending(force=True)
    return baking.cache_info(bpy.context.scene)


def test_resume_refuses_moved_geometry():
    _support.configure(STOPPED, voxel_size=DX, frame_end=FRAMES + 1)  # one more frame to bake
    check(_panel_state().resumable, "the panel does not offer Resume for an unchanged scene")
    sphere = bpy.data.objects["Sphere"]
    sphere.location.x += 0.2
    info = _panel_state()
    print(f"     sphere moved: resumable {info.resumable}, the panel says: {info.mismatch}")
    check(not info.resumable and "'Sphere' moved or changed shape" in info.mismatch, "the panel still offers Resume")
    _support.expect_operator_error(lambda: bpy.ops.snow_buildup.accumulate(resume=True), "different scene",
                                   "Free it")  # refused before the worker starts
    check(native.submodule("bake").cached_frames(STOPPED) == FRAMES, "the cache changed")
    sphere.location.x -= 0.2
    check(_panel_state().resumable, "moved back, the panel does not offer Resume again")


snow_buildup.register()
try:
    _support.run(test_uninterrupted_bake, test_stop_keeps_the_frames_written,
                 test_resume_uses_the_baked_objects_and_equals_the_whole_bake, test_resume_refuses_moved_geometry)
finally:
    shutil.rmtree(TMP, ignore_errors=True)
