"""Finds and loads the engine, the ``snowbuild`` package with its compiled ``_core`` module.

The add-on zip bundles a copy as ``snow_buildup/snowbuild``; a development checkout uses the one built
under ``build/python`` put on ``sys.path`` instead. Loading is lazy so that the add-on can be enabled, and
explain itself, when the engine is missing or broken.
"""

import importlib
import importlib.util
import os
import re
import sys

_module = None

HOW_TO_FIX = (
    "Install the add-on from the snow_buildup-<version>.zip that the CMake build makes (it bundles the "
    "engine), or put the directory holding the snowbuild package (build/python of a checkout) on Blender's "
    "Python path, e.g. with the PYTHONPATH environment variable. The zip's engine is a CPython 3.11 "
    "module for Linux x86-64 (glibc 2.34 or newer) that brings its own OpenVDB and other libraries: it "
    "loads in a Blender whose Python is 3.11, such as Debian 12's Blender 3.4 or an official 4.2."
)


class NativeModuleError(RuntimeError):
    """The engine is missing, does not load, or is not the add-on's version."""


def addon_version():
    return tuple(sys.modules[__package__].bl_info["version"])


def load():
    """Return the snowbuild module, or raise NativeModuleError saying what is wrong and what to do."""
    global _module
    if _module is None:
        module = _import()
        check_version(getattr(module, "__version__", "unknown"), addon_version(), _where(module))
        _module = module
    return _module


def submodule(name):
    """A module of the loaded snowbuild package (``bake``, ``scene``), wherever that package lives."""
    return importlib.import_module(f"{load().__name__}.{name}")


def status():
    """One line for the user: which engine is loaded, or why none is."""
    try:
        module = load()
    except NativeModuleError as error:
        return str(error)
    return f"snowbuild {module.__version__} from {_where(module)}"


def check_version(found, expected, where="?"):
    if _version_tuple(found) != tuple(expected):
        want = ".".join(map(str, expected))
        raise NativeModuleError(
            f"the snowbuild engine at {where} is version {found}, but the add-on is {want}. "
            f"Rebuild and reinstall the add-on zip so that both come from one build. {HOW_TO_FIX}"
        )


def _import():
    problems = []
    bundled = f"{__package__}.snowbuild"
    if importlib.util.find_spec(bundled) is not None:
        try:
            return importlib.import_module(bundled)
        except Exception as error:  # noqa: BLE001  (e.g. built for another Python or libopenvdb)
            problems.append(f"the engine bundled in the add-on does not load ({error})")
    else:
        problems.append("the add-on has no bundled engine")
    try:
        return importlib.import_module("snowbuild")
    except ModuleNotFoundError as error:
        if error.name != "snowbuild":
            problems.append(f"the snowbuild package on sys.path does not load ({error})")
        else:
            problems.append("there is no snowbuild package on sys.path")
    except Exception as error:  # noqa: BLE001
        problems.append(f"the snowbuild package on sys.path does not load ({error})")
    raise NativeModuleError(f"Snow Buildup cannot load its engine: {'; '.join(problems)}. {HOW_TO_FIX}")


def _version_tuple(text):
    # "0.1.0", "0.1.0.dev3" and "0.1.0+local" all compare as (0, 1, 0).
    match = re.match(r"(\d+)\.(\d+)\.(\d+)", str(text))
    return tuple(int(part) for part in match.groups()) if match else None


def _where(module):
    path = getattr(module, "__file__", None)
    return os.path.dirname(path) if path else module.__name__
