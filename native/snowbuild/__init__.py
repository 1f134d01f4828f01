"""Snow Buildup's engine for Python: level sets, wind and snow buildup on OpenVDB.

This package knows nothing of Blender; the add-on and the command line both drive it.
"""

from ._core import (  # noqa: F401  (re-exported API)
    Cancelled,
    DualLevelSet,
    Interrupter,
    LevelSet,
    Mesh,
    OpenMeshPolicy,
    __version__,
    estimate_scan_bytes,
    read_vdb,
    scan_convert,
    write_vdb,
)

__all__ = [
    "Cancelled",
    "DualLevelSet",
    "Interrupter",
    "LevelSet",
    "Mesh",
    "OpenMeshPolicy",
    "__version__",
    "estimate_scan_bytes",
    "read_vdb",
    "scan_convert",
    "write_vdb",
]
