"""The simulation settings the add-on exposes, as one table: scene properties, panel rows, command-line
options and the engine's settings dict are all made from it.

No bpy here. A row names an engine setting (snowbuild.scene.valid_setting_names()); rows the loaded engine
does not have are left out of the panel, the command line and the settings dict (an older or newer engine
simply shows fewer or more of them), but their scene properties always exist so .blend files keep them.
"""

import math
from typing import Any, Callable, NamedTuple, Optional


class Setting(NamedTuple):
    name: str  # the engine's setting name, also the scene property's name
    kind: str  # "float", "int" or "enum"
    label: str
    description: str
    default: Any
    section: str  # panel section, see SECTIONS
    min: Optional[float] = None
    max: Optional[float] = None
    soft_min: Optional[float] = None
    soft_max: Optional[float] = None
    subtype: str = "NONE"  # Blender property subtype (ANGLE stores radians)
    unit: str = "NONE"  # Blender property unit (LENGTH, VELOCITY, VOLUME)
    precision: int = 3
    items: tuple = ()  # (identifier, label, description) for enums; the identifier is the engine's value
    to_engine: Callable[[Any], Any] = None  # property value -> engine value (None: the same)
    from_engine: Callable[[Any], Any] = None  # engine value -> property value (None: the same)
    cli_help: str = ""  # unit as the command line takes it


def _wind_direction_to_engine(radians):
    # Degrees on [0, 360): one angle, one cached value, however the user typed it (-90 is 270).
    return rounded(math.degrees(radians)) % 360.0


SECTIONS = (
    ("RESOLUTION", "Resolution"),
    ("SNOWFALL", "Snowfall"),
    ("WIND", "Wind"),
    ("PACKAGES", "Snow Packages"),
)

