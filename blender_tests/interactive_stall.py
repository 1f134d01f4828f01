"""Driven by test_ui_stall.py in a real window (xvfb-run): how long Blender's main thread is kept from its
events while the modal Accumulate Snow bakes the demo scene, and how soon Esc stops it.

    xvfb-run -a blender --factory-startup --enable-event-simulate --window-geometry 0 0 800 600 \\
        DEMO/scene.blend --python blender_tests/interactive_stall.py -- CACHE_DIR

A 10 ms bpy.app.timers callback runs whenever the main loop is free: the gaps between its calls are the
stalls (the add-on's work, Blender's evaluation of the new frame and every redraw, the viewport's
anti-aliasing samples included). The operator's modal() is timed too: that part is the add-on's own.
Bake A runs to the end; bake B gets Esc during its scan conversion, bake C after its second frame.
Prints "RESULT name value" lines and "DRIVER OK"/"DRIVER FAILED"; exits 0 only if every check passed.
"""

import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _support  # noqa: E402
import _driver  # noqa: E402
from _driver import expect, finish, guarded, result  # noqa: E402

_support.setup_paths()

import bpy  # noqa: E402

import snow_buildup  # noqa: E402
from snow_buildup import bake_job, baking, operators  # noqa: E402

CACHE = sys.argv[sys.argv.index("--") + 1]
TICK = 0.01
STALL_LIMIT = 0.25  # the add-on's own main-thread time for one event
# Any stall, Blender's own redraws included. In Xvfb every redraw is drawn in software (0.06 s alone on the demo
# scene, 0.2-0.5 s beside a bake at Blender's priority), and the viewport's anti-aliasing redraws 8 times
# after each new frame; so this bound is looser than the add-on's own (STALL_LIMIT), but a frozen UI still
# fails it.
GAP_LIMIT = 1.5
# Half the main loop's passes during a whole bake end within this: the bake runs in a process of lower
# priority (snowbuild.worker), so Blender's redraws take what they need. With the engine in a thread of
# Blender's at the same priority, the median was 0.19-0.22 s (each software redraw slowed 3x).
MEDIAN_LIMIT = 0.05
# Passes over STALL_LIMIT during a bake: the engine pauses while Blender takes in each new frame (the pass
# that shows one took 0.19-0.21 s in Xvfb with no bake at all, 0.24-0.31 s beside a running engine). Two
# such passes of the six frames are let through for the machine's noise (with one, 1 run in 7 failed,
# with two, and an unchanged build's run had one of 0.31 s); with the engine in a thread there were 4-9.
SLOW_PASSES_LIMIT = 2
ESC_LIMIT = 1.0
modal_seconds = []
modal_ended = []
frame_evaluations = []  # seconds from frame_change_pre to frame_change_post: Blender evaluating a new frame
_frame_change_started = []


def _frame_pre(_scene, *_args):
    _frame_change_started[:] = [time.perf_counter()]


def _frame_post(_scene, *_args):
    if _frame_change_started:
        frame_evaluations.append(time.perf_counter() - _frame_change_started.pop())


bpy.app.handlers.frame_change_pre.append(_frame_pre)
bpy.app.handlers.frame_change_post.append(_frame_post)


def _timed_modal():
    modal = operators.SNOW_BUILDUP_OT_accumulate.modal

    def timed(self, context, event):
        start = time.perf_counter()
        try:
            return modal(self, context, event)
        finally:
            modal_seconds.append(time.perf_counter() - start)
    operators.SNOW_BUILDUP_OT_accumulate.modal = timed
    end_modal = operators.SNOW_BUILDUP_OT_accumulate._end_modal

    def ended(self, context):
        modal_ended.append(time.perf_counter())
        return end_modal(self, context)
    operators.SNOW_BUILDUP_OT_accumulate._end_modal = ended


invoked_at = []


def invoke():
    invoked_at.append(time.perf_counter())
    window = bpy.context.window_manager.windows[0]
    area = next(a for a in window.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=window, area=area, region=region, screen=window.screen):
        return bpy.ops.snow_buildup.accumulate("INVOKE_DEFAULT")


def press_esc():
    window = bpy.context.window_manager.windows[0]
    window.event_simulate(type="ESC", value="PRESS")
    window.event_simulate(type="ESC", value="RELEASE")


