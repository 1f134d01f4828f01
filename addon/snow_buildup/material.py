"""The snow material: a white Principled BSDF with subsurface scattering."""

import bpy

MATERIAL_NAME = "Snow"
_KEY = "snow_buildup_material"  # marks the material this add-on made, so a user's own "Snow" is left alone

BASE_COLOR = (0.93, 0.95, 1.0, 1.0)
SUBSURFACE_COLOR = (0.85, 0.92, 1.0, 1.0)
# Cycles scatters over Subsurface x Subsurface Radius: about 2-5 cm, bluer light travelling furthest.
SUBSURFACE = 0.05
SUBSURFACE_RADIUS = (0.4, 0.6, 1.0)


def snow_material():
    """The add-on's snow material, made on first use and shared by every snow mesh."""
    material = next((m for m in bpy.data.materials if m.get(_KEY)), None)
    if material is None:
        material = bpy.data.materials.new(MATERIAL_NAME)
        material[_KEY] = True
        _build(material)
    return material


def _build(material):
    material.use_nodes = True
    material.diffuse_color = BASE_COLOR  # the viewport's Solid mode colour
    material.roughness = 0.6
    bsdf = next(n for n in material.node_tree.nodes if n.type == "BSDF_PRINCIPLED")
    bsdf.subsurface_method = "RANDOM_WALK"
    bsdf.inputs["Base Color"].default_value = BASE_COLOR
    bsdf.inputs["Subsurface"].default_value = SUBSURFACE
    bsdf.inputs["Subsurface Radius"].default_value = SUBSURFACE_RADIUS
    bsdf.inputs["Subsurface Color"].default_value = SUBSURFACE_COLOR
    bsdf.inputs["Roughness"].default_value = 0.6
    bsdf.inputs["Specular"].default_value = 0.4


def assign(ob, material):
    """Give mesh object ``ob`` ``material`` unless it has a material already (the user's choice stays)."""
    if not ob.data.materials:
        ob.data.materials.append(material)
