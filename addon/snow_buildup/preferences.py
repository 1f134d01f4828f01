"""Add-on preferences: where the user sees whether the engine loaded, and what to do if it did not."""

import textwrap

import bpy

from . import native


class SnowBuildupPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    def draw(self, _context):
        column = self.layout.column(align=True)
        for line in textwrap.wrap(native.status(), 100):
            column.label(text=line)
