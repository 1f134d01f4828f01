"""Driven by test_modal.py in a real window (xvfb-run, --enable-event-simulate): the modal Accumulate Snow.

    xvfb-run -a blender --factory-startup --enable-event-simulate --window-geometry 0 0 800 600 \\
        --python blender_tests/interactive_modal.py -- CACHE_DIR

Steps, each started from a bpy.app.timers callback once the window's event loop runs (the panel is drawn,
as a popover, in each state of the cache: empty, baking, resumable, complete):
  A. invoke -> RUNNING_MODAL; timer events advance frames, status and the Volume while this script's own
     timer keeps running (the UI is not blocked); it finishes with every frame on disk.
  B. a longer bake; after frame 2 a simulated Esc (Window.event_simulate) cancels it: frames kept, Resume.
  C. Resume (invoke) -> finishes from the kept frames.
Prints "RESULT name value" lines and "DRIVER OK"/"DRIVER FAILED"; exits 0 only if every check passed.
"""

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
import _driver  # noqa: E402
from _driver import expect, finish, guarded, log, result  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402

import snow_buildup  # noqa: E402
from snow_buildup import bake_job, baking, native, panel  # noqa: E402

CACHE = sys.argv[sys.argv.index("--") + 1]
DX = 0.02
FRAMES_A, FRAMES_B, FRAMES_C = 6, 40, 5
TICK = 0.02


def override():
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return bpy.context.temp_override(window=window, area=area, region=region, screen=window.screen)


def invoke(**props):
    with override():
        return bpy.ops.snow_buildup.accumulate("INVOKE_DEFAULT", **props)


def _record_panel_states():
    """Wrap the panel's button drawing to note which cache state each draw showed."""
    draw_buttons = panel._draw_bake_buttons

    def recording(layout, scene):
        if bake_job.current() is not None:
            state = "baking"
        else:
            info = baking.cache_info(scene)
            state = "empty" if info.empty else "resumable" if info.resumable else "complete"
        panel_states.add(state)
        return draw_buttons(layout, scene)
    panel._draw_bake_buttons = recording


panel_states = set()


def show_panel():
    """Draw the Snow panel and its sections now-ish, as a popover (the sidebar's tab cannot be picked here)."""
    with override():
        bpy.ops.wm.call_panel(name="VIEW3D_PT_snow_buildup", keep_open=True)


def close_popups():
    bpy.context.window_manager.windows[0].event_simulate(type="ESC", value="PRESS")
    bpy.context.window_manager.windows[0].event_simulate(type="ESC", value="RELEASE")


def cached():
    return native.submodule("bake").cached_frames(CACHE)


class Watch:
    """Samples the running bake from this script's own timer: if the worker blocked Blender, this would not
    run between frames."""

    def __init__(self, name, then, on_tick=None):
        self.name, self.then, self.on_tick = name, then, on_tick
        self.ticks, self.gaps, self.statuses, self.durations = 0, [], [], []
        self.started = self.last = time.perf_counter()
        self.job = bake_job.current()

    def __call__(self):
        now = time.perf_counter()
        self.gaps.append(now - self.last)
        self.last = now
        job = bake_job.current()
        if job is None:
            return self.done()
        self.ticks += 1
        status = job.status()
        if not self.statuses or self.statuses[-1] != status:
            self.statuses.append(status)
        volume = baking.props(bpy.context.scene).volume_object
        if volume is not None and volume.data is not None:
            self.durations.append(volume.data.frame_duration)
        if self.on_tick is not None:
            self.on_tick(self, job)
        return TICK

    def done(self):
        job = self.job
        level, text = job.outcome()
        result(f"{self.name}_outcome", text)
        result(f"{self.name}_seconds", f"{time.perf_counter() - self.started:.2f}")
        result(f"{self.name}_ticks_during_bake", self.ticks)
        result(f"{self.name}_max_tick_gap_s", f"{max(self.gaps):.3f}")
        per_frame = job.seconds_per_frame()
        result(f"{self.name}_s_per_frame", f"{per_frame:.3f}" if per_frame else "none")
        # The first status, then the first few of the frames (the scan's percentage makes a status a tick).
        shown = [s for i, s in enumerate(self.statuses) if i == 0 or not s.startswith("scan-converting")]
        result(f"{self.name}_statuses", " | ".join(shown[:4]))
        result(f"{self.name}_volume_frames_seen", sorted(set(self.durations)))
        bpy.app.timers.register(guarded(self.then), first_interval=0.2)
        return None


def step_a():
    _support.snow_scene()
    _support.configure(CACHE, voxel_size=DX, radius=0.05, snowfall=0.02, frame_end=FRAMES_A)
    outcome = invoke()
    result("a_invoke", sorted(outcome))
    expect(outcome == {"RUNNING_MODAL"}, f"invoke returned {outcome}")
    expect(bake_job.current() is not None, "no job running after invoke")
    bpy.app.timers.register(guarded(Watch("a", check_a, on_tick=show_panel_once)), first_interval=TICK)


