"""Operators: Accumulate Snow (modal, the engine in a process of its own, or blocking in execute()), Free, Cancel, and
Convert Selected to Level Sets. Thin: the work is in baking.py and bake_job.py."""

import os
import time

import bpy
from bpy.props import BoolProperty, FloatProperty, StringProperty

from . import bake_job, bake_process, baking, convert, scene_import

# RuntimeError covers native.NativeModuleError and snowbuild.Cancelled too.
USER_ERRORS = (ValueError, RuntimeError, OSError)
TIMER_SECONDS = 0.1
STATUS_SECONDS = 0.5


def _error_text(error):
    return "Snow: " + (" ".join(str(error).split()) or type(error).__name__)


def _redraw(context):
    """Redraw the sidebars showing the Snow panel; the viewports redraw by themselves when the snow changes
    (a whole-area redraw per frame would cost the UI more than the bake's progress is worth)."""
    for window in context.window_manager.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                for region in area.regions:
                    if region.type == "UI":
                        region.tag_redraw()


def _no_bake_running(operator_class):
    """Poll: one bake at a time, since two would write one cache."""
    if bake_job.current() is not None:
        operator_class.poll_message_set("A snow bake is running (Esc cancels it)")
        return False
    return True


class SNOW_BUILDUP_OT_accumulate(bpy.types.Operator):
    """Grow snow on the selected mesh objects, frame by frame, into the cache directory (Esc cancels and
    keeps the frames done)"""

    bl_idname = "snow_buildup.accumulate"
    bl_label = "Accumulate Snow"
    # UNDO: the step holds the Snow objects, so undoing a later edit does not take them away too. (The
    # cache is on disk; no undo takes it back.) Not REGISTER: Repeat Last (Shift+R) and the redo panel
    # would call execute(), the blocking bake, on the UI thread (Blender froze for the whole bake, Esc
    # dead); a bake from the UI is always the modal one.
    bl_options = {"UNDO"}

    resume: BoolProperty(
        name="Resume", default=False, options={"SKIP_SAVE"},
        description="Continue the cached bake with the objects it was baked from, not the selection")

    @classmethod
    def poll(cls, _context):
        return _no_bake_running(cls)

    def _plan(self, context):
        """The checked bake of the selection (or the cache, on Resume); None, reported, when there is none."""
        try:
            planned = baking.plan(context, self.resume)
        except USER_ERRORS as error:
            self.report({"ERROR"}, _error_text(error))
            return None
        self._report_warnings(planned.exported.warnings)
        return planned

    def _start(self, context, planned, estimated=None):
        """The bake job of a plan (not started yet); None, reported, when it cannot start."""
        try:
            return baking.start(context, planned, estimated)
        except USER_ERRORS as error:
            self.report({"ERROR"}, _error_text(error))
            return None

    def _prepare(self, context):
        planned = self._plan(context)
        return self._start(context, planned) if planned is not None else None

    # ---- blocking: --background, scripts, the command line -----------------------------------------

    def execute(self, context):
        if getattr(self, "_confirming", None) is not None:
            # OK in invoke()'s confirmation dialog: the modal bake of the plan it showed. A dialog's OK calls
            # execute(), and Blender keeps an operator whose execute() returns RUNNING_MODAL running.
            planned, estimated = self._confirming
            self._confirming = None
            return self._run_modal(context, planned, estimated)
        wm = context.window_manager

        def progress(p):
            line = p.line()
            if line:
                print(f"Snow: {line}", flush=True)
            wm.progress_update(job.fraction())

        job = self._prepare(context)
        if job is None:
            return {"CANCELLED"}
        wm.progress_begin(0.0, 1.0)
        try:
            job.run(progress)
        finally:
            wm.progress_end()
        return self._finish(context, job)

    # ---- modal: the UI stays responsive while the engine bakes in its own process -----------------

    def invoke(self, context, _event):
        planned = self._plan(context)
        if planned is None:
            return {"CANCELLED"}
        # The bake's process starts now and imports the engine while the estimate runs.
        bake_process.prestart()
        # Before any heavy work, what it will cost (a probe of about 0.3 s); a bake estimated to take long
        # or much memory is shown and asked for, as Blender asks before anything it cannot undo.
        estimated = baking.estimate(context.scene, planned)
        reasons = baking.confirmation_reasons(context, estimated)
        if reasons:
            self._confirming = (planned, estimated)
            self._lines = baking.confirmation_lines(estimated, reasons)
            print("Snow: " + " ".join(self._lines), flush=True)
            return context.window_manager.invoke_props_dialog(self, width=520)
        return self._run_modal(context, planned, estimated)

    def draw(self, _context):
        """The confirmation dialog: the estimate and why it asks."""
        column = self.layout.column(align=True)
        for i, line in enumerate(getattr(self, "_lines", ())):
            column.label(text=line, icon="ERROR" if i == 0 else "BLANK1")

    def _run_modal(self, context, planned, estimated):
        job = self._start(context, planned, estimated)
        if job is None:
            bake_process.discard_prestarted()
            return {"CANCELLED"}
        # The scene by name: a reference kept across events would dangle if the scene were deleted meanwhile.
        self._job, self._scene_name, self._shown, self._status = job, context.scene.name, False, None
        self._display_failed = False
        job.start()
        wm = context.window_manager
        self._timer = wm.event_timer_add(TIMER_SECONDS, window=context.window)
        wm.modal_handler_add(self)
        wm.progress_begin(0.0, 1.0)
        self._update_status(context)
        return {"RUNNING_MODAL"}

    def modal(self, context, event):
        if event.type == "ESC" and event.value == "PRESS":
            self._job.cancel()
            self._update_status(context)
            return {"RUNNING_MODAL"}
        if event.type == "TIMER":
            # A tick comes after the main loop has evaluated and drawn what the last tick showed.
            self._job.release()
            scene = bpy.data.scenes.get(self._scene_name)
            events = self._job.poll()
            if scene is not None and not self._display_failed:
                try:
                    self._shown = baking.apply_progress(scene, events, self._shown)
                except USER_ERRORS as error:  # the bake goes on; the frames stay on disk
                    self._display_failed = True
                    self.report({"WARNING"}, f"Snow: cannot show the baked frames: {error}")
                shown_frame = any(e.kind == "frame" and baking.brings_snow(e) for e in events)
                if shown_frame and not self._job.finished.is_set():
                    self._job.hold()  # until the next tick: Blender takes the new frame in at full speed
            if self._job.finished.is_set():
                self._end_modal(context)
                return self._finish(context, self._job)
            self._update_status(context)
        # Everything else goes on to Blender: the user can scrub, orbit and look at the snow as it grows.
        return {"PASS_THROUGH"}

    def cancel(self, context):
        # Blender ends the operator (window closed, another file opened): stop the worker, keep the frames.
        # Or the confirmation dialog was dismissed: there is no bake to stop, and nothing was changed.
        if getattr(self, "_job", None) is None:
            self._confirming = None
            bake_process.discard_prestarted()
            return
        self._job.cancel()
        self._job.wait(10.0)
        self._end_modal(context)

    def _update_status(self, context):
        status = "Snow: " + self._job.status()
        if status == self._status:
            return  # redraw only for news: a redraw costs far more than a timer tick
        # The scan conversion's percentage and seconds change at every tick: shown at most every
        # STATUS_SECONDS (in Xvfb a redraw takes 0.2-0.5 s, and redrawing each tick starved the main loop).
        now = time.perf_counter()
        ticking = self._job.scan_percent() is not None and not self._job.cancel_requested
        if ticking and now - getattr(self, "_status_time", 0.0) < STATUS_SECONDS:
            return
        self._status, self._status_time = status, now
        context.window_manager.progress_update(self._job.fraction())
        if context.workspace is not None:
            context.workspace.status_text_set(status)
        _redraw(context)

    def _end_modal(self, context):
        self._job.release()
        wm = context.window_manager
        wm.event_timer_remove(self._timer)
        wm.progress_end()
        if context.workspace is not None:
            context.workspace.status_text_set(None)
        _redraw(context)

    # ---- both -------------------------------------------------------------------------------------

    def _report_warnings(self, warnings):
        for warning in warnings:
            self.report({"WARNING"}, f"Snow: {warning}")

    def _finish(self, context, job):
        scene = bpy.data.scenes.get(getattr(self, "_scene_name", context.scene.name))
        try:
            if scene is not None:
                baking.finish(scene, job, getattr(self, "_shown", False))
        except USER_ERRORS as error:
            self.report({"WARNING"}, f"Snow: cannot show the baked frames: {error}")
        level, text = job.outcome()
        self.report({level}, text)
        print(text, flush=True)
        # A stopped or failed bake that left frames still changed the scene (its frames are shown).
        shown = scene is not None and baking.props(scene).volume_object is not None
        return {"FINISHED"} if job.succeeded or shown else {"CANCELLED"}