# Kinds, hard ranges and defaults are copies of the engine's settings table (snowbuild.settings_schema(),
# declared in SettingsSchema.h), held equal by tests/test_settings_schema.py, so the panel never offers
# a value a bake refuses. Two departures: the voxel size defaults to 0.05 m (the scene format's 0.02 m
# makes a default 2 m scene slow for a first try; 0.05 m bakes it in seconds), and the seed stops at
# 2^31 - 1, the largest value a Blender IntProperty holds.
SETTINGS = (
    Setting("voxel_size", "float", "Voxel Size",
            "Edge of one voxel of the level sets: the resolution of the snow (smaller is finer and slower; "
            "halving it costs about 4-8 times the time and memory)",
            0.05, "RESOLUTION", min=0.0001, max=10.0, soft_min=0.005, soft_max=0.5, unit="LENGTH", precision=3,
            cli_help="m"),
    Setting("temperature", "float", "Temperature (°C)",
            "Air temperature in degrees Celsius: it sets the angle of repose, the steepest slope snow stays "
            "on (warm, wet snow sticks to steeper slopes than cold powder)",
            -5.0, "SNOWFALL", min=-35.0, max=0.0, precision=1, cli_help="°C"),
    Setting("snowfall", "float", "Snowfall per Frame",
            "Depth of fresh snow that falls per frame on open, flat ground", 0.01, "SNOWFALL",
            min=0.0, max=100.0, soft_max=0.1, unit="LENGTH", precision=3, cli_help="m"),
    Setting("terminal_speed", "float", "Fall Speed",
            "Terminal fall speed of a snowflake in still air (dry snow falls at about 0.5-1.5 m/s); slower "
            "flakes drift further in the wind", 1.0, "SNOWFALL", min=0.05, max=10.0, soft_min=0.1,
            soft_max=5.0, unit="VELOCITY", precision=2, cli_help="m/s"),
    Setting("seed", "int", "Seed", "Random seed of where snow packages are emitted", 0, "SNOWFALL",
            min=0, max=2**31 - 1),
    Setting("wind_speed", "float", "Wind Speed", "Speed of the wind far from the objects (0: still air)",
            0.0, "WIND", min=0.0, max=100.0, soft_max=10.0, unit="VELOCITY", precision=2, cli_help="m/s"),
    Setting("wind_direction", "float", "Wind Direction",
            "Azimuth the wind blows toward: 0° blows toward +X, 90° toward +Y (counter-clockwise seen from "
            "above)", 0.0, "WIND", min=-2 * math.pi, max=2 * math.pi, soft_min=0.0, soft_max=2 * math.pi,
            subtype="ANGLE", precision=1, to_engine=_wind_direction_to_engine, from_engine=math.radians,
            cli_help="degrees"),
    Setting("wind_resolution", "int", "Wind Resolution",
            "Cells of the wind simulation along the scene's longest axis", 64, "WIND", min=8, max=512,
            soft_min=16, soft_max=128),
    Setting("flutter", "float", "Gusts", "Amplitude of random gusts on top of the wind", 0.0, "WIND",
            min=0.0, max=10.0, soft_max=2.0, unit="VELOCITY", precision=2, cli_help="m/s"),
    Setting("radius", "float", "Package Radius",
            "Radius of a snow package, the unit in which snow falls, slides and settles: the smallest "
            "feature of the snow's shape (keep it at one voxel or more)", 0.05, "PACKAGES",
            min=0.0001, max=100.0, soft_min=0.005, soft_max=0.5, unit="LENGTH", precision=3, cli_help="m"),
    Setting("alpha", "float", "Smoothing",
            "Shape of one deposit: the part of the package radius with a rounded top (the paper's alpha)",
            0.8, "PACKAGES", min=0.001, max=1.0, precision=2),
    Setting("buffer_size", "int", "Batch Size",
            "Deposits applied together before the surface is updated: smaller is more exact, larger faster",
            128, "PACKAGES", min=1, max=1 << 20, soft_max=1024),
    Setting("min_package_volume", "float", "Minimum Package Volume",
            "Remainders of packages smaller than this are dropped (0: a quarter of a voxel)", 0.0, "PACKAGES",
            min=0.0, max=1e6, soft_max=0.001, unit="VOLUME", precision=6, cli_help="m³"),
    Setting("max_steps", "int", "Max Steps", "Steps a package may take before it counts as lost", 5000,
            "PACKAGES", min=10, max=10**9, soft_max=100000),
    Setting("deposit_domain", "enum", "Deposit Domain", "How a stable place turns a package into snow", "hold",
            "PACKAGES", items=(
                ("hold", "Hold", "Keep each package where it lands: a deposit sized to hold it (2-4 package "
                 "radii); what it cannot hold goes inwards from an edge, or downhill near the limit slope"),
                ("package_sphere", "Package Sphere", "The paper's rule: deposits only inside the package's "
                 "sphere, the rest hopping on (sheds much of the snow on level and pitched surfaces)"),
                ("fit_volume", "Fit Volume", "The paper's rule with the deposit widened until it holds the "
                 "package's whole volume"),
            )),
)

BY_NAME = {s.name: s for s in SETTINGS}

# What the baked mesh shows, and the grid of each frame it is made from.
OUTPUTS = (
    ("SNOW", "Snow Layer", "Only the snow, to show with the objects (grid 'snow')"),
    ("SURFACE", "Snow + Objects", "One mesh of the objects under their snow (grid 'surface'); it encloses the "
     "objects, so hide them to see their colours"),
)
GRID_OF_OUTPUT = {"SNOW": "snow", "SURFACE": "surface"}


def available(engine_names):
    """The rows the engine has, in table order."""
    names = set(engine_names)
    return [s for s in SETTINGS if s.name in names]


def rounded(value):
    """A float32 property value as the decimal the user typed: 0.05, not 0.0500000007.

    Six significant digits is what a float32 holds, so the same typed value always gives the same setting
    (the cache compares settings exactly).
    """
    return float(f"{value:.6g}")


def engine_value(setting, value):
    """The engine's value for a property value of ``setting``."""
    if setting.to_engine:
        value = setting.to_engine(value)
    if setting.kind == "float":
        value = rounded(value)
    elif setting.kind == "int":
        value = int(value)
    return value


def property_value(setting, value):
    """The property value for an engine (or command-line) value of ``setting``."""
    return setting.from_engine(value) if setting.from_engine else value


def engine_settings(values, engine_names, frames):
    """The settings dict of a bake: ``values`` (name -> property value) of the rows the engine has, plus
    ``frames``. Engine settings without a row keep the engine's defaults."""
    out = {s.name: engine_value(s, values[s.name]) for s in available(engine_names)}
    out["frames"] = int(frames)
    return out
