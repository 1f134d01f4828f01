"""Operators. The full bake UI (panel, modal bake) comes later; this converts the selection once."""

import os
import tempfile

import bpy
from bpy.props import FloatProperty, StringProperty

from . import convert, scene_import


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
            scene_import.import_level_sets(path)
        # RuntimeError covers native.NativeModuleError and snowbuild.Cancelled too.
        except (ValueError, RuntimeError, OSError) as error:
            self.report({"ERROR"}, str(error))
            return {"CANCELLED"}
        for warning in result.warnings:
            self.report({"WARNING"}, warning)
        solid = result.grids[0]
        self.report({"INFO"}, f"wrote {path}: {solid.active_voxel_count} active voxels of {voxel_size:g} m")
        return {"FINISHED"}


def output_path(filepath):
    """Absolute path for ``filepath``; '//' means the temporary folder while the .blend is unsaved."""
    if filepath.startswith("//") and not bpy.data.filepath:
        return os.path.join(tempfile.gettempdir(), filepath[2:])
    return os.path.abspath(bpy.path.abspath(filepath))


def draw_object_menu(menu, _context):
    menu.layout.separator()
    menu.layout.operator(SNOW_BUILDUP_OT_convert_selected.bl_idname)
