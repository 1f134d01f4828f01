"""Add-on preferences: where the user sees whether the engine loaded, and what to do if it did not, and when
Accumulate Snow asks before starting a large bake."""

import textwrap

import bpy
from bpy.props import FloatProperty

from . import native

# When Accumulate Snow asks first (Edit > Preferences > Add-ons > Snow Buildup): a bake whose estimate
# (snowbuild.estimate) says its scan conversion or one frame takes longer than this, or that needs more
# memory. Half a minute is where a bake stops being "press and watch"; 2 GiB is a good share of a laptop.
DEFAULT_CONFIRM_SECONDS = 30.0
DEFAULT_CONFIRM_MEMORY_GIB = 2.0


class SnowBuildupPreferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    confirm_seconds: FloatProperty(
        name="Ask Before Frames Over", default=DEFAULT_CONFIRM_SECONDS, min=0.0, soft_max=600.0, unit="TIME_ABSOLUTE",
        description="Accumulate Snow shows its estimate and asks before starting when the scan conversion or "
        "one frame is estimated to take longer than this (0: always ask)")
    confirm_memory_gib: FloatProperty(
        name="Ask Before Memory Over (GiB)", default=DEFAULT_CONFIRM_MEMORY_GIB, min=0.0, soft_max=64.0,
        description="Accumulate Snow shows its estimate and asks before starting when the bake is estimated to "
        "need more memory than this, in GiB (0: always ask)")

    def draw(self, _context):
        column = self.layout.column(align=True)
        for line in textwrap.wrap(native.status(), 100):
            column.label(text=line)
        column = self.layout.column()
        column.prop(self, "confirm_seconds")
        column.prop(self, "confirm_memory_gib")


def confirm_limits(context):
    """(seconds, bytes) past which Accumulate Snow asks first: the preferences' values, or their defaults
    where the add-on was registered without being enabled in the preferences (scripts, tests)."""
    addon = context.preferences.addons.get(__package__)
    prefs = addon.preferences if addon is not None else None
    seconds = prefs.confirm_seconds if prefs is not None else DEFAULT_CONFIRM_SECONDS
    gib = prefs.confirm_memory_gib if prefs is not None else DEFAULT_CONFIRM_MEMORY_GIB
    return float(seconds), float(gib) * 2**30