class Watch:
    """Ticks while a bake runs; ``esc_when(job)`` says when to press Esc; then(watch) runs after."""

    def __init__(self, name, then, esc_when=None, hold_median=False):
        self.name, self.then, self.esc_when, self.hold_median = name, then, esc_when, hold_median
        self.gaps, self.esc_at, self.frames_at_esc, self.job = [], None, None, bake_job.current()
        self.final_gap = None  # the pass that ended the bake: the finished snow shown at full resolution
        self.last = time.perf_counter()
        self.invoked = invoked_at[-1] if invoked_at else None
        self.first_frame = None  # when the main loop first saw frame 1 on disk
        modal_seconds.clear()
        modal_ended.clear()
        frame_evaluations.clear()

    def __call__(self):
        now = time.perf_counter()
        gap, self.last = now - self.last, now
        if self.first_frame is None and self.job.last_done >= 1:
            self.first_frame = now
        if self.job.finished.is_set() and modal_ended:
            self.final_gap = gap
            self.ended = modal_ended[-1]
            bpy.app.timers.register(guarded(lambda: self.then(self)), first_interval=0.2)
            return None
        self.gaps.append(gap)
        if self.esc_when is not None and self.esc_at is None and self.esc_when(self.job):
            self.press_esc()
        return TICK

    def press_esc(self):
        self.esc_at = time.perf_counter()
        self.frames_at_esc = self.job.last_done
        press_esc()

    def report(self):
        gaps = sorted(self.gaps)
        result(f"{self.name}_outcome", self.job.outcome()[1])
        result(f"{self.name}_ticks", len(gaps))
        result(f"{self.name}_max_gap_s", f"{gaps[-1]:.3f}")
        result(f"{self.name}_median_gap_s", f"{gaps[len(gaps) // 2]:.3f}")
        slow = sum(g > STALL_LIMIT for g in gaps)
        result(f"{self.name}_gaps_over_0.25_s", slow)
        result(f"{self.name}_final_display_s", f"{self.final_gap:.3f}")  # reported: Blender's own redraw
        result(f"{self.name}_max_modal_s", f"{max(modal_seconds):.4f}")
        if frame_evaluations:  # the new frame's evaluation (volume load, re-mesh): reported, not held
            result(f"{self.name}_max_frame_evaluation_s", f"{max(frame_evaluations):.3f}")
        if self.first_frame is not None and self.invoked is not None:  # reported, not held: a timing
            result(f"{self.name}_invoke_to_first_frame_s", f"{self.first_frame - self.invoked:.3f}")
        expect(max(modal_seconds) <= STALL_LIMIT, f"{self.name}: modal() took {max(modal_seconds):.3f} s")
        expect(gaps[-1] <= GAP_LIMIT, f"{self.name}: the main loop stalled {gaps[-1]:.3f} s")
        if self.hold_median:
            median = gaps[len(gaps) // 2]
            expect(median <= MEDIAN_LIMIT, f"{self.name}: half the main loop's passes took over {median:.3f} s")
            expect(slow <= SLOW_PASSES_LIMIT, f"{self.name}: {slow} passes of the main loop took over {STALL_LIMIT} s")
        if self.esc_at is not None:
            stop = self.job.ended - self.esc_at
            result(f"{self.name}_esc_to_worker_end_s", f"{stop:.3f}")
            result(f"{self.name}_esc_to_modal_end_s", f"{self.ended - self.esc_at:.3f}")
            result(f"{self.name}_frames_at_esc", self.frames_at_esc)
            expect(stop <= ESC_LIMIT, f"{self.name}: Esc took {stop:.3f} s to stop the bake")
            expect("canceled" in self.job.outcome()[1], self.job.outcome()[1])


def set_cache_directory():
    # Set well before A is pressed, as a user would: a setting changed just before pressing set off the
    # viewport's anti-aliasing redraws, which in Xvfb (drawn in software) held up the first frame by 0.3 s.
    baking.props(bpy.context.scene).cache_directory = CACHE


def step_a():
    expect(invoke() == {"RUNNING_MODAL"}, "A: invoke")
    bpy.app.timers.register(guarded(Watch("a", check_a, hold_median=True)), first_interval=TICK)


def check_a(watch):
    watch.report()
    p = baking.props(bpy.context.scene)
    expect(watch.job.succeeded and baking.cache_info(bpy.context.scene).complete, "A: not complete")
    modifier = next(m for m in p.mesh_object.modifiers if m.type == "VOLUME_TO_MESH")
    result("a_resolution_after_bake", modifier.resolution_mode)
    expect(modifier.resolution_mode == "GRID", "A: the finished snow is still the coarse preview")
    bpy.ops.snow_buildup.free()
    expect(invoke() == {"RUNNING_MODAL"}, "B: invoke")
    # Esc while frame 0 (the scan conversion) runs: pressed at once, since the first tick may come only
    # after the demo scene's quick scan conversion (the bake then ran to the end without an Esc).
    watch = Watch("b", check_b)
    watch.press_esc()
    bpy.app.timers.register(guarded(watch), first_interval=TICK)


def check_b(watch):
    watch.report()
    expect(watch.frames_at_esc is not None and watch.frames_at_esc < 0, "B: Esc came after the scan conversion")
    bpy.ops.snow_buildup.free()
    expect(invoke() == {"RUNNING_MODAL"}, "C: invoke")
    bpy.app.timers.register(guarded(Watch("c", check_c, esc_when=lambda job: job.last_done >= 2)),
                            first_interval=TICK)


def check_c(watch):
    watch.report()
    finish()


_timed_modal()
snow_buildup.register()
bpy.app.timers.register(guarded(set_cache_directory), first_interval=0.2)
_driver.start(step_a, 2.0)
