"""The Snow panel in the 3D Viewport's sidebar (N): the cache with its one button, then the settings.

In the sidebar rather than in Properties > Physics: Physics shows the *active object's* simulations,
while snow here is a scene-wide bake over a selection of many objects, and the viewport is where that
selection is made and where the snow grows while it bakes.

The button follows the cache as Blender's fluid cache does: Accumulate Snow -> Baking (Esc) -> Resume +
Free -> Free. Settings a cached frame depends on are greyed out while the cache holds frames.
"""

import bpy

from . import bake_job, baking, cache, cache_sync, native, settings_table


class _SnowPanel:
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Snow"

    @classmethod
    def poll(cls, context):
        return context.scene is not None


class VIEW3D_PT_snow_buildup(_SnowPanel, bpy.types.Panel):
    bl_label = "Snow Buildup"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        try:
            native.load()
        except native.NativeModuleError as error:
            _wrapped_label(layout, str(error), icon="ERROR")
            return
        scene = context.scene
        p = baking.props(scene)
        locked = baking.is_locked(scene)
        column = layout.column()
        column.prop(p, "cache_directory")
        if p.cache_directory.startswith("//") and not bpy.data.filepath:
            _wrapped_label(column, f"Unsaved .blend: cache in {baking.output_path(p.cache_directory)} until it "
                           f"is saved", icon="INFO")
        if cache_sync.notice(scene):
            _wrapped_label(column, cache_sync.notice(scene), icon="ERROR")
        frames = layout.column(align=True)
        start = frames.row()
        start.enabled = not locked  # it places file 0 in the scene, and the Volume with it
        start.prop(p, "frame_start", text="Frame Start")
        frames.prop(p, "frame_end", text="End")
        _draw_bake_buttons(layout, scene)


def _draw_bake_buttons(layout, scene):
    """The button that follows the cache state, and a line saying what the cache holds."""
    job = bake_job.current()
    if job is not None:
        row = layout.row(align=True)
        row.scale_y = 1.4
        sub = row.row(align=True)
        sub.enabled = False
        sub.operator("snow_buildup.accumulate", text=f"Baking {job.status(hint='Esc')}", icon="FREEZE")
        row.operator("snow_buildup.cancel", text="", icon="CANCEL")
        return
    try:
        info = baking.cache_info(scene)
    except (ValueError, RuntimeError, OSError) as error:
        _wrapped_label(layout, str(error), icon="ERROR")
        return
    row = layout.row(align=True)
    row.scale_y = 1.4
    if info.empty:
        row.operator("snow_buildup.accumulate", text="Accumulate Snow", icon="FREEZE")
        estimated = baking.last_estimate(scene)
        if estimated is not None:  # the last Accumulate Snow's, while the settings are still the same
            layout.label(text=estimated.short(), icon="INFO")
    elif info.resumable:
        row.operator("snow_buildup.accumulate", text="Resume", icon="PLAY").resume = True
        row.operator("snow_buildup.free", text="Free", icon="TRASH")
    else:
        row.operator("snow_buildup.free", text="Free", icon="TRASH")
    if info.mismatch:
        _wrapped_label(layout, f"{info.mismatch}. Free it or choose another directory.", icon="ERROR")
    elif not info.empty:
        p = baking.props(scene)
        names = ", ".join(item.object.name for item in p.objects if item.object is not None)
        layout.label(text=f"{cache.frame_range_text(info)}" + (f" · {names}" if names else ""), icon="INFO")


def _wrapped_label(layout, text, icon="NONE", width=40):
    import textwrap

    column = layout.column(align=True)
    for i, line in enumerate(textwrap.wrap(text, width)):
        column.label(text=line, icon=icon if i == 0 else "BLANK1")


class _SettingsSection(_SnowPanel):
    """A sub-panel drawing one section of settings_table, greyed out while the cache holds frames."""

    bl_parent_id = "VIEW3D_PT_snow_buildup"
    section = ""

    @classmethod
    def poll(cls, context):
        try:
            return bool(baking.visible_settings(cls.section))
        except native.NativeModuleError:
            return False

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.enabled = not baking.is_locked(context.scene)
        p = baking.props(context.scene)
        for setting in baking.visible_settings(self.section):
            layout.prop(p, setting.name)


def _section_panel(section, label, closed):
    return type(f"VIEW3D_PT_snow_buildup_{section.lower()}", (_SettingsSection, bpy.types.Panel), {
        "bl_label": label, "section": section, "bl_options": {"DEFAULT_CLOSED"} if closed else set(),
    })


class VIEW3D_PT_snow_buildup_object(_SnowPanel, bpy.types.Panel):
    """The active object's part in the bake: its role and where snow may stay on it."""

    bl_label = "Object"
    bl_parent_id = "VIEW3D_PT_snow_buildup"

    @classmethod
    def poll(cls, context):
        ob = context.object
        return ob is not None and ob.type == "MESH" and hasattr(ob, "snow_buildup")

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        ob = context.object
        settings = ob.snow_buildup
        # Like the settings: a cached frame depends on every object's role and mask.
        layout.enabled = not baking.is_locked(context.scene)
        layout.prop(settings, "role", text="Role")
        if settings.role != "RECEIVE":
            return
        layout.prop(settings, "stick_mask", text="Sticks On")
        if settings.stick_mask == "VERTEX_GROUP":
            layout.prop_search(settings, "vertex_group", ob, "vertex_groups", text="Group")


class VIEW3D_PT_snow_buildup_display(_SnowPanel, bpy.types.Panel):
    """What the snow mesh shows; changing it re-meshes the cached frames, no bake needed."""

    bl_label = "Display"
    bl_parent_id = "VIEW3D_PT_snow_buildup"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        p = baking.props(context.scene)
        layout.prop(p, "output")
        layout.prop(p, "gap", text="Gap (voxels)")
        layout.prop(p, "follow_bake")
        # A developer's tool (the level sets of the selection, as a VDB file): here, not in the main menu.
        layout.operator("snow_buildup.convert_selected", icon="EXPORT")


_sections = tuple(_section_panel(name, label, closed=(name == "PACKAGES"))
                  for name, label in settings_table.SECTIONS)
classes = (VIEW3D_PT_snow_buildup, VIEW3D_PT_snow_buildup_object) + _sections + (VIEW3D_PT_snow_buildup_display,)