def show_panel_once(watch, job):
    if job.last_done >= 1 and not getattr(watch, "panel_shown", False):
        watch.panel_shown = True
        show_panel()


def check_a():
    expect(cached() == FRAMES_A, f"A: frames 0-{cached()} cached, want 0-{FRAMES_A}")
    expect(log["a_outcome"].startswith("Snow: complete"), log["a_outcome"])
    # Frames became visible while baking: the Volume played more and more files before the end.
    seen = log["a_volume_frames_seen"]
    expect(len(seen) >= 3, f"A: the Volume grew through only {seen} during the bake")
    # A bake blocking Blender would let this script's timer run once, at the end.
    expect(log["a_ticks_during_bake"] >= 3, f"A: only {log['a_ticks_during_bake']} UI ticks during the bake")
    expect(float(log["a_max_tick_gap_s"]) < 0.5 * float(log["a_seconds"]), "A: the UI stalled")
    expect(any("s/frame" in s and "Esc to cancel" in s for s in log["a_statuses"].split(" | ")), "A: status text")
    volume = baking.props(bpy.context.scene).volume_object.data
    expect(volume.frame_duration == FRAMES_A + 1, f"A: volume plays {volume.frame_duration} files")
    show_panel()  # complete
    then(0.5, close_popups, 0.3, step_b)


def then(*delays_and_steps):
    """Run steps one after another with a delay before each, so that Blender redraws in between."""
    if not delays_and_steps:
        return
    delay, step, rest = delays_and_steps[0], delays_and_steps[1], delays_and_steps[2:]

    def run():
        step()
        then(*rest)
    bpy.app.timers.register(guarded(run), first_interval=delay)


def step_b():
    with override():
        bpy.ops.snow_buildup.free()
    expect(cached() == -1, "B: Free left frames")
    _support.select_only([bpy.data.objects[n] for n in ("Ground", "Sphere", "Box")])
    baking.props(bpy.context.scene).frame_end = FRAMES_B
    show_panel()  # empty; closed before the bake, where Esc must reach the operator, not the popover
    then(0.5, close_popups, 0.3, start_b)


def start_b():
    expect(invoke() == {"RUNNING_MODAL"}, "B: invoke")
    bpy.app.timers.register(guarded(Watch("b", check_b, on_tick=press_esc_after_frame_2)), first_interval=TICK)


def press_esc_after_frame_2(watch, job):
    global bake_job_b
    bake_job_b = job
    if job.last_done >= 2 and "esc_at" not in log:
        log["esc_at"] = time.perf_counter()
        log["frames_at_esc"] = job.last_done
        window = bpy.context.window_manager.windows[0]
        window.event_simulate(type="ESC", value="PRESS")
        window.event_simulate(type="ESC", value="RELEASE")


def check_b():
    stopped_after = time.perf_counter() - log["esc_at"]
    result("b_esc_to_stop_s", f"{stopped_after:.3f}")
    # Of that, the engine's part: from the operator's cancel() (on the Esc event) to the worker's end.
    result("b_cancel_to_worker_end_s", f"{bake_job_b.stop_latency():.3f}")
    result("b_frames_at_esc", log["frames_at_esc"])
    result("b_frames_kept", cached())
    expect("canceled at frame" in log["b_outcome"], log["b_outcome"])
    expect(log["frames_at_esc"] <= cached() < FRAMES_B // 2, "B: Esc did not stop the bake")
    # Prompt: the engine stops within a frame of the cancel (the rest of the wait is the UI's own latency).
    expect(bake_job_b.stop_latency() < max(0.5, 1.5 * float(log["b_s_per_frame"])), "B: slow to stop")
    expect(baking.cache_info(bpy.context.scene).resumable, "B: the cache cannot be resumed")
    expect(not any(".tmp" in n for n in os.listdir(CACHE)), "B: temporary files left")
    baking.props(bpy.context.scene).frame_end = FRAMES_C + cached()
    show_panel()  # resumable
    then(0.5, close_popups, 0.3, step_c)


def step_c():
    log["c_from"] = cached()
    _support.select_only([])
    expect(invoke(resume=True) == {"RUNNING_MODAL"}, "C: invoke resume")
    bpy.app.timers.register(guarded(Watch("c", check_c)), first_interval=TICK)


def check_c():
    want = baking.props(bpy.context.scene).frame_end
    result("c_resumed_from", log["c_from"])
    result("c_frames", cached())
    expect(cached() == want, f"C: frames 0-{cached()}, want 0-{want}")
    expect(log["c_outcome"].startswith("Snow: complete"), log["c_outcome"])
    result("panel_states_drawn", sorted(panel_states))
    expect(panel_states == {"empty", "baking", "resumable", "complete"}, f"panel drawn in {panel_states}")
    finish()


_record_panel_states()
snow_buildup.register()
_driver.start(step_a, 0.5)
