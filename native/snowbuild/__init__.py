"""Snow Buildup's engine for Python: level sets, wind and snow buildup on OpenVDB.

This package knows nothing of Blender; the add-on and the command line both drive it. Everything public
of the compiled ``_core`` (see ``_core.pyi``) is re-exported here.
"""

from . import _core
from ._core import *  # noqa: F401,F403  (the engine's API, listed in _core.pyi)
from ._core import __version__  # noqa: F401

__all__ = sorted(name for name in dir(_core) if not name.startswith("_")) + ["__version__"]
