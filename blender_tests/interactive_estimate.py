"""Driven by test_estimate_dialog.py in a real window (xvfb-run): Accumulate Snow asks before a large bake and
starts a small one at once; the scan conversion's progress moves and Esc stops it within a second.

    xvfb-run -a blender --factory-startup --enable-event-simulate --window-geometry 0 0 800 600 \\
        --python blender_tests/interactive_estimate.py -- TMP_DIR

1. The demo scene (scripts/demo_scene.py) with the default limits: no dialog, the bake starts (Esc ends it).
2. The issue's scene, a 100 m plane and a 20 m cube at the default 5 cm voxels (asking past 30 s or
   1 GiB, so that its 1.3 GiB asks however fast the machine is): invoke shows the dialog
   with the estimate and starts nothing (no job, no file, no object, no remembered objects); Esc closes it
   and still nothing has happened.
3. The same, confirmed with Return: the bake starts; while it scan-converts, the engine's percentage is
   read every tick and must only grow, and grow; Esc must end the bake within ESC_LIMIT.
4. The small test scene with "ask before frames over 0 s": the dialog, Return, and the bake runs to its end.
Prints "RESULT name value" lines and "DRIVER OK"/"DRIVER FAILED"; exits 0 only if every check passed.
"""

import os
import sys
import time
from types import SimpleNamespace

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
import _driver  # noqa: E402
from _driver import expect, finish, guarded, result  # noqa: E402

_support.setup_paths()
sys.path.insert(0, os.path.join(_support.REPO, "scripts"))

import addon_utils  # noqa: E402
import bpy  # noqa: E402

import demo_scene  # noqa: E402
from snow_buildup import bake_job, baking  # noqa: E402

TMP = sys.argv[sys.argv.index("--") + 1]
TICK = 0.05
ESC_LIMIT = 1.0
SCAN_WATCH = 4  # seconds of the issue scene's scan conversion watched before Esc


def window_context():
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return bpy.context.temp_override(window=window, area=area, region=region, screen=window.screen)


def invoke():
    with window_context():
        return bpy.ops.snow_buildup.accumulate("INVOKE_DEFAULT")


def press(key):
    window = bpy.context.window_manager.windows[0]
    # The dialog opens under the mouse; put the mouse in the middle of the window, where it will be.
    window.event_simulate(type="MOUSEMOVE", value="NOTHING", x=400, y=300)
    window.event_simulate(type=key, value="PRESS")
    window.event_simulate(type=key, value="RELEASE")


def later(step, delay=TICK):
    bpy.app.timers.register(guarded(step), first_interval=delay)


def files_in(directory):
    return sorted(os.listdir(directory)) if os.path.isdir(directory) else []


def limits(seconds, gib):
    prefs = bpy.context.preferences.addons["snow_buildup"].preferences
    prefs.confirm_seconds, prefs.confirm_memory_gib = seconds, gib


def wait_for_end(job, then):
    def tick():
        if job.finished.is_set() and bake_job.current() is None:
            later(then, 0.3)  # the modal's last timer tick shows the frames and ends the operator
            return None
        return TICK
    later(tick)


# ---- 1. the demo scene starts at once ---------------------------------------------------------------

def step_demo():
    demo_scene.build_scene()
    demo_scene.snow_settings(bpy.context.scene, SimpleNamespace(voxel_size=0.02, radius=0.04, snowfall=0.012,
                                                                temperature=-5.0, frames=4))
    baking.props(bpy.context.scene).cache_directory = os.path.join(TMP, "demo")
    started = time.perf_counter()
    expect(invoke() == {"RUNNING_MODAL"}, "demo: invoke")
    job = bake_job.current()
    result("demo_invoke_s", f"{time.perf_counter() - started:.2f}")
    expect(job is not None, "demo: the bake did not start at once (a dialog was shown?)")
    estimate = job.estimate if job is not None else None
    result("demo_estimate", estimate.summary() if estimate is not None else None)
    if job is None:
        return finish()
    job.cancel()
    wait_for_end(job, step_issue_dialog)


# ---- 2. the issue's scene asks first, and Esc leaves everything as it was ------------------------