class SNOW_BUILDUP_OT_free(bpy.types.Operator):
    """Delete the frames this add-on wrote in the cache directory (no other file) and the snow objects"""

    bl_idname = "snow_buildup.free"
    bl_label = "Free"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, _context):
        return _no_bake_running(cls)

    def execute(self, context):
        try:
            removed = baking.free(context.scene)
        except USER_ERRORS as error:
            self.report({"ERROR"}, _error_text(error))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Snow: freed the cache ({len(removed)} files deleted)")
        return {"FINISHED"}


class SNOW_BUILDUP_OT_cancel(bpy.types.Operator):
    """Stop the snow bake after the frame being baked is dropped; every finished frame stays (same as Esc)"""

    bl_idname = "snow_buildup.cancel"
    bl_label = "Cancel Bake"

    @classmethod
    def poll(cls, _context):
        return bake_job.current() is not None

    def execute(self, _context):
        bake_job.current().cancel()
        return {"FINISHED"}


class SNOW_BUILDUP_OT_convert_selected(bpy.types.Operator):
    """Convert the selected mesh objects to level sets, write them to a VDB file and show its surface"""

    bl_idname = "snow_buildup.convert_selected"
    bl_label = "Convert Selected to Level Sets"
    bl_options = {"REGISTER", "UNDO"}

    voxel_size: FloatProperty(
        name="Voxel Size", description="Edge of one voxel", default=0.05, min=1e-4, soft_min=0.005,
        soft_max=1.0, unit="LENGTH", precision=3,
    )
    half_width: FloatProperty(
        name="Band Half Width", description="Half width of the narrow band, in voxels", default=3.0,
        min=1.0, max=64.0,
    )
    filepath: StringProperty(
        name="File", description="VDB file to write; '//' is the .blend file's folder (or the temporary "
        "folder while the .blend is unsaved)", default="//snow_buildup/levelsets.vdb", subtype="FILE_PATH",
    )

    def execute(self, context):
        path = output_path(self.filepath)
        # The properties are float32: 0.05 would reach the engine and the file as 0.0500000007.
        voxel_size, half_width = float(f"{self.voxel_size:.6g}"), float(f"{self.half_width:.6g}")
        try:
            result = convert.convert_objects(
                context.selected_objects, context.evaluated_depsgraph_get(), voxel_size, half_width
            )
            os.makedirs(os.path.dirname(path), exist_ok=True)
            convert.write_level_sets(path, result.grids, context.scene.frame_current, voxel_size, half_width)
            scene_import.import_level_sets(path, collection=baking.snow_collection(context.scene))
        except USER_ERRORS as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        for warning in result.warnings:
            self.report({"WARNING"}, warning)
        solid = result.grids[0]
        self.report({"INFO"}, f"wrote {path}: {solid.active_voxel_count} active voxels of {voxel_size:g} m")
        return {"FINISHED"}


output_path = baking.output_path

classes = (
    SNOW_BUILDUP_OT_accumulate,
    SNOW_BUILDUP_OT_free,
    SNOW_BUILDUP_OT_cancel,
    SNOW_BUILDUP_OT_convert_selected,
)


def draw_quick_effects_menu(menu, _context):
    """Object > Quick Effects, where Blender puts its own one-click simulations (Quick Smoke, Quick Liquid)."""
    menu.layout.operator(SNOW_BUILDUP_OT_accumulate.bl_idname, icon="FREEZE")
