"""Snow Buildup's engine for Python: level sets, wind and snow buildup on OpenVDB.

This package knows nothing of Blender; the add-on and the command line both drive it.
"""

from ._core import (  # noqa: F401  (re-exported API)
    angle_of_repose,
    BuildupSettings,
    Cancelled,
    DualLevelSet,
    estimate_scan_bytes,
    Interrupter,
    LevelSet,
    Mesh,
    OpenMeshPolicy,
    read_vdb,
    required_half_width,
    scan_convert,
    set_thread_count,
    shape_height,
    shape_profile,
    shape_volume,
    Simulation,
    write_vdb,
    __version__,
)

__all__ = [
    "angle_of_repose",
    "BuildupSettings",
    "Cancelled",
    "DualLevelSet",
    "estimate_scan_bytes",
    "Interrupter",
    "LevelSet",
    "Mesh",
    "OpenMeshPolicy",
    "read_vdb",
    "required_half_width",
    "scan_convert",
    "set_thread_count",
    "shape_height",
    "shape_profile",
    "shape_volume",
    "Simulation",
    "write_vdb",
    "__version__",
]