def issue_scene():
    _support.clear_scene()
    baking.props(bpy.context.scene).objects.clear()  # the demo bake's, whose objects are gone
    bpy.ops.mesh.primitive_plane_add(size=100.0, location=(0.0, 0.0, 0.0))
    plane = bpy.context.active_object
    bpy.ops.mesh.primitive_cube_add(size=20.0, location=(0.0, 0.0, 10.0))
    cube = bpy.context.active_object
    _support.select_only([plane, cube])
    p = baking.props(bpy.context.scene)
    p.cache_directory = os.path.join(TMP, "issue")
    p.voxel_size, p.radius, p.snowfall, p.frame_start, p.frame_end = 0.05, 0.05, 0.01, 1, 24
    return p


def nothing_happened(what):
    p = baking.props(bpy.context.scene)
    expect(bake_job.current() is None, f"{what}: a bake is running")
    expect(files_in(p.cache_directory) == [], f"{what}: files in the cache: {files_in(p.cache_directory)}")
    expect(len(p.objects) == 0, f"{what}: the scene remembers objects {[i.object for i in p.objects]}")
    expect(p.volume_object is None and p.mesh_object is None, f"{what}: Snow objects were made")
    names = sorted(ob.name for ob in bpy.data.objects)
    expect(names == ["Cube", "Plane"], f"{what}: objects are {names}")


def step_issue_dialog():
    issue_scene()
    # Ask past 30 s (the default) or 1 GiB: the scene's ~1.3 GiB asks on any machine, however fast its frames.
    limits(30.0, 1.0)
    started = time.perf_counter()
    expect(invoke() == {"RUNNING_MODAL"}, "issue: invoke did not open the dialog")
    result("issue_invoke_s", f"{time.perf_counter() - started:.2f}")
    nothing_happened("issue, dialog open")
    estimate = baking.last_estimate(bpy.context.scene)
    expect(estimate is not None, "issue: no estimate")
    if estimate is None:
        return finish()
    lines = baking.confirmation_lines(estimate, baking.confirmation_reasons(bpy.context, estimate))
    for line in lines:
        result("issue_dialog", line)
    text = "\n".join(lines)
    # The numbers: the plane is a slab 3 voxels thick whose faces' bands (3 voxels each side) overlap, about
    # 2000^2 * 8 = 32 million voxels at 5 cm, and the cube's faces about 6 * 400^2 * 6 = 5.8 million (36.1
    # million measured by the scan itself); the snowfall over 100 x 100 m is 0.01 * 1e4 / (4/3 pi 0.05^3).
    expect(30e6 <= estimate.voxels <= 45e6, f"issue: {estimate.voxels} voxels")
    expect(abs(estimate.packages - 190986) <= 0.1 * 190986, f"issue: {estimate.packages} packages")
    # Four grids of about 9 bytes a voxel (1.2 GiB for 36 million voxels, measured: 0.32 GiB a grid).
    expect(0.8 * 2**30 <= estimate.memory_bytes <= 2 * 2**30, f"issue: {estimate.memory_bytes} bytes")
    expect(estimate.scan_seconds > 0 and estimate.frame_seconds > 0, f"issue: {estimate.summary()}")
    for fragment in (f"Voxels: {estimate.voxels / 1e6:.1f} million", "Memory: about", "GiB",
                     f"Snow packages: {estimate.packages:,} a frame", "Scan conversion: about", "Each frame: about",
                     "24 frames"):
        expect(fragment in text, f"issue: {fragment!r} not in the dialog")
    press("ESC")
    later(step_issue_escaped, 0.5)


def step_issue_escaped():
    nothing_happened("issue, after Esc in the dialog")
    expect(invoke() == {"RUNNING_MODAL"}, "issue: second invoke")
    nothing_happened("issue, dialog open again")
    press("RET")
    later(step_issue_confirmed, 0.2)


# ---- 3. confirmed: the scan conversion's progress moves, and Esc stops it ------------------------

def step_issue_confirmed():
    job = bake_job.current()
    expect(job is not None, "issue: Return in the dialog did not start the bake")
    if job is None:
        return finish()
    expect(job.estimate is not None, "issue: the bake did not get the dialog's estimate")
    watch = SimpleNamespace(job=job, start=time.perf_counter(), percents=[], engine=[], fractions=[],
                            statuses=set())

    def tick():
        percent = job.scan_percent()
        now = time.perf_counter()
        watch.gap = max(getattr(watch, "gap", 0.0), now - getattr(watch, "last", now))
        watch.last = now
        if percent is not None:
            watch.percents.append(percent)
            watch.engine.append(job.engine_percent())
            watch.fractions.append(job.fraction())
            watch.statuses.add(job.status())
        if time.perf_counter() - watch.start < SCAN_WATCH and not job.finished.is_set():
            return TICK
        result("issue_scan_percents", watch.percents)
        result("issue_engine_percents", watch.engine)
        result("issue_max_tick_gap_s", f"{watch.gap:.3f}")
        for status in sorted(watch.statuses)[:3]:
            result("issue_status", status)
        # At least one reading a second: on this 2-core machine under other jobs' load, Xvfb's software
        # redraws (whose renderer runs threads of its own beside the scan's) leave the main loop ~0.75 s
        # between ticks at worst, measured.
        expect(len(watch.percents) >= SCAN_WATCH, f"issue: only {len(watch.percents)} readings of the progress")
        for name, values in (("progress", watch.percents), ("engine's percentage", watch.engine),
                             ("progress bar", watch.fractions)):
            expect(all(b >= a for a, b in zip(values, values[1:])), f"issue: the {name} went back: {values}")
        # What the status line and the progress bar show moves: several steps up in SCAN_WATCH seconds.
        expect(len(set(watch.percents)) >= 3, f"issue: the progress did not move in {SCAN_WATCH} s: {watch.percents}")
        expect(len(set(watch.fractions)) >= 3, f"issue: the progress bar did not move: {watch.fractions}")
        expect(len(watch.statuses) >= 3, f"issue: the status line did not change: {watch.statuses}")
        expect(job.last_done < 0, "issue: the scan conversion ended before Esc: the scene is too small for this")
        watch.esc_at = time.perf_counter()
        press("ESC")
        later(lambda: stopped(watch))
        return None
    later(tick)


def stopped(watch):
    job = watch.job
    if not job.finished.is_set():
        if time.perf_counter() - watch.esc_at < 10.0:
            return TICK
    latency = (job.ended or time.perf_counter()) - watch.esc_at
    result("issue_esc_to_worker_end_s", f"{latency:.3f}")
    if job.cancel_time is not None:  # of which Blender's event loop took this to hand Esc to the operator
        result("issue_esc_to_cancel_s", f"{job.cancel_time - watch.esc_at:.3f}")
    result("issue_outcome", job.outcome()[1])
    expect(latency <= ESC_LIMIT, f"issue: Esc took {latency:.3f} s to stop the scan conversion")
    expect("canceled" in job.outcome()[1], job.outcome()[1])
    wait_for_end(job, step_small_confirmed)
    return None


# ---- 4. a small bake, asked for by the limits, runs to its end once confirmed ----------------------

def step_small_confirmed():
    expect(baking.props(bpy.context.scene).volume_object is None, "issue: Snow objects after a canceled scan")
    _support.snow_scene()
    _support.configure(os.path.join(TMP, "small"), frame_end=2)
    limits(0.0, 64.0)  # ask for every bake
    expect(invoke() == {"RUNNING_MODAL"}, "small: invoke")
    expect(bake_job.current() is None, "small: the bake started without asking")
    press("RET")

    def started():
        job = bake_job.current()
        if job is None:  # a bake this small (its scan conversion the estimate's own) can be over already
            expect(baking.cache_info(bpy.context.scene).complete, "small: Return did not start the bake")
            return later(lambda: small_done(None), 0.5)  # the modal's next ticks (0.1 s) end it
        wait_for_end(job, lambda: small_done(job))
    later(started, 0.2)


def small_done(job):
    p = baking.props(bpy.context.scene)
    if job is not None:
        result("small_outcome", job.outcome()[1])
        expect(job.succeeded, f"small: {job.outcome()}")
    expect(baking.cache_info(bpy.context.scene).complete, "small: the cache is not complete")
    expect(p.volume_object is not None and p.mesh_object is not None, "small: no Snow objects")
    finish()


addon_utils.enable("snow_buildup", default_set=True)
_driver.start(step_demo, 1.0, timeout=80.0)
